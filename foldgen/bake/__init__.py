"""Bake stage: LOD, UV atlas, MikkTSpace tangents, normal and displacement maps, exports.

The entry point is :func:`bake`; see docs/bake.md for the conventions and measured figures.
"""
from foldgen.bake.bake import BakeResult, bake

__all__ = ["BakeResult", "bake"]
