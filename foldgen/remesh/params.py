"""Remeshing settings: declared once in :mod:`foldgen.settings.remesh` (re-exported here).

:class:`RemeshParams` is the ``[remesh]`` recipe table plus the thresholds that are not recipe
keys yet; stage cores never import ``foldgen.recipe``.
"""
from __future__ import annotations

from foldgen.settings.remesh import RemeshParams, RemeshSettings

__all__ = ["RemeshParams", "RemeshSettings"]
