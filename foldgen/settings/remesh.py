"""Settings of the remesh stage: the `[remesh]` table."""
from __future__ import annotations

import math
from typing import Any

from pydantic import Field
from pydantic_core import InitErrorDetails

from foldgen.settings.table import Table
from foldgen.settings.types import number_at, problem


class RemeshSettings(Table):
    """`[remesh]`: refinement of the mesh where folds form, before the solve and between stages."""

    enabled: bool = Field(True, description="refine the base mesh once, before the solve, "
                                             "where folds will form")
    edges_per_wavelength: int = Field(8, ge=2, description="target edges per fold wavelength")
    split_ratio: float = Field(1.5, gt=1, description="split edges longer than this × target "
                               "(above √2 so a checkerboard grid at the target keeps its "
                               "diagonals)")
    collapse_ratio: float = Field(0.5, gt=0, lt=1, description="collapse edges shorter than "
                                                               "this × target")
    normal_angle: float = Field(20.0, gt=0, lt=180, description="degrees of normal change "
                                                                "that call for refinement")
    min_angle: float = Field(20.0, gt=0, lt=60, description="degrees: smallest triangle angle "
                                                            "aimed for")
    between_stages: bool = Field(False, description="remesh again after each growth stage's "
                                 "equilibrium but the last, refined where the forming folds "
                                 "bend (foldgen/pipeline/stage_remesh.py; docs/remesh.md)")
    stage_normal_angle: float = Field(40.0, gt=0, lt=180, description="between stages: "
                                      "degrees of normal change along an edge of the folded "
                                      "surface that call for refinement")
    strict: bool = Field(False, description="check the mesh invariants after every remesh "
                                            "operation and fail on the first violation "
                                            "(unchecked otherwise; FOLDGEN_STRICT=1 forces it)")

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        split = number_at(data, "split_ratio", 1.5)
        collapse = number_at(data, "collapse_ratio", 0.5)
        # A split edge's halves must not be collapse candidates, or the two undo each other
        if split and collapse and split > 1 and 0 < collapse < 1 and not collapse * 2 < split:
            return [problem(("collapse_ratio",), collapse, f"is not below split_ratio / 2 = "
                            f"{split / 2:g}; expected collapse_ratio < split_ratio / 2")]
        return []




class RemeshParams(RemeshSettings):
    """What the remesher receives: the ``[remesh]`` table plus thresholds that are not recipe
    keys yet (defaults measured and documented in docs/remesh.md).

    ``growth_step``: split an edge along which ln(growth) changes by more. ``boundary_angle``
    (degrees): a boundary vertex may be removed only where the boundary turns by less, in 3D and
    in the rest metric. ``max_rounds``: batched rounds per operation kind in one pass.
    ``min_length`` (metres): normal-angle and growth splits stop below it; None: a quarter of
    the smallest sizing.
    """

    growth_step: float = Field(0.1, gt=0, description="split where ln(growth) changes more")
    boundary_angle: float = Field(1.0, ge=0, lt=90, description="degrees a removable boundary "
                                                                "vertex may turn")
    max_rounds: int = Field(40, ge=1, description="batched rounds per operation kind")
    min_length: float | None = Field(None, gt=0, description="metres; splits stop below it")

    @classmethod
    def from_settings(cls, settings: RemeshSettings | dict | None = None,
                      **extra: Any) -> RemeshParams:
        """From the validated ``[remesh]`` table (or a dict of its keys) plus ``extra``."""
        if isinstance(settings, RemeshSettings):
            settings = settings.model_dump()
        return cls(**{**(settings or {}), **extra})

    @property
    def min_angle_rad(self) -> float:
        return math.radians(self.min_angle)

    @property
    def normal_angle_rad(self) -> float:
        return math.radians(self.normal_angle)
