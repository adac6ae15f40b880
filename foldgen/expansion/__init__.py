"""Expansion textures (paper §4.1): fields, directions and stretch tensors → per-edge growth.

Entry point: :func:`evaluate_expansion`; building blocks in ``tensor``, ``fields``,
``directions``, ``strokes`` and ``integrate``.
"""
from foldgen.expansion.build import ExpansionResult, evaluate_expansion
from foldgen.expansion.fields import make_field

__all__ = ["ExpansionResult", "evaluate_expansion", "make_field"]
