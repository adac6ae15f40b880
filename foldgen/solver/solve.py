"""The fold solver's entry points: the one-shot :func:`solve` and the :class:`Solver` holding
its precomputed state.

Per stage: rest lengths for the stage → rest model → force model → relax to equilibrium
(positions after each update → colliders → constraints) → plasticity. The fold filter is
built once per mesh on the base surface. Coarse-to-fine: when the mesh is a subdivision
(hierarchy.py), every stage is solved on the coarsest level that keeps ~4 edges per λ, and each
finer level starts from the coarser equilibrium, subdivided, and solves the last stage only.
See docs/solver.md.

Code layout: params.py (:class:`SolverParams`), level.py (one mesh of the hierarchy and its
precomputed state), problem.py (one stage on one level, as the relaxation sees it),
schedule.py (stages, settle phase, levels; :class:`SolveResult`); this module puts them
together and re-exports :class:`SolverParams` and :class:`SolveResult`.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from foldgen.errors import SolverError
from foldgen.solver._threads import single_threaded_blas
from foldgen.solver.contact_policy import decide_self_contact
# Handed to the levels from here, looked up when a Solver is built: benchmarks/regularity.py
# swaps the fold filter by assigning foldgen.solver.solve.BandPassFilter (docs/regularity.md).
from foldgen.solver.diffusion import BandPassFilter
from foldgen.solver.forces import Loads, vertex_side_bias
from foldgen.solver.level import (ContactSpec, Level, LevelOptions, build_hierarchy,
                                  coarse_level_limit)
from foldgen.solver.params import SolverParams
from foldgen.solver.schedule import Progress, SolveResult, run_schedule
from foldgen.solver.staging import stage_count

__all__ = ["SolveResult", "Solver", "SolverParams", "solve"]


class Solver:
    """Precomputed state of one fold solve (arguments as :func:`solve`).

    Attributes
    ----------
    params : SolverParams
    vertices : (n,3) float64
        The base surface.
    levels : list of Level
        The meshes solved, coarsest first; the last is the fine mesh (one level unless the
        mesh is a subdivision and ``params.multilevel`` allows coarse levels; see level.py).
    n_stages : int
    loads : Loads
    seed : int
        Of the side bias and of the fold filter's Λ drive (``params.regularity_drive``).
    self_contact_decision : dict
        ``{"self_contact": bool, "reason": str}`` (contact_policy.py).
    stage_remesh : foldgen.pipeline.stage_remesh.StageRemesh or None
        Remeshing between stages (``remesh.between_stages``): anything with
        ``between_stages(levels, ...) -> (hook or None, reason)``.
    setup_seconds : float
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, edge_rest_length: np.ndarray,
                 *, vertex_direction: np.ndarray, vertex_wavelength: np.ndarray | float,
                 vertex_regularity: np.ndarray | float, vertex_side: np.ndarray | float,
                 params: SolverParams | None = None, constraints: Any = None,
                 colliders: Any = None, forces: Any = None, seed: int = 0,
                 vertex_anisotropy: np.ndarray | None = None, coarse_levels: bool = True,
                 stage_remesh: Any = None):
        t0 = time.perf_counter()
        self.params = params if params is not None else SolverParams()
        p = self.params
        self.vertices = np.array(vertices, dtype=np.float64, copy=True)
        self.seed = int(seed)
        n = len(self.vertices)
        wavelength = np.broadcast_to(np.asarray(vertex_wavelength, np.float64), (n,)).copy()
        side = np.broadcast_to(np.asarray(vertex_side, np.float64), (n,))
        bias = vertex_side_bias(side, p.side_bias, seed)
        self.loads = Loads.from_any(forces)
        direction = np.asarray(vertex_direction, dtype=np.float64).reshape(n, 3)
        regularity = np.broadcast_to(np.asarray(vertex_regularity, np.float64), (n,))
        anisotropy = (None if vertex_anisotropy is None else
                      np.broadcast_to(np.asarray(vertex_anisotropy, np.float64), (n,)))
        self.self_contact_decision = decide_self_contact(
            p, self.vertices, faces, edge_rest_length, colliders)
        options = self._level_options()
        fine = Level.build(vertices=self.vertices, faces=faces,
                           edge_rest_length=edge_rest_length, wavelength=wavelength, bias=bias,
                           direction=direction, regularity=regularity, anisotropy=anisotropy,
                           constraints=constraints, colliders=colliders, options=options)
        self.n_stages = stage_count(fine.base_length, fine.target_length, p.stages)
        # A warm start solves the fine level alone (schedule.run_schedule): the one-shot
        # solve() does not build coarse levels it would not use.
        limit = coarse_level_limit(p.multilevel, p.plasticity) if coarse_levels else 0
        self.levels = build_hierarchy(fine, limit=limit,
                                      direction=direction, regularity=regularity,
                                      anisotropy=anisotropy, options=options)
        self.stage_remesh = stage_remesh
        self._filter_fields = (regularity, anisotropy)
        self.setup_seconds = time.perf_counter() - t0

    def _level_options(self) -> LevelOptions:
        p = self.params
        contact = ContactSpec(p.contact_thickness, p.contact_stiffness)
        return LevelOptions(
            foundation=p.foundation, stretch_stiffness=p.stretch_stiffness,
            self_contact=contact if self.self_contact_decision["self_contact"] else None,
            cushion_stiffness=contact.stiffness if p.collider_cushion else None,
            # folds.regularity_drive: the Λ drive, seeded like the side bias (docs/regularity.md)
            filter_type=(BandPassFilter.with_drive(self.seed) if p.regularity_drive
                         else BandPassFilter))

    def run(self, progress: Progress | None = None, *,
            initial_position: np.ndarray | None = None,
            keep_stages: bool = False) -> SolveResult:
        """Solve every stage (on the coarsest level; the finer ones start from the coarser
        equilibrium, subdivided, and solve the last stage only); returns a SolveResult.

        ``initial_position`` (n,3): a warm start, the last stage alone on the fine mesh from
        these positions (docs/solver.md, "Warm start"). ``keep_stages``: the result's
        ``stage_positions`` holds the start and every stage's equilibrium."""
        initial = None
        if initial_position is not None:
            initial = np.asarray(initial_position, dtype=np.float64)
            n = len(self.vertices)
            if initial.shape != (n, 3) or not np.isfinite(initial).all():
                raise SolverError(f"initial_position must be ({n}, 3) finite positions, one "
                                  f"per vertex of the surface; got shape {initial.shape}"
                                  + ("" if initial.shape != (n, 3) else " with non-finite "
                                     "values"))
        hook, reason = None, ""
        if self.stage_remesh is not None:
            hook, reason = self.stage_remesh.between_stages(
                self.levels, warm=initial is not None, keep_stages=keep_stages,
                regularity=self._filter_fields[0], anisotropy=self._filter_fields[1],
                options=self._level_options(), n_stages=self.n_stages)
        with single_threaded_blas():
            out = run_schedule(self.levels, self.params, n_stages=self.n_stages,
                               loads=self.loads, progress=progress, initial=initial,
                               keep_stages=keep_stages, remesh_between=hook)
        out.timings = {"setup": self.setup_seconds, **out.timings}
        out.timings["total"] = out.timings["setup"] + out.timings["relax"]
        out.self_contact = dict(self.self_contact_decision)
        layers = [lv.self_contact for lv in self.levels if lv.self_contact is not None]
        if layers:
            # the sleeping layer on flat sheets (contact_dormant.py), finest level last
            out.self_contact["asleep"] = [
                {"vertices": sc.n, "evaluations_asleep": sc.slept, "woke_after": sc.woke,
                 "may_sleep": sc.guard is not None} for sc in layers]
        if hook is not None:
            out.mesh = hook.mesh()
            out.stage_remesh = hook.records
            out.timings["filter"] = hook.filter_seconds
        elif reason:
            out.stage_remesh = [{"skipped": reason}]
        return out


def solve(vertices: np.ndarray, faces: np.ndarray, edge_rest_length: np.ndarray, *,
          vertex_direction: np.ndarray, vertex_wavelength: np.ndarray | float,
          vertex_regularity: np.ndarray | float, vertex_side: np.ndarray | float,
          params: SolverParams | None = None, constraints: Any = None, colliders: Any = None,
          forces: Any = None, seed: int = 0, progress: Progress | None = None,
          vertex_anisotropy: np.ndarray | None = None,
          initial_position: np.ndarray | None = None,
          keep_stages: bool = False, stage_remesh: Any = None) -> SolveResult:
    """Fold a surface to the equilibrium of its grown rest lengths.

    Parameters
    ----------
    vertices : (n,3) float64
        Base surface (also the initial state).
    faces : (m,3) int32
    edge_rest_length : (E,) float64
        Target rest length per canonical edge (base length × growth).
    vertex_direction : (n,3) float64
        Unit tangent of largest growth (fold heights oscillate along it); zero = isotropic.
    vertex_wavelength, vertex_regularity : (n,) float64 or float
        λ and Λ in metres.
    vertex_side : (n,) float64
        Preferred side along the oriented normal (+1 out, −1 in, 0 random).
    params : SolverParams
    constraints : object with ``project_velocity``, ``apply``, ``fixed_mask`` (or None)
    colliders : object with ``resolve(positions) -> (positions, contact, normal)`` (or None)
    forces : Loads, dict(gravity, density, load) or None
    seed : int
        Seed of the random side bias.
    progress : callable(stage, iteration, residual) or None
    vertex_anisotropy : (n,) float64 or None
        1 unidirectional … 0 isotropic growth (default 1 where a direction is given).
    initial_position : (n,3) float64 or None
        Warm start: the equilibrium of a similar problem on this mesh (a cached solve with
        another λ, factor or texture); the partial-expansion stages and the coarse levels are
        skipped and the last stage starts from it. None: from ``vertices``.
    keep_stages : bool
        Fill ``SolveResult.stage_positions`` (the start, then each stage's equilibrium).
    stage_remesh : foldgen.pipeline.stage_remesh.StageRemesh or None
        Remesh after every stage but the last where the folds bend
        (``remesh.between_stages``); the result's ``mesh`` is then the mesh
        it ended on (None when no pass changed it) and ``stage_remesh`` the passes' records.

    Returns
    -------
    SolveResult
    """
    return Solver(vertices, faces, edge_rest_length, vertex_direction=vertex_direction,
                  vertex_wavelength=vertex_wavelength, vertex_regularity=vertex_regularity,
                  vertex_side=vertex_side, params=params, constraints=constraints,
                  colliders=colliders, forces=forces, seed=seed,
                  vertex_anisotropy=vertex_anisotropy,
                  coarse_levels=initial_position is None, stage_remesh=stage_remesh).run(
                      progress, initial_position=initial_position, keep_stages=keep_stages)
