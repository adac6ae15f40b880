"""foldgen arrays → a Mitsuba triangle mesh (positions, normals, UVs, per-vertex colour).

Mitsuba 3.9.1 builds a mesh from arrays as ``mi.Mesh(name, vertex_count, face_count,
has_vertex_normals=, has_vertex_texcoords=)`` and fills it through ``mi.traverse``; the newer
"from arrays" constructors in Mitsuba's current docs do not exist in this version. Buffers are
flat, float32 / uint32, and of whatever array type the active variant uses (LLVM arrays for
``llvm_ad_*``, ``drjit.scalar.ArrayX*`` for ``scalar_*``), so we build them from the type that
``traverse`` hands back instead of naming one.
"""
from __future__ import annotations

import numpy as np

from foldgen.errors import MeshError
from foldgen.surface.topology import vertex_normals

# Name of the per-vertex colour attribute; a BSDF reads it with
# {'type': 'mesh_attribute', 'name': VERTEX_COLOR_ATTRIBUTE}.
VERTEX_COLOR_ATTRIBUTE = "vertex_color"


def _as_vertex_array(name, arr, n, width):
    a = np.asarray(arr, dtype=np.float64)
    if a.shape != (n, width):
        raise MeshError(f"{name} must have shape ({n}, {width}) (one row per vertex); got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
        raise MeshError(f"{name} must be finite; row {bad} is {a[bad].tolist()}")
    return a


def check_mesh_arrays(vertices, faces):
    """Validate and convert ``vertices (n,3)`` and ``faces (m,3)``; returns float64, int64 copies.

    Raises
    ------
    MeshError
        Wrong shapes, non-finite coordinates, non-integer or out-of-range indices, no faces.
    """
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(f"vertices must have shape (n, 3); got {v.shape}")
    v = _as_vertex_array("vertices", v, len(v), 3)
    f_in = np.asarray(faces)
    if f_in.ndim != 2 or f_in.shape[1] != 3:
        raise MeshError(f"faces must have shape (m, 3); got {f_in.shape}")
    if len(f_in) == 0:
        raise MeshError("faces is empty; a preview needs at least one triangle")
    if not np.issubdtype(f_in.dtype, np.integer):
        raise MeshError(f"faces must hold integer vertex indices; got dtype {f_in.dtype}")
    f = f_in.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(
            f"faces index vertices 0..{len(v) - 1}; got indices from {int(f.min())} to {int(f.max())}"
        )
    return v, f


def to_mitsuba_mesh(vertices, faces, *, normals=None, uv=None, vertex_color=None, name="mesh",
                    bsdf=None):
    """Build an ``mi.Mesh`` in the active Mitsuba variant.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
        Counter-clockwise seen from the side the normal points to.
    normals : (n, 3) float, optional
        Vertex normals; default the area-weighted normals of
        :func:`foldgen.surface.topology.vertex_normals`. Rows of zeros (isolated vertices)
        are allowed.
    uv : (n, 2) float, optional
        Per-vertex texture coordinates (``vertex_texcoords``).
    vertex_color : (n, 3) float, optional
        Linear RGB stored as the mesh attribute ``"vertex_color"``; read it in a BSDF with
        ``{'type': 'mesh_attribute', 'name': 'vertex_color'}``.
    name : str
        Mitsuba's id for the shape (also its key prefix in ``mi.traverse(scene)``).
    bsdf : mitsuba.BSDF, optional
        Material to attach; default Mitsuba's grey diffuse.

    Returns
    -------
    mitsuba.Mesh

    Raises
    ------
    MeshError
        Bad shapes, non-finite values or out-of-range face indices.
    """
    import mitsuba as mi

    if mi.variant() is None:
        from foldgen.render.variants import choose_variant

        choose_variant()

    v, f = check_mesh_arrays(vertices, faces)
    n = len(v)
    if normals is None:
        nrm = vertex_normals(v, f)
    else:
        nrm = _as_vertex_array("normals", normals, n, 3)
    tex = None if uv is None else _as_vertex_array("uv", uv, n, 2)
    col = None if vertex_color is None else _as_vertex_array("vertex_color", vertex_color, n, 3)

    mesh = mi.Mesh(name, n, len(f), has_vertex_normals=True, has_vertex_texcoords=tex is not None)
    mesh.set_id(name)  # the constructor's name is only a label; the id is what lookups use
    params = mi.traverse(mesh)
    float_buffer = type(params["vertex_positions"])
    index_buffer = type(params["faces"])
    params["vertex_positions"] = float_buffer(v.astype(np.float32).ravel())
    params["faces"] = index_buffer(f.astype(np.uint32).ravel())
    params["vertex_normals"] = float_buffer(nrm.astype(np.float32).ravel())
    if tex is not None:
        params["vertex_texcoords"] = float_buffer(tex.astype(np.float32).ravel())
    params.update()
    if col is not None:
        mesh.add_attribute(VERTEX_COLOR_ATTRIBUTE, 3, col.astype(np.float32).ravel())
    if bsdf is not None:
        mesh.set_bsdf(bsdf)
    return mesh
