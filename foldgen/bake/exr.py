"""Map files: OpenEXR (float, named channels, ZIP) and PNG (16- and 8-bit), written here.

Arrays come in with row 0 at the bottom (v = 0, the OpenGL convention of the bake); files are
written top row first, as every image format stores them, so the file's first row is v = 1.

Pillow cannot write 16-bit colour PNGs, so :func:`write_png` encodes PNG itself: one IHDR, one
IDAT (zlib, each row with the "Up" filter, which suits smooth maps), IEND.

Every map is data, not colour, so the PNGs are tagged *linear*: a ``cICP`` chunk (BT.709
primaries, transfer characteristic 8 = linear, RGB, full range; PNG 3rd edition) and ``gAMA``
= 1.0 for older readers, and no ``sRGB`` or ``iCCP`` chunk. Readers that honour the tags (libpng,
browsers, Pillow's ``info["gamma"]``) decode the values as stored; Blender ignores them (it
picks a colour space per image node: its glTF and USD importers pick Non-Color for normal maps).
"""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from foldgen.errors import FoldgenError


def write_exr(path, channels, attributes=None, half=False):
    """Write named float channels to an OpenEXR file (ZIP compression, scanlines).

    Parameters
    ----------
    path : str or Path
    channels : dict of str -> (H, W) float array
        Row 0 is the bottom of the image. Names are the file's channel names ("R", "G", "B",
        "A", "Y", ...).
    attributes : dict of str -> str, optional
        Extra header attributes (string values), e.g. what the channels mean and their units.
    half : bool
        Store 16-bit half floats instead of 32-bit floats.
    """
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    for key, value in (attributes or {}).items():
        header[str(key)] = str(value)
    dtype = np.float16 if half else np.float32
    data = {name: np.ascontiguousarray(np.asarray(arr)[::-1], dtype=dtype) for name, arr in channels.items()}
    shapes = {a.shape for a in data.values()}
    if len(shapes) != 1 or len(next(iter(shapes))) != 2:
        raise FoldgenError(f"write_exr {path}: channels must be 2D arrays of one shape; got {sorted(shapes)}")
    OpenEXR.File(header, data).write(str(path))


def read_exr(path):
    """Read an EXR's channels as a dict name -> (H, W) float array, row 0 at the bottom.

    OpenEXR groups R, G, B (and A) into one "RGB"/"RGBA" entry; this splits them back.
    """
    import OpenEXR

    out = {}
    for name, channel in OpenEXR.File(str(path)).channels().items():
        pix = np.asarray(channel.pixels)
        if pix.ndim == 3:
            for k, letter in enumerate(name):
                out[letter] = pix[::-1, :, k]
        else:
            out[name] = pix[::-1]
    return out


def _chunk(kind, payload):
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload) & 0xFFFFFFFF)


# cICP: colour primaries 1 (BT.709), transfer 8 (linear), matrix 0 (RGB), full range.
LINEAR_CICP = bytes([1, 8, 0, 1])


def encode_png(values, bits=16, level=1, linear=True):
    """PNG bytes of an (H, W) or (H, W, 3) array of values in [0, 1] (row 0 at the bottom).

    ``linear`` (default) tags the file as linear data (``cICP`` + ``gAMA`` 1.0, see above).

    ``level`` is zlib's: 1 (the default) writes a 2048² 16-bit map in half the time of level 3
    for a file about 10 % larger.
    """
    arr = np.asarray(values)
    if arr.dtype != np.float32:
        arr = arr.astype(np.float64)
    if arr.ndim == 2:
        arr = arr[..., None]
    h, w, c = arr.shape
    if c not in (1, 3) or bits not in (8, 16):
        raise FoldgenError(f"encode_png: need 1 or 3 channels and 8 or 16 bits; got {c} channels, {bits} bits")
    top = np.clip(arr[::-1], 0.0, 1.0)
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
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + tags
            + _chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + _chunk(b"IEND", b""))


def write_png(path, values, bits=16, level=1, linear=True):
    """Write :func:`encode_png` bytes to ``path``; return the path."""
    Path(path).write_bytes(encode_png(values, bits=bits, level=level, linear=linear))
    return Path(path)
