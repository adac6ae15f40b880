"""Settings of the render stage (filled in by the settings work of #14)."""
from __future__ import annotations

#: Mitsuba variants tried in order; the first that loads is used and recorded in the manifest.
#: The one declaration of this list: the recipe default, the bake's ray caster and the render
#: stage all read it from here.
MITSUBA_VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")
