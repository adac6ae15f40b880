"""Equilibrium search: preconditioned FIRE (Bitzek et al. 2006), and plain damped stepping.

The forces are not conservative (the fold pressure follows the filtered curvature), so the
search works on forces only; the membrane energy is reported, never minimised directly. FIRE is
molecular dynamics with a velocity that is turned towards the force and stopped whenever it runs
against it, with an adaptive step; per-vertex masses (the diagonal of the membrane stiffness)
play the role of the paper's per-vertex rates (§4.6): every vertex moves at its own stable rate,
so irregular meshes and varying stiffness cost no extra iterations.

Residual (documented in docs/solver.md): max over free vertices of |F_i| / (μ·h̄), F_i the total
force after constraint projection, h̄ the mean rest edge length — the largest unbalanced force
in units of the force of a unit strain on one edge.
"""
from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import numpy.typing as npt

from foldgen.errors import SolverError
from foldgen.solver import contact_barrier, kernels

if TYPE_CHECKING:
    from foldgen.solver.problem import StageProblem

FIRE_DT_START = 0.1
FIRE_DT_MAX = 1.0
FIRE_N_DELAY = 5
FIRE_F_INC = 1.1
FIRE_F_DEC = 0.5
FIRE_ALPHA0 = 0.1
FIRE_F_ALPHA = 0.99
EXPLICIT_DT = 0.5
EXPLICIT_DAMPING = 0.05
# A residual this many times the stage's starting residual (or NaN) is a divergence.
DIVERGENCE_FACTOR = 1e4
# A FIRE step that diverges (a stiff small element out-stepped between mass refreshes: the
# teapot's 0.5 mm rim triangles beside 9 mm ones, residual 0.14 → 2e4 in 40 iterations) is
# rolled back to the last sane state with the step limit cut, this many times before the
# divergence is an error; a checkpoint is taken every CHECKPOINT_EVERY iterations while the
# residual is within CHECKPOINT_SANE × its best.
ROLLBACKS = 4
ROLLBACK_DT_SHRINK = 0.25
CHECKPOINT_EVERY = 25
CHECKPOINT_SANE = 2.0
# A stalled fold phase hands over its lowest-residual state since it first was folded, tested
# every FOLDED_EVERY iterations (StallTracker ``folded``). The lowest overall came in the first
# 47–117 iterations in the quick angle45-lr-refon seeds that failed (an egg-crate of bumps),
# and the settle merged that unfinished pattern into one diagonal ridge (λ +197 %, +234 %).
FOLDED_EVERY = 10
# A stall: the residual has not fallen below this fraction of its best value for a window.
STALL_FACTOR = 0.7
# Restart storms (#12). A mode whose stiffness over its mass is near the stability limit of the
# step (dt² k/m → 4) oscillates with a period of 3–4 iterations; where it carries the largest
# forces it turns the global power F·v negative every few steps, so FIRE restarts, dt never
# grows and the whole mesh loses its momentum. Measured on the remeshed Suzanne of the
# robustness matrix (edges 0.7–51 mm, the settle bending k_b = β μ ν² dominating the
# membrane on the 2 % smallest vertices: λ_max(M⁻¹J) ≈ 2.7–2.9): 112–140 restarts per
# 1,334–1,666 settle iterations (median gap 3) and no convergence at dt ≤ 1; at dt ≤ 0.5,
# 2–6 restarts per relaxation and converged. So when RESTART_LIMIT restarts fall within
# RESTART_WINDOW iterations, dt_max of that relaxation is multiplied by DT_MAX_SHRINK (down to
# DT_MAX_FLOOR). A relaxation without such a storm is unchanged bit for bit;
# RESTART_LIMIT = None never lowers dt_max (the behaviour before).
RESTART_WINDOW = 100
RESTART_LIMIT: int | None = 10
DT_MAX_SHRINK = 0.7
DT_MAX_FLOOR = 0.2
# The self-contact barrier's stiffness acts along its pairs' normals only (contact_barrier.py),
# but a FIRE mass is one number per vertex: with the barrier in it, a vertex pressed into a
# pair moves as slowly along the contact, where only the membrane resists. True: FIRE's
# acceleration at the barrier's vertices is M_i⁻¹ F_i, M_i = (m_i − b_i) I + B_i (B_i the
# barrier's stiffness tensor there, contact_barrier ``barrier_tensor``, b_i its trace, which
# problem.StageProblem put into m_i); False: F_i / m_i. Off (session s26, quick mesh cases
# back to back): the sliding vertices then ran into the gap cap instead (the largest force on
# a capped vertex in 91–97 % of the evaluations) and the final settles had restart storms
# (quick teapot-gradient 6,408 → 15,592 iterations, 416 restarts; suzanne-fixed-gradient
# 8,297 → 13,095), though suzanne-gradient fell 8,400 → 5,999 (docs/solver.md, item 7).
BARRIER_TENSOR = False


@dataclass
class RelaxOutcome:
    positions: np.ndarray
    iterations: int
    residual: float
    converged: bool
    history: list = field(default_factory=list)
    seconds: float = 0.0
    stalled: bool = False
    best_iteration: int | None = None   # the state handed over after a stall
    restarts: int = 0                   # FIRE restarts (power F·v ≤ 0)
    dt_max: float = FIRE_DT_MAX         # FIRE's step limit at the end (lowered by storms)
    rollbacks: int = 0                  # divergences rolled back (ROLLBACKS)
    fire: FireState | None = None       # FIRE's state at the end (method "fire")


@dataclass
class FireState:
    """FIRE's step, mixing and velocities (n,3) where a relaxation stopped: the start of a
    next one that goes on from the same positions (``relax(..., warm=...)``)."""

    dt: float
    alpha: float
    n_pos: int
    velocity: np.ndarray


@dataclass(frozen=True)
class EarlyStall:
    """A shorter stall window for a phase whose best came early (schedule.py, #12).

    A fold phase with no equilibrium (remeshed Suzanne and teapot spots of the robustness
    matrix) reaches its best residual in its first ~50–80 iterations and then wanders for the
    whole window before it stalls, handing over that early state anyway. So when the best came
    within ``best_within`` iterations, the phase stalls after ``window`` iterations without a
    new best — provided the state it would hand over is ``folded``: a flat start (best at
    iteration 0 while the residual rises as the sheet buckles) keeps the full window.
    """

    best_within: int
    window: int
    folded: Callable[[np.ndarray], bool]


class StallTracker:
    """The stall test and the lowest-residual state of one relaxation (relax and
    lbfgs.minimise): stalled when the residual has not fallen below STALL_FACTOR × its best for
    ``window`` iterations (or ``early.window`` after an early best, :class:`EarlyStall`); a
    stalled search hands over its lowest-residual state."""

    def __init__(self, x: np.ndarray, residual: float, window: int | None,
                 early: EarlyStall | None = None,
                 folded: Callable[[np.ndarray], bool] | None = None) -> None:
        self.window = window
        self.early = early if window is not None else None
        self._early_refused = False       # the early test failed for the current best
        self.best, self.best_it = residual, 0
        keep = window is not None
        self.x: np.ndarray | None = x.copy() if keep else None
        self.residual: float
        self.iteration: int | None
        self.residual, self.iteration = (residual, 0) if keep else (math.inf, None)
        # With ``folded``, the state handed over after a stall is the lowest-residual one
        # since the first folded state (FOLDED_EVERY); before that, the lowest overall.
        self.folded = folded if keep else None
        self.folded_at: int | None = None

    def update(self, x: np.ndarray, residual: float, it: int) -> bool:
        """Record iteration ``it``; True when the search has stalled."""
        if (self.folded is not None and self.folded_at is None and it % FOLDED_EVERY == 0
                and self.folded(x)):
            # from the first folded state on, only folded states are handed over (a folded
            # sheet does not flatten: later states are not tested)
            self.folded_at = it
            self.residual = math.inf
        if self.x is not None and residual < self.residual:
            self.x[:] = x
            self.residual, self.iteration = residual, it
        if residual < STALL_FACTOR * self.best:
            self.best, self.best_it = residual, it
            self._early_refused = False
            return False
        if self.window is None:
            return False
        span = it - self.best_it
        if span >= self.window:
            return True
        e = self.early
        if (e is not None and not self._early_refused and self.best_it <= e.best_within
                and span >= e.window):
            # asked once per best: a state that is not folded keeps the full window
            if e.folded(cast(np.ndarray, self.x)):
                return True
            self._early_refused = True
        return False

    def hand_over(self, x: np.ndarray, residual: float, stalled: bool
                  ) -> tuple[np.ndarray, float, int | None]:
        """(positions, residual, best_iteration or None) to hand on."""
        if stalled and self.residual < residual:
            # self.x is kept whenever a window is set, and only a window stalls
            return cast(np.ndarray, self.x), self.residual, self.iteration
        return x, residual, None


class RelaxProblem:
    """What the equilibrium search needs from a stage (problem.StageProblem).

    Subclasses or instances provide ``force(x, refresh) -> (n,3)`` (constraint-projected total
    force; ``refresh`` asks for a fresh fold filter), ``after_step(x, v) -> x`` (colliders,
    then constraints; may edit v), ``inv_mass`` (n,), ``free`` (n,) bool and ``force_scale``.
    """


def _check(value, stage, iteration, residual, what, note=""):
    if not math.isfinite(value):
        raise SolverError(f"solver diverged at stage {stage}, iteration {iteration}: {what} is "
                          f"not finite (last residual {residual:.3g}){note}; try a smaller "
                          "growth per stage (solver.stages) or stiffer curvature")


def relax(problem: StageProblem, x0: npt.ArrayLike, *, tolerance: float, max_iterations: int,
          allow_unconverged: bool = False, method: str = "fire", stage: int = 1,
          filter_every: int = 5, progress: Callable[..., Any] | None = None,
          stall_window: int | None = None, handover: Any = None,
          early_stall: EarlyStall | None = None,
          stall_folded: Callable[[np.ndarray], bool] | None = None,
          warm: FireState | None = None) -> RelaxOutcome:
    """Move ``x0`` (n,3) until the residual is below ``tolerance``.

    ``handover`` (a staging.FoldHandover, or anything with ``tolerance`` and
    ``ready(x, iteration) -> bool``): also stop, converged, below ``handover.tolerance`` once
    ``ready`` says so — the guarded loose hand-over of a fold phase (schedule.py); None (the
    default) changes nothing. ``early_stall`` (with ``stall_window``): the shorter window of
    :class:`EarlyStall`. ``stall_folded`` (with ``stall_window``): ``folded(x) -> bool``; a
    stalled search then hands over its lowest-residual state since it was first folded
    (tested every FOLDED_EVERY iterations; :class:`StallTracker`). ``warm`` (a
    :class:`FireState`, method "fire"): start with that step, mixing and velocities instead of
    FIRE_DT_START and rest — the next relaxation of the same positions (schedule.py's settle
    rounds); the outcome's ``fire`` is the state to hand on (None after a stall's hand-over
    of an earlier state, whose velocities are gone).

    ``stall_window``: stop early (not converged, ``stalled`` set) when the residual has not
    fallen below STALL_FACTOR × its best value for that many iterations — the fold pressure
    has no equilibrium where a compressed strip cannot fold, and the settle phase takes over
    (schedule.py). A stalled relaxation hands over the state of its lowest residual, not its last
    one (``best_iteration``): after a stall the search wanders without an equilibrium and its
    last state is an arbitrary moment of that wander (reduced scrunchie, stage 3: 1.27 handed
    over where 0.016 had been reached; docs/solver.md "Convergence robustness"). A search
    that runs out of ``max_iterations`` was still progressing and hands over its last state.
    Returns a :class:`RelaxOutcome`; raises SolverError on NaN/divergence, or when
    ``max_iterations`` is reached (or a stall) and ``allow_unconverged`` is false.
    """
    if method not in ("fire", "explicit"):
        raise SolverError(f"solver.method must be 'fire' or 'explicit'; received {method!r}")
    t0 = time.perf_counter()
    x = np.array(x0, dtype=np.float64, copy=True)
    v = np.zeros_like(x)
    fixed = ~problem.free
    inv_mass = problem.inv_mass
    scale = problem.force_scale
    force = problem.force(x, True)
    residual = kernels.max_norm_rows(force, fixed) / scale
    start = max(residual, 1e-30)
    contact = _barrier_layer(problem) if method == "fire" else None
    limit = _directional(problem)
    x_eval = x.copy() if limit is not None else x     # the positions of the last evaluation
    history = [(0, residual)]
    dt, alpha, n_pos = FIRE_DT_START, FIRE_ALPHA0, 0
    if warm is not None and method == "fire":
        dt, alpha, n_pos = min(warm.dt, FIRE_DT_MAX), warm.alpha, warm.n_pos
        v[:] = warm.velocity
    storm = _RestartStorm()
    it = 0
    # the loose hand-over's tolerance; the stage's own one without a guard
    loose = tolerance if handover is None else max(tolerance, handover.tolerance)

    def met(res: float, at: int) -> bool:
        return res < tolerance or (res < loose and handover.ready(x, at))

    converged = met(residual, 0)
    stalled = False
    tracker = StallTracker(x, residual, stall_window, early_stall, stall_folded)
    rollback = _Rollback(x, residual)
    while not converged and it < max_iterations:
        it += 1
        if method == "fire":
            drive = force if contact is None else barrier_drive(contact, force, inv_mass)
            p, vv, aa = kernels.fire_power(drive, v, inv_mass)
            if p > 0.0:
                n_pos += 1
                if n_pos > FIRE_N_DELAY:
                    dt = min(dt * FIRE_F_INC, storm.dt_max)
                    alpha *= FIRE_F_ALPHA
                mix = alpha
            else:
                n_pos = 0
                dt = min(dt * FIRE_F_DEC, storm.restart(it))
                alpha = FIRE_ALPHA0
                x -= 0.5 * dt * v        # step back half of the overshoot (FIRE 2.0)
                v[:] = 0.0
                vv = 0.0
                mix = 0.0
            kscale = math.sqrt(vv / aa) if aa > 0.0 else 0.0
            kernels.fire_update(x, v, drive, inv_mass, dt, mix, kscale)
        else:
            v *= 1.0 - EXPLICIT_DAMPING
            kernels.fire_update(x, v, force, inv_mass, EXPLICIT_DT, 0.0, 0.0)
        if limit is not None:
            contact_barrier.limit_steps(limit, x_eval, x, v)
        x = problem.after_step(x, v)
        finite = math.isfinite(float(np.sum(x)))
        if finite:
            force = problem.force(x, it % filter_every == 0)
            residual = kernels.max_norm_rows(force, fixed) / scale
            if limit is not None:
                x_eval[:] = x
        if (not finite or not math.isfinite(residual)
                or (residual > DIVERGENCE_FACTOR * start and residual > 1.0)):
            if method == "fire" and rollback.left:
                x, force, residual = rollback.restore(problem, fixed, scale, it)
                if limit is not None:
                    x_eval[:] = x
                v[:] = 0.0
                storm.dt_max = storm.dt_max * ROLLBACK_DT_SHRINK
                dt, alpha, n_pos = min(FIRE_DT_START, storm.dt_max), FIRE_ALPHA0, 0
                continue
            # named at the first divergence: the later ones are its retries
            first = rollback.first or it
            retried = (f" (rolled back {rollback.count} times to a checkpoint with a smaller "
                       f"step, diverged again at iteration {it})" if rollback.count else "")
            if not finite:
                _check(math.nan, stage, first, history[-1][1], "a vertex position", retried)
            _check(residual, stage, first, history[-1][1], "the residual", retried)
            raise SolverError(f"solver diverged at stage {stage}, iteration {first}: residual "
                              f"{residual:.3g} grew from {start:.3g}{retried}")
        if it % CHECKPOINT_EVERY == 0:
            rollback.offer(x, residual)
        if residual < loose and met(residual, it):
            # Confirm with a fresh fold filter: a stale κ* must not pass for equilibrium.
            force = problem.force(x, True)
            residual = kernels.max_norm_rows(force, fixed) / scale
            converged = met(residual, it)
        if tracker.update(x, residual, it):
            stalled = True
            break
        if it % 50 == 0:
            history.append((it, residual))
            if progress is not None:
                progress(stage, it, residual)
    history.append((it, residual))
    x, residual, best_iteration = tracker.hand_over(x, residual, stalled)
    _check(float(np.sum(x)), stage, it, residual, "a vertex position")
    if not converged and not allow_unconverged:
        raise SolverError(f"solver did not converge at stage {stage}: residual {residual:.3g} "
                          f"> tolerance {tolerance:.3g} after {it} iterations "
                          "(raise solver.max_iterations, or set solver.allow_unconverged)")
    fire = (FireState(dt, alpha, n_pos, v) if method == "fire" and best_iteration is None
            else None)
    return RelaxOutcome(x, it, residual, converged, history, time.perf_counter() - t0,
                        stalled, best_iteration, storm.count, storm.dt_max, rollback.count, fire)


def _barrier_layer(problem: Any) -> Any:
    """The self-contact layer of ``problem`` whose barrier FIRE weighs by its normals
    (BARRIER_TENSOR), or None."""
    if not BARRIER_TENSOR:
        return None
    sc = getattr(getattr(problem, "level", None), "self_contact", None)
    return sc if sc is not None and getattr(sc, "barrier", False) else None


def _directional(problem: Any) -> Any:
    """The self-contact layer of ``problem`` whose barrier caps steps by its directional gaps
    (contact_barrier.DIRECTIONAL), or None."""
    sc = getattr(getattr(problem, "level", None), "self_contact", None)
    if sc is None or not getattr(sc, "barrier", False) or not contact_barrier.DIRECTIONAL:
        return None
    return sc


def barrier_drive(sc: Any, force: np.ndarray, inv_mass: np.ndarray) -> np.ndarray:
    """``force`` (n,3), or a copy in which each vertex the self-contact barrier of ``sc``
    stiffens has F_i replaced by m_i M_i⁻¹ F_i (BARRIER_TENSOR), so that FIRE's a = F/m is
    M_i⁻¹ F_i there: the scalar mass m_i = 1/inv_mass_i less the barrier's b_i along the
    contact, m_i along its normals' stiffness B_i (``sc.barrier_tensor``, (n,6))."""
    if not sc.barrier_vertices:
        return force
    tensor = getattr(sc, "barrier_tensor", None)
    if tensor is None:
        return force
    idx = np.flatnonzero(sc.barrier_diag)
    m = 1.0 / inv_mass[idx]
    # the mass without the barrier (problem.StageProblem added b_i to it); never below a
    # millionth of the mass, were it not there
    base = np.maximum(m - sc.barrier_diag[idx], 1e-6 * m)
    t = tensor[idx]
    mat = np.empty((len(idx), 3, 3))
    mat[:, 0, 0], mat[:, 1, 1], mat[:, 2, 2] = t[:, 0] + base, t[:, 1] + base, t[:, 2] + base
    mat[:, 0, 1] = mat[:, 1, 0] = t[:, 3]
    mat[:, 0, 2] = mat[:, 2, 0] = t[:, 4]
    mat[:, 1, 2] = mat[:, 2, 1] = t[:, 5]
    out = force.copy()
    out[idx] = np.linalg.solve(mat, force[idx][:, :, None])[:, :, 0] * m[:, None]
    return out


class _Rollback:
    """The last sane state of a FIRE relaxation, to return to when a step diverges."""

    def __init__(self, x: np.ndarray, residual: float) -> None:
        self.x = x.copy()
        self.best = residual
        self.count = 0
        self.first = 0      # the iteration of the first divergence

    @property
    def left(self) -> bool:
        return self.count < ROLLBACKS

    def offer(self, x: np.ndarray, residual: float) -> None:
        self.best = min(self.best, residual)
        if residual <= CHECKPOINT_SANE * self.best:
            self.x[:] = x

    def restore(self, problem: Any, fixed: np.ndarray, scale: float, it: int
                ) -> tuple[np.ndarray, np.ndarray, float]:
        """The checkpoint, its force with a fresh filter (and masses), and its residual."""
        self.count += 1
        self.first = self.first or it
        x = self.x.copy()
        force = problem.force(x, True)
        return x, force, kernels.max_norm_rows(force, fixed) / scale


class _RestartStorm:
    """FIRE's step limit of one relaxation, lowered in restart storms (RESTART_LIMIT)."""

    def __init__(self) -> None:
        self.dt_max = FIRE_DT_MAX
        self.count = 0
        self._recent: deque[int] = deque()

    def restart(self, it: int) -> float:
        """Record a restart at iteration ``it``; returns the (possibly lowered) dt_max."""
        self.count += 1
        if RESTART_LIMIT is None:
            return self.dt_max
        recent = self._recent
        recent.append(it)
        while recent[0] <= it - RESTART_WINDOW:
            recent.popleft()
        if len(recent) >= RESTART_LIMIT and self.dt_max > DT_MAX_FLOOR:
            self.dt_max = max(DT_MAX_FLOOR, self.dt_max * DT_MAX_SHRINK)
            recent.clear()     # the next lowering needs a storm at the new limit
        return self.dt_max
