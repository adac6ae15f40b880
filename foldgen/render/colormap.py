"""Perceptual colour maps for per-vertex fields, built here from a few OKLab control points.

Why our own: matplotlib is not a dependency, and the look we want (viridis-like: dark purple →
blue → teal → green → yellow, lightness rising steadily) is easy to construct in OKLab, a space
where equal steps look roughly equal. Each map is a 256-entry LUT of sRGB-encoded colours in
[0, 1], made once at import by

1. interpolating lightness L, chroma C and hue h (OKLCh) between control points,
2. reducing chroma where a colour falls outside the sRGB gamut (bisection, L and h kept),
3. resampling along the accumulated OKLab distance so neighbouring entries are equally far
   apart (the "perceptually uniform" part).

``colormap(values)`` returns sRGB display colours; :func:`srgb_to_linear` turns them into the
linear reflectances a renderer wants.
"""
from __future__ import annotations

import numpy as np

from foldgen.errors import FieldError

LUT_SIZE = 256

# Colour of NaN / inf samples: a neutral grey that no map uses at its ends.
NAN_COLOR = np.array([0.5, 0.5, 0.5])

# (position, L, C, hue in degrees) in OKLCh.
_SEQUENTIAL_POINTS = {
    # Dark violet → blue → teal → green → yellow; lightness rises linearly.
    "viridis": [
        (0.00, 0.30, 0.11, 300.0),
        (0.25, 0.47, 0.10, 255.0),
        (0.50, 0.62, 0.10, 195.0),
        (0.75, 0.76, 0.15, 145.0),
        (1.00, 0.92, 0.17, 105.0),
    ],
    # Black-ish violet → magenta → orange → pale yellow ("magma"/"inferno"-like).
    "magma": [
        (0.00, 0.22, 0.08, 290.0),
        (0.35, 0.47, 0.17, 340.0),
        (0.70, 0.72, 0.16, 45.0),
        (1.00, 0.95, 0.10, 100.0),
    ],
}

# Diverging: blue (negative) → light neutral (centre) → red (positive); lightness symmetric so
# neither sign looks stronger.
_DIVERGING_POINTS = {
    "diverging": [
        (0.00, 0.45, 0.15, 262.0),
        (0.25, 0.69, 0.10, 258.0),
        (0.50, 0.95, 0.00, 258.0),
        (0.75, 0.69, 0.11, 35.0),
        (1.00, 0.45, 0.16, 28.0),
    ],
}


def srgb_to_linear(rgb):
    """sRGB-encoded values in [0, 1] → linear values (same shape, float64)."""
    c = np.clip(np.asarray(rgb, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(rgb):
    """Linear values → sRGB-encoded values in [0, 1] (clipped; same shape, float64)."""
    c = np.clip(np.asarray(rgb, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1.0 / 2.4) - 0.055)


# OKLab (Ottosson 2020) matrices: linear sRGB ↔ LMS ↔ Lab.
_M1 = np.array([[0.4122214708, 0.5363325363, 0.0514459929],
                [0.2119034982, 0.6806995451, 0.1073969566],
                [0.0883024619, 0.2817188376, 0.6299787005]])
_M2 = np.array([[0.2104542553, 0.7936177850, -0.0040720468],
                [1.9779984951, -2.4285922050, 0.4505937099],
                [0.0259040371, 0.7827717662, -0.8086757660]])
_M2_INV = np.linalg.inv(_M2)
_M1_INV = np.linalg.inv(_M1)


def linear_srgb_to_oklab(rgb):
    """Linear sRGB (..., 3) → OKLab (..., 3)."""
    lms = np.asarray(rgb, dtype=np.float64) @ _M1.T
    return np.cbrt(lms) @ _M2.T


def oklab_to_linear_srgb(lab):
    """OKLab (..., 3) → linear sRGB (..., 3), not clipped (out-of-gamut values leave [0, 1])."""
    lms_root = np.asarray(lab, dtype=np.float64) @ _M2_INV.T
    return (lms_root ** 3) @ _M1_INV.T


def _oklch_to_lab(lightness, chroma, hue_deg):
    h = np.radians(hue_deg)
    return np.stack([lightness, chroma * np.cos(h), chroma * np.sin(h)], axis=-1)


def _in_gamut(lab, tol=1e-9):
    rgb = oklab_to_linear_srgb(lab)
    return np.all((rgb >= -tol) & (rgb <= 1.0 + tol), axis=-1)


def _build_lut(points, size=LUT_SIZE):
    pos = np.array([p[0] for p in points])
    lightness = np.array([p[1] for p in points])
    chroma = np.array([p[2] for p in points])
    # Unwrap hues so interpolation takes the short way round the circle.
    hue = np.degrees(np.unwrap(np.radians([p[3] for p in points])))

    # Dense sampling first, then equal-distance resampling in OKLab.
    t = np.linspace(0.0, 1.0, 4 * size)
    L = np.interp(t, pos, lightness)
    C = np.interp(t, pos, chroma)
    H = np.interp(t, pos, hue)

    # Largest in-gamut chroma ≤ C at each (L, h), by bisection (monotone for fixed L, h).
    lo = np.zeros_like(C)  # greys (C = 0) are always inside
    hi = C.copy()
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        inside = _in_gamut(_oklch_to_lab(L, mid, H))
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    ok = _in_gamut(_oklch_to_lab(L, C, H))
    lo = np.where(ok, C, lo)
    lab = _oklch_to_lab(L, lo, H)

    step = np.linalg.norm(np.diff(lab, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    arc_target = np.linspace(0.0, arc[-1], size)
    lab_uniform = np.stack([np.interp(arc_target, arc, lab[:, k]) for k in range(3)], axis=1)
    return linear_to_srgb(oklab_to_linear_srgb(lab_uniform))


def _build_diverging_lut(points, size=LUT_SIZE + 1):
    # Each half is made uniform on its own so the neutral centre sits exactly at t = 0.5
    # (entry size // 2), whatever the two arms' lengths.
    mid = [p for p in points if p[0] == 0.5]
    if len(mid) != 1:
        raise ValueError("a diverging map needs a control point at 0.5")
    half = size // 2 + 1
    low = [(2.0 * p[0],) + p[1:] for p in points if p[0] <= 0.5]
    high = [(2.0 * p[0] - 1.0,) + p[1:] for p in points if p[0] >= 0.5]
    return np.concatenate([_build_lut(low, half), _build_lut(high, half)[1:]])


_LUTS = {name: _build_lut(pts) for name, pts in _SEQUENTIAL_POINTS.items()}
_LUTS.update({name: _build_diverging_lut(pts) for name, pts in _DIVERGING_POINTS.items()})
DIVERGING_NAMES = tuple(_DIVERGING_POINTS)
COLORMAP_NAMES = tuple(_LUTS)


def colormap_lut(name="viridis"):
    """The sRGB LUT of a named map, (256, 3) float64 ((257, 3) for diverging maps); a copy."""
    try:
        return _LUTS[name].copy()
    except KeyError:
        raise FieldError(
            f"unknown colour map {name!r}; expected one of {', '.join(COLORMAP_NAMES)}"
        ) from None


def colormap(values, vmin=None, vmax=None, name="viridis"):
    """Map scalars to sRGB display colours.

    Parameters
    ----------
    values : (k,) array_like
        Scalars; NaN and ±inf get :data:`NAN_COLOR`.
    vmin, vmax : float, optional
        Range mapped to the ends of the map (values outside are clipped). Default: the finite
        minimum / maximum of ``values``. When ``vmin == vmax`` every value maps to the middle.
    name : str
        One of :data:`COLORMAP_NAMES` ("viridis", "magma", "diverging").

    Returns
    -------
    (k, 3) float64
        sRGB-encoded colours in [0, 1], linearly interpolated in the LUT.
    """
    lut = colormap_lut(name)
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    finite = np.isfinite(v)
    if vmin is None:
        vmin = float(v[finite].min()) if finite.any() else 0.0
    if vmax is None:
        vmax = float(v[finite].max()) if finite.any() else 1.0
    vmin, vmax = float(vmin), float(vmax)
    if not (np.isfinite(vmin) and np.isfinite(vmax)) or vmax < vmin:
        raise FieldError(
            f"colour map range must be finite with vmin <= vmax; got vmin={vmin}, vmax={vmax}"
        )
    if vmax > vmin:
        t = np.clip((np.where(finite, v, vmin) - vmin) / (vmax - vmin), 0.0, 1.0)
    else:
        t = np.full_like(v, 0.5)
    x = t * (len(lut) - 1)
    i0 = np.minimum(np.floor(x).astype(np.int64), len(lut) - 2)
    w = (x - i0)[:, None]
    out = (1.0 - w) * lut[i0] + w * lut[i0 + 1]
    out[~finite] = NAN_COLOR
    return out


def diverging_colormap(values, limit=None, center=0.0, name="diverging"):
    """Map signed scalars so that ``center`` is neutral and ±``limit`` are the saturated ends.

    Parameters
    ----------
    values : (k,) array_like
    limit : float, optional
        Half-width of the range around ``center``; default the largest finite |value − center|
        (so the colour scale is symmetric and equal magnitudes look equally strong).
    center : float
    name : str
        A diverging map from :data:`DIVERGING_NAMES`.

    Returns
    -------
    (k, 3) float64 sRGB colours in [0, 1].
    """
    if name not in DIVERGING_NAMES:
        raise FieldError(
            f"{name!r} is not a diverging colour map; expected one of {', '.join(DIVERGING_NAMES)}"
        )
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if limit is None:
        dev = np.abs(v[np.isfinite(v)] - center)
        limit = float(dev.max()) if dev.size else 0.0
    limit = abs(float(limit))
    return colormap(v, vmin=center - limit, vmax=center + limit, name=name)
