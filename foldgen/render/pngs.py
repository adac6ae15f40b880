"""Writing the render stage's PNGs: atomically (a temporary file renamed into place), and tiled
with labels into contact sheets (the comparison sheet, the benchmarks' crops).

Pillow writes them: it is already the project's image library (foldgen/io/png.py reads with it)
and its PNG encoder takes the zlib level the turntable frames use (``compress_level``).
Moved out of :mod:`foldgen.render.preview` in #15 (that module re-exports both functions).
"""
from __future__ import annotations

import contextlib
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from foldgen.errors import RenderError


def atomic_save_png(pixels, out_png, *, compress_level=None):
    """Write (h, w, 3) or (h, w, 4) uint8 pixels as a PNG via a temp file renamed into place.

    A reader never sees a half-written file, and a failed write leaves nothing behind.
    Missing parent folders are created. ``compress_level``: zlib's 0-9 (None: Pillow's
    default, 6; the turntable frames use 1: the same pixels in a quarter more bytes, written
    3.5 times faster). Returns the path as :class:`pathlib.Path`.
    """
    from PIL import Image

    path = Path(out_png)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            options = {} if compress_level is None else {"compress_level": int(compress_level)}
            Image.fromarray(np.ascontiguousarray(pixels, dtype=np.uint8)).save(
                fh, format="PNG", **options)
        os.chmod(tmp, 0o644)  # mkstemp makes it owner-only; a render is for everyone to read
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def _load_font(size):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has only the fixed bitmap font
        return ImageFont.load_default()


def _fit_label(draw, text, max_width, font_size):
    """Shrink the font (down to 8 px), then cut the text with an ellipsis, to fit ``max_width``."""
    size = font_size
    font = _load_font(size)
    while draw.textlength(text, font=font) > max_width and size > 8:
        size -= 1
        font = _load_font(size)
    if draw.textlength(text, font=font) > max_width:
        while text and draw.textlength(text + "…", font=font) > max_width:
            text = text[:-1]
        text += "…"
    return font, text


def contact_sheet(png_paths, out_png, labels=None, columns=None, *, background=(255, 255, 255),
                  padding=8):
    """Tile images on a grid, each above a label strip; written atomically as a PNG.

    Parameters
    ----------
    png_paths : sequence of str or Path
        Images of any size; each cell is as large as the largest, images centred in it.
    out_png : str or Path
    labels : sequence of str, optional
        One per image (default the file names).
    columns : int, optional
        Default ``ceil(sqrt(k))``.
    background : (3,) int
        8-bit sRGB colour of the sheet.
    padding : int
        Pixels between cells and around the sheet.

    Returns
    -------
    pathlib.Path
    """
    from PIL import Image, ImageDraw

    paths = [Path(p) for p in png_paths]
    if not paths:
        raise RenderError("contact_sheet needs at least one image; got none")
    if labels is None:
        labels = [p.name for p in paths]
    labels = [str(s) for s in labels]
    if len(labels) != len(paths):
        raise RenderError(f"contact_sheet got {len(paths)} images but {len(labels)} labels")
    columns = math.ceil(math.sqrt(len(paths))) if columns is None else int(columns)
    if columns < 1:
        raise RenderError(f"columns must be at least 1; got {columns}")
    images = []
    for p in paths:
        try:
            with Image.open(p) as im:
                images.append(im.convert("RGB"))
        except (OSError, ValueError) as exc:
            raise RenderError(f"contact_sheet cannot read image {str(p)!r}: {exc}") from None
    cell_w = max(im.width for im in images)
    cell_h = max(im.height for im in images)
    font_size = max(10, min(32, cell_w // 22))
    label_h = int(font_size * 1.6)
    rows = math.ceil(len(images) / columns)
    sheet_w = padding + columns * (cell_w + padding)
    sheet_h = padding + rows * (cell_h + label_h + padding)
    sheet = Image.new("RGB", (sheet_w, sheet_h), tuple(int(c) for c in background))
    draw = ImageDraw.Draw(sheet)
    for k, (im, text) in enumerate(zip(images, labels)):
        r, c = divmod(k, columns)
        x0 = padding + c * (cell_w + padding)
        y0 = padding + r * (cell_h + label_h + padding)
        sheet.paste(im, (x0 + (cell_w - im.width) // 2, y0 + (cell_h - im.height) // 2))
        tx = x0 + cell_w / 2
        ty = y0 + cell_h + label_h / 2
        font, text = _fit_label(draw, text, cell_w - 4, font_size)
        draw.text((tx, ty), text, fill=(40, 40, 40), font=font, anchor="mm")
    return atomic_save_png(np.asarray(sheet), out_png)
