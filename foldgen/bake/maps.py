"""Baking: from each texel of the LOD's atlas, a ray along the LOD normal to the high-res surface.

For every texel the rasteriser assigned (covered, or in the band next to a chart) we evaluate the
LOD at the texel centre: position ``p``, normal and tangent interpolants ``vN`` and ``vT`` and
``vB = w cross(vN, vT)`` (see :mod:`foldgen.bake.tangents`). The ray ``p + s n`` with ``n = vN /
|vN|`` is cast both ways up to ``max_distance``; the nearer hit ``h`` wins. The maps are then

* **displacement** ``s`` (metres, signed, positive along ``n``): ``p + s n`` is the hit;
* **vector displacement** ``(x, y, z)`` with ``x vT + y vB + z vN = h - p`` (metres): the decode
  a tangent-space vector-displacement shader applies. Since the ray runs along ``n`` it carries
  the same information as the scalar map here (``x = y = 0``, ``z = s / |vN|``); it exists for
  tools that take vector maps, and for LODs whose ``vN`` is not unit length where a scalar map
  would need ``|vN|`` at decode time;
* **normal** ``(x, y, z)``, unit, with ``normalize(x vT + y vB + z vN)`` equal to the high-res
  surface's interpolated vertex normal at ``h``: exactly how a MikkTSpace / glTF renderer
  decodes it.

Texels whose ray misses in both directions, and texels outside the band, are filled by
:func:`foldgen.bake.raster.dilate` from their neighbours; the misses among *covered* texels are
counted and reported.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foldgen.bake.raster import dilate
from foldgen.bake.tangents import encode_in_frames, pixel_frames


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
        Tangent-space offset, metres.
    coverage : (H, W)
        1 where the texel centre lies in a chart, else 0.
    covered_texels, missed_texels : int
        Covered texels, and those among them whose ray hit nothing.
    """

    normal: np.ndarray
    displacement: np.ndarray
    vector_displacement: np.ndarray
    coverage: np.ndarray
    covered_texels: int
    missed_texels: int

    @property
    def miss_fraction(self):
        return self.missed_texels / max(self.covered_texels, 1)


def interpolate(values, faces, face, bary):
    """Barycentric interpolation of per-vertex ``values`` (k, c) at (face, bary) points."""
    return np.einsum("pk,pkj->pj", bary, np.asarray(values)[np.asarray(faces)[face]])


def auto_max_distance(caster_lod, hi_vertices, hi_normals, diagonal, sample=200_000, seed=0):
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


def bake_maps(raster, split_positions, split_normals, split_tangents, split_faces,
              caster_hi, hi_faces, hi_normals, max_distance, padding):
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

    Returns
    -------
    Maps
    timings : dict
        Seconds for ``cast`` and ``encode`` and ``pad``.
    """
    import time

    h, w = raster.face.shape
    jj, ii = np.nonzero(raster.filled)
    face = raster.face[jj, ii]
    bary = raster.bary[jj, ii]
    p = interpolate(split_positions, split_faces, face, bary)
    vT, vB, vN = pixel_frames(split_normals, split_tangents, split_faces, face, bary)
    n = vN / np.maximum(np.linalg.norm(vN, axis=1, keepdims=True), 1e-300)

    t0 = time.perf_counter()
    hits = caster_hi.nearest_both_ways(p, n, max_distance)
    t1 = time.perf_counter()
    ok = hits.hit
    s = np.where(ok, hits.t, 0.0)
    hit_normal = interpolate(hi_normals, hi_faces, np.where(ok, hits.face, 0), hits.bary)
    hit_normal /= np.maximum(np.linalg.norm(hit_normal, axis=1, keepdims=True), 1e-300)
    hit_normal[~ok] = n[~ok]
    coeff_n = encode_in_frames(hit_normal, vT, vB, vN)
    coeff_n /= np.maximum(np.linalg.norm(coeff_n, axis=1, keepdims=True), 1e-300)
    coeff_d = encode_in_frames(s[:, None] * n, vT, vB, vN)
    t2 = time.perf_counter()

    stack = np.zeros((h, w, 7), dtype=np.float32)
    stack[..., 2] = 1.0  # neutral normal outside charts
    stack[jj, ii, 0:3] = coeff_n
    stack[jj, ii, 3] = s
    stack[jj, ii, 4:7] = coeff_d
    known = np.zeros((h, w), dtype=bool)
    known[jj[ok], ii[ok]] = True
    # Misses inside the band are refilled from neighbours like the gutter; so are holes.
    rings = int(np.ceil(padding)) + 2
    stack, _ = dilate(stack, known, rings)
    normal = stack[..., 0:3]
    normal /= np.maximum(np.linalg.norm(normal, axis=2, keepdims=True), 1e-300)
    t3 = time.perf_counter()

    covered = raster.covered
    missed = int(np.count_nonzero(covered[jj, ii] & ~ok))
    maps = Maps(
        normal=normal.astype(np.float32),
        displacement=stack[..., 3].astype(np.float32),
        vector_displacement=stack[..., 4:7].astype(np.float32),
        coverage=covered.astype(np.float32),
        covered_texels=int(np.count_nonzero(covered)),
        missed_texels=missed,
    )
    return maps, {"cast": t1 - t0, "encode": t2 - t1, "pad": t3 - t2}
