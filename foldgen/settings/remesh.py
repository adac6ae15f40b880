"""Settings of the remesh stage: the `[remesh]` table."""
from __future__ import annotations


from pydantic import Field

from foldgen.settings.table import Table
from foldgen.settings.types import number_at, problem


class RemeshSettings(Table):
    """`[remesh]`: adaptive refinement while folds form."""

    enabled: bool = Field(True, description="remesh between stages")
    edges_per_wavelength: int = Field(8, ge=2, description="target edges per fold wavelength")
    split_ratio: float = Field(1.5, gt=1, description="split edges longer than this × target (above √2 so a checkerboard grid at the target keeps its diagonals)")
    collapse_ratio: float = Field(0.5, gt=0, lt=1, description="collapse edges shorter than "
                                                               "this × target")
    normal_angle: float = Field(20.0, gt=0, lt=180, description="degrees of normal change "
                                                                "that call for refinement")
    min_angle: float = Field(20.0, gt=0, lt=60, description="degrees: smallest triangle angle "
                                                            "aimed for")
    strict: bool = Field(False, description="fail instead of warning when mesh quality "
                                            "invariants are violated")

    @classmethod
    def table_problems(cls, data):
        split, collapse = number_at(data, "split_ratio", 1.5), number_at(data, "collapse_ratio", 0.5)
        # A split edge's halves must not be collapse candidates, or the two undo each other
        # (RemeshParams refuses it too).
        if split and collapse and split > 1 and 0 < collapse < 1 and not collapse * 2 < split:
            return [problem(("collapse_ratio",), collapse, f"is not below split_ratio / 2 = "
                            f"{split / 2:g}; expected collapse_ratio < split_ratio / 2")]
        return []


