"""PLY: the one writer (binary little-endian) and the raw reader behind mesh loading.

The writer serves both the solve stage's ``rest.ply`` / ``folded.ply`` (through
:func:`foldgen.surface.io.save_mesh`: UVs and vertex groups) and the bake's ``folded.ply``
(positions and attributes): double ``x y z``, float attributes, optional float ``s t``
per vertex, ``uchar group_<name>`` 0/1 properties, and a face list of ``int`` indices with an
optional per-face ``texcoord`` list (6 floats, the three corners' UVs). The header says
``comment up_axis Z`` and ``comment units metres`` (see :mod:`foldgen.io.axes`).

The reader goes through trimesh's PLY parser (ASCII and binary; trimesh is a dependency for
mesh file I/O) but takes the raw element table, so vertices are never split or reordered.
"""
from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import numpy.typing as npt

from foldgen.errors import MeshError

__all__ = ["PLY_RESERVED", "attribute_columns", "read_ply", "write_ply"]

# Vertex properties that are positions, normals, colours or UVs, not attributes or groups.
PLY_RESERVED = frozenset({"x", "y", "z", "nx", "ny", "nz", "red", "green", "blue", "alpha",
                          "s", "t", "u", "v", "texture_u", "texture_v"})
_UV_NAMES = (("texture_u", "texture_v"), ("s", "t"), ("u", "v"))
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_PLY_TYPE = {"<f8": "double", "<f4": "float", "u1": "uchar"}


def attribute_columns(vertex_attributes: Mapping[str, npt.ArrayLike] | None, n: int, who: str
                      ) -> dict[str, np.ndarray]:
    """Float columns ``name`` or ``name_0 .. name_{k-1}`` of (n,) / (n, k) vertex attributes.

    Parameters
    ----------
    vertex_attributes : dict of str -> (n,) or (n, k) array_like, or None
    n : int
        Vertex count.
    who : str
        Who writes, for messages (``"save_mesh"``, ``"write_ply out/folded.ply"``).

    Returns
    -------
    dict of str -> (n,) float64

    Raises
    ------
    MeshError
        An attribute of another shape, or a name that is not letters, digits and underscores
        (PLY property names and glTF attribute names).
    """
    columns = {}
    for name, values in (vertex_attributes or {}).items():
        a = np.asarray(values, dtype=np.float64)
        if a.ndim not in (1, 2) or a.shape[0] != n:
            raise MeshError(f"{who}: vertex attribute {name!r} must have shape ({n},) or ({n}, k), "
                            f"got {a.shape}")
        if not _NAME.fullmatch(str(name)):
            raise MeshError(f"{who}: attribute name {name!r} must be letters, digits and underscores")
        if a.ndim == 1:
            columns[name] = a
        else:
            for k in range(a.shape[1]):
                columns[f"{name}_{k}"] = a[:, k]
    return columns


def write_ply(path: str | Path, vertices: np.ndarray, faces: np.ndarray,
              vertex_attributes: Mapping[str, npt.ArrayLike] | None = None, *,
              vertex_uv: np.ndarray | None = None, corner_uv: np.ndarray | None = None,
              vertex_groups: Mapping[str, np.ndarray] | None = None) -> Path:
    """Write a binary little-endian PLY file.

    Parameters
    ----------
    path : str or Path
    vertices : (n, 3) float
        Stored as doubles, foldgen's +Z-up frame as is.
    faces : (m, 3) int
    vertex_attributes : dict of str -> (n,) or (n, k) float, optional
        Float properties ``name`` or ``name_0 .. name_{k-1}``.
    vertex_uv : (n, 2) float, optional
        Float properties ``s t``.
    corner_uv : (m, 3, 2) float, optional
        The face list property ``texcoord`` (6 floats per face).
    vertex_groups : dict of str -> (n,) bool, optional
        ``uchar`` properties ``group_<name>``, 1 = in the group.

    Returns
    -------
    Path
    """
    v = np.asarray(vertices, dtype="<f8")
    f = np.asarray(faces, dtype="<i4")
    n, m = len(v), len(f)
    columns = attribute_columns(vertex_attributes, n, f"write_ply {path}")
    groups = dict(vertex_groups or {})
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    if vertex_uv is not None:
        fields += [("s", "<f4"), ("t", "<f4")]
    fields += [(name, "<f4") for name in columns]
    fields += [(f"group_{name}", "u1") for name in groups]
    names = [name for name, _ in fields]
    if len(set(names)) != len(names):
        clash = sorted({name for name in names if names.count(name) > 1})
        raise MeshError(f"write_ply {path}: property names {clash} occur twice; expected "
                        "attribute names other than x, y, z, s, t and the group_ names")
    vertex = np.zeros(n, dtype=fields)
    for k, axis in enumerate("xyz"):
        vertex[axis] = v[:, k]
    if vertex_uv is not None:
        uv = np.asarray(vertex_uv)
        vertex["s"], vertex["t"] = uv[:, 0], uv[:, 1]
    for name, values in columns.items():
        vertex[name] = values
    for name, mask in groups.items():
        vertex[f"group_{name}"] = mask
    face_fields = [("n", "u1"), ("vertex_indices", "<i4", (3,))]
    if corner_uv is not None:
        face_fields += [("n_uv", "u1"), ("texcoord", "<f4", (6,))]
    face = np.zeros(m, dtype=face_fields)
    face["n"] = 3
    face["vertex_indices"] = f
    if corner_uv is not None:
        face["n_uv"] = 6
        face["texcoord"] = np.asarray(corner_uv).reshape(m, 6)
    header = ["ply", "format binary_little_endian 1.0", "comment written by foldgen",
              "comment up_axis Z", "comment units metres", f"element vertex {n}"]
    header += [f"property {_PLY_TYPE[kind]} {name}" for name, kind in fields]
    header += [f"element face {m}", "property list uchar int vertex_indices"]
    if corner_uv is not None:
        header.append("property list uchar float texcoord")
    header.append("end_header")
    with open(path, "wb") as handle:
        handle.write(("\n".join(header) + "\n").encode("ascii"))
        handle.write(vertex.tobytes())
        handle.write(face.tobytes())
    return Path(path)


def read_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None,
                                        dict[str, np.ndarray]]:
    """Read a PLY file's triangles without splitting or reordering vertices.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    corner_uv : (m, 3, 2) float64 or None
        From the face property ``texcoord`` (6 floats per face), else from per-vertex
        ``texture_u texture_v``, ``s t`` or ``u v``.
    table : dict of str -> (n,) array
        Every vertex property by name (:func:`foldgen.io.meshes.gather_columns` turns those
        outside :data:`PLY_RESERVED` into attributes and groups).

    Raises
    ------
    MeshError
        The file has no face element.
    """
    import trimesh

    with open(path, "rb") as handle:
        kwargs = trimesh.exchange.ply.load_ply(handle, fix_texture=False, skip_materials=True)
    raw = kwargs["metadata"]["_ply_raw"]
    if "faces" not in kwargs or kwargs.get("faces") is None:
        raise MeshError(f"{path}: the PLY file has no faces; expected a triangle surface")
    vertex_data = raw["vertex"]["data"]
    if isinstance(vertex_data, np.ndarray) and vertex_data.dtype.names:
        table = {name: vertex_data[name] for name in vertex_data.dtype.names}
    else:
        table = dict(vertex_data)
    # trimesh's ASCII reader gives (n, 1) columns.
    table = {name: (np.asarray(c)[:, 0] if np.ndim(c) == 2 and np.shape(c)[1] == 1
                    else np.asarray(c)) for name, c in table.items()}
    faces = np.asarray(kwargs["faces"])
    corner_uv = None
    face_data = raw["face"]["data"]
    texcoord = None
    try:
        if (isinstance(face_data, np.ndarray) and face_data.dtype.names
                and "texcoord" in face_data.dtype.names):
            texcoord = np.asarray(face_data["texcoord"]["f1"])
        elif isinstance(face_data, dict) and "texcoord" in face_data:
            texcoord = np.asarray(face_data["texcoord"])
    except (KeyError, ValueError, IndexError):
        texcoord = None
    if texcoord is not None and texcoord.shape == (len(faces), 6):
        corner_uv = texcoord.reshape(-1, 3, 2).astype(np.float64)
    else:
        for u_name, v_name in _UV_NAMES:
            if u_name in table and v_name in table:
                vertex_uv = np.column_stack([table[u_name], table[v_name]]).astype(np.float64)
                corner_uv = vertex_uv[faces]
                break
    vertices = np.asarray(kwargs["vertices"], dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    return vertices, faces, corner_uv, table
