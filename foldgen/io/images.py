"""Image files in: the header check, PNG and EXR decoding; EXR files out.

**Rows.** Every array here is in file order, **row 0 at the top** of the image, as images are
stored: :func:`read_image`, :func:`read_exr` return it, :func:`write_exr` takes it. (Textures
sample with row 0 at v = 0, :mod:`foldgen.textures` flips; the bake's maps are kept bottom row
first, :mod:`foldgen.bake.exr` flips them on writing.)

**Size guard.** Before anything is decoded the image's dimensions are read from its header
(:func:`image_header`: the PNG IHDR chunk, the EXR ``dataWindow`` attribute) and an image of
more than ``max_pixels`` texels is refused: a small, highly compressed file can describe an image
whose decoded float64 texels need gigabytes. Messages name the file, never quote its bytes.

OpenEXR (the Academy Software Foundation's Python bindings) reads and writes the float maps;
PNG decoding is :mod:`foldgen.io.png`'s.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from foldgen.errors import FieldError, FoldgenError
from foldgen.io.messages import texture_where
from foldgen.io.png import PNG_SIGNATURE, read_png

__all__ = ["HARD_MAX_IMAGE_PIXELS", "ImageHeader", "MAX_IMAGE_PIXELS", "check_image_size",
           "image_header", "read_exr", "read_image", "write_exr"]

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
    def pixels(self) -> int:
        return self.width * self.height


def image_header(path: str | Path, *, key: str | None = None) -> ImageHeader:
    """Format and dimensions of a PNG or EXR file from its header only (nothing decoded).

    Raises
    ------
    FieldError
        Missing, unreadable, not a PNG / EXR, or a header without dimensions; the message
        names ``key`` (a recipe key path) when given, and the file.
    """
    path = Path(path)
    where = texture_where(path, key)
    if not path.is_file():
        raise FieldError(f"{where}: texture file not found: {path} (expected a PNG or EXR file)")
    try:
        with open(path, "rb") as fh:
            head = fh.read(33)
            if head[:8] == PNG_SIGNATURE:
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


def check_image_size(header: ImageHeader, max_pixels: float, *, path: str | Path,
                     key: str | None = None, limit_key: str | None = None) -> None:
    """Refuse an image whose header gives more than ``max_pixels`` texels (FieldError)."""
    if header.pixels > max_pixels:
        limit = (f"{limit_key} = {max_pixels:.12g}" if limit_key
                 else f"the limit {max_pixels:.12g}")
        raise FieldError(f"{texture_where(path, key)}: the image is {header.width} x "
                         f"{header.height} = {header.pixels:.3g} pixels (from its header), over "
                         f"{limit}; expected a smaller image")


def read_exr(path: str | Path) -> dict[str, np.ndarray]:
    """An EXR file's channels as stored, **top row first**.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict of str -> (H, W) array
        The file's channel names ("R", "G", "B", "Y", "coverage", "layer.R", ...) and their
        values in the stored precision (float32 or float16).
    """
    import OpenEXR

    with OpenEXR.File(str(path), separate_channels=True) as exr:
        return {name: np.asarray(channel.pixels) for name, channel in exr.channels().items()}


def write_exr(path: str | Path, channels: dict[str, np.ndarray],
              attributes: dict[str, str] | None = None, half: bool = False) -> None:
    """Write named float channels to an OpenEXR file (ZIP compression, scanlines).

    Parameters
    ----------
    path : str or Path
    channels : dict of str -> (H, W) float array
        Row 0 is the image's top. Names are the file's channel names ("R", "G", "B", "A", "Y",
        ...).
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
    data = {name: np.ascontiguousarray(np.asarray(arr), dtype=dtype) for name, arr in channels.items()}
    shapes = {a.shape for a in data.values()}
    if len(shapes) != 1 or len(next(iter(shapes))) != 2:
        raise FoldgenError(f"write_exr {path}: channels must be 2D arrays of one shape; got {sorted(shapes)}")
    OpenEXR.File(header, data).write(str(path))


def _exr_values(path):
    """(H, W, C) float64 of an EXR texture, top row first: R, G, B[, A], Y[, A] or one channel."""
    try:
        channels = {name.split(".")[-1].upper(): np.asarray(values, dtype=np.float64)
                    for name, values in read_exr(path).items()}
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


def read_image(path: str | Path, *, max_pixels: int = HARD_MAX_IMAGE_PIXELS,
               key: str | None = None) -> np.ndarray:
    """Read a PNG or EXR image after checking its header's size.

    Parameters
    ----------
    path : str or Path
    max_pixels : int
        Images of more texels are refused before decoding (never more than
        :data:`HARD_MAX_IMAGE_PIXELS`).
    key : str, optional
        The recipe key naming the file, for messages.

    Returns
    -------
    (H, W, C) float64
        Top row first. PNG values scaled to [0, 1]; EXR values as stored, channels R, G, B[, A]
        or Y[, A] (or the only one).

    Raises
    ------
    FieldError
        Missing, unreadable or too large a file, or EXR channels of another layout.
    """
    path = Path(path)
    header = image_header(path, key=key)
    check_image_size(header, min(max_pixels, HARD_MAX_IMAGE_PIXELS), path=path, key=key)
    if header.format == "png":
        return read_png(path, max_pixels=max_pixels, key=key)
    return _exr_values(path)
