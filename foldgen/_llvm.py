"""Re-export of :mod:`foldgen.mitsuba.llvm` (moved in #14): DRJIT_LIBLLVM_PATH from karellen-llvm-core."""
from __future__ import annotations

from foldgen.mitsuba.llvm import ensure_drjit_llvm, find_libllvm  # noqa: F401  (re-export: moved in #14)

__all__ = ["ensure_drjit_llvm", "find_libllvm"]
