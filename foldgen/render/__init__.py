"""Render stage: Mitsuba variant choice, meshes from arrays, colour maps, studio previews.

Importing this package does not import Mitsuba; the functions do, after ``foldgen`` has pointed
drjit at a usable libLLVM.
"""
from foldgen.render.colormap import (
    COLORMAP_NAMES,
    colormap,
    colormap_lut,
    diverging_colormap,
    linear_to_srgb,
    srgb_to_linear,
)
from foldgen.render.mesh import VERTEX_COLOR_ATTRIBUTE, to_mitsuba_mesh
from foldgen.render.preview import (
    CameraPose,
    Lighting,
    PreviewScene,
    atomic_save_png,
    contact_sheet,
    frame_camera,
    render_field_preview,
    render_height_preview,
    render_preview,
)
from foldgen.render.variants import (
    DEFAULT_PREFERENCES,
    available_variants,
    choose_variant,
    clear_variant_cache,
    use_variant,
    variant_scope,
)

__all__ = [
    "COLORMAP_NAMES", "colormap", "colormap_lut", "diverging_colormap", "linear_to_srgb",
    "srgb_to_linear", "VERTEX_COLOR_ATTRIBUTE", "to_mitsuba_mesh", "CameraPose", "Lighting",
    "PreviewScene", "atomic_save_png", "contact_sheet", "frame_camera", "render_field_preview",
    "render_height_preview", "render_preview", "DEFAULT_PREFERENCES", "available_variants",
    "choose_variant", "clear_variant_cache", "use_variant", "variant_scope",
]
