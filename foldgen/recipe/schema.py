"""The recipe schema: the settings models of :mod:`foldgen.settings`, composed into a recipe.

Each stage's table is declared once, in ``foldgen/settings/<stage>.py``; this module keeps the
names the recipe loader, the docs generator and older code import (re-exports).
"""
from __future__ import annotations

from foldgen.settings.bake import BakeSettings as Bake
from foldgen.settings.colliders import (COLLIDER_TYPES, BoxCollider, CapsuleCollider, Collider,
                                        ColliderBase, MeshCollider, PlaneCollider, SphereCollider,
                                        TorusCollider)
from foldgen.settings.expansion import Constraint, ExpansionLayer
from foldgen.settings.expansion import FoldSettings as Folds
from foldgen.settings.expansion import ForceSettings as Forces
from foldgen.settings.limits import LimitSettings as Limits
from foldgen.settings.recipe import RecipeModel
from foldgen.settings.remesh import RemeshSettings as Remesh
from foldgen.settings.render import SCENES
from foldgen.settings.render import RenderSettings as Render
from foldgen.settings.solver import SolverSettings as Solver
from foldgen.settings.surface import PRIMITIVES
from foldgen.settings.surface import SurfaceSettings as Surface

__all__ = ["Bake", "BoxCollider", "COLLIDER_TYPES", "CapsuleCollider", "Collider", "ColliderBase",
           "Constraint", "ExpansionLayer", "Folds", "Forces", "Limits", "MeshCollider",
           "PRIMITIVES", "PlaneCollider", "RecipeModel", "Remesh", "Render", "SCENES", "Solver",
           "SphereCollider", "Surface", "TorusCollider"]
