"""Re-export of :mod:`foldgen.mitsuba.variants` (moved in #14): choosing a Mitsuba variant.

The preference list is :data:`foldgen.settings.render.MITSUBA_VARIANTS`;
:data:`DEFAULT_PREFERENCES` is the same tuple under its old name.
"""
from __future__ import annotations

from foldgen.mitsuba.variants import (DEFAULT_PREFERENCES,  # noqa: F401  (re-export: moved in #14)
                                      available_variants, choose_variant, clear_variant_cache,
                                      use_variant, variant_scope)

__all__ = ["DEFAULT_PREFERENCES", "available_variants", "choose_variant", "clear_variant_cache",
           "use_variant", "variant_scope"]
