"""Measures of the paper figures' looks that the generic fold metrics do not read.

Five of the paper's figures are judged by how the folds are laid out, not only by λ and area:

- Fig. 1 right (recipes/floor-drape.toml): positive folds that grow from the top of the sheet
  to the bottom. :func:`band_profile` gives, per horizontal band of the base, the spread of the
  heights (p90 − p10), the ridges per row and the band's area gain, top band first.
- Fig. 7 (recipes/annulus.toml): organised *radial* folds round an annulus.
  :func:`crest_orientation` reads the crests' direction from the structure tensor of the height
  field (the smoothed outer product of its gradient: its leading eigenvector points across the
  crests) and gives the angle between crest and radius; :func:`ring_wavelength` reads λ along
  circles about the centre (the spectral peak of the heights round each circle).
- Fig. 11 (recipes/bending-square.toml): a square that bends as a whole. :func:`flank_bend`
  gives the angle between its two flanks' mean normals in the folded shape.
- Fig. 10 left (recipes/brain.toml) and Fig. 6 right (recipes/gathers.toml):
  :func:`sphere_crest_order` and :func:`gather_profile`, in
  :mod:`foldgen.analysis.figures_crests` (re-exported here).

The planar ones take the base positions (the material frame) or the folded positions' projection
on the base plane (the world frame, what a viewer sees from above) as the sample points. The
heights are rasterised on the mesh's own triangles (:func:`raster_heights`, linear in each; it
lives in :mod:`foldgen.analysis.figures_crests`, which gather_profile shares): scipy's
Delaunay interpolation of the scattered points was tried first and its point location fell
back to a search over every triangle across the annulus' hole (10-30 s for one 400² grid).
scipy is used for the Gaussian smoothing of the tensor and the sampling of the grid
(``ndimage``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.ndimage import gaussian_filter, map_coordinates

# re-export: moved to figures_crests in #12 to keep this module under 500 lines
from foldgen.analysis.figures_crests import (INV_E, CrestOrder, GatherProfile,  # noqa: F401
                                             gather_profile, raster_heights, sphere_crest_order)

__all__ = ["BandProfile", "band_profile", "CrestOrientation", "crest_orientation", "flank_bend",
           "raster_heights", "ring_wavelength", "CrestOrder", "sphere_crest_order",
           "GatherProfile", "gather_profile"]


@dataclass(frozen=True)
class BandProfile:
    """Per-band figures of :func:`band_profile`, each (k,) float64, top band first.

    Attributes
    ----------
    y_top, y_bottom : band limits along y (m)
    spread : fold amplitude: p90 − p10 of the heights along each pixel row of the band (x
        only, so the slope of a sheet hanging from its pinned top or bottom edge, which runs
        along y, does not count), averaged over the rows (m)
    ridges : mean number of runs of heights above ``ridge_height`` per row
    area_gain : folded / rest area of the band's faces (rest from the base positions)
    """

    y_top: np.ndarray
    y_bottom: np.ndarray
    spread: np.ndarray
    ridges: np.ndarray
    area_gain: np.ndarray


def _face_areas(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    a, b = x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]]
    return 0.5 * np.linalg.norm(np.cross(a, b), axis=1)


def band_profile(base: npt.ArrayLike, faces: npt.ArrayLike, folded: npt.ArrayLike, *,
                 bands: int = 5, floor: float = 0.0, ridge_height: float = 0.01,
                 margin: float = 0.1, rows: int = 7, size: int = 400) -> BandProfile:
    """Heights of a flat sheet (base in z = const) per horizontal band, top (y max) first.

    Parameters
    ----------
    base, folded : (n, 3) float
        Base and folded positions; the heights are ``folded z − floor``, placed at the base
        positions (the material frame).
    faces : (m, 3) int
    bands : int
        Equal bands over the base's y extent less ``margin`` at each end.
    floor : float
        Height of the floor (m).
    ridge_height : float
        A ridge is a run of heights above ``floor + ridge_height`` along a row.
    margin : float
        Width (m) left out at each of the four sides, where pinned edges hold the sheet
        flat.
    rows : int
        Rows per band at which ridges are counted.
    size : int
        Pixels of the height grid along its longer side.

    Returns
    -------
    BandProfile
    """
    v0 = np.asarray(base, np.float64)
    v = np.asarray(folded, np.float64)
    f = np.asarray(faces, np.int64)
    if v0.shape != v.shape or v0.ndim != 2 or v0.shape[1] != 3:
        raise ValueError(f"base and folded must be the same (n, 3) shape, got {v0.shape} "
                         f"and {v.shape}")
    h = v[:, 2] - floor
    lo, hi = v0[:, :2].min(axis=0), v0[:, :2].max(axis=0)
    grid = raster_heights(v0[:, :2], f, h, lo, hi, size)
    step = float(np.max(hi - lo)) / (size - 1)
    col = slice(int(np.ceil(margin / step)), grid.shape[1] - int(np.ceil(margin / step)))
    edges = np.linspace(hi[1] - margin, lo[1] + margin, bands + 1)
    centre_y = v0[f].mean(axis=1)[:, 1]
    a0, a = _face_areas(v0, f), _face_areas(v, f)
    row_y = lo[1] + step * np.arange(grid.shape[0])
    row_p10, row_p90 = np.nanpercentile(grid[:, col], [10, 90], axis=1)
    spread, ridges, gain = [], [], []
    for top, bottom in zip(edges[:-1], edges[1:]):
        in_band = (row_y <= top) & (row_y >= bottom)
        spread.append(float(np.mean(row_p90[in_band] - row_p10[in_band])))
        counts = []
        gap = (top - bottom) / (rows + 1)
        for y in bottom + gap * np.arange(1, rows + 1):
            up = grid[int(round((y - lo[1]) / step)), col] > ridge_height
            counts.append(int(up[0]) + np.count_nonzero(up[1:] & ~up[:-1]))
        ridges.append(np.mean(counts))
        fs = (centre_y <= top) & (centre_y >= bottom)
        gain.append(a[fs].sum() / a0[fs].sum())
    return BandProfile(edges[:-1], edges[1:], np.array(spread), np.array(ridges),
                       np.array(gain))


@dataclass(frozen=True)
class CrestOrientation:
    """What :func:`crest_orientation` read.

    Attributes
    ----------
    median_deg : weighted median angle between crest and radius (degrees, 0 = radial)
    within_30 : weighted fraction of the annulus whose crests are within 30° of radial
    coherence : weighted mean coherence of the structure tensor (0 isotropic ... 1 one
        direction)
    """

    median_deg: float
    within_30: float
    coherence: float


def _annulus_grid(points, faces, h, r_out, size):
    """Heights on a grid over the disc of ``r_out`` about the origin: (grid, x, y, step)."""
    grid = raster_heights(points, faces, h, (-r_out, -r_out), (r_out, r_out), size)
    step = 2.0 * r_out / (size - 1)
    g = -r_out + step * np.arange(grid.shape[0])
    x, y = np.meshgrid(g, g)
    return grid, x, y, step


def crest_orientation(points: npt.ArrayLike, faces: npt.ArrayLike, h: npt.ArrayLike,
                      r_in: float, r_out: float, wavelength: float, *,
                      size: int = 400) -> CrestOrientation:
    """Angle between fold crests and the radial direction, from the height field's structure
    tensor, over an annulus about the origin.

    Parameters
    ----------
    points : (n, 2) float
        Where the heights are (base xy for the material frame, folded xy for the world one).
    faces : (m, 3) int
    h : (n,) float
        Heights along the base normal.
    r_in, r_out : float
        The annulus; half a wavelength at each rim is left out (the rims bend the crests).
    wavelength : float
        λ: the tensor is smoothed over a Gaussian of σ = λ/2.
    size : int
        Grid points per side.

    Returns
    -------
    CrestOrientation
        Weights: tensor trace × coherence (strong, one-directional folds count most).
    """
    grid, x, y, step = _annulus_grid(points, faces, h, r_out, size)
    r = np.hypot(x, y)
    inside = np.isfinite(grid) & (r > r_in + 0.5 * wavelength) & (r < r_out - 0.5 * wavelength)
    if not inside.any():
        raise ValueError(f"no grid point between radii {r_in + 0.5 * wavelength:g} and "
                         f"{r_out - 0.5 * wavelength:g}: the annulus is narrower than λ")
    gy, gx = np.gradient(np.nan_to_num(grid, nan=0.0), step)
    sigma = 0.5 * wavelength / step
    jxx, jxy, jyy = (gaussian_filter(c, sigma) for c in (gx * gx, gx * gy, gy * gy))
    trace = jxx + jyy
    coherence = np.hypot(jxx - jyy, 2 * jxy) / np.maximum(trace, 1e-300)
    across = 0.5 * np.arctan2(2 * jxy, jxx - jyy)       # direction across the crests
    cos_across_radius = np.abs(np.cos(across) * x + np.sin(across) * y) / np.maximum(r, 1e-300)
    # the crest is perpendicular to `across`: crest-to-radius angle = 90° − across-to-radius
    angle = 90.0 - np.degrees(np.arccos(np.clip(cos_across_radius, 0.0, 1.0)))
    w = (trace * coherence)[inside]
    a = angle[inside]
    order = np.argsort(a)
    cumulative = np.cumsum(w[order]) / w.sum()
    median = float(a[order][min(np.searchsorted(cumulative, 0.5), len(a) - 1)])
    return CrestOrientation(median, float(w[a < 30.0].sum() / w.sum()),
                            float(np.average(coherence[inside], weights=trace[inside])))


def ring_wavelength(points: npt.ArrayLike, faces: npt.ArrayLike, h: npt.ArrayLike,
                    r_in: float, r_out: float, *, rings: int = 9, samples: int = 4096,
                    size: int = 800) -> tuple[float, np.ndarray]:
    """λ along circles about the origin: 2πr / (the strongest number of waves round it).

    Parameters
    ----------
    points : (n, 2) float
        Where the heights are (as :func:`crest_orientation`).
    faces : (m, 3) int
    h : (n,) float
    r_in, r_out : float
        Circles are taken from 15 % to 90 % of the way across the annulus.
    rings, samples : int
        Circles, and points round each.
    size : int
        Pixels per side of the height grid the circles are sampled from (bilinear).

    Returns
    -------
    (wavelength, per_ring)
        The mean of the circles' λ weighted by their peak power, and (rings,) their λ (NaN for
        a circle that leaves the covered region). Waves 0-2 round a circle (a tilt or a saddle
        of the whole annulus) are not folds and are skipped.
    """
    grid, _, _, step = _annulus_grid(points, faces, h, r_out, size)
    covered = np.isfinite(grid)
    values = np.nan_to_num(grid, nan=0.0)
    theta = np.linspace(-np.pi, np.pi, samples, endpoint=False)
    radii = np.linspace(r_in + 0.15 * (r_out - r_in), r_out - 0.1 * (r_out - r_in), rings)
    lam = np.full(rings, np.nan)
    power = np.zeros(rings)
    for k, r in enumerate(radii):
        where = np.array([(r * np.sin(theta) + r_out) / step, (r * np.cos(theta) + r_out) / step])
        hit = map_coordinates(covered.astype(np.float64), where, order=0) > 0.5
        if hit.mean() < 0.99:
            continue
        ring = map_coordinates(values, where, order=1)
        spectrum = np.abs(np.fft.rfft(ring - ring.mean())) ** 2
        spectrum[:3] = 0.0
        n = int(np.argmax(spectrum))
        lam[k], power[k] = 2 * np.pi * r / n, spectrum[n]
    ok = np.isfinite(lam)
    if not ok.any():
        raise ValueError(f"no circle between radii {radii[0]:g} and {radii[-1]:g} lies inside "
                         f"the mesh")
    return float(np.average(lam[ok], weights=power[ok])), lam


def flank_bend(base: npt.ArrayLike, faces: npt.ArrayLike, folded: npt.ArrayLike, *,
               axis: int = 0, split: float = 0.2) -> float:
    """Bend of a sheet as a whole (paper Fig. 11): the angle between its two flanks' normals.

    Parameters
    ----------
    base : (n, 3) float
        Rest positions; the flanks are picked in this (material) frame.
    faces : (m, 3) int
    folded : (n, 3) float
        Folded positions; the normals are read in this (world) frame.
    axis : int
        Base axis across which the sheet bends (0: x, the flanks are x < c − split and
        x > c + split, c the middle of the base's extent along it).
    split : float
        Half-width (m) of the middle strip left out (the bend's hinge or grown band).

    Returns
    -------
    float
        Degrees between the area-weighted mean face normals of the two flanks: 0 flat, 180
        folded shut. Folds smaller than a flank average out; a twist or a bend along the other
        axis tilts both flanks alike and reads little here.
    """
    b = np.asarray(base, np.float64)
    x = np.asarray(folded, np.float64)
    f = np.asarray(faces, np.int64)
    n = np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]])   # |n| = 2 × area
    c = b[f, axis].mean(axis=1)
    mid = 0.5 * (b[:, axis].min() + b[:, axis].max())
    if not (np.any(c < mid - split) and np.any(c > mid + split)):
        raise ValueError(f"flank_bend: no face lies beyond ±{split:g} m of the middle along "
                         f"axis {axis}; expected a split smaller than half the sheet")
    lo, hi = n[c < mid - split].sum(axis=0), n[c > mid + split].sum(axis=0)
    cos = lo @ hi / max(float(np.linalg.norm(lo) * np.linalg.norm(hi)), 1e-300)
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
