"""Texel rasterisation of a UV atlas, and chart padding.

Each texel centre that lies inside a triangle of the atlas is *covered*: it gets that triangle and
its barycentric coordinates. Bilinear filtering at a point just inside a chart's edge also reads
texels whose centres lie just outside it, so texels within ``band`` texels of a triangle (and
inside none) get the nearest such triangle with *extrapolated* barycentrics (some slightly
negative): the bake then evaluates the surface's linear continuation there, which is what a
bilinear lookup next to the edge needs. Further out, :func:`dilate` copies the average of
already-filled neighbours outward, ring by ring, up to the padding, so mip levels down to
``log2(padding)`` still average chart texels with chart-like values instead of background.

Texel (i, j): column i, row j from the **bottom**, centre ``((i + .5) / W, (j + .5) / H)`` in UV
(the OpenGL convention of :mod:`foldgen.textures`); arrays are indexed ``[j, i]``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numba
import numpy as np
import numpy.typing as npt


@dataclass(frozen=True, eq=False)
class Raster:
    """Per-texel triangle assignment.

    Attributes
    ----------
    face : (H, W) int32
        Triangle index, or -1 for texels that are neither covered nor in the band.
    bary : (H, W, 3) float64
        Barycentric coordinates in that triangle (extrapolated in the band).
    covered : (H, W) bool
        Texel centre inside a triangle.
    """

    face: np.ndarray
    bary: np.ndarray
    covered: np.ndarray

    @property
    def filled(self) -> np.ndarray:
        """(H, W) bool: covered or in the band (texels the bake evaluates)."""
        return self.face >= 0


@numba.njit(cache=True)
def _raster_kernel(uv_pix, faces, width, height, band, face_out, bary_out, dist_out):
    for f in range(faces.shape[0]):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        ax, ay = uv_pix[a, 0], uv_pix[a, 1]
        bx, by = uv_pix[b, 0], uv_pix[b, 1]
        cx, cy = uv_pix[c, 0], uv_pix[c, 1]
        area2 = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
        if abs(area2) < 1e-12:
            continue
        # Distance from an edge's line per unit of the opposite barycentric: height / 1.
        la = np.hypot(cx - bx, cy - by)
        lb = np.hypot(ax - cx, ay - cy)
        lc = np.hypot(bx - ax, by - ay)
        ha = abs(area2) / max(la, 1e-300)
        hb = abs(area2) / max(lb, 1e-300)
        hc = abs(area2) / max(lc, 1e-300)
        x0 = max(int(np.floor(min(ax, bx, cx) - band - 0.5)), 0)
        x1 = min(int(np.ceil(max(ax, bx, cx) + band - 0.5)), width - 1)
        y0 = max(int(np.floor(min(ay, by, cy) - band - 0.5)), 0)
        y1 = min(int(np.ceil(max(ay, by, cy) + band - 0.5)), height - 1)
        inv = 1.0 / area2
        for j in range(y0, y1 + 1):
            py = j + 0.5
            for i in range(x0, x1 + 1):
                px = i + 0.5
                wa = ((bx - px) * (cy - py) - (cx - px) * (by - py)) * inv
                wb = ((cx - px) * (ay - py) - (ax - px) * (cy - py)) * inv
                wc = 1.0 - wa - wb
                d = 0.0
                if wa < 0.0:
                    d = max(d, -wa * ha)
                if wb < 0.0:
                    d = max(d, -wb * hb)
                if wc < 0.0:
                    d = max(d, -wc * hc)
                if d > band or d >= dist_out[j, i]:
                    continue
                dist_out[j, i] = d
                face_out[j, i] = f
                bary_out[j, i, 0] = wa
                bary_out[j, i, 1] = wb
                bary_out[j, i, 2] = wc


def rasterise(uv: npt.ArrayLike, faces: npt.ArrayLike, resolution: int | tuple[int, int],
              band: float = 1.5) -> Raster:
    """Assign texels of a ``resolution``² atlas to triangles.

    Parameters
    ----------
    uv : (k, 2) float
        Per split vertex, in [0, 1] (OpenGL convention).
    faces : (l, 3) int
    resolution : int or (W, H)
    band : float
        Texels whose centre is within this distance (texels) of a triangle, outside all of them,
        get extrapolated barycentrics.

    Returns
    -------
    Raster
    """
    w, h = cast(tuple[int, int], (resolution, resolution) if np.isscalar(resolution) else resolution)
    w, h = int(w), int(h)
    uv_pix = np.asarray(uv, dtype=np.float64) * np.array([w, h], dtype=np.float64)
    face = np.full((h, w), -1, dtype=np.int32)
    bary = np.zeros((h, w, 3), dtype=np.float64)
    dist = np.full((h, w), np.inf, dtype=np.float64)
    _raster_kernel(uv_pix, np.ascontiguousarray(faces, dtype=np.int32), w, h, float(band), face, bary, dist)
    return Raster(face, bary, dist == 0.0)


@numba.njit(cache=True)
def _dilate_kernel(values, ring, order):
    h, w, c = values.shape
    acc = np.zeros(c)
    for q in order:
        j, i = q // w, q % w
        r = ring[j, i]
        n = 0
        acc[:] = 0.0
        for dj in range(-1, 2):
            jj = j + dj
            if jj < 0 or jj >= h:
                continue
            for di in range(-1, 2):
                ii = i + di
                if ii < 0 or ii >= w or ring[jj, ii] >= r:
                    continue
                n += 1
                for k in range(c):
                    acc[k] += values[jj, ii, k]
        if n > 0:
            for k in range(c):
                values[j, i, k] = acc[k] / n


def dilate(values: np.ndarray, known: np.ndarray, rings: int) -> tuple[np.ndarray, np.ndarray]:
    """Grow known texels outward by ``rings`` rings (8-neighbour average), on a copy.

    Ring r holds the texels at chessboard distance r from the known ones; each takes the mean of
    its neighbours in earlier rings. Only those texels are visited (ordered by ring), not the
    whole image once per ring.

    Parameters
    ----------
    values : (H, W) or (H, W, C) float
    known : (H, W) bool
    rings : int

    Returns
    -------
    values : same shape as the input (float32 stays float32, anything else becomes float64)
    filled : (H, W) bool
        Known after dilation.
    """
    from scipy.ndimage import distance_transform_cdt

    arr = np.array(values, dtype=np.float32 if np.asarray(values).dtype == np.float32 else np.float64)
    flat = arr.ndim == 2
    if flat:
        arr = arr[..., None]
    out = np.ascontiguousarray(arr)
    known = np.asarray(known, dtype=bool)
    if not known.any():
        return (out[..., 0] if flat else out), known.copy()
    ring = distance_transform_cdt(~known, metric="chessboard").astype(np.int32)
    grow = (ring > 0) & (ring <= int(rings))
    flat_ring = ring.ravel()
    cand = np.nonzero(grow.ravel())[0]
    order = cand[np.argsort(flat_ring[cand], kind="stable")]
    _dilate_kernel(out, ring, order.astype(np.int64))
    return (out[..., 0] if flat else out), known | grow
