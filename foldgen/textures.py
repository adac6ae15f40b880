"""Image maps for expansion fields, selections and direction maps.

Conventions
-----------
UV (0, 0) is the image's **bottom-left** corner and (1, 1) its top-right (the OpenGL
convention, the one glTF-free bakers and most paint programs' UV views use): the *first row of
the file* is at v = 1, the last at v = 0. Texel (i, j) -- column i from the left, row j from
the bottom -- has its centre at ``((i + 0.5) / W, (j + 0.5) / H)``; sampling there returns the
texel's value exactly.

Values: 8- and 16-bit PNGs are scaled to [0, 1] (``k / 255``, ``k / 65535``); EXR float or half
channels are used as they are. Grey images answer r = g = b = grey; images without alpha
answer a = 1. ``luminance`` is the Rec. 709 weighting ``0.2126 r + 0.7152 g + 0.0722 b`` of the
stored values (no gamma decoding: maps are data, not colour).

Files are read by :func:`foldgen.io.images.read_image` (PNG at full 8- or 16-bit depth,
interlaced or not; EXR), which reads the image's dimensions from its header first and refuses an
image of more than ``max_pixels`` texels before decoding anything. It returns the file's rows
top first; :func:`texture_from_array` turns them to row 0 at v = 0.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from foldgen.errors import FieldError
from foldgen.io.images import (HARD_MAX_IMAGE_PIXELS, MAX_IMAGE_PIXELS,  # noqa: F401  (re-export: moved in #14)
                               ImageHeader, check_image_size, image_header, read_image)
from foldgen.io.messages import texture_where as _where  # noqa: F401  (re-export: moved in #14)
from foldgen.io.png import read_png as _read_png  # noqa: F401  (re-export: moved in #14)

CHANNELS = ("r", "g", "b", "a", "luminance")
WRAPS = ("repeat", "clamp")
_LUMA = np.array([0.2126, 0.7152, 0.0722])


@dataclass(frozen=True, eq=False)
class Texture:
    """A decoded image map.

    Attributes
    ----------
    data : (H, W, C) float64
        Texel values, **row 0 at the bottom** (v increasing with the row index), so
        ``data[j, i]`` is the texel whose centre is at ``((i + .5) / W, (j + .5) / H)``.
    channel_names : tuple of str
        What the C stored channels are: ``("y",)``, ``("y", "a")``, ``("r", "g", "b")`` or
        ``("r", "g", "b", "a")``.
    path : str
        The file it came from (for messages).
    """

    data: np.ndarray
    channel_names: tuple
    path: str = "<array>"
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def width(self) -> int:
        return self.data.shape[1]

    @property
    def height(self) -> int:
        return self.data.shape[0]

    def channel(self, name: str) -> np.ndarray:
        """(H, W) float64 values of one of ``r g b a luminance`` (rows bottom to top)."""
        if name not in CHANNELS:
            raise FieldError(
                f"texture {self.path}: channel must be one of {', '.join(CHANNELS)}, got {name!r}")
        cached = self._cache.get(("channel", name))
        if cached is not None:
            return cached
        names = self.channel_names
        if name == "a":
            out = self.data[..., names.index("a")] if "a" in names else np.ones(self.data.shape[:2])
        elif names[0] == "y":
            out = self.data[..., 0]
        elif name == "luminance":
            out = self.data[..., :3] @ _LUMA
        else:
            out = self.data[..., "rgb".index(name)]
        out = np.ascontiguousarray(out, dtype=np.float64)
        self._cache[("channel", name)] = out
        return out


def texture_from_array(values: npt.ArrayLike, *, path: str | Path = "<array>",
                       top_row_first: bool = True) -> Texture:
    """Build a :class:`Texture` from an array (no scaling).

    Parameters
    ----------
    values : (H, W) or (H, W, C) array, C in 1..4 (grey, grey+alpha, RGB, RGBA)
    top_row_first : bool
        True when row 0 of ``values`` is the image's top (file order, v = 1).
    """
    data = np.asarray(values, dtype=np.float64)
    if data.ndim == 2:
        data = data[..., None]
    if data.ndim != 3 or data.shape[2] not in (1, 2, 3, 4) or 0 in data.shape[:2]:
        raise FieldError(f"texture {path}: expected an (H, W[, 1..4]) image, got shape "
                         f"{np.shape(values)}")
    if top_row_first:
        data = data[::-1]
    bad = int(np.count_nonzero(~np.isfinite(data)))
    if bad:
        raise FieldError(f"texture {path}: {bad} texel value(s) are NaN or infinite; "
                         "expected finite values everywhere")
    names = {1: ("y",), 2: ("y", "a"), 3: ("r", "g", "b"), 4: ("r", "g", "b", "a")}[data.shape[2]]
    data = np.ascontiguousarray(data)
    data.setflags(write=False)
    return Texture(data=data, channel_names=names, path=str(path))


def load_texture(path: str | Path, *, max_pixels: int = HARD_MAX_IMAGE_PIXELS,
                 key: str | None = None) -> Texture:
    """Read a PNG (8/16-bit grey, grey+alpha, RGB, RGBA, palette) or an EXR into a Texture.

    The header is read first and an image of more than ``max_pixels`` texels is refused before
    any decoding (``key``, a recipe key path, is named in messages when given).

    Raises
    ------
    FieldError
        Missing or unreadable file, too large an image, unsupported layout, or NaN / infinite
        texels (the message names the file and the number of bad texels).
    """
    values = read_image(path, max_pixels=max_pixels, key=key)
    return texture_from_array(values, path=str(Path(path)), top_row_first=True)


# ---------------------------------------------------------------------------------------------
# Sampling

def _check(texture, uv, channel, wrap):
    if wrap not in WRAPS:
        raise FieldError(f"texture {texture.path}: wrap must be 'repeat' or 'clamp', got {wrap!r}")
    uv = np.asarray(uv, dtype=np.float64)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise FieldError(f"texture {texture.path}: uv must have shape (k, 2), got {uv.shape}")
    return texture.channel(channel), uv


def _axis_weights(coord, size, wrap):
    """Texel indices (lo, hi) and weight of hi for 1D linear interpolation between centres."""
    x = coord * size - 0.5
    # Snap to texel centres that rounding (e.g. (i + .5) / W * W) missed by an ulp or so, so a
    # centre returns its texel's value exactly.
    nearest = np.rint(x)
    x = np.where(np.abs(x - nearest) < 1e-9, nearest, x)
    lo = np.floor(x)
    t = x - lo
    lo = lo.astype(np.int64)
    hi = lo + 1
    if wrap == "repeat":
        return np.mod(lo, size), np.mod(hi, size), t
    return np.clip(lo, 0, size - 1), np.clip(hi, 0, size - 1), t


def sample_texture(texture: Texture, uv: np.ndarray, channel: str = "r", wrap: str = "repeat"
                   ) -> np.ndarray:
    """Bilinear sample of one channel.

    Parameters
    ----------
    texture : Texture
    uv : (k, 2) float
        UV coordinates, (0, 0) at the image's bottom-left.
    channel : {"r", "g", "b", "a", "luminance"}
    wrap : {"repeat", "clamp"}
        ``repeat`` tiles the image; ``clamp`` holds the border texels beyond the outer centres.

    Returns
    -------
    (k,) float64
    """
    img, uv = _check(texture, uv, channel, wrap)
    h, w = img.shape
    x0, x1, tx = _axis_weights(uv[:, 0], w, wrap)
    y0, y1, ty = _axis_weights(uv[:, 1], h, wrap)
    top = img[y1, x0] * (1.0 - tx) + img[y1, x1] * tx
    bottom = img[y0, x0] * (1.0 - tx) + img[y0, x1] * tx
    return bottom * (1.0 - ty) + top * ty


def _integral_tables(texture, channel):
    """Summed-area table (H+1, W+1) of the nearest-texel image and its border integrals."""
    key = ("sat", channel)
    cached = texture._cache.get(key)
    if cached is None:
        img = texture.channel(channel)
        h, w = img.shape
        sat = np.zeros((h + 1, w + 1))
        sat[1:, 1:] = img.cumsum(0).cumsum(1)
        # 1D integrals along the four border rows/columns, for clamp beyond the image.
        first_col = np.concatenate([[0.0], img[:, 0].cumsum()])
        last_col = np.concatenate([[0.0], img[:, -1].cumsum()])
        first_row = np.concatenate([[0.0], img[0, :].cumsum()])
        last_row = np.concatenate([[0.0], img[-1, :].cumsum()])
        cached = (img, sat, first_col, last_col, first_row, last_row)
        texture._cache[key] = cached
    return cached


def _interp_table(table, x, y):
    """Bilinear interpolation of a (H+1, W+1) corner table at texel coordinates in [0,W]x[0,H]."""
    h1, w1 = table.shape
    xi = np.clip(np.floor(x).astype(np.int64), 0, w1 - 2)
    yi = np.clip(np.floor(y).astype(np.int64), 0, h1 - 2)
    tx, ty = x - xi, y - yi
    return ((table[yi, xi] * (1 - tx) + table[yi, xi + 1] * tx) * (1 - ty)
            + (table[yi + 1, xi] * (1 - tx) + table[yi + 1, xi + 1] * tx) * ty)


def _integral(tables, x, y, wrap):
    """Signed integral of the nearest-texel image over [0, x] x [0, y] (texel units)."""
    img, sat, first_col, last_col, first_row, last_row = tables
    h, w = img.shape
    if wrap == "repeat":
        qx, rx = np.floor_divide(x, w), np.mod(x, w)
        qy, ry = np.floor_divide(y, h), np.mod(y, h)
        full = sat[h, w]
        return (full * qx * qy + _interp_table(sat, rx, np.full_like(rx, h)) * qy
                + _interp_table(sat, np.full_like(ry, w), ry) * qx + _interp_table(sat, rx, ry))
    # clamp: beyond the image the border texels extend, so the integral grows linearly there.
    cx, cy = np.clip(x, 0, w), np.clip(y, 0, h)
    dx, dy = x - cx, y - cy
    col = np.where(x > w, np.interp(cy, np.arange(h + 1), last_col),
                   np.interp(cy, np.arange(h + 1), first_col))
    row = np.where(y > h, np.interp(cx, np.arange(w + 1), last_row),
                   np.interp(cx, np.arange(w + 1), first_row))
    corner = img[np.where(y > h, h - 1, 0), np.where(x > w, w - 1, 0)]
    return _interp_table(sat, cx, cy) + dx * col + dy * row + dx * dy * corner


def sample_texture_filtered(texture: Texture, uv: np.ndarray,
                            footprint: float | np.ndarray, channel: str = "r",
                            wrap: str = "repeat") -> np.ndarray:
    """Box-filtered sample: the mean of the texels over a footprint centred at ``uv``.

    The mean is taken over the nearest-texel image on a box of side ``max(footprint, 1 texel)``
    per axis, computed exactly with a summed-area table (a continuous-footprint replacement for a
    MIP pyramid). A one-texel box over nearest texels is exactly bilinear interpolation, so at
    footprints of a texel or less this equals :func:`sample_texture`, and it blurs continuously
    as the footprint grows (long edges average what they cross instead of aliasing).

    Parameters
    ----------
    texture : Texture
    uv : (k, 2) float
    footprint : float, (k,) or (k, 2) float
        Box side in UV units (one value for both axes, or (du, dv)).
    channel, wrap : as in :func:`sample_texture`

    Returns
    -------
    (k,) float64
    """
    img, uv = _check(texture, uv, channel, wrap)
    h, w = img.shape
    fp = np.broadcast_to(np.asarray(footprint, dtype=np.float64), (len(uv),) if np.ndim(
        footprint) < 2 else (len(uv), 2))
    if fp.ndim == 1:
        fp = np.stack([fp, fp], axis=1)
    if np.any(~np.isfinite(fp)) or np.any(fp < 0):
        raise FieldError(f"texture {texture.path}: footprints must be finite and >= 0")
    half_x = 0.5 * np.maximum(fp[:, 0] * w, 1.0)
    half_y = 0.5 * np.maximum(fp[:, 1] * h, 1.0)
    x, y = uv[:, 0] * w, uv[:, 1] * h
    tables = _integral_tables(texture, channel)
    x0, x1, y0, y1 = x - half_x, x + half_x, y - half_y, y + half_y
    total = (_integral(tables, x1, y1, wrap) - _integral(tables, x0, y1, wrap)
             - _integral(tables, x1, y0, wrap) + _integral(tables, x0, y0, wrap))
    return total / (4.0 * half_x * half_y)
