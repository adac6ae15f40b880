"""Settings of the render stage: the `[render]` table."""
from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from foldgen.settings.table import Table
from foldgen.settings.types import Doc, PathKey, Resolution


#: Mitsuba variants tried in order; the first that loads is used and recorded in the manifest.
#: The one declaration of this list: the recipe default, the bake's ray caster and the render
#: stage all read it from here.
MITSUBA_VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")

SCENES = ("studio", "clay", "backlit")


class RenderSettings(Table):
    """`[render]`: Mitsuba look-dev renders."""

    enabled: bool = Field(True, description="run the render stage")
    variants: Annotated[list[str], Field(min_length=1)] = Field(
        list(MITSUBA_VARIANTS), description="Mitsuba variants, first "
                                                                  "that loads is used")
    scene: Annotated[str, PathKey(builtins=SCENES), Doc('"studio" | "clay" | "backlit" | path')] \
        = Field("studio", description="built-in look-dev scene, or a scene file")
    resolution: Resolution = Field([512, 512], description="[width, height] in pixels")
    spp: int = Field(64, ge=1, le=65536, description="samples per pixel (see "
                                                      "limits.max_render_samples)")
    turntable_frames: int = Field(8, ge=0, le=3600, description="frames of the turntable "
                                                                "(0: none)")
    elevation: float = Field(25.0, ge=-90, le=90, description="camera elevation, degrees")
    fov: float = Field(35.0, ge=1, le=179, description="camera field of view, degrees")
    material: Literal["clay", "cloth", "plastic"] = Field("cloth", description="surface look")
    compare: bool = Field(True, description="render the before/after comparison sheet")
    denoise: bool = Field(True, description="denoise the previews, turntables and comparison "
                          "panels with Intel Open Image Denoise, guided by albedo and normal "
                          "AOVs (pyoidn; the plain render, with a warning, where it cannot "
                          "load; the comparison's difference figures are never denoised)")
    compare_spp: int | None = Field(None, ge=1, le=65536, description="samples per pixel "
                                    "of the comparison panels (default: spp when denoise is "
                                    "on, else at least 32)")
    difference_spp: int = Field(0, ge=0, le=65536, description="samples per pixel of separate "
                                "renders for the comparison's image differences; 0: none, the "
                                "differences are measured on the panels' own plain renders "
                                "averaged over 3 x 3 pixels (compare_spp x 9 samples a pixel)")
    growth_frames: int = Field(0, ge=0, le=3600, description="frames of a turntable that shows "
                               "the folds forming through the solver's stages "
                               "(renders/growth/growth.webp; 0: none)")


#: The comparison sheet's panels, and how many times smaller the difference images' film is
#: (an integer dividing the panels' size: render.difference_spp = 0 averages the panels). Here,
#: beside comparison_spp, because the render stage renders with them and the recipe budget
#: counts with them.
COMPARE_RESOLUTION = (384, 384)
COMPARE_DISTANCE = 3


def comparison_spp(settings: RenderSettings) -> int:
    """Samples per pixel of the comparison panels: ``compare_spp``, else ``spp`` when denoised
    (its low-discrepancy sampler at 16 spp, denoised, is cleaner than the independent sampler
    foldgen gives 32; docs/benchmarks.md), else at least 32. The render stage renders with it
    and the recipe budget counts with it."""
    if settings.compare_spp is not None:
        return int(settings.compare_spp)
    return int(settings.spp) if settings.denoise else max(32, int(settings.spp))
