"""Ridge coherence length: how far along the ridges the fold pattern stays the same (issue #12).

Λ, the regularity a recipe asks for, is a length along the ridges. This module measures the
length the folded sheet shows, from its height field (:mod:`foldgen.analysis.heightfield`):

1. the heights minus their cubic trend (:func:`foldgen.analysis.spectrum._detrend`, as the
   spectral measures do) are band-passed around the dominant wavelength λ (the
   Gaussian-in-log-k band of :meth:`foldgen.analysis.spectrum.FoldSpectrum._band`, ±50 % at one
   sigma: it removes sag and mesh-scale noise, and keeps variation along the ridges down to
   about λ);
2. the correlation of the band-passed heights at points ``s`` apart *along the ridges*,

       C(s) = Σ z(p) z(p + s t) / sqrt(Σ z(p)² · Σ z(p + s t)²)

   over the pairs of points both inside the sheet (eroded by λ/2, where the band-pass rings),
   is the normalised correlation of the profiles taken along the growth direction at ridge
   separation ``s``: 1 for straight parallel ridges, cos Δφ for profiles whose phases differ
   by Δφ;
3. the coherence length is the first ``s`` where C(s) falls below 1/e (linearly interpolated).

Ridge direction ``t``: perpendicular to the growth direction when one is given (unidirectional
growth: ``method="growth-direction"``, exact FFT lags over the field resampled in the (d, t)
frame), otherwise the local ridge orientation of a structure tensor of the band-passed heights
smoothed over one wavelength (isotropic growth: ``method="local-orientation"``, straight steps
of ``s`` along each pixel's own ridge tangent; wandering ridges then read shorter than along a
fixed direction, since a straight step leaves a ridge that turns).

**Never silently saturated**: separations are measured while the pairs still cover
``min_overlap`` (5 %) of the points at s = 0: that is the *window* (0.95 of the sheet's extent
along the ridges for a rectangle). When C stays above 1/e over the whole window the length
returned is the window, ``saturated`` is True, and it is a lower bound.

Known answers (tests/test_coherence.py): a straight sinusoid is saturated, C(window) ≈ 1;
ridges whose phase wanders as a random walk with E cos Δφ = exp(−s/L) give L (10–20 % long at
L = λ, where the band-pass starts to remove the variation along the ridges); straight ridge
segments of exponentially distributed length, mean L, with independent phases give L (their
correlation is exp(−s/L)); segments all of length L (random offsets) give 0.63 L (their
correlation is the triangle 1 − s/L); a random isotropic pattern at λ gives ~0.3 λ (the floor:
the correlation of a ring of wavenumbers 1/λ). Straight ridges tilted by θ from the direction
read along decorrelate at s ≈ 0.19 λ / tan θ (the ridge angle error is reported separately).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy import fft as sfft
from scipy import ndimage

from foldgen.analysis.heightfield import HeightField
from foldgen.analysis.spectrum import FoldSpectrum, _detrend

__all__ = ["RidgeCoherence", "ridge_coherence", "coherence_metrics", "INV_E", "MIN_OVERLAP"]

INV_E = math.exp(-1.0)
# Fraction of the s = 0 pairs still overlapping at the largest separation measured.
MIN_OVERLAP = 0.05


@dataclass
class RidgeCoherence:
    """Result of :func:`ridge_coherence` (lengths in the height field's world units)."""

    length: float                 # 1/e length; the window (a lower bound) when saturated
    saturated: bool               # C stayed above 1/e over the whole window
    window: float                 # largest separation measured (local-orientation: stops
                                  # two steps past the 1/e crossing)
    method: str                   # "growth-direction" | "local-orientation" | "none"
    wavelength: float             # the λ the band-pass was centred on
    ridge_direction: np.ndarray | None = None   # unit grid 2-vector t (growth-direction only)
    separations: np.ndarray = field(default_factory=lambda: np.zeros(0))
    correlation: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def correlation_at_window(self) -> float:
        return float(self.correlation[-1]) if len(self.correlation) else math.nan


def ridge_coherence(field: HeightField, direction: float | npt.ArrayLike | None = None, *,
                    wavelength: float | None = None, spectrum: FoldSpectrum | None = None,
                    min_overlap: float = MIN_OVERLAP) -> RidgeCoherence:
    """Coherence length of the fold ridges of a height field (module docstring).

    Parameters
    ----------
    field : foldgen.analysis.heightfield.HeightField
    direction : float, (2,) or (3,) array, optional
        Growth direction (heights oscillate along it; ridges run across it), as
        :meth:`FoldSpectrum.grid_direction` takes it. None: local ridge orientation.
    wavelength : float, optional
        Centre of the band-pass; default the spectrum's dominant wavelength (along
        ``direction`` if given).
    spectrum : FoldSpectrum, optional
        Of ``field``, when the caller has one (saves a transform).
    min_overlap : float
        See :data:`MIN_OVERLAP`.
    """
    spec = FoldSpectrum(field) if spectrum is None else spectrum
    d = None if direction is None else spec.grid_direction(direction)
    lam = float(wavelength) if wavelength is not None else spec.dominant_wavelength(d)
    if spec.flat or not np.isfinite(lam) or lam <= 0:
        return RidgeCoherence(math.nan, False, math.nan, "none", lam)
    h = field.spacing
    z = _band_passed(field, spec, lam)
    mask = _interior(field.valid, 0.5 * lam / h)
    if d is not None:
        t = np.array([-d[1], d[0]])
        s, c = _correlation_fixed(z, mask, d, t, min_overlap)
        method = "growth-direction"
    else:
        t = None
        s, c = _correlation_local(z, mask, lam / h, min_overlap)
        method = "local-orientation"
    s = s * h
    below = np.flatnonzero(c < INV_E)
    if len(below) == 0:
        return RidgeCoherence(float(s[-1]), True, float(s[-1]), method, lam, t, s, c)
    i = int(below[0])
    if i == 0:
        length = 0.0
    else:
        frac = (c[i - 1] - INV_E) / max(c[i - 1] - c[i], 1e-300)
        length = float(s[i - 1] + frac * (s[i] - s[i - 1]))
    window = float(s[-1])
    return RidgeCoherence(length, False, window, method, lam, t, s, c)


def coherence_metrics(result: RidgeCoherence, requested_regularity: float | None = None) -> dict:
    """The manifest's ``ridge_coherence_*`` entries (JSON-ready; unmeasurable values None)."""
    def num(x):
        return None if x is None or not np.isfinite(x) else float(x)

    req = num(requested_regularity)
    length = num(result.length)
    return {
        "ridge_coherence_length": length,
        "ridge_coherence_saturated": bool(result.saturated),
        "ridge_coherence_window": num(result.window),
        "ridge_coherence_at_window": num(result.correlation_at_window),
        "ridge_coherence_method": result.method,
        "requested_regularity": req,
        "ridge_coherence_over_regularity": (length / req if length is not None and req
                                            else None),
    }


# --------------------------------------------------------------------------- internals
def _band_passed(field, spec, lam):
    """Detrended heights band-passed around 1/λ (zero outside the sheet)."""
    valid = field.valid
    z = getattr(spec, "detrended", None)
    if z is None or spec.field is not field:
        z = _detrend(field.height, valid, 3)
    n = spec.n
    f = sfft.rfft2(z, s=(n, n)) * spec._band(1.0 / lam)
    out = sfft.irfft2(f, s=(n, n))[: valid.shape[0], : valid.shape[1]]
    return np.where(valid, out, 0.0)


def _interior(valid, radius_px):
    """``valid`` eroded by ``radius_px`` pixels, unless that leaves under a tenth of it."""
    r = int(round(radius_px))
    if r < 1:
        return valid.copy()
    inner = ndimage.binary_erosion(valid, iterations=r)
    return inner if inner.sum() >= 0.1 * valid.sum() else valid.copy()


def _correlation_fixed(z, mask, d, t, min_overlap):
    """C(s) along the fixed grid direction t, s in pixels (0, 1, 2, ...)."""
    if abs(abs(d[0]) - 1.0) < 1e-9:          # growth along x: ridges along the rows' axis 0
        zr, wr = z, mask.astype(np.float64)
    elif abs(abs(d[1]) - 1.0) < 1e-9:
        zr, wr = z.T, mask.T.astype(np.float64)
    else:
        # resample in the (t, d) frame: axis 0 along t, axis 1 along d, one-pixel steps
        ny, nx = z.shape
        centre = np.array([(nx - 1) / 2.0, (ny - 1) / 2.0])
        half = int(math.ceil(0.5 * math.hypot(nx, ny)))
        a = np.arange(-half, half + 1, dtype=np.float64)
        vv, uu = np.meshgrid(a, a, indexing="ij")        # vv along t, uu along d
        px = centre[0] + uu * d[0] + vv * t[0]
        py = centre[1] + uu * d[1] + vv * t[1]
        inside = (px >= 0) & (px <= nx - 1) & (py >= 0) & (py <= ny - 1)
        zr = ndimage.map_coordinates(z, [py, px], order=1, mode="constant")
        m = ndimage.map_coordinates(mask.astype(np.float64), [py, px], order=1,
                                    mode="constant")
        wr = ((m > 0.999) & inside).astype(np.float64)
        zr = zr * wr
    wz = wr * zr
    m = zr.shape[0]
    num = _lagged(wz, wz, m)
    den1 = _lagged(wz * zr, wr, m)
    den2 = _lagged(wr, wz * zr, m)
    pairs = _lagged(wr, wr, m)
    return _trim(num, den1, den2, pairs, min_overlap)


def _lagged(a, b, m):
    """r[s] = Σ_rows Σ_cols a[v, :] b[v + s, :] for s = 0 .. m-1 (linear, by FFT along axis 0)."""
    n = sfft.next_fast_len(2 * m, real=True)
    fa = sfft.rfft(a, n, axis=0)
    fb = sfft.rfft(b, n, axis=0)
    return sfft.irfft(np.conj(fa) * fb, n, axis=0)[:m].sum(axis=1)


def _trim(num, den1, den2, pairs, min_overlap):
    """Separations and C(s) up to the last s with enough overlapping pairs (contiguous)."""
    ok = pairs >= min_overlap * pairs[0]
    last = int(np.argmin(ok)) if not ok.all() else len(ok)
    last = max(last, 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = num[:last] / np.sqrt(np.maximum(den1[:last] * den2[:last], 1e-300))
    return np.arange(last, dtype=np.float64), np.clip(c, -1.0, 1.0)


def _correlation_local(z, mask, lam_px, min_overlap, max_points=40_000):
    """C(s) with each point stepping along its own ridge tangent (structure tensor, σ = λ)."""
    gy, gx = np.gradient(z)
    w = mask.astype(np.float64)
    sigma = max(lam_px, 1.0)
    norm = np.maximum(ndimage.gaussian_filter(w, sigma), 1e-12)
    jxx = ndimage.gaussian_filter(w * gx * gx, sigma) / norm
    jyy = ndimage.gaussian_filter(w * gy * gy, sigma) / norm
    jxy = ndimage.gaussian_filter(w * gx * gy, sigma) / norm
    wave = 0.5 * np.arctan2(2.0 * jxy, jxx - jyy)        # gradient (wave-vector) direction
    tx, ty = -np.sin(wave), np.cos(wave)                 # ridge tangent
    rows, cols = np.nonzero(mask)
    stride = max(1, int(math.ceil(len(rows) / max_points)))
    rows, cols = rows[::stride], cols[::stride]
    z0 = z[rows, cols]
    tx, ty = tx[rows, cols], ty[rows, cols]
    ny, nx = z.shape
    step = max(1.0, lam_px / 8.0)
    extent = math.hypot(ny, nx)
    sep, corr = [0.0], [1.0]
    n0 = len(rows)
    k = 1
    while k * step < extent:
        s = k * step
        py, px = rows + s * ty, cols + s * tx
        inside = (px >= 0) & (px <= nx - 1) & (py >= 0) & (py <= ny - 1)
        inside &= ndimage.map_coordinates(w, [py, px], order=0, mode="constant") > 0.5
        if inside.sum() < min_overlap * n0:
            break
        z1 = ndimage.map_coordinates(z, [py[inside], px[inside]], order=1)
        a = z0[inside]
        c = float(np.sum(a * z1) / math.sqrt(max(np.sum(a * a) * np.sum(z1 * z1), 1e-300)))
        sep.append(s)
        corr.append(c)
        if c < INV_E and len(corr) > 2 and corr[-2] < INV_E:
            break                    # past the 1/e crossing: the rest is not needed
        k += 1
    return np.asarray(sep), np.clip(np.asarray(corr), -1.0, 1.0)
