"""Fold wavelength in the world (folded) frame, next to the material-frame one of ``metrics``.

:mod:`foldgen.analysis.metrics` reads every height at its *base* position (material
coordinates): that is the wavelength the solver was asked for, in the material the growth was
painted on. A viewer sees the folded sheet, which may also have slid or stretched in its plane
(pinned edges, free rims): a crest spacing of λ in the material can be λ·stretch on screen
(issue #12: crests 0.075 m apart at the centre, 0.127 m near one pin). This module measures the
same height in the world frame:

- :func:`world_wavelength` (flat base): the height along the base normal, placed at the folded
  vertex's projection on the base plane (``height_field(frame="world")``), the peak of the
  spectrum of profiles along the growth direction (the same estimator as the material frame,
  :class:`~foldgen.analysis.spectrum.FoldSpectrum`), plus the spread of the local crest
  spacing along those profiles (:func:`crest_spacing`: distance between successive
  up-crossings of the mean height).
- :func:`wavenumber_wavelength` (any base, no UVs needed): 2π · rms|∇h| / rms|Δ_s h| over the
  folded region, the gradient and surface Laplacian taken with the base metric (material) or
  with the metric of the base carried by the sheet's smoothed in-plane motion
  (:func:`smoothed_world_positions`, world). For one sinusoid of wavelength λ it returns λ;
  for a band, a weighted mean wavelength. It is what a curved mesh without UVs (the teapot,
  Suzanne) can be measured with.

Closest points on the base (:func:`~foldgen.analysis.closest.project_onto_base`, formerly here)
are in :mod:`foldgen.analysis.closest`.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import ndimage, sparse

from foldgen.analysis.heightfield import HeightField, height_field
from foldgen.analysis.spectrum import FoldSpectrum
from foldgen.surface.topology import face_normals_and_areas, vertex_normals

__all__ = ["world_wavelength", "crest_spacing", "wavenumber_wavelength",
           "smoothed_world_positions", "world_metric", "frame_positions"]


def world_wavelength(base_vertices: npt.ArrayLike, faces: npt.ArrayLike,
                     folded_vertices: npt.ArrayLike, direction: npt.ArrayLike | None = None
                     ) -> dict[str, Any]:
    """World-frame fold measures of a folded surface over a flat base.

    Returns a dict: ``wavelength`` (spectral peak along ``direction``, radial without it),
    ``wavelength_radial``, ``crest_median``, ``crest_p10``, ``crest_p90`` (local crest
    spacings along the growth direction; None without a direction) and ``crest_count``.
    Values are None where they cannot be read (flat heights, no crossings).
    """
    field = height_field(base_vertices, faces, folded_vertices, frame="world")
    spec = FoldSpectrum(field)
    out = {"wavelength": _num(spec.dominant_wavelength(direction)),
           "wavelength_radial": _num(spec.dominant_wavelength()),
           "crest_median": None, "crest_p10": None, "crest_p90": None, "crest_count": 0}
    if direction is not None and not spec.flat:
        d = spec.grid_direction(direction)
        spacings = crest_spacing(field, d)
        if len(spacings):
            out.update(crest_median=float(np.median(spacings)),
                       crest_p10=float(np.percentile(spacings, 10)),
                       crest_p90=float(np.percentile(spacings, 90)),
                       crest_count=int(len(spacings)))
    return out


def crest_spacing(field: HeightField, direction: npt.ArrayLike, *,
                  line_spacing: float | None = None, smooth_px: float = 1.0) -> np.ndarray:
    """Local wavelengths along profiles of ``field`` parallel to ``direction`` (grid 2-vector).

    Profiles are sampled every pixel along lines ``line_spacing`` apart (default 4 pixels);
    each profile's mean is removed and the distance between successive up-crossings of zero is
    one local wavelength. Only crossings fully inside the covered pixels count.
    """
    d = np.asarray(direction, float)[:2]
    d = d / np.linalg.norm(d)
    n = np.array([-d[1], d[0]])
    h, valid, s = field.height, field.valid, field.spacing
    z = ndimage.gaussian_filter(np.where(valid, h, 0.0), smooth_px)
    w = ndimage.gaussian_filter(valid.astype(float), smooth_px)
    z = np.where(w > 1e-6, z / np.maximum(w, 1e-6), 0.0)
    ny, nx = h.shape
    centre = np.array([(nx - 1) / 2.0, (ny - 1) / 2.0])      # pixel coordinates (col, row)
    half = 0.5 * math.hypot(nx, ny)
    step = line_spacing / s if line_spacing else 4.0
    t = np.arange(-half, half, 1.0)
    out = []
    for offset in np.arange(-half, half, step):
        p = centre[None, :] + offset * n[None, :] + t[:, None] * d[None, :]
        inside = (p[:, 0] >= 0) & (p[:, 0] <= nx - 1) & (p[:, 1] >= 0) & (p[:, 1] <= ny - 1)
        if inside.sum() < 8:
            continue
        p = p[inside]
        ok = ndimage.map_coordinates(valid.astype(float), [p[:, 1], p[:, 0]], order=0) > 0.5
        prof = ndimage.map_coordinates(z, [p[:, 1], p[:, 0]], order=1)
        # the longest covered run of the line
        runs = np.flatnonzero(np.diff(np.r_[0, ok.astype(int), 0]))
        if len(runs) < 2:
            continue
        lengths = runs[1::2] - runs[0::2]
        k = int(np.argmax(lengths))
        a, b = runs[2 * k], runs[2 * k + 1]
        prof = prof[a:b]
        if len(prof) < 8:
            continue
        prof = prof - prof.mean()
        up = np.flatnonzero((prof[:-1] < 0) & (prof[1:] >= 0))
        if len(up) < 2:
            continue
        frac = prof[up] / (prof[up] - prof[up + 1])       # sub-pixel crossing
        x = (up + frac) * s
        out.extend(np.diff(x).tolist())
    return np.asarray(out, float)


def _dot(x, y):
    return np.einsum("ij,ij->i", x, y)


def _cotan_laplacian(x, f):
    """Cotangent stiffness K (n, n) and lumped (barycentric) areas (n,) of positions ``x``."""
    n = len(x)
    rows, cols, vals = [], [], []
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        u = x[f[:, i]] - x[f[:, k]]
        w = x[f[:, j]] - x[f[:, k]]
        cot = _dot(u, w) / np.maximum(np.linalg.norm(np.cross(u, w), axis=1), 1e-300)
        rows += [f[:, i], f[:, j]]
        cols += [f[:, j], f[:, i]]
        vals += [0.5 * cot, 0.5 * cot]
    w = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(n, n))
    lap = sparse.diags(np.asarray(w.sum(axis=1)).ravel()) - w
    area = face_normals_and_areas(x, f)[1]
    lumped = np.bincount(f.ravel(), weights=np.repeat(area / 3.0, 3), minlength=n)
    return lap, lumped


def smoothed_world_positions(base_vertices: np.ndarray, faces: np.ndarray,
                             folded_vertices: np.ndarray, wavelength: float) -> np.ndarray:
    """Base positions carried by the folded sheet's in-plane motion at scales above λ.

    The displacement of every vertex from its base position, low-passed by one implicit heat
    step (M + t K) u_s = M u, t = 10 ν², ν = λ/2π (gain 1/11 at the fold wavenumber, 0.7 at
    5 λ), with its component along the base normal removed: where the sheet has slid sideways
    as a whole, without the fold-scale flanks (projected, those are near-vertical and their
    triangles flip, so the world metric cannot be read off the folded positions directly).
    """
    from scipy.sparse.linalg import splu

    base = np.asarray(base_vertices, float)
    f = np.asarray(faces)
    u = np.asarray(folded_vertices, float) - base
    lap, area = _cotan_laplacian(base, f)
    nu = float(np.median(np.atleast_1d(wavelength))) / (2 * math.pi)
    a = (sparse.diags(area) + 10.0 * nu * nu * lap).tocsc()
    us = splu(a).solve(area[:, None] * u)
    normal = vertex_normals(base, f)
    us -= np.einsum("ij,ij->i", us, normal)[:, None] * normal
    return base + us


def world_metric(base_vertices: np.ndarray, faces: np.ndarray, folded_vertices: np.ndarray,
                 wavelength: float) -> np.ndarray | None:
    """:func:`smoothed_world_positions`, or None where they still fold over (a face turned
    over or shrunk below a tenth of its base area): then there is no world metric to read."""
    x = smoothed_world_positions(base_vertices, faces, folded_vertices, wavelength)
    n0, a0 = face_normals_and_areas(base_vertices, faces)
    n1, a1 = face_normals_and_areas(x, faces)
    if np.any(np.einsum("ij,ij->i", n0, n1) <= 0) or np.any(a1 < 0.1 * a0):
        return None
    return x


def frame_positions(base_vertices: np.ndarray, faces: np.ndarray, folded_vertices: np.ndarray,
                    frame: str, wavelength: float | None) -> np.ndarray | None:
    """The positions whose metric a measure is read in: the base ("base", material frame) or
    :func:`world_metric` ("world"; None where it folds over)."""
    if frame == "base":
        return np.asarray(base_vertices, float)
    if frame == "world":
        if wavelength is None:
            raise ValueError("frame='world' needs the wavelength (the smoothing scale)")
        return world_metric(base_vertices, faces, folded_vertices, wavelength)
    raise ValueError(f"frame: expected 'base' or 'world', got {frame!r}")


def wavenumber_wavelength(base_vertices: npt.ArrayLike, faces: npt.ArrayLike,
                          folded_vertices: npt.ArrayLike, *, frame: str = "base",
                          wavelength: float | None = None, region: np.ndarray | None = None,
                          free_mask: np.ndarray | None = None) -> float | None:
    """UV-free mean fold wavelength 2π · sqrt(∫|∇h|² / ∫(Δh)²) over the folded region.

    ``h`` is the displacement along the base normal. For one sinusoid of wavelength λ this is
    λ; for a band, a mean weighted towards the shorter wavelengths; the sheet-scale sag
    weighs little (its Δh is small). ``frame="base"`` takes gradients with the base metric
    (material frame); ``frame="world"`` with the metric of
    :func:`smoothed_world_positions` (needs ``wavelength``, the requested λ). ``region`` (n,)
    bool restricts the sums (default: vertices with |h| above 10 % of its maximum and their
    one-ring); boundary vertices and those not in ``free_mask`` are left out. None when flat.
    """
    base = np.asarray(base_vertices, float)
    f = np.asarray(faces)
    folded = np.asarray(folded_vertices, float)
    normal = vertex_normals(base, f)
    h = np.einsum("ij,ij->i", folded - base, normal)
    x = frame_positions(base, f, folded, frame, wavelength)
    if x is None:
        return None
    if not np.any(np.abs(h) > 0):
        return None
    lap, area = _cotan_laplacian(x, f)
    lh = (lap @ h) / np.maximum(area, 1e-300)                 # −Δh at vertices
    n = len(base)
    if region is None:
        big = np.abs(h) > 0.1 * np.abs(h).max()
        adj = sparse.csr_matrix((np.ones(3 * len(f)), (np.repeat(np.arange(len(f)), 3),
                                                       f.ravel())), shape=(len(f), n))
        region = big | (adj.T @ (adj @ big.astype(float)) > 0)
    from foldgen.surface.topology import boundary_vertex_mask

    inner = np.asarray(region, bool) & ~boundary_vertex_mask(f, n)
    if free_mask is not None:
        inner &= np.asarray(free_mask, bool)
    if inner.sum() < 8:
        return None
    # ∫|∇h|² on the edges with both ends inside: Σ w_ij (h_i − h_j)², w_ij = −K_ij
    coo = sparse.triu(lap, k=1).tocoo()
    keep = inner[coo.row] & inner[coo.col]
    g2 = float(np.sum(-coo.data[keep] * (h[coo.row[keep]] - h[coo.col[keep]]) ** 2))
    l2 = float(np.sum(area[inner] * lh[inner] ** 2))
    if not (g2 > 0 and l2 > 0):
        return None
    return float(2 * math.pi * math.sqrt(g2 / l2))


def _num(x):
    return None if x is None or not np.isfinite(x) else float(x)
