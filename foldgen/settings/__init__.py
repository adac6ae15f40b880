"""Typed settings of every stage, declared once (issue #14).

Each recipe table is one pydantic model here: :class:`SolverSettings` (``[solver]``),
:class:`RemeshSettings`, :class:`BakeSettings`, :class:`RenderSettings`, the surface, growth,
constraint, force and limit tables, and the specs of scalar fields and colliders. The recipe
schema (:class:`RecipeModel`) is composed of them and the stage cores take them, so a key is
declared in one place; its row in docs/recipe-keys.md is generated (``make keys``).

This package imports nothing else of foldgen (only pydantic), so every stage and the recipe
loader can import it without a cycle. pydantic is used because it gives strict, frozen tables
with per-key errors and the field descriptions the docs are generated from.
"""
from foldgen.settings.bake import BakeSettings
from foldgen.settings.colliders import COLLIDER_TYPES, Collider
from foldgen.settings.expansion import Constraint, ExpansionLayer, FoldSettings, ForceSettings
from foldgen.settings.limits import LimitSettings
from foldgen.settings.recipe import RecipeModel
from foldgen.settings.remesh import RemeshSettings
from foldgen.settings.render import MITSUBA_VARIANTS, RenderSettings
from foldgen.settings.solver import SolverSettings
from foldgen.settings.surface import SurfaceSettings

__all__ = ["BakeSettings", "COLLIDER_TYPES", "Collider", "Constraint", "ExpansionLayer",
           "FoldSettings", "ForceSettings", "LimitSettings", "MITSUBA_VARIANTS", "RecipeModel",
           "RemeshSettings", "RenderSettings", "SolverSettings", "SurfaceSettings"]
