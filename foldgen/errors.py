"""Errors that the command line turns into a clear message and exit status 2.

Every user-facing failure (bad recipe, bad mesh, missing file, diverging solve) raises a
subclass of :class:`FoldgenError`; anything else is a bug and keeps its traceback.
"""
from __future__ import annotations


class FoldgenError(Exception):
    """A failure caused by the user's input; the CLI prints it and exits with status 2."""

    exit_status = 2


class RecipeError(FoldgenError):
    """A recipe is invalid: unknown keys, wrong types, out-of-range values, missing files."""


class MeshError(FoldgenError):
    """An input mesh is refused (non-manifold, NaN coordinates, ...)."""


class FieldError(FoldgenError):
    """An expansion field or texture cannot be evaluated (NaN in a map, bad image, ...)."""


class SolverError(FoldgenError):
    """The equilibrium search failed: divergence, NaN, or no convergence within the budget."""


class RenderError(FoldgenError):
    """A scene file is missing or broken, or no Mitsuba variant could be loaded."""
