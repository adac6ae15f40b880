"""Mesh files in and out as :class:`Surface`: OBJ, PLY, STL, GLB/GLTF (formats in :mod:`foldgen.io`).

Loading (:func:`load_mesh`) returns a welded :class:`Surface` and a report:

* **Welding.** trimesh splits a vertex wherever its corners carry different UVs (OBJ, GLB), and
  STL is a triangle soup. Those copies are welded back by exact position, the UVs staying per
  corner, with one report line (an OBJ without ``vt`` and groups is not split, so its coincident
  vertices are the file's own and go to :func:`check_surface`). PLY is read from trimesh's raw element table without splitting,
  so coincident vertices in a PLY are real duplicates and go to :func:`check_surface`.
* **UVs.** OBJ ``vt``; PLY face ``texcoord`` (6 floats per triangle) or per-vertex
  ``s t`` / ``u v`` / ``texture_u texture_v``; glTF ``TEXCOORD_0`` (trimesh flips it to v up).
* **Vertex attributes.** PLY vertex properties other than position, normal, colour and UV become
  ``vertex_attributes``; properties ``name_0 .. name_{k-1}`` are gathered into one (n, k)
  attribute ``name``. glTF custom attributes (``_name``) likewise, without the underscore.
* **Vertex groups.** A PLY property or glTF attribute named ``group_<name>`` becomes group
  ``<name>`` (non-zero = in); an integer PLY property holding only 0 and 1 becomes a group
  under its own name. OBJ ``g`` groups (or, without any ``g``, several ``o`` objects) become
  groups named as in the file, a vertex on the border of two groups being in both.
  STL carries none of these.
* **Checks.** The result goes through :func:`check_surface` with ``repair`` and
  ``repair_nonmanifold``, and positions are multiplied by ``scale`` first.

Vertex and face order follow the file where the parser keeps it (PLY, STL after welding in
order of first appearance); trimesh regroups OBJ faces by group and material.

Saving (:func:`save_mesh`) writes binary little-endian PLY (double positions, float attributes,
uchar groups, per-vertex ``s t`` and per-face ``texcoord`` from the corner UVs), OBJ (``v``,
``vt`` from the corner UVs, ``f v/vt``; OBJ has no place for attributes or groups) and GLB
(vertices split at UV seams as glTF needs; attributes and groups as custom ``_name`` /
``_group_name`` float attributes; positions stored as they are, not turned to +Y up, so
:func:`load_mesh` reads them back unchanged).

The file formats themselves (parsing, encoding) are :mod:`foldgen.io`'s; this module adds what
makes a :class:`Surface`: welding, UV corners, groups, and :func:`check_surface`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from foldgen.errors import MeshError
from foldgen.io.gltf import write_glb
from foldgen.io.meshes import LOAD_FORMATS, RawMesh, check_mesh_path, read_mesh
from foldgen.io.obj import write_obj
from foldgen.io.ply import attribute_columns, write_ply
from foldgen.surface.checks import check_surface
from foldgen.surface.mesh import Surface
from foldgen.surface.topology import unique_rows

__all__ = ["LOAD_FORMATS", "SAVE_FORMATS", "load_mesh", "save_mesh"]

SAVE_FORMATS = (".ply", ".obj", ".glb")


def _weld_exact(loaded, report):
    vertices = loaded.vertices
    if len(vertices) == 0:
        return loaded
    first, inverse = unique_rows(vertices)
    n_copies = len(vertices) - len(first)
    if n_copies == 0:
        return loaded
    # Keep the order in which positions first appear.
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    new_index = rank[inverse]
    keep = first[order]
    groups = {}
    for name, mask in loaded.groups.items():
        merged = np.zeros(len(keep), bool)
        np.logical_or.at(merged, new_index, mask)
        groups[name] = merged
    report.append(f"welded {n_copies} vertex {'copy' if n_copies == 1 else 'copies'} ({loaded.split})")
    return RawMesh(
        vertices[keep],
        new_index[loaded.faces],
        loaded.corner_uv,
        {name: values[keep] for name, values in loaded.attributes.items()},
        groups,
    )


def load_mesh(path: str | Path, *, scale: float = 1.0, repair: bool = True,
              repair_nonmanifold: bool = False) -> tuple[Surface, list[str]]:
    """Read a mesh file into a checked :class:`Surface`.

    Parameters
    ----------
    path : str or Path
        ``.obj``, ``.ply``, ``.stl``, ``.glb`` or ``.gltf``.
    scale : float
        Uniform scale applied to positions after loading.
    repair : bool
        Passed to :func:`check_surface`.
    repair_nonmanifold : bool
        Passed to :func:`check_surface`: drop the faces beyond two on an edge and split bow-tie
        vertices instead of refusing them (after the weld, so the weld cannot undo a split).

    Returns
    -------
    surface : Surface
        Named after the file's stem.
    report : list of str
        Welding and repair lines.
    """
    path = Path(path)
    check_mesh_path(path)
    if not (isinstance(scale, (int, float)) and np.isfinite(scale) and scale > 0):
        raise MeshError(f"{path}: scale must be a number > 0, got {scale!r}")
    report: list[str] = []
    loaded = read_mesh(path, report)
    if loaded.split is not None:
        loaded = _weld_exact(loaded, report)
    surface = Surface(
        loaded.vertices * float(scale),
        loaded.faces,
        loaded.corner_uv,
        None,
        loaded.groups,
        loaded.attributes,
        path.stem,
    )
    surface, check_report = check_surface(surface, repair=repair,
                                          repair_nonmanifold=repair_nonmanifold, source=str(path))
    return surface, report + check_report


# ----------------------------------------------------------------------------- writers

def _save_obj(path, surface):
    uv = uv_faces = None
    if surface.corner_uv is not None:
        corners = surface.corner_uv.reshape(-1, 2)
        first, uv_index = unique_rows(corners)
        uv, uv_faces = corners[first], uv_index.reshape(-1, 3)
    # 17 digits: positions and UVs read back bit for bit; +Z up, as solved.
    write_obj(path, surface.vertices, surface.faces, uv=uv, uv_faces=uv_faces, up="z", digits=17,
              comments=[f"written by foldgen: {surface.n_vertices} vertices, {surface.n_faces} faces"])


def _save_glb(path, surface, columns):
    faces = surface.faces
    uv = None
    if surface.corner_uv is not None:
        # glTF has one UV per vertex: one vertex per distinct (vertex, UV) corner.
        corner_key = np.column_stack([faces.reshape(-1, 1).astype(np.float64), surface.corner_uv.reshape(-1, 2)])
        first, inverse = unique_rows(corner_key)
        unique = corner_key[first]
        source = unique[:, 0].astype(np.int64)
        faces = inverse.reshape(-1, 3)
        uv = unique[:, 1:]
    else:
        source = np.arange(surface.n_vertices)
    attributes = {name: values[source] for name, values in columns.items()}
    attributes.update({f"group_{name}": mask[source] for name, mask in surface.vertex_groups.items()})
    write_glb(path, surface.vertices[source], faces, uv=uv, attributes=attributes, y_up=False,
              name=surface.name or "mesh", generator="foldgen", material_name="surface")


def save_mesh(path: str | Path, surface: Surface,
              vertex_attributes: dict[str, np.ndarray] | None = None) -> None:
    """Write ``surface`` as PLY, OBJ or GLB (by the file suffix).

    Parameters
    ----------
    path : str or Path
    surface : Surface
    vertex_attributes : dict[str, (n,) or (n, k) array] or None
        Extra per-vertex attributes written beside the surface's own (PLY and GLB).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SAVE_FORMATS:
        raise MeshError(f"{path}: cannot write format {suffix or '(none)'!r}; expected one of {', '.join(SAVE_FORMATS)}")
    columns = attribute_columns({**surface.vertex_attributes, **(vertex_attributes or {})},
                                surface.n_vertices, "save_mesh")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".ply":
        write_ply(path, surface.vertices, surface.faces, columns, vertex_uv=surface.vertex_uv,
                  corner_uv=surface.corner_uv, vertex_groups=surface.vertex_groups)
    elif suffix == ".obj":
        _save_obj(path, surface)
    else:
        _save_glb(path, surface, columns)
