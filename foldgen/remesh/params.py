"""Remeshing settings: the ``[remesh]`` recipe table as a plain dataclass (stage cores never
import ``foldgen.recipe``; the pipeline passes the validated table to :meth:`from_table`)."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from foldgen.errors import RecipeError


@dataclass(frozen=True)
class RemeshParams:
    """Thresholds of adaptive remeshing (docs/remesh.md).

    Recipe keys (``[remesh]``): ``enabled``, ``edges_per_wavelength`` N (edges across one fold
    wavelength λ; sizing h = λ / N where folds will be), ``split_ratio`` (split an edge longer
    than split_ratio · h), ``collapse_ratio`` (collapse an edge shorter than collapse_ratio · h;
    also scales the normal-angle and growth thresholds of collapses, for hysteresis),
    ``normal_angle`` (degrees; split an edge whose vertex normals differ more), ``min_angle``
    (degrees; triangles whose smallest angle is below it are slivers), ``strict`` (check the
    invariants after every operation).

    Not recipe keys yet (defaults documented in docs/remesh.md): ``growth_step`` (split an edge
    along which ln(growth) changes by more), ``boundary_angle`` (degrees; a boundary vertex may
    be removed only where the boundary turns by less, in 3D and in the rest metric),
    ``max_rounds`` (batched rounds per operation kind in one pass), ``min_length`` (metres;
    normal-angle and growth splits stop below it; None: a quarter of the smallest sizing).
    """

    enabled: bool = True
    edges_per_wavelength: int = 8
    split_ratio: float = 1.5
    collapse_ratio: float = 0.5
    normal_angle: float = 20.0
    min_angle: float = 20.0
    strict: bool = False
    growth_step: float = 0.1
    boundary_angle: float = 1.0
    max_rounds: int = 40
    min_length: float | None = None

    def __post_init__(self):
        def bad(key, expected):
            raise RecipeError(f"remesh.{key} must be {expected}; received "
                              f"{getattr(self, key)!r}")

        if not (isinstance(self.edges_per_wavelength, int) and self.edges_per_wavelength >= 2):
            bad("edges_per_wavelength", "an int >= 2")
        if not self.split_ratio > 1:
            bad("split_ratio", "> 1")
        if not 0 < self.collapse_ratio < 1:
            bad("collapse_ratio", "in (0, 1)")
        if not self.collapse_ratio * 2.0 < self.split_ratio:
            # A split edge's halves must not be collapse candidates, or the two undo each other.
            bad("collapse_ratio", f"< split_ratio / 2 = {self.split_ratio / 2:g}")
        if not 0 < self.normal_angle < 180:
            bad("normal_angle", "in (0, 180) degrees")
        if not 0 < self.min_angle < 60:
            bad("min_angle", "in (0, 60) degrees")
        if not self.growth_step > 0:
            bad("growth_step", "> 0")
        if not 0 <= self.boundary_angle < 90:
            bad("boundary_angle", "in [0, 90) degrees")
        if not (isinstance(self.max_rounds, int) and self.max_rounds >= 1):
            bad("max_rounds", "an int >= 1")
        if self.min_length is not None and not self.min_length > 0:
            bad("min_length", "None or > 0")

    @property
    def min_angle_rad(self):
        return math.radians(self.min_angle)

    @property
    def normal_angle_rad(self):
        return math.radians(self.normal_angle)

    @classmethod
    def from_table(cls, table):
        """From the ``[remesh]`` table (a dict); unknown keys raise RecipeError."""
        table = dict(table or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise RecipeError(f"remesh: unknown key(s) {', '.join(unknown)}; expected one of "
                              f"{', '.join(sorted(known))}")
        return cls(**table)
