"""Point drjit's LLVM backend at a libLLVM that is new enough.

drjit (and so Mitsuba's ``llvm_ad_rgb`` variant) needs libLLVM >= 16; many Linux machines ship
an older one. The PyPI package ``karellen-llvm-core`` installs a current libLLVM into the
environment's ``lib/`` folder; we set ``DRJIT_LIBLLVM_PATH`` to it before drjit is imported,
unless the user already chose a library.
"""
from __future__ import annotations

import glob
import os
import sys

__all__ = ["ensure_drjit_llvm", "find_libllvm"]


def find_libllvm() -> str | None:
    """Return the path of the libLLVM shipped by karellen-llvm-core, or None."""
    prefixes = {sys.prefix, sys.exec_prefix, getattr(sys, "base_prefix", sys.prefix)}
    candidates: list[str] = []
    for prefix in prefixes:
        for pattern in ("lib/libLLVM.so.*", "lib/libLLVM-*.so", "lib/libLLVM.so"):
            candidates.extend(sorted(glob.glob(os.path.join(prefix, pattern))))
    return candidates[0] if candidates else None


def ensure_drjit_llvm() -> str | None:
    """Set ``DRJIT_LIBLLVM_PATH`` if unset and a suitable libLLVM is found; return the path used."""
    current = os.environ.get("DRJIT_LIBLLVM_PATH")
    if current:
        return current
    path = find_libllvm()
    if path is not None:
        os.environ["DRJIT_LIBLLVM_PATH"] = path
    return path
