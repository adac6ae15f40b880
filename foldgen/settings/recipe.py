"""The whole recipe: the top-level model composed of every stage's settings."""
from __future__ import annotations

import re
from typing import Annotated, Any

from pydantic import Field
from pydantic_core import InitErrorDetails

from foldgen.settings.bake import BakeSettings
from foldgen.settings.colliders import Collider
from foldgen.settings.expansion import Constraint, ExpansionLayer, FoldSettings, ForceSettings
from foldgen.settings.limits import LimitSettings
from foldgen.settings.remesh import RemeshSettings
from foldgen.settings.render import RenderSettings
from foldgen.settings.solver import SolverSettings
from foldgen.settings.surface import SurfaceSettings
from foldgen.settings.table import Table
from foldgen.settings.types import Doc, problem

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


class RecipeModel(Table):
    """Top level of a recipe."""

    name: Annotated[str, Doc("str", default="file stem")] | None = Field(
        None, description="recipe name, names out/<name>/")
    description: str = Field("", description="free text")
    extends: str | None = Field(None, description="base recipe merged under this one (tables "
                                                  "merge key by key; arrays and lists replace)")
    seed: int = Field(0, ge=0, description="seed of every random choice")
    surface: SurfaceSettings = Field(description="the base surface ([surface] table)")
    expansion: list[ExpansionLayer] = Field([], description="expansion layers, composed in order")
    folds: FoldSettings = Field({}, description="fold shape")
    constraint: list[Constraint] = Field([], description="pins and rigid regions")
    forces: ForceSettings = Field({}, description="gravity and loads")
    collider: list[Collider] = Field([], description="obstacles")
    solver: SolverSettings = Field({}, description="equilibrium search settings")
    remesh: RemeshSettings = Field({}, description="remeshing settings")
    bake: BakeSettings = Field({}, description="bake settings")
    render: RenderSettings = Field({}, description="render settings")
    limits: LimitSettings = Field({}, description="resource limits checked before running")
    variants: dict[str, Any] = Field({}, description="key path → list of values (product), "
                                                     "plus optional zip")

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        name = data.get("name")
        if isinstance(name, str) and not _NAME.match(name):
            return [problem(("name",), name, "is not usable as a folder name; expected "
                            "letters, digits, '.', '_' or '-' (starting with a letter or digit)")]
        return []

