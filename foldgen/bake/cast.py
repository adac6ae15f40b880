"""Re-export of :mod:`foldgen.mitsuba.cast` (moved in #14): vectorised ray casting with Mitsuba."""
from __future__ import annotations

from foldgen.mitsuba.cast import (Hits, RayCaster, VECTOR_PREFIXES,  # noqa: F401  (re-export: moved in #14)
                                  choose_cast_variant)

__all__ = ["Hits", "RayCaster", "VECTOR_PREFIXES", "choose_cast_variant"]
