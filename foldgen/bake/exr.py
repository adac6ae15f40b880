"""The bake's map files, EXR and PNG, written by :mod:`foldgen.io` (moved in #14).

The bake's arrays have **row 0 at the bottom** (v = 0, the OpenGL convention of the bake);
files are stored top row first, as every image format stores them, so the file's first row is
v = 1. The writers here take the bake's arrays and flip them for :mod:`foldgen.io`, whose
arrays are in file order. :func:`read_exr` is :mod:`foldgen.io.images`' and returns file order
(top row first): flip with ``[::-1]`` to compare with the bake's arrays.

PNG encoding (16-bit, tagged linear) is described in :mod:`foldgen.io.png`, EXR writing in
:mod:`foldgen.io.images`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from foldgen.io import images as _images
from foldgen.io import png as _png
from foldgen.io.images import read_exr  # noqa: F401  (re-export: moved in #14; top row first)
from foldgen.io.png import LINEAR_CICP  # noqa: F401  (re-export: moved in #14)

__all__ = ["LINEAR_CICP", "encode_png", "read_exr", "write_exr", "write_png"]


def write_exr(path: str | Path, channels: dict[str, np.ndarray],
              attributes: dict[str, str] | None = None, half: bool = False) -> None:
    """:func:`foldgen.io.images.write_exr` of the bake's (H, W) channels, row 0 at the bottom."""
    flipped = {name: np.asarray(arr)[::-1] for name, arr in channels.items()}
    return _images.write_exr(path, flipped, attributes, half)


def encode_png(values: np.ndarray, bits: int = 16, level: int = 1, linear: bool = True) -> bytes:
    """:func:`foldgen.io.png.encode_png` of a bake map ((H, W) or (H, W, 3), row 0 at the bottom)."""
    return _png.encode_png(np.asarray(values)[::-1], bits=bits, level=level, linear=linear)


def write_png(path: str | Path, values: np.ndarray, bits: int = 16, level: int = 1,
              linear: bool = True) -> Path:
    """:func:`foldgen.io.png.write_png` of a bake map (row 0 at the bottom); return the path."""
    return _png.write_png(path, np.asarray(values)[::-1], bits=bits, level=level, linear=linear)
