"""Settings of the growth, folds, constraints and loads: `[[expansion]]`, `[folds]`, `[[constraint]]`, `[forces]`."""
from __future__ import annotations

from typing import Literal

from pydantic import Field
from pydantic_core import InitErrorDetails

from foldgen.settings.fields import (Direction, Selection, Vec3, Vec3NonZero, mask_field,
                                     scalar_field)
from foldgen.settings.table import Table
from foldgen.settings.types import problem, vector


class ExpansionLayer(Table):
    """`[[expansion]]`: one expansion layer; layers compose as F = F_k ··· F_1."""

    type: Literal["unidirectional", "isotropic", "ellipse"] = Field(
        "unidirectional", description="tensor kind")
    factor: float = Field(1.5, gt=0, le=100, description="s (unidirectional, isotropic); < 1 "
                                                          "contracts")
    factors: vector(2, positive=True) | None = Field(
        None, description="ellipse (required): (s1 along direction, s2 across)")
    angle: float = Field(0.0, description="ellipse: extra rotation of the ellipse's axis from "
                                          "direction, degrees")
    direction: Direction = Field({"uv_angle": 0.0}, description="direction spec")
    magnitude: scalar_field() = Field(1.0, description="w: the layer's effective factor is "
                                                       "1 + w·(s − 1)")
    mask: mask_field() | None = Field(None, description="multiplies w (a selection gives 1 "
                                                        "inside, 0 outside)")
    samples: int = Field(5, ge=1, le=64, description="samples per edge when integrating the "
                                                     "growth along the edge")
    name: str = Field("", description="label")

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        errors = []
        kind = data.get("type", "unidirectional")
        if kind == "ellipse":
            if "factors" not in data:
                errors.append(problem(("factors",), data, "ellipse layers need factors = "
                                      "[s1, s2] (along and across direction)", missing=True))
            if "factor" in data:
                errors.append(problem(("factor",), data["factor"], "ellipse layers use "
                                      "'factors'; expected factors = [s1, s2] instead"))
        elif kind in ("unidirectional", "isotropic"):
            for key in ("factors", "angle"):
                if key in data:
                    errors.append(problem((key,), data[key], f"is only used by type "
                                          f"'ellipse' (this layer is '{kind}'); expected "
                                          f"type = \"ellipse\" or no '{key}'"))
        direction, magnitude = data.get("direction"), data.get("magnitude")
        if isinstance(direction, dict) and direction.get("follow_stroke") is True and not (
                isinstance(magnitude, dict) and magnitude.get("type") == "stroke"):
            errors.append(problem(("direction", "follow_stroke"), True, "needs a stroke "
                                  "magnitude; expected magnitude = {type = \"stroke\", ...}"))
        return errors


class FoldSettings(Table):
    """`[folds]`: fold shape."""

    wavelength: scalar_field(gt=0) = Field(0.05, description="λ, metres")
    regularity: scalar_field(ge=0) = Field(0.05, description="Λ, metres: coherence length scale "
                                                             "along the ridges")
    side: Literal["random", "out", "in"] = Field("random", description="preferred side along "
                                                                       "the oriented normal")
    side_bias: float = Field(0.02, ge=0, description="magnitude of k_pi (relative)")
    regularity_drive: bool = Field(
        False, description="impose Λ: the fold filter blends in a seeded fold template whose "
                           "ridge coherence is about Λ (docs/regularity.md); off, Λ only damps "
                           "ridge bends and acts as a switch between bent and straight ridges")
    frame: Literal["material", "balanced"] = Field(
        "material", description="where λ holds: material (on the base surface, the paper's) or "
                                "balanced (the fold filter is re-tuned to the sheet's in-plane "
                                "stretch J once the folds have formed, so λ holds within √J "
                                "both on the base and as seen; one more fold phase: "
                                "docs/solver.md)")


class Constraint(Table):
    """`[[constraint]]`: a pin or rigid region on a selection."""

    type: Literal["pin", "axis", "plane", "rigid"] = Field(
        "pin", description="pin: fixed; axis: moves only along `axis`; plane: moves only in the "
                           "plane of `normal`; rigid: the region moves as one rigid body")
    select: Selection = Field(description="the constrained vertices (a selection table)")
    axis: Vec3NonZero | None = Field(None, description="direction of motion (required for "
                                                       "type axis)")
    normal: Vec3NonZero | None = Field(None, description="normal of the plane of motion "
                                                         "(required for type plane)")
    name: str = Field("", description="label")

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        errors = []
        kind = data.get("type", "pin")
        for key, owner in (("axis", "axis"), ("normal", "plane")):
            if kind == owner and key not in data:
                errors.append(problem((key,), data, f"type '{owner}' constraints need "
                                      f"{key} = [x, y, z]", missing=True))
            elif kind != owner and key in data and isinstance(kind, str):
                errors.append(problem((key,), data[key], f"is only used by type '{owner}' "
                                      f"(this constraint is '{kind}'); expected "
                                      f"type = \"{owner}\" or no '{key}'"))
        return errors


class ForceSettings(Table):
    """`[forces]`: gravity and loads."""

    gravity: Vec3 = Field([0.0, 0.0, 0.0], description="acceleration, m/s²")
    density: float = Field(0.2, gt=0, description="areal density kg/m² (gravity force = "
                                                  "density · area · g)")
    load: Vec3 = Field([0.0, 0.0, 0.0], description="constant force per unit area, N/m²")


