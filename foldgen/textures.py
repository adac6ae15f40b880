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

Pillow reads 16-bit colour PNGs as 8-bit, so 16-bit PNGs are decoded here (zlib + the five PNG
row filters, non-interlaced); everything else goes through Pillow or OpenEXR.

Before anything is decoded the image's dimensions are read from its header
(:func:`image_header`: the PNG IHDR chunk, the EXR ``dataWindow`` attribute) and an image of more
than ``max_pixels`` texels is refused: a small, highly compressed file can describe an image
whose decoded float64 texels need gigabytes. Messages name the file, never quote its bytes.
"""
from __future__ import annotations

import struct
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from foldgen.errors import FieldError

CHANNELS = ("r", "g", "b", "a", "luminance")
WRAPS = ("repeat", "clamp")
_LUMA = np.array([0.2126, 0.7152, 0.0722])
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_EXR_MAGIC = b"\x76\x2f\x31\x01"
# Default (and largest allowed) texel count of one image: the recipe's limits.max_image_pixels.
MAX_IMAGE_PIXELS = 8192 * 8192
HARD_MAX_IMAGE_PIXELS = 1 << 28
# Bytes of EXR header read at most while looking for its dataWindow.
_EXR_HEADER_BYTES = 1 << 20


@dataclass(frozen=True)
class ImageHeader:
    """What an image file's header says: format ("png" or "exr"), width and height."""

    format: str
    width: int
    height: int

    @property
    def pixels(self):
        return self.width * self.height


def _where(path, key):
    return f"{key} = {str(path)!r}" if key else f"texture {path}"


def image_header(path, *, key=None):
    """Format and dimensions of a PNG or EXR file from its header only (nothing decoded).

    Raises
    ------
    FieldError
        Missing, unreadable, not a PNG / EXR, or a header without dimensions; the message
        names ``key`` (a recipe key path) when given, and the file.
    """
    path = Path(path)
    where = _where(path, key)
    if not path.is_file():
        raise FieldError(f"{where}: texture file not found: {path} (expected a PNG or EXR file)")
    try:
        with open(path, "rb") as fh:
            head = fh.read(33)
            if head[:8] == _PNG_SIGNATURE:
                if len(head) < 33 or head[12:16] != b"IHDR":
                    raise FieldError(f"{where}: PNG without an IHDR chunk (truncated or damaged "
                                     "file)")
                width, height = struct.unpack(">II", head[16:24])
                fmt = "png"
            elif head[:4] == _EXR_MAGIC:
                fh.seek(0)
                width, height = _exr_size(fh.read(_EXR_HEADER_BYTES), where)
                fmt = "exr"
            else:
                raise FieldError(f"{where}: not a PNG or EXR file (its signature is neither); "
                                 "expected a PNG or EXR image")
    except OSError as exc:
        raise FieldError(f"{where}: cannot read texture {path} ({exc.strerror or exc})") from exc
    if width < 1 or height < 1:
        raise FieldError(f"{where}: the header gives a {width} x {height} image; expected at "
                         "least 1 x 1")
    return ImageHeader(fmt, int(width), int(height))


def _exr_size(blob, where):
    """Width and height from an EXR header's dataWindow attribute (box2i)."""
    pos = 8
    while pos < len(blob):
        end = blob.find(b"\0", pos)
        if end < 0 or end == pos:
            break
        name = blob[pos:end]
        tend = blob.find(b"\0", end + 1)
        if tend < 0 or tend + 5 > len(blob):
            break
        (size,) = struct.unpack("<i", blob[tend + 1:tend + 5])
        value = blob[tend + 5:tend + 5 + size]
        if name == b"dataWindow" and size == 16 and len(value) == 16:
            x0, y0, x1, y1 = struct.unpack("<iiii", value)
            return x1 - x0 + 1, y1 - y0 + 1
        if size < 0:
            break
        pos = tend + 5 + size
    raise FieldError(f"{where}: EXR header without a readable dataWindow (truncated or damaged "
                     "file)")


def check_image_size(header, max_pixels, *, path, key=None, limit_key=None):
    """Refuse an image whose header gives more than ``max_pixels`` texels (FieldError)."""
    if header.pixels > max_pixels:
        limit = (f"{limit_key} = {max_pixels:.12g}" if limit_key
                 else f"the limit {max_pixels:.12g}")
        raise FieldError(f"{_where(path, key)}: the image is {header.width} x {header.height} "
                         f"= {header.pixels:.3g} pixels (from its header), over {limit}; "
                         "expected a smaller image")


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
    def width(self):
        return self.data.shape[1]

    @property
    def height(self):
        return self.data.shape[0]

    def channel(self, name):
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


def texture_from_array(values, *, path="<array>", top_row_first=True):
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


def load_texture(path, *, max_pixels=HARD_MAX_IMAGE_PIXELS, key=None):
    """Read a PNG (8/16-bit grey, grey+alpha, RGB, RGBA, palette) or an EXR into a Texture.

    The header is read first and an image of more than ``max_pixels`` texels is refused before
    any decoding (``key``, a recipe key path, is named in messages when given).

    Raises
    ------
    FieldError
        Missing or unreadable file, too large an image, unsupported layout, or NaN / infinite
        texels (the message names the file and the number of bad texels).
    """
    path = Path(path)
    header = image_header(path, key=key)
    check_image_size(header, min(max_pixels, HARD_MAX_IMAGE_PIXELS), path=path, key=key)
    if header.format == "png":
        values = _read_png(path, max_pixels=max_pixels, key=key)
    else:
        values = _read_exr(path)
    return texture_from_array(values, path=str(path), top_row_first=True)


def _read_png(path, *, max_pixels=MAX_IMAGE_PIXELS, key=None):
    """(H, W, C) float64 in [0, 1], top row first."""
    try:
        with open(path, "rb") as fh:
            blob = fh.read()
        header = _png_header(blob)
        if header["bit_depth"] == 16 and header["interlace"] == 0:
            return _decode_png16(blob, header) / 65535.0
        from PIL import Image

        previous = Image.MAX_IMAGE_PIXELS
        try:
            # The header check above is the size limit; Pillow's own bomb guard then only
            # trips on an image whose decoder disagrees with its header.
            Image.MAX_IMAGE_PIXELS = max(int(max_pixels), 1)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", Image.DecompressionBombWarning)
                im = Image.open(path)
        except Image.DecompressionBombError as exc:
            raise FieldError(f"{_where(path, key)}: refused as a decompression bomb (an image "
                             f"far larger than its file, over {max_pixels:g} pixels): "
                             f"{exc}") from None
        finally:
            Image.MAX_IMAGE_PIXELS = previous
        with im:
            im.load()
            if im.mode in ("I;16", "I;16B", "I;16L", "I"):
                return np.asarray(im, dtype=np.float64)[..., None] / 65535.0
            if im.mode == "P":
                im = im.convert("RGBA" if "transparency" in im.info else "RGB")
            elif im.mode == "1":
                im = im.convert("L")
            elif im.mode not in ("L", "LA", "RGB", "RGBA"):
                raise FieldError(f"texture {path}: unsupported PNG mode {im.mode!r}")
            arr = np.asarray(im, dtype=np.float64) / 255.0
    except FieldError as exc:
        if str(path) in str(exc):
            raise
        raise FieldError(f"cannot read texture {path}: {exc}") from exc
    except (OSError, ValueError, zlib.error, struct.error) as exc:
        raise FieldError(f"cannot read texture {path}: {exc}") from exc
    return arr if arr.ndim == 3 else arr[..., None]


def _png_header(blob):
    if len(blob) < 33 or blob[12:16] != b"IHDR":
        raise FieldError("PNG without an IHDR chunk")
    width, height, bit_depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", blob[16:29])
    return {"width": width, "height": height, "bit_depth": bit_depth, "colour": colour,
            "interlace": interlace}


def _decode_png16(blob, header):
    """Decode a non-interlaced 16-bit PNG to (H, W, C) uint16 (top row first)."""
    samples = {0: 1, 2: 3, 4: 2, 6: 4}.get(header["colour"])
    if samples is None:
        raise FieldError(f"unsupported 16-bit PNG colour type {header['colour']}")
    pos, idat = 8, []
    while pos + 8 <= len(blob):
        length, kind = struct.unpack(">I4s", blob[pos:pos + 8])
        if kind == b"IDAT":
            idat.append(blob[pos + 8:pos + 8 + length])
        elif kind == b"IEND":
            break
        pos += 12 + length
    width, height = header["width"], header["height"]
    bpp = 2 * samples
    stride = width * bpp
    # Never inflate more than the header's image needs (a bomb stops here, not in memory).
    inflate = zlib.decompressobj()
    raw = np.frombuffer(inflate.decompress(b"".join(idat), height * (stride + 1)),
                        dtype=np.uint8)
    if raw.size < height * (stride + 1):
        raise FieldError(f"truncated PNG data ({raw.size} bytes, expected {height * (stride + 1)})")
    rows = _png_unfilter(raw[:height * (stride + 1)].reshape(height, stride + 1), bpp)
    return rows.view(">u2").reshape(height, width, samples).astype(np.uint16)


def _png_unfilter(filtered, bpp):
    """Undo the per-row PNG filters; rows (H, 1 + stride) uint8 -> (H, stride) uint8."""
    kinds = filtered[:, 0]
    if np.any(kinds > 4):
        raise FieldError(f"bad PNG filter type {int(kinds.max())}")
    if np.all(kinds <= 2):
        # None / Sub / Up are cumulative sums, vectorised without a compiled kernel.
        out = np.empty((filtered.shape[0], filtered.shape[1] - 1), dtype=np.uint8)
        prev = np.zeros(out.shape[1], dtype=np.uint8)
        for r in range(out.shape[0]):
            row = filtered[r, 1:]
            if kinds[r] == 1:
                row = np.cumsum(row.reshape(-1, bpp), axis=0, dtype=np.uint8).ravel()
            elif kinds[r] == 2:
                row = row + prev
            out[r] = row
            prev = out[r]
        return out
    return _unfilter_kernel()(np.ascontiguousarray(filtered), bpp)


def _unfilter_rows(filtered, bpp):
    """Plain-Python PNG unfilter (compiled by numba in :func:`_unfilter_kernel`)."""
    h, w1 = filtered.shape
    w = w1 - 1
    out = np.zeros((h, w), dtype=np.uint8)
    for r in range(h):
        kind = filtered[r, 0]
        for x in range(w):
            a = np.int32(out[r, x - bpp]) if x >= bpp else np.int32(0)
            b = np.int32(out[r - 1, x]) if r > 0 else np.int32(0)
            c = np.int32(out[r - 1, x - bpp]) if (r > 0 and x >= bpp) else np.int32(0)
            v = np.int32(filtered[r, x + 1])
            if kind == 1:
                v += a
            elif kind == 2:
                v += b
            elif kind == 3:
                v += (a + b) // 2
            elif kind == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                if pa <= pb and pa <= pc:
                    v += a
                elif pb <= pc:
                    v += b
                else:
                    v += c
            out[r, x] = np.uint8(v & 255)
    return out


_UNFILTER = None


def _unfilter_kernel():
    # numba is imported only when a 16-bit PNG uses the Average or Paeth filter.
    global _UNFILTER
    if _UNFILTER is None:
        from numba import njit

        _UNFILTER = njit(cache=True)(_unfilter_rows)
    return _UNFILTER


def _read_exr(path):
    """(H, W, C) float64 as stored, top row first."""
    try:
        import OpenEXR

        with OpenEXR.File(str(path), separate_channels=True) as exr:
            channels = {name.split(".")[-1].upper(): np.asarray(ch.pixels, dtype=np.float64)
                        for name, ch in exr.channels().items()}
    except (OSError, RuntimeError, ValueError) as exc:
        raise FieldError(f"cannot read texture {path}: {exc}") from exc
    if {"R", "G", "B"} <= channels.keys():
        order = ["R", "G", "B"] + (["A"] if "A" in channels else [])
    elif "Y" in channels:
        order = ["Y"] + (["A"] if "A" in channels else [])
    elif len(channels) == 1:
        order = list(channels)
    else:
        raise FieldError(f"texture {path}: EXR channels {sorted(channels)} are not R,G,B[,A] "
                         "or Y[,A] or a single channel")
    return np.stack([channels[c] for c in order], axis=-1)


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


def sample_texture(texture, uv, channel="r", wrap="repeat"):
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


def sample_texture_filtered(texture, uv, footprint, channel="r", wrap="repeat"):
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
