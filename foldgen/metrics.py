"""Fold measurements shared by tests, manifests and benchmarks.

Everything starts from the *height field*: the displacement of each vertex along the base
surface's normal, resampled on a regular square-pixel grid over the base's 2D parameterisation
(its own plane for a flat base, otherwise UVs scaled to world units). The fold measures are read
from that grid's power spectrum:

- dominant wavelength: peak of the 1D spectrum of profiles across the ridges (averaged over all
  parallel profiles) when the direction is known, else of the radially averaged 2D spectrum;
- ridge direction: principal orientation of the spectral energy in the dominant band, turned by
  90 degrees (ridges run across the wave vector);
- regularity: the distance along the ridges over which the heights stay correlated, read from
  the width of the dominant band's spectral peak along the ridge direction (the 1/e lag of its
  autocorrelation for a Gaussian peak), divided by the wavelength.

Before the spectrum, a cubic polynomial is removed (a drape's sag is far larger than its folds),
the grid is tapered by a Hann window and zero-padded twofold. Wavelengths longer than half the
domain are not searched (``max_wavelength``), and below about a third of it the detrend starts
to eat the signal: a pattern that long reads as ``nan`` or as one of its harmonics. Measured on
synthetic sinusoids with 5 to 40 periods across the domain, noise and sag included, wavelengths
are within 0.5 % and ridge angles within 0.1 degree (tests/test_metrics.py). Measures are
``nan`` where the heights are flat.

Also here: area gain against the rest lengths' area, the relative force residual, and the count of
self-intersecting triangle pairs (:mod:`foldgen._intersect`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft
from scipy import ndimage

from foldgen._intersect import intersecting_pairs, self_intersections
from foldgen.errors import MeshError
from foldgen.surface.topology import face_normals_and_areas, mesh_edges, vertex_normals

__all__ = [
    "HeightField", "FoldSpectrum", "height_field", "dominant_wavelength", "ridge_direction",
    "regularity", "angle_difference", "area_gain", "expected_area_gain", "residual",
    "self_intersections", "intersecting_pairs", "fold_metrics",
]

MAX_GRID_PIXELS = 1024 * 1024
SAMPLES_PER_EDGE = 4.0
FLAT_AREA_RATIO = 0.99      # projected / true area below which a base is "not flat"


# --------------------------------------------------------------------------- height field
@dataclass(frozen=True, eq=False)
class HeightField:
    """Heights over the base surface, sampled on a regular grid.

    Attributes
    ----------
    height : (ny, nx) float64
        Height at pixel centres (row = y, column = x); 0 where ``valid`` is False.
    valid : (ny, nx) bool
        Pixels covered by a base triangle.
    spacing : float
        Pixel size in world units (square pixels).
    origin : (2,) float64
        Plane coordinates of pixel (0, 0).
    axes : (2, 3) float64 or None
        World directions of the grid's x and y axes for a planar parameterisation; None for UVs.
    tangent_map : (2, 3) float64
        Linear map from a 3D tangent vector to grid coordinates (the axes for a plane, the
        area-weighted mean UV Jacobian for UVs).
    parameterisation : str
        ``"plane"`` or ``"uv"``.
    vertex_height : (n,) float64
        Per-vertex height along the base normal.
    vertex_coord : (n, 2) float64 or None
        Grid coordinates of the vertices (base, or folded in the world frame; None for
        per-corner UVs).
    """

    height: np.ndarray
    valid: np.ndarray
    spacing: float
    origin: np.ndarray
    axes: np.ndarray | None
    tangent_map: np.ndarray
    parameterisation: str
    vertex_height: np.ndarray
    vertex_coord: np.ndarray | None

    @property
    def shape(self):
        return self.height.shape

    @property
    def extent(self):
        """(x_min, x_max, y_min, y_max) of the pixel centres, in grid coordinates."""
        ny, nx = self.height.shape
        x0, y0 = self.origin
        return (float(x0), float(x0 + (nx - 1) * self.spacing),
                float(y0), float(y0 + (ny - 1) * self.spacing))


def height_field(base_vertices, faces, folded_vertices, *, base_normals=None, resolution=None,
                 uv=None, frame="base"):
    """Resample the heights of a folded surface over its base on a regular grid.

    Parameters
    ----------
    base_vertices, folded_vertices : (n, 3) float arrays
    faces : (m, 3) int array
    base_normals : (n, 3) float array, optional
        Unit normals of the base; default :func:`foldgen.surface.topology.vertex_normals`.
    resolution : int, optional
        Pixels along the longer side of the grid. Default: ``SAMPLES_PER_EDGE`` pixels per mean
        edge length, capped at ``MAX_GRID_PIXELS`` pixels in all.
    uv : (n, 2) or (m, 3, 2) float array, optional
        Per-vertex or per-corner UVs for a curved base; each UV axis is scaled to world units
        by the surface's mean metric. Without UVs the base must be flat (it is projected on
        its own plane; a base in z = const keeps world x and y as grid axes).
    frame : {"base", "world"}
        Where each height is placed: at its base position (material coordinates, the default)
        or, for a flat base only, at the folded vertex's projection on the base plane (world
        coordinates). They differ when the sheet also stretches in its plane (free edges):
        then folds of world wavelength λ read λ / stretch in the base frame. Where folds
        overhang, the world frame keeps one layer arbitrarily.

    Returns
    -------
    HeightField

    Raises
    ------
    MeshError
        Bad shapes, non-finite coordinates, a curved base without UVs, or folded-over UVs.
    """
    base = _as_vertices("base_vertices", base_vertices)
    folded = _as_vertices("folded_vertices", folded_vertices, len(base))
    f = _as_faces(faces, len(base))
    if base_normals is None:
        normal = vertex_normals(base, f)
    else:
        normal = _as_vertices("base_normals", base_normals, len(base))
    vertex_height = np.einsum("ij,ij->i", folded - base, normal)

    if frame not in ("base", "world"):
        raise ValueError(f"frame: expected 'base' or 'world', got {frame!r}")
    if uv is None:
        axes = _plane_axes(base)
        coord = base @ axes.T
        _check_injective(coord[f], f, base, "the base's own plane", flat_check=True)
        if frame == "world":
            coord = folded @ axes.T
        corner = coord[f]
        tangent_map, vertex_coord, kind = axes, coord, "plane"
    elif frame == "world":
        raise ValueError("frame='world' needs a flat base (no uv): a curved base has no plane "
                         "to project the folded surface on")
    else:
        corner, tangent_map, scale = _scaled_uv(uv, base, f)
        _check_injective(corner, f, base, "uv", flat_check=False)
        per_vertex = np.asarray(uv).shape == (len(base), 2)
        vertex_coord = np.asarray(uv, dtype=np.float64) * scale if per_vertex else None
        axes, kind = None, "uv"

    lo = corner.reshape(-1, 2).min(axis=0)
    hi = corner.reshape(-1, 2).max(axis=0)
    spacing = _grid_spacing(corner, hi - lo, resolution)
    shape = tuple(int(s) for s in np.floor((hi - lo)[::-1] / spacing + 1e-9).astype(int) + 1)
    height, valid = _rasterise(corner, vertex_height[f], lo, spacing, shape)
    return HeightField(height, valid, float(spacing), lo, axes, np.asarray(tangent_map), kind,
                       vertex_height, vertex_coord)


def _plane_axes(base):
    """Grid axes (2, 3): world x (or y) projected on the best-fit plane, and normal × it."""
    centred = base - base.mean(axis=0)
    _, eigvec = np.linalg.eigh(centred.T @ centred)
    normal = eigvec[:, 0]
    normal = normal * np.sign(normal[np.argmax(np.abs(normal))])
    # Project a world axis rather than take principal axes: those are arbitrary on a square.
    ref = np.eye(3)[0] if abs(normal[0]) < 0.9 else np.eye(3)[1]
    ax0 = ref - normal * (ref @ normal)
    ax0 /= np.linalg.norm(ax0)
    ax0[np.abs(ax0) < 1e-15] = 0.0
    ax1 = np.cross(normal, ax0)
    ax1[np.abs(ax1) < 1e-15] = 0.0
    return np.stack([ax0, ax1])


def _scaled_uv(uv, base, f):
    """Corner UVs (m, 3, 2) scaled per axis to world units, the 3D → grid map, the scale (2,)."""
    uv = np.asarray(uv, dtype=np.float64)
    if uv.shape == (len(base), 2):
        corner = uv[f]
    elif uv.shape == (len(f), 3, 2):
        corner = uv
    else:
        raise MeshError(f"uv: expected shape ({len(base)}, 2) per vertex or ({len(f)}, 3, 2) per "
                        f"corner, got {uv.shape}")
    if not np.all(np.isfinite(corner)):
        raise MeshError("uv: expected finite UV coordinates, got NaN or inf")
    tri = base[f]
    edge3 = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]], axis=2)        # (m,3,2)
    edge2 = np.stack([corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]], axis=2)
    det = np.linalg.det(edge2)
    ok = np.abs(det) > 1e-300
    jac = np.zeros((len(f), 3, 2))
    jac[ok] = edge3[ok] @ np.linalg.inv(edge2[ok])            # world = jac @ uv
    _, area = face_normals_and_areas(base, f)
    weight = np.where(ok, area, 0.0)
    metric = np.einsum("m,mki,mkj->ij", weight, jac, jac) / weight.sum()
    scale = np.sqrt(np.diag(metric))
    gram = np.einsum("mki,mkj->mij", jac[ok], jac[ok])
    pinv = np.linalg.solve(gram, np.transpose(jac[ok], (0, 2, 1)))               # (k,2,3)
    tangent_map = scale[:, None] * np.einsum("m,mij->ij", weight[ok], pinv) / weight.sum()
    return corner * scale, tangent_map, scale


def _check_injective(corner, f, base, what, flat_check):
    """Refuse parameterisations that fold over (and, for a plane, curved bases)."""
    e1, e2 = corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]
    signed = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    total = np.abs(signed).sum()
    flipped = min(signed[signed > 0].sum(), -signed[signed < 0].sum())
    if total == 0 or flipped > 1e-3 * total:
        share = flipped / max(total, 1e-300)
        hint = "pass uv= for a curved base" if flat_check else "pass UVs without overlaps"
        raise MeshError(f"height field: the base folds over itself in {what} ({share:.1%} of "
                        f"its area is flipped); expected a one-to-one parameterisation ({hint})")
    if flat_check:
        true_area = face_normals_and_areas(base, f)[1].sum()
        if total < FLAT_AREA_RATIO * true_area:
            raise MeshError(f"height field: the base is not flat (projected area / area = "
                            f"{total / true_area:.3f}, expected >= {FLAT_AREA_RATIO}); "
                            "pass uv= to measure over a curved base")


def _grid_spacing(corner, extent, resolution):
    if resolution is not None:
        if int(resolution) < 8:
            raise ValueError(f"resolution: expected an int >= 8 pixels, got {resolution!r}")
        return float(extent.max()) / (int(resolution) - 1)
    edge = np.linalg.norm(np.roll(corner, -1, axis=1) - corner, axis=2)
    spacing = float(edge.mean()) / SAMPLES_PER_EDGE
    pixels = np.prod(np.floor(extent / spacing) + 1)
    if pixels > MAX_GRID_PIXELS:
        spacing = math.sqrt(float(np.prod(np.maximum(extent, 1e-300))) / MAX_GRID_PIXELS)
        while np.prod(np.floor(extent / spacing) + 1) > MAX_GRID_PIXELS:
            spacing *= 1.01
    return spacing


def _rasterise(corner, corner_value, origin, spacing, shape, chunk=4_000_000):
    """Barycentric rasterisation of per-corner values on pixel centres (vectorised)."""
    ny, nx = shape
    q = (corner - origin) / spacing                                   # (m, 3, 2) pixel units
    qmin, qmax = q.min(axis=1), q.max(axis=1)
    ix0 = np.clip(np.ceil(qmin[:, 0] - 1e-9), 0, nx).astype(np.int64)
    ix1 = np.clip(np.floor(qmax[:, 0] + 1e-9), -1, nx - 1).astype(np.int64)
    iy0 = np.clip(np.ceil(qmin[:, 1] - 1e-9), 0, ny).astype(np.int64)
    iy1 = np.clip(np.floor(qmax[:, 1] + 1e-9), -1, ny - 1).astype(np.int64)
    width = np.maximum(ix1 - ix0 + 1, 0)
    count = width * np.maximum(iy1 - iy0 + 1, 0)
    e1, e2 = q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    count[np.abs(det) < 1e-12] = 0
    height = np.zeros(shape)
    valid = np.zeros(shape, dtype=bool)
    cum = np.cumsum(count)
    start = 0
    while start < len(count):
        stop = max(int(np.searchsorted(cum, cum[start] - count[start] + chunk, side="right")),
                   start + 1)
        t = np.repeat(np.arange(start, stop), count[start:stop])
        first = cum[start:stop] - count[start:stop] - (cum[start] - count[start])
        local = np.arange(len(t)) - np.repeat(first, count[start:stop])
        px = ix0[t] + local % width[t]
        py = iy0[t] + local // width[t]
        rx, ry = px - q[t, 0, 0], py - q[t, 0, 1]
        b1 = (rx * e2[t, 1] - ry * e2[t, 0]) / det[t]
        b2 = (ry * e1[t, 0] - rx * e1[t, 1]) / det[t]
        inside = (b1 >= -1e-9) & (b2 >= -1e-9) & (b1 + b2 <= 1 + 1e-9)
        t, b1, b2 = t[inside], b1[inside], b2[inside]
        val = corner_value[t]
        height[py[inside], px[inside]] = (val[:, 0] + b1 * (val[:, 1] - val[:, 0])
                                          + b2 * (val[:, 2] - val[:, 0]))
        valid[py[inside], px[inside]] = True
        start = stop
    return height, valid


# --------------------------------------------------------------------------- spectrum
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

    def __init__(self, field, *, detrend_degree=3, max_wavelength=None):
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
        self._radial = None
        self._ridge = None

    # -- 1D spectra and peaks
    def radial_spectrum(self):
        """Radial spectrum: bin frequencies (b,) and ring-mean power times sqrt(k) (b,)."""
        return self._tent_spectrum(self.k, strip=False)

    def profile_spectrum(self, direction):
        """Mean power spectrum of profiles along ``direction``: frequencies (b,), power (b,)."""
        d = self.grid_direction(direction)
        return self._tent_spectrum(np.abs(self.kx * d[0] + self.ky * d[1]), strip=True)

    def dominant_wavelength(self, direction=None):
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

    def ridge_direction(self):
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

    def coherence_length(self):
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

    def regularity(self):
        """Coherence length along the ridges divided by the dominant wavelength."""
        lam = self.dominant_wavelength()
        return self.coherence_length()[0] / lam if np.isfinite(lam) else math.nan

    def grid_direction(self, direction):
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


# --------------------------------------------------------------------------- one-shot measures
def dominant_wavelength(base_vertices, faces, folded_vertices, direction=None, *,
                        max_wavelength=None, **kw):
    """Dominant fold wavelength in world units.

    Parameters
    ----------
    base_vertices, folded_vertices : (n, 3) float arrays
    faces : (m, 3) int array
    direction : float, (2,) or (3,) array, optional
        The direction heights oscillate along (across the ridges: the expansion direction), as
        an angle in degrees from the grid's x axis, a 2D grid vector or a 3D vector (projected).
        With it, the peak of the mean spectrum of profiles along it: folds turned by θ from it
        read as λ / cos θ. Without it, the peak of the radially averaged 2D spectrum.
    max_wavelength : float, optional
        Longest wavelength searched (default half the domain's width).
    **kw
        Passed to :func:`height_field` (``base_normals``, ``resolution``, ``uv``).

    Returns
    -------
    float
        ``nan`` when the heights are flat or the spectrum has no peak in range.
    """
    spectrum = FoldSpectrum(height_field(base_vertices, faces, folded_vertices, **kw),
                            max_wavelength=max_wavelength)
    return spectrum.dominant_wavelength(direction)


def ridge_direction(base_vertices, faces, folded_vertices, **kw):
    """Angle of the fold ridges (lines of constant height), degrees in [0, 180) from the grid's
    x axis (world x for a base in z = const); ``nan`` when flat. ``**kw`` as :func:`height_field`.
    """
    field = height_field(base_vertices, faces, folded_vertices, **kw)
    return FoldSpectrum(field).ridge_direction()[0]


def regularity(base_vertices, faces, folded_vertices, **kw):
    """Ridge coherence length along the ridge direction divided by the dominant wavelength.

    Measured on random-phase wave sums: about 0.27 for isotropic blobs, about 0.225 / σ for
    ridges whose orientation spreads by σ radians (Gaussian); straight ridges saturate at the
    window's resolution, about 0.4 of the domain's width over λ (``FoldSpectrum.
    coherence_length`` says when). ``**kw`` as :func:`height_field`.
    """
    return FoldSpectrum(height_field(base_vertices, faces, folded_vertices, **kw)).regularity()


def angle_difference(a, b):
    """Smallest difference of two undirected angles (degrees, modulo 180), in [0, 90]."""
    d = np.abs((np.asarray(a, dtype=np.float64) - b + 90.0) % 180.0 - 90.0)
    return float(d) if d.ndim == 0 else d


def area_gain(base_vertices, folded_vertices, faces):
    """Folded area / base area (float)."""
    base = _as_vertices("base_vertices", base_vertices)
    folded = _as_vertices("folded_vertices", folded_vertices, len(base))
    f = _as_faces(faces, len(base))
    folded_area = face_normals_and_areas(folded, f)[1].sum()
    return float(folded_area / face_normals_and_areas(base, f)[1].sum())


def expected_area_gain(base_vertices, faces, edge_rest_length):
    """Area of the rest triangles (Heron, from rest lengths) / base area.

    Parameters
    ----------
    base_vertices : (n, 3) float array
    faces : (m, 3) int array
    edge_rest_length : (E,) float array
        In :func:`foldgen.surface.topology.mesh_edges` order. Rest triangles that violate the
        triangle inequality count as zero area.
    """
    base = _as_vertices("base_vertices", base_vertices)
    f = _as_faces(faces, len(base))
    edges, face_edges = mesh_edges(f)
    rest = np.asarray(edge_rest_length, dtype=np.float64)
    if rest.shape != (len(edges),):
        raise MeshError(f"edge_rest_length: expected shape ({len(edges)},) (one per canonical "
                        f"edge), got {rest.shape}")
    side = -np.sort(-rest[face_edges], axis=1)                  # a >= b >= c
    a, b, c = side[:, 0], side[:, 1], side[:, 2]
    # Kahan's ordering of Heron's formula stays accurate for needle triangles.
    prod = (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c))
    tri_rest_area = 0.25 * np.sqrt(np.maximum(prod, 0.0))
    return float(tri_rest_area.sum() / face_normals_and_areas(base, f)[1].sum())


def residual(force, free_mask, stiffness, edge_length):
    """Relative force residual: max over free vertices of |force| / (stiffness · edge_length).

    With forces from a spring-like membrane of stiffness k (force per unit length of
    stretch, N/m), an edge of length l strained by ε pulls with about k·l·ε, so the residual
    reads as the strain still out of balance: 1e-3 means forces worth a 0.1 % strain remain.
    The scale is the caller's: pass ``edge_length=1`` for ``max|f| / k`` (a stiffness in N,
    force per unit strain), or any other reference force as ``stiffness`` with length 1.

    Parameters
    ----------
    force : (n, 3) float array
    free_mask : (n,) bool array
        Vertices the solver moves (pinned vertices carry reaction forces and are ignored).
    stiffness, edge_length : float > 0

    Returns
    -------
    float
        0.0 when no vertex is free.
    """
    force = np.asarray(force, dtype=np.float64)
    free = np.asarray(free_mask, dtype=bool)
    if force.ndim != 2 or force.shape[1] != 3 or free.shape != (len(force),):
        raise ValueError(f"residual: expected force (n, 3) and free_mask (n,), got {force.shape} "
                         f"and {free.shape}")
    scale = float(stiffness) * float(edge_length)
    if not scale > 0 or not np.isfinite(scale):
        raise ValueError(f"residual: expected stiffness and edge_length > 0, got {stiffness!r} "
                         f"and {edge_length!r}")
    if not free.any():
        return 0.0
    return float(np.sqrt(np.max(np.einsum("ij,ij->i", force[free], force[free]))) / scale)


def fold_metrics(base_vertices, faces, folded_vertices, *, expected_direction=None,
                 requested_wavelength=None, edge_rest_length=None, count_intersections=True,
                 **kw):
    """JSON-ready summary of the fold measures for manifests.

    Parameters
    ----------
    base_vertices, folded_vertices : (n, 3) float arrays
    faces : (m, 3) int array
    expected_direction : float, (2,) or (3,) array, optional
        The direction heights should oscillate along (the expansion direction, across the
        ridges), as :func:`dominant_wavelength` takes it; the expected ridge angle is this
        direction turned by 90 degrees. With it, ``wavelength`` is read along it.
    requested_wavelength : float, optional
    edge_rest_length : (E,) float array, optional
    count_intersections : bool
    **kw
        Passed to :func:`height_field` (``base_normals``, ``resolution``, ``uv``, ``frame``).

    Returns
    -------
    dict
        ``wavelength`` (profile along ``expected_direction`` if given, else radial),
        ``wavelength_radial``, ``wavelength_method``, ``requested_wavelength``,
        ``wavelength_error`` (signed, relative), ``ridge_direction_deg``,
        ``expected_ridge_direction_deg``, ``ridge_direction_error_deg`` (in [0, 90]),
        ``ridge_anisotropy``, ``regularity``, ``coherence_length``, ``regularity_saturated``,
        ``height_rms``, ``area_gain``, ``expected_area_gain``, ``self_intersections``,
        ``grid_shape``, ``grid_spacing``, ``parameterisation``, ``frame``. Unmeasurable values
        are None.
    """
    field = height_field(base_vertices, faces, folded_vertices, **kw)
    spectrum = FoldSpectrum(field)
    lam_radial = spectrum.dominant_wavelength()
    lam = (lam_radial if expected_direction is None
           else spectrum.dominant_wavelength(expected_direction))
    ridge, aniso = spectrum.ridge_direction()
    coherence, saturated = spectrum.coherence_length()
    out = {
        "wavelength": _json(lam),
        "wavelength_radial": _json(lam_radial),
        "wavelength_method": "profile" if expected_direction is not None else "radial",
        "requested_wavelength": _json(requested_wavelength),
        "wavelength_error": None,
        "ridge_direction_deg": _json(ridge),
        "expected_ridge_direction_deg": None,
        "ridge_direction_error_deg": None,
        "ridge_anisotropy": _json(aniso),
        "regularity": _json(coherence / lam_radial if np.isfinite(lam_radial) else math.nan),
        "coherence_length": _json(coherence),
        "regularity_saturated": bool(saturated),
        "height_rms": spectrum.height_rms,
        "area_gain": area_gain(base_vertices, folded_vertices, faces),
        "expected_area_gain": None,
        "self_intersections": (self_intersections(folded_vertices, faces)
                               if count_intersections else None),
        "grid_shape": list(field.shape),
        "grid_spacing": field.spacing,
        "parameterisation": field.parameterisation,
        "frame": kw.get("frame", "base"),
    }
    if requested_wavelength is not None and np.isfinite(lam):
        out["wavelength_error"] = float(lam / requested_wavelength - 1.0)
    if expected_direction is not None:
        d = spectrum.grid_direction(expected_direction)
        expected_ridge = (math.degrees(math.atan2(d[1], d[0])) + 90.0) % 180.0
        out["expected_ridge_direction_deg"] = expected_ridge
        if np.isfinite(ridge):
            out["ridge_direction_error_deg"] = angle_difference(ridge, expected_ridge)
    if edge_rest_length is not None:
        out["expected_area_gain"] = expected_area_gain(base_vertices, faces, edge_rest_length)
    return out


def _json(x):
    return None if x is None or not np.isfinite(x) else float(x)


# --------------------------------------------------------------------------- input checks
def _as_vertices(name, value, n=None):
    v = np.asarray(value, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(f"{name}: expected an (n, 3) array of positions, got shape {v.shape}")
    if n is not None and len(v) != n:
        raise MeshError(f"{name}: expected {n} rows (as many as base_vertices), got {len(v)}")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise MeshError(f"{name}: expected finite coordinates, got NaN or inf at row "
                        f"{int(np.flatnonzero(bad)[0])} ({int(bad.sum())} rows)")
    return v


def _as_faces(faces, n):
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or not np.issubdtype(f.dtype, np.integer):
        raise MeshError(f"faces: expected a non-empty (m, 3) integer array, got shape {f.shape} "
                        f"dtype {f.dtype}")
    if f.min() < 0 or f.max() >= n:
        raise MeshError(f"faces: expected vertex indices in [0, {n}), got range "
                        f"[{int(f.min())}, {int(f.max())}]")
    return f.astype(np.int64)
