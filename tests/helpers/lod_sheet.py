"""A hand-made LOD for the look-dev tests, built without the bake stage.

A flat LOD sheet with two UV charts (the right one mirrored in u, as xatlas mirrors about half
its charts), its MikkTSpace tangents, and a tangent-space normal map and displacement map
holding the analytic normals and heights of a diagonal sinusoid; plus the matching high-res
folded sheet. tests/test_lookdev_normalmap.py and tests/test_lookdev_compare.py use it (it
lived in the first, which the second imported).
"""
from __future__ import annotations

import numpy as np

from foldgen.bake.raster import dilate, rasterise
from foldgen.bake.tangents import encode_in_frames, pixel_frames, vertex_tangents
from tests.helpers.synthetic import grid_faces

WAVELENGTH = 0.125
AMPLITUDE = 0.008


def height(x, y):
    """Diagonal folds: the normal has x and y slopes, so a y flip on a chart shows."""
    return AMPLITUDE * np.sin(2 * np.pi * (x + y) / WAVELENGTH)


def height_normal(x, y):
    """Unit normals (..., 3) of :func:`height` at ``x``, ``y``."""
    g = AMPLITUDE * 2 * np.pi / WAVELENGTH * np.cos(2 * np.pi * (x + y) / WAVELENGTH)
    n = np.stack([-g, -g, np.ones_like(g)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def folded_highres(n=121):
    """The folded sheet on an n x n grid: folded (n², 3), flat base (n², 3), faces int32."""
    t = np.linspace(-0.5, 0.5, n)
    x, y = np.meshgrid(t, t)
    v = np.stack([x.ravel(), y.ravel(), height(x, y).ravel()], axis=1)
    return v, np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1), grid_faces(n, n)


def chart_uv(x, y, mirrored):
    """UVs (k, 2) of sheet points on their chart (the right chart mirrored in u)."""
    u = 0.99 - 0.96 * x if mirrored else 0.01 + 0.96 * (x + 0.5)
    return np.stack([u, 0.01 + 0.98 * (y + 0.5)], axis=-1)


def uv_to_xy(uv, mirrored):
    """Inverse of :func:`chart_uv`: sheet x, y of UVs (..., 2)."""
    x = np.where(mirrored, (0.99 - uv[..., 0]) / 0.96, (uv[..., 0] - 0.01) / 0.96 - 0.5)
    return x, (uv[..., 1] - 0.01) / 0.98 - 0.5


def synthetic_lod(cells=6, resolution=128, mirror=True):
    """Flat LOD in z = 0 over [-0.5, 0.5]^2, split at x = 0 into two charts.

    Returns a dict in render_comparison's ``lod`` format with array maps (row 0 at v = 0):
    ``vertices, faces, uv, tangents, normals, normal_map (MikkTSpace), displacement``.
    """
    half = cells // 2
    xs_left = np.linspace(-0.5, 0.0, half + 1)
    xs_right = np.linspace(0.0, 0.5, half + 1)
    ys = np.linspace(-0.5, 0.5, cells + 1)
    verts, uvs, faces = [], [], []
    offset = 0
    for xs, mirrored in ((xs_left, False), (xs_right, mirror)):
        x, y = np.meshgrid(xs, ys)
        verts.append(np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1))
        uvs.append(chart_uv(x.ravel(), y.ravel(), mirrored))
        f = grid_faces(len(ys), len(xs)) + offset
        faces.append(f)
        offset += x.size
    v = np.concatenate(verts)
    uv = np.concatenate(uvs)
    f = np.concatenate(faces).astype(np.int32)
    normals = np.tile([0.0, 0.0, 1.0], (len(v), 1))
    tangents = vertex_tangents(v, normals, uv, f)
    raster = rasterise(uv, f, resolution, band=1.5)
    filled = raster.filled
    h, w = filled.shape
    jj, ii = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    tex_uv = np.stack([(ii + 0.5) / w, (jj + 0.5) / h], axis=-1)[filled]
    face = raster.face[filled]
    mirrored = (tangents[f[face, 0], 3] < 0) if mirror else np.zeros(len(face), bool)
    x, y = uv_to_xy(tex_uv, mirrored)
    vT, vB, vN = pixel_frames(normals, tangents, f, face, raster.bary[filled])
    coeff = encode_in_frames(height_normal(x, y), vT, vB, vN)
    nm = np.zeros((h, w, 3))
    nm[..., 2] = 1.0
    nm[filled] = coeff / np.linalg.norm(coeff, axis=1, keepdims=True)
    nm, _ = dilate(nm, filled, 8)
    disp = np.zeros((h, w))
    disp[filled] = height(x, y)
    disp, _ = dilate(disp, filled, 8)
    return {"vertices": v, "faces": f, "uv": uv, "tangents": tangents, "normals": normals,
            "normal_map": nm, "displacement": disp}
