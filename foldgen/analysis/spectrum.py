"""Windowed power spectrum of a height field, and the spectral fold measures read from it.

:class:`FoldSpectrum` transforms a :class:`~foldgen.analysis.heightfield.HeightField` once;
every spectral measure reads that one transform:

- dominant wavelength: peak of the 1D spectrum of profiles across the ridges (averaged over all
  parallel profiles) when the direction is known, else of the radially averaged 2D spectrum;
- ridge direction: principal orientation of the spectral energy in the dominant band, turned by
  90 degrees (ridges run across the wave vector);
- regularity: the distance along the ridges over which the heights stay correlated, read from
  the width of the dominant band's spectral peak along the ridge direction (the 1/e lag of its
  autocorrelation for a Gaussian peak), divided by the wavelength.

Before the spectrum, a cubic polynomial is removed (:func:`_detrend`: a drape's sag is far larger
than its folds), the grid is tapered by a Hann window (:func:`_window`) and zero-padded twofold.
The one-shot functions over meshes, and the accuracy measured on synthetic sinusoids, are in
:mod:`foldgen.analysis.metrics`.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from scipy import fft as sfft
from scipy import ndimage

from foldgen.errors import MeshError

if TYPE_CHECKING:
    from foldgen.analysis.heightfield import HeightField

__all__ = ["FoldSpectrum"]


class FoldSpectrum:
    """Windowed power spectrum of a height field, computed once for every spectral measure.

    Parameters
    ----------
    field : HeightField
    detrend_degree : int
        Degree of the least-squares polynomial removed before the transform (sag, tilt).
    max_wavelength : float, optional
        Longest wavelength searched; default half the domain's width along the profile
        direction (half its longer side for the radial spectrum).

    Notes
    -----
    Frequencies ``k`` are in cycles per world unit; the grid is zero-padded to a square of
    ``n >= 2 max(nx, ny)`` pixels, so bins are ``1 / (n spacing)`` wide and the inverse transform
    of the power is the linear (not circular) autocorrelation.
    """

    def __init__(self, field: HeightField, *, detrend_degree: int = 3,
                 max_wavelength: float | None = None) -> None:
        if not field.valid.any():
            raise MeshError("height field: no pixel is covered by the base; expected a base "
                            "with non-zero area")
        self.field = field
        self.max_wavelength = max_wavelength
        h = field.spacing
        valid = field.valid
        rows, cols = np.flatnonzero(valid.any(axis=1)), np.flatnonzero(valid.any(axis=0))
        self.size = np.array([cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1]) * h  # (Lx, Ly)
        z = _detrend(field.height, valid, detrend_degree)
        self.detrended = z              # kept for analysis.coherence (the lstsq is the cost)
        self.height_rms = float(np.sqrt(np.mean(z[valid] ** 2)))
        scale = max(float(self.size.max()), float(np.abs(field.height).max()))
        self.flat = self.height_rms <= 1e-9 * scale
        self.window = _window(valid)
        self.n = n = sfft.next_fast_len(2 * max(valid.shape), real=True)
        spectrum = sfft.rfft2(z * self.window, s=(n, n))
        self.power = spectrum.real ** 2 + spectrum.imag ** 2
        self.kx = sfft.rfftfreq(n, h)[None, :]
        self.ky = sfft.fftfreq(n, h)[:, None]
        self.k = np.hypot(self.kx, self.ky)
        self.dk = 1.0 / (n * h)
        self.k_nyquist = 0.5 / h
        # rfft keeps kx >= 0: every column but kx = 0 (and Nyquist) stands for two frequencies.
        self.half_weight = np.full((1, self.kx.shape[1]), 2.0)
        self.half_weight[0, 0] = 1.0
        if n % 2 == 0:
            self.half_weight[0, -1] = 1.0
        self._radial: float | None = None
        self._ridge: tuple[float, float] | None = None

    # -- 1D spectra and peaks
    def radial_spectrum(self) -> tuple[np.ndarray, np.ndarray]:
        """Radial spectrum: bin frequencies (b,) and ring-mean power times sqrt(k) (b,)."""
        return self._tent_spectrum(self.k, strip=False)

    def profile_spectrum(self, direction: float | npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Mean power spectrum of profiles along ``direction``: frequencies (b,), power (b,)."""
        d = self.grid_direction(direction)
        return self._tent_spectrum(np.abs(self.kx * d[0] + self.ky * d[1]), strip=True)

    def dominant_wavelength(self, direction: float | npt.ArrayLike | None = None) -> float:
        """Wavelength (world units) of the spectral peak; ``nan`` if flat or no peak."""
        if self.flat:
            return math.nan
        if direction is None:
            if self._radial is None:
                k, power = self.radial_spectrum()
                self._radial = self._peak(k, power, self._k_low(float(self.size.max())))
            return self._radial
        d = self.grid_direction(direction)
        k, power = self.profile_spectrum(d)
        width = abs(d[0]) * self.size[0] + abs(d[1]) * self.size[1]
        return self._peak(k, power, self._k_low(float(width)))

    def _k_low(self, width):
        return 1.0 / self.max_wavelength if self.max_wavelength else 2.0 / width

    def _tent_spectrum(self, coord, strip):
        inside = self.k <= self.k_nyquist
        u = (coord / self.dk)[inside]
        weight = np.broadcast_to(self.half_weight, self.k.shape)[inside]
        value = self.power[inside]
        i0 = np.floor(u).astype(np.int64)
        frac = u - i0
        nbin = int(i0.max()) + 2
        total = (np.bincount(i0, weight * (1 - frac) * value, nbin)
                 + np.bincount(i0 + 1, weight * frac * value, nbin))
        count = (np.bincount(i0, weight * (1 - frac), nbin)
                 + np.bincount(i0 + 1, weight * frac, nbin))
        k = np.arange(nbin) * self.dk
        mean = np.where(count > 0, total / np.maximum(count, 1e-300), 0.0)
        if strip:
            # Profiles integrate the 2D power across the direction: the chord of the disc.
            return k, mean * 2.0 * np.sqrt(np.maximum(self.k_nyquist ** 2 - k ** 2, 0.0))
        # A fold's spectral spot of width s at k0 spans an angle ~ s / sqrt(k k0) of the ring
        # of radius k: the ring mean then peaks ~1 % below k0 at 5 periods, the ring sum ~1 %
        # above; mean * sqrt(k) is unbiased for a spot and near the mean for a blob ring.
        return k, mean * np.sqrt(k)

    def _peak(self, k, power, k_low):
        """Highest interior local maximum in [k_low, 0.9 Nyquist], refined in log power."""
        lo = max(int(math.ceil(k_low / self.dk)), 1)
        hi = min(int(0.9 * self.k_nyquist / self.dk), len(k) - 2)
        if hi <= lo:
            return math.nan
        i = np.arange(lo, hi + 1)
        local = (power[i] > power[i - 1]) & (power[i] >= power[i + 1])
        if not local.any():
            return math.nan
        best = i[local][np.argmax(power[i[local]])]
        y = np.log(np.maximum(power[best - 1:best + 2], 1e-300 * power[best]))
        curv = y[0] - 2.0 * y[1] + y[2]
        delta = 0.5 * (y[0] - y[2]) / curv if curv < 0 else 0.0
        return 1.0 / ((best + float(np.clip(delta, -0.5, 0.5))) * self.dk)

    # -- orientation and coherence
    def _band(self, k0):
        """Smooth band-pass around frequency k0 (Gaussian in log k, ±50 % at one sigma)."""
        with np.errstate(divide="ignore"):
            logr = np.log(np.where(self.k > 0, self.k, 1e-300) / k0)
        band = np.exp(-0.5 * (logr / math.log(1.5)) ** 2)
        band[(self.k == 0) | (self.k > self.k_nyquist)] = 0.0
        return band

    def ridge_direction(self) -> tuple[float, float]:
        """(ridge angle in degrees in [0, 180) from the grid's x axis, anisotropy in [0, 1]).

        The anisotropy is the structure tensor's (e1 - e2) / (e1 + e2): 1 for straight parallel
        ridges, near 0 for blobs or crossing folds (whose angle is then meaningless).
        """
        if self._ridge is None:
            lam = self.dominant_wavelength()
            if not np.isfinite(lam):
                self._ridge = (math.nan, math.nan)
                return self._ridge
            weight = self.power * self._band(1.0 / lam) * self.half_weight
            with np.errstate(invalid="ignore", divide="ignore"):
                inv = np.where(self.k > 0, 1.0 / self.k, 0.0)
            cx, cy = self.kx * inv, self.ky * inv
            txx, tyy = (weight * cx * cx).sum(), (weight * cy * cy).sum()
            txy = (weight * cx * cy).sum()
            wave = 0.5 * math.degrees(math.atan2(2.0 * txy, txx - tyy))
            aniso = math.hypot(txx - tyy, 2.0 * txy) / max(txx + tyy, 1e-300)
            self._ridge = ((wave + 90.0) % 180.0, float(aniso))
        return self._ridge

    def coherence_length(self) -> tuple[float, bool]:
        """(distance along the ridges over which the heights stay correlated, saturated).

        From the spread of the band's spectral energy along the ridge direction t: q is the
        half-width of the central 68.3 % of the power in |k·t| (the standard deviation for a
        Gaussian peak, and robust to an isotropic noise floor), the window's own spread is
        removed in quadrature, and the length is sqrt(2) / (2π q): where a Gaussian peak's
        autocorrelation along t falls to 1/e. ``saturated`` is True when the pattern's spread
        is below the window's (ridges coherent across the domain): the length returned is
        then the resolution limit, a lower bound (about 0.4 of the domain's width).
        """
        lam = self.dominant_wavelength()
        if not np.isfinite(lam):
            return math.nan, False
        angle = math.radians(self.ridge_direction()[0])
        along = np.abs(self.kx * math.cos(angle) + self.ky * math.sin(angle))
        q_pattern = _central_width(along, self.power * self._band(1.0 / lam) * self.half_weight,
                                   self.dk)
        win = sfft.rfft2(self.window, s=(self.n, self.n))
        win_power = (win.real ** 2 + win.imag ** 2) * self.half_weight
        q_window = _central_width(along, win_power * (self.k <= 0.5 * self.k_nyquist), self.dk)
        excess = q_pattern ** 2 - q_window ** 2
        saturated = excess < q_window ** 2
        q = q_window if saturated else math.sqrt(excess)
        return math.sqrt(2.0) / (2.0 * math.pi * q), bool(saturated)

    def regularity(self) -> float:
        """Coherence length along the ridges divided by the dominant wavelength."""
        lam = self.dominant_wavelength()
        return self.coherence_length()[0] / lam if np.isfinite(lam) else math.nan

    def grid_direction(self, direction: float | npt.ArrayLike) -> np.ndarray:
        """Unit 2D grid direction from an angle (degrees), a 2D grid vector or a 3D vector."""
        d = np.asarray(direction, dtype=np.float64)
        if d.ndim == 0:
            d = np.array([math.cos(math.radians(float(d))), math.sin(math.radians(float(d)))])
        elif d.shape == (3,):
            d = self.field.tangent_map @ d
        elif d.shape != (2,):
            raise ValueError(f"direction: expected an angle in degrees, a 2D or a 3D vector, got "
                             f"shape {d.shape}")
        norm = float(np.linalg.norm(d))
        if not np.isfinite(norm) or norm < 1e-12:
            raise ValueError(f"direction: expected a non-zero vector in the base's plane, got "
                             f"{np.asarray(direction).tolist()} (its projection is {d.tolist()})")
        return d / norm


def _central_width(coord, weight, bin_width, fraction=0.683):
    """Smallest c with ``fraction`` of the weight at coord <= c, for coord >= 0 on a lattice.

    Each lattice value stands for a cell ``bin_width`` wide (the histogram is smoothed by a box
    of that width, folded at 0), so the answer varies smoothly as the direction turns across
    lattice lines instead of jumping between lattice values.
    """
    step = bin_width / 8.0
    # Lattice values land on bin centres (+ 0.5), not on bin edges where rounding decides.
    index = np.minimum((coord / step + 0.5).astype(np.int64), 4 * 1024 * 1024).ravel()
    hist = np.bincount(index, np.broadcast_to(weight, coord.shape).ravel())
    both = np.convolve(np.r_[hist[::-1], hist], np.full(8, 1.0 / 8.0), mode="same")
    cum = np.cumsum(both[len(hist):] + both[:len(hist)][::-1])
    edges = (np.arange(1, len(cum) + 1) - 0.5) * step
    return float(np.interp(fraction * cum[-1], np.r_[0.0, cum], np.r_[0.0, edges]))


def _detrend(height, valid, degree):
    """Heights minus their least-squares polynomial of total ``degree`` in x and y."""
    ny, nx = height.shape
    x, y = np.linspace(-1.0, 1.0, nx), np.linspace(-1.0, 1.0, ny)
    terms = [(i, j) for i in range(degree + 1) for j in range(degree + 1 - i)]
    step = max(1, int(math.sqrt(valid.sum() / 200_000)))    # a subsample fits a cubic fine
    sub = valid[::step, ::step]
    yy, xx = np.nonzero(sub)
    xs, ys = x[::step][xx], y[::step][yy]
    design = np.stack([xs ** i * ys ** j for i, j in terms], axis=1)
    coef = np.linalg.lstsq(design, height[::step, ::step][sub], rcond=None)[0]
    trend = sum(c * np.outer(y ** j, x ** i) for c, (i, j) in zip(coef, terms))
    return np.where(valid, height - trend, 0.0)


def _window(valid):
    """Hann taper: separable on a full rectangle, else of the distance to the domain's edge."""
    if valid.mean() > 0.999:
        ny, nx = valid.shape
        return np.outer(np.hanning(ny + 2)[1:-1], np.hanning(nx + 2)[1:-1]) * valid
    dist = ndimage.distance_transform_edt(np.pad(valid, 1))[1:-1, 1:-1]
    return np.sin(0.5 * math.pi * np.minimum(dist / dist.max(), 1.0)) ** 2 * valid
