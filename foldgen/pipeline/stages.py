"""Turn a stage's settings (foldgen.settings models) into the arguments of its cores.

Stage cores (surface, expansion, remesh, solver) never see the recipe: they take the settings
models or plain arrays, and this module is the one place that knows both. :func:`prepare_solve`
is everything the solve stage does before the solver runs, shared by the pipeline, the
robustness matrix and the benchmarks.
"""
from __future__ import annotations

import logging
import time
from typing import TYPE_CHECKING, Any
from dataclasses import dataclass, field

import numpy as np

from foldgen.errors import FoldgenError
from foldgen.pipeline.contracts import SolveInput
from foldgen.settings import ForceSettings, RecipeModel, SurfaceSettings

if TYPE_CHECKING:
    from foldgen.expansion.build import ExpansionResult
    from foldgen.settings.solver import SolverParams
    from foldgen.solver.colliders import ColliderSet
    from foldgen.solver.constraints import Constraints
    from foldgen.surface.mesh import Surface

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


def build_surface(settings: SurfaceSettings):
    """The base surface of the ``[surface]`` settings, checked.

    Returns
    -------
    surface : foldgen.surface.mesh.Surface
    report : list of str
        One line per repair made to an input mesh.
    """
    from foldgen.surface.checks import check_surface
    from foldgen.surface.io import load_mesh
    from foldgen.surface.primitives import make_primitive

    if settings.file:
        from foldgen.surface.refine import refine_to_edge_length

        surface, report = load_mesh(settings.file, scale=settings.scale, repair=settings.repair,
                                    repair_nonmanifold=settings.repair_nonmanifold)
        surface, levels = refine_to_edge_length(surface, settings.edge_length,
                                                scheme=settings.subdivision)
        if levels:
            report = list(report) + [
                f"subdivided {levels}x (1-to-4, {settings.subdivision}) to reach edge_length {settings.edge_length} m: "
                f"{surface.n_vertices} vertices, {surface.n_faces} faces"]
        return surface, report
    kind = str(settings.primitive)      # the table refuses neither-file-nor-primitive
    params = {k: getattr(settings, k) for k in _PRIMITIVE_PARAMS[kind]}
    surface = make_primitive(kind, settings.edge_length, **params)
    surface, report = check_surface(surface, repair=False, source=f"primitive {kind}")
    return surface, report


def build_expansion(surface, model: RecipeModel | SolveInput):
    """Evaluate the expansion layers and fold fields of ``model`` on ``surface``."""
    from foldgen.expansion.build import evaluate_expansion

    return evaluate_expansion(surface, list(model.expansion), model.folds, seed=model.seed)


def build_constraints(surface, constraints):
    """Solver constraints from the ``[[constraint]]`` specs (selections resolved), or None.

    ``constraints`` is a sequence of :class:`foldgen.settings.Constraint`, or a recipe model
    (its ``constraint`` list is used).
    """
    from foldgen.solver.constraints import Constraints, ConstraintSpec
    from foldgen.surface.selections import select_vertices

    items = getattr(constraints, "constraint", constraints) or ()
    specs = []
    for index, item in enumerate(items):
        selection = item.select.model_dump(mode="json", by_alias=True, exclude_none=True)
        mask = select_vertices(surface, selection)
        if not mask.any():
            raise FoldgenError(
                f"constraint[{index}] ({item.name or item.type}): its selection "
                f"{selection!r} picks no vertex of the surface; expected at least one")
        specs.append(ConstraintSpec(
            type=item.type, vertex_mask=mask,
            axis=None if item.axis is None else np.asarray(item.axis, float),
            normal=None if item.normal is None else np.asarray(item.normal, float),
            name=item.name or f"constraint[{index}]"))
    if not specs:
        return None
    return Constraints(surface.vertices, specs, faces=surface.faces)


def build_colliders(model):
    """ColliderSet from the ``[[collider]]`` specs of ``model``, or None when there is none."""
    items = list(model.collider)
    if not items:
        return None
    from foldgen.solver.colliders import build_colliders as _build

    return _build(items)


def solver_params(model):
    """SolverParams: the ``[solver]`` settings plus ``folds.side_bias``."""
    from foldgen.settings.solver import SolverParams

    return SolverParams.from_settings(model.solver, side_bias=model.folds.side_bias,
                                      wavelength_frame=model.folds.frame,
                                      regularity_drive=model.folds.regularity_drive)


def forces_of(model) -> dict:
    """The ``[forces]`` settings as arrays."""
    forces: ForceSettings = model.forces
    return {"gravity": np.asarray(forces.gravity, float), "density": float(forces.density),
            "load": np.asarray(forces.load, float)}


@dataclass(eq=False)
class PreparedSolve:
    """Everything the solver is called with, built from a stage input."""

    surface: Surface
    report: list[str]
    expansion: ExpansionResult
    remesh_stats: dict | None
    edges: np.ndarray                 # (E, 2) int32, canonical (mesh_edges)
    edge_rest_length: np.ndarray      # (E,) float64, base length x growth
    constraints: Constraints | None
    colliders: ColliderSet | None
    params: SolverParams
    forces: dict
    seed: int
    # remesh.between_stages: what the solver carries through its remeshes (adapt.py), or None
    stage_remesh: Any = None

    def solve_kwargs(self) -> dict:
        """Keyword arguments of :func:`foldgen.solver.solve.solve` after the three arrays."""
        e = self.expansion
        return dict(vertex_direction=e.vertex_direction, vertex_wavelength=e.vertex_wavelength,
                    vertex_regularity=e.vertex_regularity, vertex_side=e.vertex_side,
                    vertex_anisotropy=e.vertex_anisotropy, params=self.params,
                    constraints=self.constraints, colliders=self.colliders, forces=self.forces,
                    seed=self.seed, stage_remesh=self.stage_remesh)


def prepare_solve(inp: SolveInput | RecipeModel, timer: StageTimer | None = None,
                  **remesh_extra) -> PreparedSolve:
    """Surface, expansion, remesh, constraints, colliders and solver settings of ``inp``.

    ``remesh_extra`` replaces ``[remesh]`` settings (e.g. ``strict=True`` in tests).
    """
    from foldgen.pipeline.adapt import stage_remesh_of
    from foldgen.surface.topology import mesh_edges

    timer = timer or StageTimer()
    surface, report = timer.run("surface", build_surface, inp.surface)
    expansion = timer.run("expansion", build_expansion, surface, inp)
    remesh_stats = None
    remesh = inp.remesh.model_copy(update=remesh_extra) if remesh_extra else inp.remesh
    if remesh.enabled:
        from foldgen.pipeline.adapt import adapt_surface

        refined, remesh_stats = timer.run("remesh", adapt_surface, surface, expansion, remesh)
        if refined is not surface:
            surface = refined
            expansion = timer.run("expansion", build_expansion, surface, inp)
    edges, _ = mesh_edges(surface.faces)
    base_length = np.linalg.norm(surface.vertices[edges[:, 1]] - surface.vertices[edges[:, 0]],
                                 axis=1)
    constraints = timer.run("constraints", build_constraints, surface, inp.constraint)
    colliders = timer.run("colliders", build_colliders, inp)
    return PreparedSolve(surface=surface, report=list(report), expansion=expansion,
                         remesh_stats=remesh_stats, edges=edges,
                         edge_rest_length=base_length * expansion.edge_growth,
                         constraints=constraints, colliders=colliders,
                         params=solver_params(inp), forces=forces_of(inp), seed=int(inp.seed),
                         stage_remesh=stage_remesh_of(surface, expansion, remesh))
