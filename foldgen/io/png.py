"""PNG files: the one encoder (8- and 16-bit, tagged linear) and the one decoder.

**Rows.** Arrays here are in file order, **row 0 at the top** of the image, as PNG stores them.
(The bake's maps have row 0 at v = 0, the bottom: :mod:`foldgen.bake.exr` flips them.)

**Writing.** Pillow cannot write 16-bit colour PNGs, so :func:`encode_png` encodes PNG itself:
one IHDR, one IDAT (zlib, each row with the "Up" filter, which suits smooth maps), IEND. Every
map is data, not colour, so the PNGs are tagged *linear*: a ``cICP`` chunk (BT.709 primaries,
transfer characteristic 8 = linear, RGB, full range; PNG 3rd edition) and ``gAMA`` = 1.0 for
older readers, and no ``sRGB`` or ``iCCP`` chunk. Readers that honour the tags (libpng,
browsers, Pillow's ``info["gamma"]``) decode the values as stored; Blender ignores them (it
picks a colour space per image node: its glTF and USD importers pick Non-Color for normal maps).

**Reading** (:func:`read_png`) goes through two libraries, each where it is exact:

* 16-bit colour (RGB, RGBA, grey + alpha) through **pypng**: Pillow converts those to 8 bits
  per channel (checked with Pillow 13), and pypng reads every PNG layout at full depth,
  interlaced (Adam7) or not. It is pure Python: about 1.8 s for a 1024 x 1024 16-bit RGB map
  (Up-filtered) on this 2-core machine, so it is kept to the layouts Pillow cannot read.
* everything else (1- to 8-bit, palette, 16-bit grey) through **Pillow**, compiled and exact
  there; its decompression-bomb guard follows ``max_pixels``.

Values come back scaled to [0, 1] (``k / 255``, ``k / 65535``); the image-size guard (the header
read before any decoding) is :func:`foldgen.io.images.read_image`'s.
"""
from __future__ import annotations

import struct
import warnings
import zlib
from pathlib import Path

import numpy as np

from foldgen.errors import FieldError, FoldgenError
from foldgen.io.messages import parser_reason, texture_where

__all__ = ["LINEAR_CICP", "PNG_SIGNATURE", "encode_png", "png_header", "read_png", "write_png"]

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# cICP: colour primaries 1 (BT.709), transfer 8 (linear), matrix 0 (RGB), full range.
LINEAR_CICP = bytes([1, 8, 0, 1])
# Colour types whose 16-bit samples Pillow reduces to 8 bits: RGB, grey + alpha, RGBA.
_PYPNG_COLOUR_TYPES = (2, 4, 6)


def _chunk(kind, payload):
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload) & 0xFFFFFFFF)


def encode_png(values: np.ndarray, bits: int = 16, level: int = 1, linear: bool = True) -> bytes:
    """PNG bytes of an image of values in [0, 1].

    Parameters
    ----------
    values : (H, W) or (H, W, 3) float
        Row 0 is the image's top. Values outside [0, 1] are clipped, then rounded half up.
    bits : {8, 16}
    level : int
        zlib's: 1 (the default) writes a 2048² 16-bit map in half the time of level 3 for a
        file about 10 % larger.
    linear : bool
        Tag the file as linear data (``cICP`` + ``gAMA`` 1.0, see above).

    Returns
    -------
    bytes
    """
    arr = np.asarray(values)
    if arr.dtype != np.float32:
        arr = arr.astype(np.float64)
    if arr.ndim == 2:
        arr = arr[..., None]
    h, w, c = arr.shape
    if c not in (1, 3) or bits not in (8, 16):
        raise FoldgenError(f"encode_png: need 1 or 3 channels and 8 or 16 bits; got {c} channels, {bits} bits")
    top = np.clip(arr, 0.0, 1.0)
    peak = 65535.0 if bits == 16 else 255.0
    # Rounding half up (values are >= 0); float32 keeps 16-bit steps exact below 2**24.
    quant = (top * arr.dtype.type(peak) + arr.dtype.type(0.5)).astype(np.uint16 if bits == 16 else np.uint8)
    if bits == 16:
        raw = quant.astype(">u2").view(np.uint8).reshape(h, w * c * 2)
    else:
        raw = quant.reshape(h, w * c)
    up = raw.copy()
    up[1:] -= raw[:-1]  # "Up" filter: byte minus the byte above, modulo 256
    rows = np.concatenate([np.full((h, 1), 2, dtype=np.uint8), up], axis=1)
    rows[0, 0] = 0  # the first row has nothing above; store it unfiltered
    rows[0, 1:] = raw[0]
    colour_type = 0 if c == 1 else 2
    ihdr = struct.pack(">IIBBBBB", w, h, bits, colour_type, 0, 0, 0)
    tags = (_chunk(b"cICP", LINEAR_CICP) + _chunk(b"gAMA", struct.pack(">I", 100000))) if linear else b""
    return (PNG_SIGNATURE + _chunk(b"IHDR", ihdr) + tags
            + _chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + _chunk(b"IEND", b""))


def write_png(path: str | Path, values: np.ndarray, bits: int = 16, level: int = 1,
              linear: bool = True) -> Path:
    """Write :func:`encode_png` bytes (``values`` top row first) to ``path``; return the path."""
    Path(path).write_bytes(encode_png(values, bits=bits, level=level, linear=linear))
    return Path(path)


def png_header(blob: bytes) -> dict[str, int]:
    """The IHDR fields of PNG bytes: width, height, bit_depth, colour (type), interlace."""
    if len(blob) < 33 or blob[12:16] != b"IHDR":
        raise FieldError("PNG without an IHDR chunk")
    width, height, bit_depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", blob[16:29])
    return {"width": width, "height": height, "bit_depth": bit_depth, "colour": colour,
            "interlace": interlace}


def _read_pypng(blob):
    """(H, W, C) uint16 of a 16-bit PNG, top row first (pypng, any interlace)."""
    import png  # pypng, the top-level package (not this module)

    try:
        width, height, pixels, info = png.Reader(bytes=blob).read_flat()
    except png.Error as exc:
        raise FieldError(f"not a readable 16-bit PNG ({parser_reason(exc)})") from None
    planes = int(info["planes"])
    values = np.frombuffer(pixels, dtype=np.uint16) if pixels.itemsize == 2 else np.asarray(pixels)
    if values.size != width * height * planes:
        raise FieldError(f"truncated PNG data ({values.size} samples, expected "
                         f"{width * height * planes})")
    return values.reshape(height, width, planes)


def _read_pillow(path, max_pixels, key):
    """(H, W, C) float64 in [0, 1] of a PNG Pillow reads exactly, top row first."""
    from PIL import Image

    previous = Image.MAX_IMAGE_PIXELS
    try:
        # The header check is the size limit; Pillow's own bomb guard then only trips on an
        # image whose decoder disagrees with its header.
        Image.MAX_IMAGE_PIXELS = max(int(max_pixels), 1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            im = Image.open(path)
    except Image.DecompressionBombError as exc:
        raise FieldError(f"{texture_where(path, key)}: refused as a decompression bomb (an image "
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
    return arr if arr.ndim == 3 else arr[..., None]


def read_png(path: str | Path, *, max_pixels: int, key: str | None = None) -> np.ndarray:
    """Decode a PNG file to values in [0, 1].

    Parameters
    ----------
    path : str or Path
    max_pixels : int
        Pillow's decompression-bomb limit (the caller has checked the header against it).
    key : str, optional
        The recipe key naming the file, for messages.

    Returns
    -------
    (H, W, C) float64
        Top row first; C = 1 (grey), 2 (grey + alpha), 3 (RGB) or 4 (RGBA).

    Raises
    ------
    FieldError
        An unreadable or damaged file; the message names the file, never quotes its bytes.
    """
    try:
        with open(path, "rb") as fh:
            blob = fh.read()
        header = png_header(blob)
        if header["bit_depth"] == 16 and header["colour"] in _PYPNG_COLOUR_TYPES:
            return _read_pypng(blob) / 65535.0
        return _read_pillow(path, max_pixels, key)
    except FieldError as exc:
        if str(path) in str(exc):
            raise
        raise FieldError(f"cannot read texture {path}: {exc}") from exc
    except (OSError, ValueError, zlib.error, struct.error) as exc:
        raise FieldError(f"cannot read texture {path}: {exc}") from exc
