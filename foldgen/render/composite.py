"""A linear render over its sRGB background, as 8-bit sRGB pixels.

Its own module because both the preview scenes and the denoiser finish every render with it,
and the preview imports the denoiser: kept in either, the other would import it back (a cycle
``tests/test_layers.py`` refuses).
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

from foldgen.errors import RenderError
from foldgen.render.colormap import linear_to_srgb, srgb_to_linear


def check_color(name: str, color: npt.ArrayLike) -> np.ndarray:
    """``color`` as three sRGB values in [0, 1] (3,) float64; RenderError naming ``name`` else."""
    c = np.asarray(color, dtype=np.float64)
    if c.shape != (3,) or not np.all((c >= 0.0) & (c <= 1.0)):
        raise RenderError(f"{name} must be three sRGB values in [0, 1]; got {color!r}")
    return c


def composite_srgb(rgba: npt.ArrayLike, background: npt.ArrayLike = (1.0, 1.0, 1.0)) -> np.ndarray:
    """Linear premultiplied RGBA (h, w, 4) over an sRGB background → (h, w, 3) uint8 sRGB."""
    rgba = np.asarray(rgba, dtype=np.float64)
    alpha = np.clip(rgba[..., 3:4], 0.0, 1.0)
    bg = srgb_to_linear(check_color("background", background))
    # The film averages zero radiance where rays miss, so its RGB is already premultiplied.
    linear = rgba[..., :3] + (1.0 - alpha) * bg
    return np.round(linear_to_srgb(linear) * 255.0).astype(np.uint8)
