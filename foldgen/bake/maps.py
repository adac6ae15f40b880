"""Baking: from each texel of the LOD's atlas, a ray along the LOD normal to the high-res surface.

For every texel the rasteriser assigned (covered, or in the band next to a chart) we evaluate the
LOD at the texel centre: position ``p``, normal and tangent interpolants ``vN`` and ``vT`` and
``vB = w cross(vN, vT)`` (see :mod:`foldgen.surface.tangents`). The ray ``p + s n`` with ``n = vN /
|vN|`` is cast both ways up to ``max_distance``; the nearer hit ``h`` wins. The maps are then

* **displacement** ``s`` (metres, signed, positive along ``n``): ``p + s n`` is the hit;
* **vector displacement**, the offset ``o = h - p`` (metres) to the folded surface's point ``h``
  (the ray's hit, or the material correspondence of :func:`material_targets` when the bake has
  the rest surface), stored twice: in *object* space (foldgen's x, y, z = Blender's object
  axes), and in *tangent* space in the convention of Blender's Vector Displacement node (and
  Mudbox / ZBrush "Y-up" tangent maps): ``(r, g, b)`` with ``o = r T + g N + b B``, where ``N``
  is the unit interpolated normal, ``T`` the interpolated MikkTSpace tangent and
  ``B = normalize(w cross(N, T))``, the frame Cycles builds (``svm_node_vector_displacement``);
* **normal** ``(x, y, z)``, unit, with ``normalize(x vT + y vB + z vN)`` equal to the high-res
  surface's interpolated vertex normal at ``h``: exactly how a MikkTSpace / glTF renderer
  decodes it.

Texels whose ray misses in both directions, and texels outside the band, are filled by
:func:`foldgen.bake.raster.dilate` from their neighbours; the misses among *covered* texels are
counted and reported.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np

from foldgen.bake.raster import dilate

if TYPE_CHECKING:
    from foldgen.bake.raster import Raster
    from foldgen.mitsuba.cast import RayCaster


@dataclass(frozen=True, eq=False)
class Maps:
    """Baked maps, row 0 at the bottom (v = 0), float32.

    Attributes
    ----------
    normal : (H, W, 3)
        Tangent-space unit normals, components in [-1, 1].
    displacement : (H, W)
        Signed distance along the LOD normal, metres.
    vector_displacement : (H, W, 3)
        Tangent-space offset, metres, Blender's channel order (T, N, B).
    vector_displacement_object : (H, W, 3)
        Object-space offset, metres.
    coverage : (H, W)
        1 where the texel centre lies in a chart, else 0.
    covered_texels, missed_texels : int
        Covered texels, and those among them whose ray hit nothing.
    """

    normal: np.ndarray
    displacement: np.ndarray
    vector_displacement: np.ndarray
    vector_displacement_object: np.ndarray
    coverage: np.ndarray
    covered_texels: int
    missed_texels: int

    @property
    def miss_fraction(self) -> float:
        return self.missed_texels / max(self.covered_texels, 1)


def auto_max_distance(caster_lod: RayCaster, hi_vertices: np.ndarray, hi_normals: np.ndarray,
                      diagonal: float, sample: int = 200_000, seed: int = 0) -> float:
    """A ray length that reaches the high-res surface from the LOD: measured, not guessed.

    Casts from (a sample of) the high-res vertices along their normals, both ways, against the
    LOD, and takes 1.5 times the 99.9th percentile of the distances found, plus 0.1 % of the
    bounding-box diagonal: the fold amplitude as this LOD sees it, with margin. Clamped to
    [0.2 %, 10 %] of the diagonal; 2 % if nothing is hit.
    """
    rng = np.random.default_rng(seed)
    idx = np.arange(len(hi_vertices))
    if len(idx) > sample:
        idx = rng.choice(idx, sample, replace=False)
    hits = caster_lod.nearest_both_ways(hi_vertices[idx], hi_normals[idx], 0.1 * diagonal)
    found = np.abs(hits.t[hits.hit])
    if len(found) == 0:
        return 0.02 * diagonal
    d = 1.5 * float(np.percentile(found, 99.9)) + 1e-3 * diagonal
    return float(np.clip(d, 2e-3 * diagonal, 0.1 * diagonal))


@numba.njit(cache=True)
def _texel_frames(jj, ii, face_grid, bary_grid, pos, nrm, tan, faces):
    """LOD position, unit normal and MikkTSpace (vT, vB, vN) at each listed texel centre."""
    n_tex = len(jj)
    p = np.empty((n_tex, 3))
    n = np.empty((n_tex, 3))
    frame = np.empty((n_tex, 3, 3))
    for q in range(n_tex):
        f = face_grid[jj[q], ii[q]]
        for k in range(3):
            p[q, k] = 0.0
            frame[q, 0, k] = 0.0
            frame[q, 2, k] = 0.0
        for c in range(3):
            v = faces[f, c]
            b = bary_grid[jj[q], ii[q], c]
            for k in range(3):
                p[q, k] += b * pos[v, k]
                frame[q, 0, k] += b * tan[v, k]
                frame[q, 2, k] += b * nrm[v, k]
        w = tan[faces[f, 0], 3]
        t0, t1, t2 = frame[q, 0, 0], frame[q, 0, 1], frame[q, 0, 2]
        n0, n1, n2 = frame[q, 2, 0], frame[q, 2, 1], frame[q, 2, 2]
        frame[q, 1, 0] = w * (n1 * t2 - n2 * t1)
        frame[q, 1, 1] = w * (n2 * t0 - n0 * t2)
        frame[q, 1, 2] = w * (n0 * t1 - n1 * t0)
        ln = max(np.sqrt(n0 * n0 + n1 * n1 + n2 * n2), 1e-300)
        n[q, 0], n[q, 1], n[q, 2] = n0 / ln, n1 / ln, n2 / ln
    return p, n, frame


@numba.njit(cache=True)
def _solve3(frame, q, v0, v1, v2, out):
    """out = coefficients (x, y, z) with x T + y B + z N = v (Cramer, rows of the inverse)."""
    t0, t1, t2 = frame[q, 0, 0], frame[q, 0, 1], frame[q, 0, 2]
    b0, b1, b2 = frame[q, 1, 0], frame[q, 1, 1], frame[q, 1, 2]
    n0, n1, n2 = frame[q, 2, 0], frame[q, 2, 1], frame[q, 2, 2]
    c0, c1, c2 = b1 * n2 - b2 * n1, b2 * n0 - b0 * n2, b0 * n1 - b1 * n0  # B x N
    d0, d1, d2 = n1 * t2 - n2 * t1, n2 * t0 - n0 * t2, n0 * t1 - n1 * t0  # N x T
    e0, e1, e2 = t1 * b2 - t2 * b1, t2 * b0 - t0 * b2, t0 * b1 - t1 * b0  # T x B
    det = t0 * c0 + t1 * c1 + t2 * c2
    out[0] = (c0 * v0 + c1 * v1 + c2 * v2) / det
    out[1] = (d0 * v0 + d1 * v1 + d2 * v2) / det
    out[2] = (e0 * v0 + e1 * v1 + e2 * v2) / det


@numba.njit(cache=True)
def _encode(jj, ii, n, frame, s, hit_face, hit_bary, hi_faces, hi_normals, offset, stack, known):
    """Write normal coefficients, displacement and vector displacements into ``stack``.

    ``offset`` (p, 3): object-space offset from the LOD point to the folded surface's point."""
    coeff = np.empty(3)
    tnb = np.empty((1, 3, 3))
    # an int64, not the literal 0, which numba would compile _solve3 for a second time
    first = np.int64(0)
    for q in range(len(jj)):
        j, i = jj[q], ii[q]
        if hit_face[q] < 0:
            stack[j, i, 0], stack[j, i, 1], stack[j, i, 2] = 0.0, 0.0, 1.0
            continue
        h0 = h1 = h2 = 0.0
        for c in range(3):
            v = hi_faces[hit_face[q], c]
            b = hit_bary[q, c]
            h0 += b * hi_normals[v, 0]
            h1 += b * hi_normals[v, 1]
            h2 += b * hi_normals[v, 2]
        _solve3(frame, q, h0, h1, h2, coeff)
        ln = max(np.sqrt(coeff[0] ** 2 + coeff[1] ** 2 + coeff[2] ** 2), 1e-300)
        stack[j, i, 0], stack[j, i, 1], stack[j, i, 2] = coeff[0] / ln, coeff[1] / ln, coeff[2] / ln
        stack[j, i, 3] = s[q]
        # Blender's frame: rows (T, B, N) for _solve3 with N unit and B = normalize(w N x T).
        lb = max(np.sqrt(frame[q, 1, 0] ** 2 + frame[q, 1, 1] ** 2 + frame[q, 1, 2] ** 2), 1e-300)
        for k in range(3):
            tnb[0, 0, k] = frame[q, 0, k]
            tnb[0, 1, k] = frame[q, 1, k] / lb
            tnb[0, 2, k] = n[q, k]
        _solve3(tnb, first, offset[q, 0], offset[q, 1], offset[q, 2], coeff)
        stack[j, i, 4], stack[j, i, 5], stack[j, i, 6] = coeff[0], coeff[2], coeff[1]
        stack[j, i, 7], stack[j, i, 8], stack[j, i, 9] = offset[q, 0], offset[q, 1], offset[q, 2]
        known[j, i] = True


def bake_maps(raster: Raster, split_positions: np.ndarray, split_normals: np.ndarray,
              split_tangents: np.ndarray, split_faces: np.ndarray, caster_hi: RayCaster,
              hi_faces: np.ndarray, hi_normals: np.ndarray, max_distance: float, padding: int,
              targets: Callable[..., np.ndarray] | None = None
              ) -> tuple[Maps, dict[str, float]]:
    """Cast the texels' rays and build the maps.

    Parameters
    ----------
    raster : foldgen.bake.raster.Raster
    split_positions, split_normals : (k, 3) float
    split_tangents : (k, 4) float
    split_faces : (l, 3) int
    caster_hi : foldgen.bake.cast.RayCaster
        Holds the high-res surface.
    hi_faces : (m, 3) int
    hi_normals : (n, 3) float
        High-res unit vertex normals.
    max_distance : float
    padding : int
        Texels to dilate past the band.
    targets : callable, optional
        ``targets(face, bary, p, hits)`` -> (p, 3) folded-surface points for the vector maps
        (material correspondence); default: the ray hits ``p + s n``.

    Returns
    -------
    Maps
    timings : dict
        Seconds for ``cast`` and ``encode`` and ``pad``.
    """
    import time

    h, w = raster.face.shape
    jj, ii = np.nonzero(raster.filled)
    p, n, frame = _texel_frames(jj, ii, raster.face, raster.bary, np.ascontiguousarray(split_positions, dtype=np.float64),
                                np.ascontiguousarray(split_normals, dtype=np.float64),
                                np.ascontiguousarray(split_tangents, dtype=np.float64),
                                np.ascontiguousarray(split_faces, dtype=np.int64))

    t0 = time.perf_counter()
    # A ray that starts exactly on a triangle is not reported as hitting it (Mitsuba's
    # self-intersection epsilon): where the LOD coincides with the high-res surface (a flat
    # region, lod="base" on an unmoved patch) every texel would miss. Start a hair off, along n.
    delta = 2e-6 * max(float(np.abs(p).max()) if len(p) else 0.0, float(max_distance))
    hits = caster_hi.nearest_both_ways(p + delta * n, n, max_distance + delta)
    hits = type(hits)(np.where(np.isnan(hits.t), hits.t, hits.t + delta), hits.face, hits.bary)
    t1 = time.perf_counter()
    ok = hits.hit
    stack = np.zeros((h, w, 10), dtype=np.float32)
    stack[..., 2] = 1.0  # neutral normal outside charts
    known = np.zeros((h, w), dtype=bool)
    s = np.where(ok, hits.t, 0.0)
    offset = s[:, None] * n
    if targets is not None:
        found = targets(raster.face[jj, ii], raster.bary[jj, ii], p, hits)
        good = np.all(np.isfinite(found), axis=1)
        offset[good] = found[good] - p[good]
    _encode(jj, ii, n, frame, s, hits.face, hits.bary,
            np.ascontiguousarray(hi_faces, dtype=np.int64), np.ascontiguousarray(hi_normals, dtype=np.float64),
            np.ascontiguousarray(offset), stack, known)
    t2 = time.perf_counter()
    # Misses inside the band are refilled from neighbours like the gutter; so are holes.
    rings = int(np.ceil(padding)) + 2
    stack, _ = dilate(stack, known, rings)
    normal = stack[..., 0:3]
    normal /= np.maximum(np.linalg.norm(normal, axis=2, keepdims=True), 1e-30)
    t3 = time.perf_counter()

    covered = raster.covered
    missed = int(np.count_nonzero(covered[jj, ii] & ~ok))
    maps = Maps(
        normal=normal.astype(np.float32),
        displacement=stack[..., 3].astype(np.float32),
        vector_displacement=stack[..., 4:7].astype(np.float32),
        vector_displacement_object=stack[..., 7:10].astype(np.float32),
        coverage=covered.astype(np.float32),
        covered_texels=int(np.count_nonzero(covered)),
        missed_texels=missed,
    )
    return maps, {"cast": t1 - t0, "encode": t2 - t1, "pad": t3 - t2}
