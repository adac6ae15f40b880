"""Turn validated recipe sections into the plain arguments of each stage's core.

Stage cores (surface, expansion, solver) never see the recipe: this module is the one place that
knows both the recipe's key names and the cores' signatures.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, fields

import numpy as np

from foldgen.errors import FoldgenError
from foldgen.settings import RecipeModel

log = logging.getLogger("foldgen")

_PRIMITIVE_PARAMS = {
    "grid": ("size",),
    "disk": ("radius",),
    "annulus": ("radius", "inner_radius"),
    "cylinder": ("radius", "height", "capped"),
    "torus": ("major_radius", "minor_radius"),
    "sphere": ("radius",),
    "capsule": ("radius", "height"),
    "box": ("box_size",),
}


@dataclass
class StageTimer:
    """Seconds spent per stage, in the order the stages ran."""

    seconds: dict = field(default_factory=dict)

    def run(self, name, fn, *args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            self.seconds[name] = round(self.seconds.get(name, 0.0) + time.perf_counter() - start, 4)


def build_surface(section: dict):
    """The base surface of a recipe's ``[surface]`` table, checked.

    Returns
    -------
    surface : foldgen.surface.mesh.Surface
    report : list of str
        One line per repair made to an input mesh.
    """
    from foldgen.surface.checks import check_surface
    from foldgen.surface.io import load_mesh
    from foldgen.surface.primitives import make_primitive

    if section.get("file"):
        from foldgen.surface.refine import refine_to_edge_length

        surface, report = load_mesh(section["file"], scale=section.get("scale", 1.0),
                                    repair=section.get("repair", True),
                                    repair_nonmanifold=section.get("repair_nonmanifold", False))
        surface, levels = refine_to_edge_length(surface, section["edge_length"])
        if levels:
            report = list(report) + [
                f"subdivided {levels}x (1-to-4) to reach edge_length {section['edge_length']} m: "
                f"{surface.n_vertices} vertices, {surface.n_faces} faces"]
        return surface, report
    kind = section["primitive"]
    params = {k: section[k] for k in _PRIMITIVE_PARAMS[kind] if section.get(k) is not None}
    surface = make_primitive(kind, section["edge_length"], **params)
    surface, report = check_surface(surface, repair=False, source=f"primitive {kind}")
    return surface, report


def build_expansion(surface, model: RecipeModel):
    """Evaluate the recipe's expansion layers and fold fields on ``surface``."""
    from foldgen.expansion.build import evaluate_expansion

    return evaluate_expansion(surface, list(model.expansion), model.folds, seed=model.seed)


def build_constraints(surface, data: dict):
    """Solver constraints from ``[[constraint]]`` tables (selections resolved), or None."""
    from foldgen.solver.constraints import Constraints, ConstraintSpec
    from foldgen.surface.selections import select_vertices

    specs = []
    for index, item in enumerate(data.get("constraint") or []):
        mask = select_vertices(surface, item["select"])
        if not mask.any():
            raise FoldgenError(
                f"constraint[{index}] ({item.get('name') or item['type']}): its selection "
                f"{item['select']!r} picks no vertex of the surface; expected at least one")
        specs.append(ConstraintSpec(
            type=item["type"], vertex_mask=mask,
            axis=None if item.get("axis") is None else np.asarray(item["axis"], float),
            normal=None if item.get("normal") is None else np.asarray(item["normal"], float),
            name=item.get("name") or f"constraint[{index}]"))
    if not specs:
        return None
    return Constraints(surface.vertices, specs, faces=surface.faces)


def build_colliders(model: RecipeModel):
    """ColliderSet from the ``[[collider]]`` specs, or None when there is none."""
    items = list(model.collider)
    if not items:
        return None
    from foldgen.solver.colliders import build_colliders as _build

    return _build(items)


def solver_params(data: dict):
    """SolverParams from ``[solver]`` and ``[folds]`` (side bias lives with the folds)."""
    from foldgen.solver.solve import SolverParams

    section = dict(data.get("solver") or {})
    known = {f.name for f in fields(SolverParams)}
    kwargs = {k: v for k, v in section.items() if k in known}
    folds = data.get("folds") or {}
    if "side_bias" in known and folds.get("side_bias") is not None:
        kwargs["side_bias"] = folds["side_bias"]
    return SolverParams(**kwargs)


def forces_of(data: dict) -> dict:
    """The ``[forces]`` table as arrays."""
    section = data.get("forces") or {}
    return {
        "gravity": np.asarray(section.get("gravity", (0.0, 0.0, 0.0)), float),
        "density": float(section.get("density", 0.2)),
        "load": np.asarray(section.get("load", (0.0, 0.0, 0.0)), float),
    }
