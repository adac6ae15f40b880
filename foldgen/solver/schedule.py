"""The order of a solve's relaxations: stages, the settle phase, coarse-to-fine levels.

Per level, coarsest first: the coarsest level solves every stage from the base surface; each
finer one starts from the coarser equilibrium, subdivided, and solves the last stage only.
Per stage: rest lengths ×ratio → force model → relaxation (fold phase) → plasticity. After the
last stage on the fine level, the settle phase anneals the fold pressure to zero and relaxes
the conservative forces alone. See docs/solver.md ("Coarse-to-fine", departure 5, "Staging").

A warm start (``initial``: the equilibrium of a similar problem) solves the last stage on the
fine level only, from the given positions (docs/solver.md, "Warm start").
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Sequence, cast

import numpy as np

from foldgen.errors import SolverError
from foldgen.solver.forces import Loads
from foldgen.solver.lbfgs import relax_stage
from foldgen.solver.level import Level
from foldgen.solver.problem import StageProblem, stage_force_model
from foldgen.solver.relax import EarlyStall, RelaxOutcome
from foldgen.solver.rest import RestModel
from foldgen.solver.staging import (FoldHandover, FoldTakeUp, apply_plasticity, edge_lengths,
                                    stage_ratio)

if TYPE_CHECKING:
    from foldgen.solver.hierarchy import Coarsening

# Intermediate stages only prepare the next one: they stop at this multiple of the tolerance.
INTERMEDIATE_TOLERANCE_FACTOR = 10.0
# A coarse level only gives the next one its start: its last stage stops at this multiple of
# the tolerance, its intermediate stages at COARSE_INTERMEDIATE_FACTOR's. Measured on the 50k
# tarp (benchmarks/solve.py, #15): (3, 10) → 12,769:2,407 + 50,625:389 iterations, λ −3.5 %;
# (10, 30) → 1,103 + 478, λ −3.1 %, 22.5 → 16.3 CPU s; (10, 10) → 1,901 + 460; (30, 10) →
# 1,227 + 610; (30, 100) → 542 + 706: the fine level then pays (4× the cost per iteration)
# what the coarse one saves. At 200k (50,625 + 201,601): 3,335 + 280 → 2,477 + 417, λ −2.7 →
# −2.6 %, 103 → 82 CPU s. (An earlier schedule measured 10 stopping the coarse mesh before it
# had folded, on the 10k tarp, which has no coarse level now: docs/benchmarks.md.)
# Session s26 (with COARSE_SETTLE): (10, 30) → (30, 100). The fine level no longer folds,
# so what the coarse one leaves undone is not paid for at 4× the cost: the settle phases
# finish it. 50k tarp 5.4 → 4.1 CPU s, 200k 36.2 → 23.9 (1,161 → 605 and 2,511 → 1,267
# coarse iterations), λ −3.1 → −3.3 % and −2.6 → −2.6 %, area within 0.4 %. On a flat start
# the intermediate stage meets 100 × at once (residual 0.08), so the coarse level folds from
# flat in its last stage. What it costs: the fold defects have less time to anneal out, so at
# Λ = λ the ridges are less coherent (0.134 → 0.118 m at 50k, 0.253 → 0.085 m at 200k; seeds
# 1, 2 at 50k 0.393 → 0.182, 0.166 → 0.130 m: nearer the Λ = 0.036 m asked); at Λ = 0.3 m
# the ridges stay straight (0.916 m, the window, both). docs/benchmarks.md, session s26.
COARSE_TOLERANCE_FACTOR = 30.0
COARSE_INTERMEDIATE_FACTOR = 100.0
# Most iterations of a coarse level's relaxation (each stage); None: a quarter of the fine
# level's budget (SolverParams.max_iterations // 4).
COARSE_MAX_ITERATIONS: int | None = None
# The fold phase of a stage hands over to the settle phase when its residual has not fallen by
# 30 % for this many iterations (relax.STALL_FACTOR).
SETTLE_STALL_WINDOW = 1000
# ... or, with EARLY_STALL_WINDOW set, when its best residual came within EARLY_STALL_BEST
# iterations and the state it would hand over is folded, after EARLY_STALL_WINDOW
# (relax.EarlyStall). Off (None): measured, the quick suzanne- and teapot-spots stall at
# 1,027–1,066 iterations with their best at 47–82, and a window of 250 cut 750–1,500 of their
# 5,222–8,338 iterations with the same results; but quick sheets stalled early too, and factor2
# went from λ +4.5 % (4,359 iterations) to +19.1 % (9,905): a fold phase can sit 250
# iterations without progress and still be folding (docs/solver.md, "Fixed costs").
EARLY_STALL_BEST = 100
# A stalled fold phase hands its lowest-residual state since the folds took up all but this
# fraction of the base's compression to the settle phase (relax.FOLDED_EVERY), not its lowest
# overall; None: the lowest overall.
FOLDED_STALL_LEFT: float | None = 0.3
EARLY_STALL_WINDOW: int | None = None
# The settle rounds (pressure annealed, each to 10 × tolerance) stall by the same rule.
SETTLE_ROUND_STALL_WINDOW = SETTLE_STALL_WINDOW
# A warm start's fold phase only moves folds that exist to the new λ / amplitude; with the
# settle phase after it (which must converge to the tolerance) it stops at this multiple, like
# an intermediate stage. Measured on the tarp (6,561 vertices) from the λ = 0.1 equilibrium:
# λ 0.11 took 450 fold iterations to 1 × tolerance, 256 to 10 ×, same λ within 0.4 %.
WARM_FOLD_TOLERANCE_FACTOR = INTERMEDIATE_TOLERANCE_FACTOR
# Each settle round goes on with the FIRE state (step, mixing, velocities: relax.FireState)
# the relaxation before it stopped in, at the same positions (a round only scales the
# pressure); False: each starts afresh at FIRE_DT_START with zero velocities, as before
# session s24. A fresh start spends ~30 iterations growing its step back to dt_max (N_delay,
# then ×1.1 an iteration from 0.1): the 50k tarp's three rounds took 51, 34 and 31
# iterations, warm 28, 17 and 4 (benchmarks/solve.py, docs/benchmarks.md).
SETTLE_WARM_START = True
# ... and the final settle too (pressure and curvature force off). Off: on the 50k tarp it
# saved 60 of its 308 iterations, but on the quick teapot-gradient of the robustness matrix
# the warm final settle took 10,182 iterations with 414 FIRE restarts against 2,430 with 87
# started afresh (14,460 against 6,948 in all, over its budget).
SETTLE_WARM_FINAL = False
# The final settle refreshes its FIRE masses (the geometry pass: stretch, bending diagonal) every
# this many iterations instead of relax's 5. It solves no fold filter (the drive is off), and
# between refreshes it needs only the membrane force (ForceModel.membrane_total, a third of
# the geometry pass), so the refreshes were 25 % of its cost. Measured on the 50k tarp's final
# settle (rerun from the same start): every 5, 308 iterations, 1.99 CPU-s; every 10 and 20,
# 308 iterations, 1.79 and 1.72 s, positions 0.07 and 0.18 µm from those of every 5; every
# 50, 287 iterations, 0.8 mm apart (the masses start to matter). None: relax's default.
SETTLE_FINAL_REFRESH_EVERY: int | None = 20
# The settle on the coarse level (#15, session s26). With coarse levels and the settle phase,
# the level below the fine one also settles its last stage (the settle rounds, and the final
# settle to COARSE_SETTLE_FACTOR × tolerance), and the fine level runs only the final settle
# (membrane + frozen bending, no fold pressure) from that state prolonged: no fine fold phase
# and no fine settle rounds, which only smoothed the prolonged folds at 4× a coarse
# iteration's cost and moved no fold (the same defects in the same places, 50k and 200k
# tarps). The fine level's filter is then solved once, for the bending's reference
# curvature, by conjugate gradients from the coarse κ* prolonged (diffusion.BandPassFilter.seed)
# instead of a factorisation. False: the fine level folds and settles as before.
COARSE_SETTLE = True
COARSE_SETTLE_FACTOR = 10.0

Progress = Callable[[int, int, float], None]


@dataclass
class SolveResult:
    """What a solve hands back (docs/solver.md, "API"); ``history`` has one dict per
    relaxation (stage, level, phase, iterations, residual, convergence, timing, curve)."""

    vertex_position: np.ndarray      # (n,3)
    edge_rest_length: np.ndarray     # (E,) after plasticity
    iterations: int                  # all stages
    residual: float                  # final, relative (see relax.py)
    stages: int
    timings: dict = field(default_factory=dict)
    history: list = field(default_factory=list)
    converged: bool = True
    method: str = "fire"             # solver.method of the run (fold phases are always FIRE)
    self_contact: dict = field(default_factory=dict)   # Solver.self_contact_decision
    # keep_stages: the base, then each stage's equilibrium, (n,3) on the fine mesh
    stage_positions: list | None = None
    warm_start: bool = False         # started from given positions (last stage, fine level)
    # remesh.between_stages (pipeline/stage_remesh.py): the mesh the solve ended on (None:
    # the input's) and one record per stage boundary
    mesh: Any = None
    stage_remesh: list = field(default_factory=list)


def run_schedule(levels: Sequence[Level], params: Any, *, n_stages: int, loads: Loads,
                 progress: Progress | None = None, initial: np.ndarray | None = None,
                 keep_stages: bool = False, remesh_between: Callable | None = None
                 ) -> SolveResult:
    """Relax every stage of every level (module docstring).

    Parameters
    ----------
    levels : sequence of Level
        Coarsest first; the last is the fine mesh.
    params : SolverParams
    n_stages : int
        Stages of the growth (staging.stage_count on the fine mesh).
    loads : Loads
    progress : callable(stage, iteration, residual) or None
    initial : (n,3) float64, optional
        Warm start: positions of the fine mesh to start from; only the last stage is solved,
        on the fine level (the coarse levels and the partial expansions are skipped).
    keep_stages : bool
        Hand out ``stage_positions``: the base, then every stage's equilibrium, each (n,3) on
        the fine mesh (coarse levels' prolonged).
    remesh_between : callable, optional
        ``(level, x, rest_length, stage) -> (level, x, rest_length, ratio)``, called after
        every stage's equilibrium but the last (pipeline/stage_remesh.py); the next stages
        run on the level it returns. None: the mesh stays.

    Returns
    -------
    SolveResult
        ``vertex_position`` (n,3) and ``edge_rest_length`` (E,) of the fine mesh, with
        ``timings`` ``{"relax", "filter"}`` in seconds (Solver.run adds the rest).
    """
    p = params
    t0 = time.perf_counter()
    total_it, history, kept = 0, [], {}
    warm = initial is not None
    if warm:
        levels = list(levels)[-1:]
    x = levels[0].vertices.copy()
    rest_length = levels[0].base_length.copy()
    for depth, level in enumerate(levels):
        ratio = stage_ratio(level.base_length, level.target_length, n_stages)
        if warm:
            first = n_stages
            rest_length = level.target_length / ratio
            x = np.array(initial, dtype=np.float64, copy=True)
        elif depth == 0:
            first = 1
        else:
            # one stage short of the target: the stage loop multiplies before it relaxes
            first = n_stages
            rest_length = level.target_length / ratio
            assert level.coarsening is not None      # set on every level but the coarsest
            x = level.coarsening.prolong(x, len(level.vertices))
        if level.constraints is not None:
            x = np.ascontiguousarray(level.constraints.apply(x), dtype=np.float64)
        coarse_kstar = None if depth == 0 else levels[depth - 1].kstar
        level.kstar = None
        fine = depth == len(levels) - 1
        settle = fine and p.settle
        balanced_frame = getattr(p, "wavelength_frame", "material") == "balanced"
        # COARSE_SETTLE: the level below the fine one settles; the fine one only settles
        settle_below = (COARSE_SETTLE and p.settle and not warm and not balanced_frame
                        and len(levels) > 1)
        coarse_settle = settle_below and depth == len(levels) - 2
        settle_only = settle_below and fine
        # history counts levels from the fine mesh: 0 is the fine one
        index = len(levels) - 1 - depth
        for stage in range(first, n_stages + 1):
            rest_length = rest_length * ratio
            rest = level.rest.with_rest_lengths(rest_length)
            problem = StageProblem(level, stage_force_model(p, level, rest, loads))
            last = stage == n_stages
            tol = p.tolerance if last else p.tolerance * INTERMEDIATE_TOLERANCE_FACTOR
            if not fine:
                tol = p.tolerance * (COARSE_TOLERANCE_FACTOR if last
                                     else COARSE_INTERMEDIATE_FACTOR)
            balanced = last and fine and balanced_frame
            handover = None
            if settle_only:
                # the coarser level settled: the fine one runs the final settle alone, its
                # filter solved once from the coarse κ* (COARSE_SETTLE)
                assert level.coarsening is not None and coarse_kstar is not None
                seed = getattr(level.filter, "seed", None)
                if seed is not None:
                    seed(level.coarsening.prolong(coarse_kstar, len(level.vertices)))
                x, rounds = settle_stage(problem, x, p, stage=stage, progress=progress,
                                         rounds=0)
                total_it += sum(o.iterations for o, _ in rounds)
                history += [_record(o, stage=stage, index=index, level=level, rest=rest,
                                    phase="settle", scale=scale, method=p.method)
                            for o, scale in rounds]
                if keep_stages:
                    kept[stage] = (depth, x.copy())
                continue
            if warm and settle:
                tol = p.tolerance * WARM_FOLD_TOLERANCE_FACTOR
            elif last and fine and settle and not balanced:
                # (Not for a balanced solve's first fold phase, which keeps the stage's
                # tolerance: its re-tune reads the folds just formed.) A flat start can meet a
                # looser tolerance before anything buckles — a sheet pinned all round is
                # force-free flat: the quick boundary-pinned matrix cases stayed flat, area
                # −33 % — so the loose hand-over is guarded (staging.FoldHandover).
                handover = fold_handover(rest, p)
            # A coarse level only prepares a start: if it does not settle within a quarter
            # of the budget the finer level goes on from where it stopped. With the settle
            # phase, a fold phase that stalls (no equilibrium under the pressure, see
            # docs/solver.md) hands over too: only the settled state must converge.
            outcome = relax_stage(problem, x, lagged=True, proximal=p.settle_bending,
                                  tolerance=tol,
                                  max_iterations=(p.max_iterations if fine
                                                  else coarse_budget(p.max_iterations)),
                                  allow_unconverged=p.allow_unconverged or not fine or settle,
                                  method=p.method, stage=stage, progress=progress,
                                  stall_window=SETTLE_STALL_WINDOW if settle else None,
                                  **_fold_options(rest, handover, settle))
            x = outcome.positions
            total_it += outcome.iterations
            history.append(_record(outcome, stage=stage, index=index, level=level, rest=rest,
                                   phase="fold", scale=1.0, method=p.method))
            if handover is not None:
                history[-1]["handover"] = {"tolerance": handover.tolerance,
                                           "armed_at": handover.armed_at,
                                           "compression_left": handover.compression_left}
            if balanced:
                # the second fold phase starts folded, like a warm start's
                second = p.tolerance * WARM_FOLD_TOLERANCE_FACTOR if settle else tol
                x, outcome = _balanced_fold_phase(problem, x, p, second, stage=stage,
                                                  progress=progress, settle=settle)
                total_it += outcome.iterations
                history.append(_record(outcome, stage=stage, index=index, level=level,
                                       rest=rest, phase="fold-balanced", scale=1.0,
                                       method=p.method))
            if last and (settle or coarse_settle):
                x, rounds = settle_stage(
                    problem, x, p, stage=stage, progress=progress, start=outcome,
                    **({"tolerance": p.tolerance * COARSE_SETTLE_FACTOR,
                        "max_iterations": coarse_budget(p.max_iterations),
                        "allow_unconverged": True} if coarse_settle else {}))
                total_it += sum(o.iterations for o, _ in rounds)
                history += [_record(o, stage=stage, index=index, level=level, rest=rest,
                                    phase="settle", scale=scale, method=p.method)
                            for o, scale in rounds]
            if p.plasticity > 0:
                rest_length = apply_plasticity(rest_length, edge_lengths(x, level.rest.edges),
                                               p.plasticity)
            if keep_stages:
                kept[stage] = (depth, x.copy())      # a finer level's replaces a coarser one's
            if remesh_between is not None and not last:
                level, x, rest_length, ratio = remesh_between(level, x, rest_length, stage)
    timings = {"relax": time.perf_counter() - t0,
               "filter": sum(level.filter_seconds for level in levels)}
    final = history[-1]
    if p.settle:
        converged = final["converged"]
    else:
        # the coarse levels only prepare starts: their stages need not converge
        converged = all(h["converged"] for h in history if h["level"] == 0)
    return SolveResult(x, rest_length, total_it, final["residual"], n_stages, timings,
                       history, converged, method=p.method,
                       stage_positions=(_fine_stages(levels, kept, initial) if keep_stages
                                        else None),
                       warm_start=warm)


def coarse_budget(max_iterations: int) -> int:
    """Most iterations of one coarse-level relaxation, given the fine level's budget."""
    quarter = max(1, max_iterations // 4)
    return quarter if COARSE_MAX_ITERATIONS is None else min(quarter, COARSE_MAX_ITERATIONS)


def _fold_options(rest: RestModel, handover: FoldHandover | None, settle: bool) -> dict:
    """relax_stage's keywords for a fold phase: its loose hand-over's guard, and with the
    settle phase after it (a stall window) the early stall (EARLY_STALL_WINDOW)."""
    out: dict[str, Any] = {}
    if handover is not None:
        out["handover"] = handover
    if settle:
        take_up = handover.take_up if handover is not None else FoldTakeUp(rest)
        if FOLDED_STALL_LEFT is not None:
            out["stall_folded"] = lambda x: take_up.left(x) <= FOLDED_STALL_LEFT
        if EARLY_STALL_WINDOW is not None:
            out["early_stall"] = EarlyStall(EARLY_STALL_BEST, EARLY_STALL_WINDOW,
                                            take_up.folded)
    return out


def fold_handover(rest: RestModel, params: Any) -> FoldHandover | None:
    """The guard of the last fold phase's loose hand-over at ``solver.fold_handover`` ×
    tolerance (staging.FoldHandover), or None at 1 (the stage's own tolerance, unguarded)."""
    factor = float(getattr(params, "fold_handover", 1.0))
    if factor <= 1.0:
        return None
    return FoldHandover(rest, params.tolerance * factor)


def _balanced_fold_phase(problem: StageProblem, x: np.ndarray, params: Any, tolerance: float,
                         *, stage: int, progress: Progress | None, settle: bool
                         ) -> tuple[np.ndarray, RelaxOutcome]:
    """``folds.frame = "balanced"``: re-tune the fine level's fold filter to the in-plane
    stretch of the folds just formed (world_frame.py) and run the fold phase again from them."""
    from foldgen.solver.world_frame import balanced_wavelength, in_plane_stretch

    level = problem.level
    if level.direction is None or level.filter_factory is None:
        raise SolverError("folds.frame = \"balanced\" needs a level built by Level.build "
                          "(its growth direction and filter factory); this one has neither")
    lam = float(np.median(level.wavelength))
    stretch = in_plane_stretch(level.vertices, level.rest.faces, x, level.direction, lam)
    t = time.perf_counter()
    level.filter = level.filter_factory(balanced_wavelength(level.wavelength, stretch))
    level.filter_seconds += time.perf_counter() - t
    level.kstar = None
    outcome = relax_stage(problem, x, lagged=True, proximal=params.settle_bending,
                          tolerance=tolerance, max_iterations=params.max_iterations,
                          allow_unconverged=params.allow_unconverged or settle,
                          method=params.method, stage=stage, progress=progress,
                          stall_window=SETTLE_STALL_WINDOW if settle else None)
    return outcome.positions, outcome


def _fine_stages(levels: Sequence[Level], kept: dict, initial: np.ndarray | None) -> list:
    """The start and each kept stage's positions (``kept``: stage -> (level depth, (n_d,3))),
    prolonged level by level to the fine mesh."""
    fine = levels[-1]
    start = fine.vertices if initial is None else np.asarray(initial, np.float64)
    out = [np.array(start, dtype=np.float64, copy=True)]
    for stage in sorted(kept):
        depth, x = kept[stage]
        for finer in levels[depth + 1:]:
            x = cast(Coarsening, finer.coarsening).prolong(x, len(finer.vertices))
        out.append(x)
    return out


def settle_stage(problem: StageProblem, x: np.ndarray, params: Any, *, stage: int,
                 progress: Progress | None = None, start: RelaxOutcome | None = None,
                 rounds: int | None = None, tolerance: float | None = None,
                 max_iterations: int | None = None, allow_unconverged: bool | None = None
                 ) -> tuple[np.ndarray, list[tuple[RelaxOutcome, float]]]:
    """Settle phase of the last stage (docs/solver.md, departure 5).

    The fold pressure and the side bias are annealed to zero, k_p, k_pi ← k_p, k_pi ·
    settle_decay per round, then the conservative forces alone (membrane, curvature restoring,
    loads, contacts) are relaxed to the tolerance. The pressure only initiates the folds (side
    and wavelength); a buckled sheet is an equilibrium of the conservative forces, and where
    compression cannot be relieved by folding (next to pins, along constrained rims) the
    pressure, which never vanishes while C_a > 0, has no equilibrium at all.

    Parameters
    ----------
    problem : StageProblem
        The last stage's problem after its fold phase; gets the settle bending, and its
        drive scale ends at 0.
    x : (n,3) float64
        The fold phase's positions.
    params : SolverParams
    stage : int
    progress : callable(stage, iteration, residual) or None
    start : RelaxOutcome, optional
        The fold phase before (its FIRE state warms the first round: SETTLE_WARM_START).
    rounds : int, optional
        Annealing rounds; default ``settle_rounds`` (0: the final settle alone).
    tolerance, max_iterations, allow_unconverged : optional
        Of the final settle; default the solve's (a coarse level's settle: COARSE_SETTLE).

    Returns
    -------
    positions : (n,3) float64
    rounds : list of (RelaxOutcome, float)
        Each relaxation with its pressure scale: the annealing rounds, then the final one at 0.
    """
    p = params
    n_rounds = p.settle_rounds if rounds is None else int(rounds)
    done = []
    scale = 1.0
    problem.force(x, True)               # fresh κ* and geometry at the settle start
    problem.bending = problem.make_bending(x, problem.model.geometry(x), p.settle_bending)
    prev = start
    for _ in range(n_rounds):
        scale *= p.settle_decay
        problem.model.set_drive_scale(scale, scale)
        problem.drive = None
        outcome = relax_stage(problem, x, lagged=True, proximal=0.0,
                              tolerance=p.tolerance * INTERMEDIATE_TOLERANCE_FACTOR,
                              max_iterations=max(1, p.max_iterations // (4 * p.settle_rounds)),
                              allow_unconverged=True, method=p.method, stage=stage,
                              progress=progress, stall_window=SETTLE_ROUND_STALL_WINDOW,
                              **_warm(prev, problem, p))
        x = outcome.positions
        done.append((outcome, scale))
        prev = outcome
    problem.model.set_drive_scale(0.0, 0.0)
    problem.drive = None
    refresh = ({} if SETTLE_FINAL_REFRESH_EVERY is None
               else {"filter_every": SETTLE_FINAL_REFRESH_EVERY})
    outcome = relax_stage(problem, x, lagged=False, proximal=0.0,
                          tolerance=p.tolerance if tolerance is None else tolerance,
                          max_iterations=(p.max_iterations if max_iterations is None
                                          else max_iterations),
                          allow_unconverged=(p.allow_unconverged if allow_unconverged is None
                                             else allow_unconverged),
                          method=p.method, stage=stage,
                          progress=progress, **refresh,
                          **(_warm(prev, problem, p) if SETTLE_WARM_FINAL else {}))
    done.append((outcome, 0.0))
    return outcome.positions, done


def _warm(prev: RelaxOutcome | None, problem: StageProblem, params: Any) -> dict:
    """relax_stage's ``warm`` keyword: FIRE goes on from ``prev``'s state (SETTLE_WARM_START);
    none for L-BFGS or the drjit backend's device loop, which start their own way, nor after
    a relaxation that handed over another state than its last (a stall's best)."""
    state = getattr(prev, "fire", None)
    if (not SETTLE_WARM_START or state is None or params.method != "fire"
            or getattr(problem.model, "backend", None) == "drjit"):
        return {}
    return {"warm": state}


def _record(outcome: RelaxOutcome, *, stage: int, index: int, level: Level, rest: RestModel,
            phase: str, scale: float, method: str) -> dict:
    """One ``SolveResult.history`` entry (docs/solver.md, "API")."""
    return {"stage": stage, "level": index,
            "vertices": len(level.vertices), "phase": phase, "pressure_scale": scale,
            "iterations": outcome.iterations, "residual": outcome.residual,
            "converged": outcome.converged, "stalled": outcome.stalled,
            "best_iteration": outcome.best_iteration,
            # FIRE restarts and the step limit they left (relax.RESTART_LIMIT, #12)
            "restarts": getattr(outcome, "restarts", 0),
            "dt_max": getattr(outcome, "dt_max", None),
            # diverging FIRE steps rolled back to a checkpoint (relax.ROLLBACKS)
            "rollbacks": getattr(outcome, "rollbacks", 0),
            "method": getattr(outcome, "method", method),
            # "numba", or the drjit device that ran ("drjit-llvm", "drjit-cuda")
            "backend": getattr(outcome, "backend", None) or "numba",
            "evaluations": getattr(outcome, "evaluations", outcome.iterations),
            "seconds": outcome.seconds, "curve": outcome.history,
            "repaired_triangles": rest.n_repaired}
