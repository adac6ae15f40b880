"""The solver's parameters: :class:`SolverParams`, declared once in
:mod:`foldgen.settings.solver` and re-exported here.

It is the ``[solver]`` recipe table plus ``side_bias`` from ``[folds]``, a frozen pydantic model:
the recipe's rules are the solver's, so a bad value raises ``pydantic.ValidationError`` naming
the key. Defaults and their measurements: docs/solver.md, "Defaults"; keys:
docs/recipe-keys.md.
"""
from __future__ import annotations

from foldgen.settings.solver import SolverParams, SolverSettings

__all__ = ["SolverParams", "SolverSettings"]
