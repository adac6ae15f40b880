"""foldgen arrays → a Mitsuba triangle mesh (positions, normals, UVs, per-vertex colour).

Mitsuba 3.9.1 builds a mesh from arrays as ``mi.Mesh(name, vertex_count, face_count,
has_vertex_normals=, has_vertex_texcoords=)`` and fills it through ``mi.traverse``; the newer
"from arrays" constructors in Mitsuba's current docs do not exist in this version. Buffers are
flat, float32 / uint32, and of whatever array type the active variant uses (LLVM arrays for
``llvm_ad_*``, ``drjit.scalar.ArrayX*`` for ``scalar_*``), so we build them from the type that
``traverse`` hands back instead of naming one.
"""
from __future__ import annotations

from typing import Any, cast

import numpy as np
import numpy.typing as npt

from foldgen.io.arrays import check_mesh, check_vertex_array
from foldgen.surface.topology import vertex_normals

__all__ = ["VERTEX_COLOR_ATTRIBUTE", "to_mitsuba_mesh"]

# Name of the per-vertex colour attribute; a BSDF reads it with
# {'type': 'mesh_attribute', 'name': VERTEX_COLOR_ATTRIBUTE}.
VERTEX_COLOR_ATTRIBUTE = "vertex_color"


def to_mitsuba_mesh(vertices: npt.ArrayLike, faces: npt.ArrayLike, *,
                    normals: npt.ArrayLike | None = None, uv: npt.ArrayLike | None = None,
                    vertex_color: npt.ArrayLike | None = None, name: str = "mesh",
                    bsdf: Any = None) -> Any:
    """Build an ``mi.Mesh`` in the active Mitsuba variant (the preferred one if none is).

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
        from foldgen.mitsuba.variants import choose_variant

        choose_variant()

    v, f = check_mesh(vertices, faces)
    n = len(v)
    if normals is None:
        nrm = vertex_normals(v, f)
    else:
        nrm = check_vertex_array("normals", normals, n, 3)
    tex = None if uv is None else check_vertex_array("uv", uv, n, 2)
    col = None if vertex_color is None else check_vertex_array("vertex_color", vertex_color, n, 3)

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
        # Mitsuba's stub says Sequence[float]; it takes the float32 array as it is
        mesh.add_attribute(VERTEX_COLOR_ATTRIBUTE, 3, cast(Any, col.astype(np.float32).ravel()))
    if bsdf is not None:
        mesh.set_bsdf(bsdf)
    return mesh
