"""Equilibrium by minimisation: preconditioned L-BFGS with a backtracking line search
(Nocedal & Wright 2006, Alg. 7.4 and 3.1), on the frozen energies of energy.py.

Every accepted step decreases the frozen energy E_k (Armijo condition), so within one frozen
energy the search cannot cycle or diverge; the fold filter is refreshed every
``refresh_every`` iterations (a new E_k, differing from the last by a linear term and the
centre of H_S, so the curvature pairs stay valid and are kept). The residual is the stage's
(relax.py): it is read from the true total force, i.e. at a refresh, where −∇E_k = F.

Per-vertex step cap: no vertex moves more than ``step_cap`` (n,) in one step (half the
self-contact thickness when self-contact is on, so no vertex tunnels through the layer; half
an edge otherwise: a trust region against inverted triangles, which the membrane does not
resist), nor, with the self-contact barrier, GAP_FRACTION (0.45) of its smallest contact gap at
the current point (``step_limit``; contact_barrier.py), so no step closes a listed pair.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import numpy.typing as npt

from foldgen.errors import SolverError
from foldgen.solver import kernels
from foldgen.solver.energy import StageEnergy
from foldgen.solver.relax import DIVERGENCE_FACTOR, RelaxOutcome, StallTracker, _check, relax

if TYPE_CHECKING:
    from foldgen.solver.problem import StageProblem

MEMORY = 8
ARMIJO = 1e-4
MAX_BACKTRACKS = 20
# Energies are sums over ~1e5 terms: a decrease below this fraction of |E| is round-off, and
# a step that raises E by less is accepted (the approximate Armijo test of Hager & Zhang).
ENERGY_ROUNDOFF = 1e-12
# The Gauss–Newton preconditioner is rebuilt at the current state this often (iterations).
REFACTOR_EVERY = 20


def minimise(energy: StageEnergy, x0: npt.ArrayLike, *, tolerance: float, max_iterations: int,
             step_cap: npt.ArrayLike, allow_unconverged: bool = False, stage: int = 1,
             refresh_every: int = 5, progress: Callable[..., Any] | None = None,
             stall_window: int | None = None,
             after_step: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
             step_limit: Callable[[], np.ndarray] | None = None,
             approach: Callable[[np.ndarray, np.ndarray], float] | None = None
             ) -> RelaxOutcome:
    """Minimise the frozen energies of ``energy`` (a :class:`energy.StageEnergy`) from ``x0``
    (n,3) until the residual is below ``tolerance``; same contract as :func:`relax.relax`
    (a :class:`RelaxOutcome`; SolverError on divergence, or when unconverged and not allowed).
    ``after_step(x, v) -> x`` applies colliders and constraints to a trial point.
    ``step_limit() -> (n,)``: the step cap at the point of the last evaluation (the static
    ``step_cap`` and the self-contact gaps, problem.StageProblem.step_cap), taken at each
    accepted point, since the line search's trials evaluate elsewhere. ``approach(x, y) ->
    float``: the largest ratio of contact_barrier.approach_ratio over the step x → y (the
    directional gaps at the point of the last evaluation, x); the step is shrunk below it
    too."""
    t0 = time.perf_counter()
    x = np.array(x0, dtype=np.float64, copy=True)
    fixed = energy.fixed
    scale = energy.force_scale
    cap = np.asarray(step_cap, dtype=np.float64)
    e, f = energy.evaluate(x)
    cap_x = cap if step_limit is None else step_limit()
    residual = kernels.max_norm_rows(f, fixed) / scale
    start = max(residual, 1e-30)
    history = [(0, residual)]
    mem_s: list[np.ndarray]
    mem_y: list[np.ndarray]
    mem_rho: list[float]
    mem_s, mem_y, mem_rho = [], [], []
    it, fresh, converged = 0, True, residual < tolerance
    stalled = False
    tracker = StallTracker(x, residual, stall_window)
    failures = 0
    evaluations = 1
    while not converged and it < max_iterations:
        it += 1
        if it % REFACTOR_EVERY == 0 and hasattr(energy, "refactor"):
            energy.refactor(x)
        g = -f
        d = _two_loop(g, mem_s, mem_y, mem_rho, energy)
        d = energy.project(d)
        gd = float(np.sum(g * d))
        if not gd < 0.0:
            mem_s.clear(), mem_y.clear(), mem_rho.clear()  # type: ignore[func-returns-value]
            d = energy.project(-energy.precondition(g))
            gd = float(np.sum(g * d))
        step = np.sqrt(np.einsum("nc,nc->n", d, d))
        over = float(np.max(step / cap_x)) if len(step) else 0.0
        if approach is not None:
            over = max(over, approach(x, x + d))
        alpha = 1.0 if over <= 1.0 else 1.0 / over
        accepted = False
        for _ in range(MAX_BACKTRACKS):
            xt = x + alpha * d
            if after_step is not None:
                xt = after_step(xt, alpha * d)
            et, ft = energy.evaluate(xt)
            evaluations += 1
            if not math.isfinite(et):
                alpha *= 0.25
                continue
            if et <= e + ARMIJO * alpha * gd + ENERGY_ROUNDOFF * abs(e):
                accepted = True
                break
            # Minimum of the quadratic through e, gd and et, kept within [0.1, 0.5] α.
            denom = 2.0 * (et - e - gd * alpha)
            trial = -gd * alpha * alpha / denom if denom > 0 else 0.5 * alpha
            alpha = min(max(trial, 0.1 * alpha), 0.5 * alpha)
        if not accepted:
            failures += 1
            mem_s.clear(), mem_y.clear(), mem_rho.clear()  # type: ignore[func-returns-value]
            if failures >= 3:
                # No descent even along −P⁻¹g: x is a minimum of E_k to round-off.
                if energy.lagged:
                    energy.refresh(x)
                    e, f = energy.evaluate(x)
                    fresh = True
                    residual = kernels.max_norm_rows(f, fixed) / scale
                    converged = residual < tolerance
                stalled = not converged
                break
            continue
        failures = 0
        s = (xt - x).ravel()
        y = (f - ft).ravel()
        sy = float(np.dot(s, y))
        if sy > 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(y)):
            mem_s.append(s), mem_y.append(y), mem_rho.append(1.0 / sy)  # type: ignore[func-returns-value]
            if len(mem_s) > MEMORY:
                mem_s.pop(0), mem_y.pop(0), mem_rho.pop(0)
        x, e, f = xt, et, ft
        if step_limit is not None:
            cap_x = step_limit()            # the last evaluation was at xt
        fresh = False
        if energy.lagged and it % refresh_every == 0:
            energy.refresh(x)
            e, f = energy.evaluate(x)
            evaluations += 1
            fresh = True
        residual = kernels.max_norm_rows(f, fixed) / scale
        _check(residual, stage, it, history[-1][1], "the residual")
        _check(float(np.sum(x)), stage, it, history[-1][1], "a vertex position")
        if residual > DIVERGENCE_FACTOR * start and residual > 1.0:
            raise SolverError(f"solver diverged at stage {stage}, iteration {it}: residual "
                              f"{residual:.3g} grew from {start:.3g}")
        if residual < tolerance and not fresh and energy.lagged:
            # A stale κ* must not pass for equilibrium: confirm with a fresh filter.
            energy.refresh(x)
            e, f = energy.evaluate(x)
            evaluations += 1
            fresh = True
            residual = kernels.max_norm_rows(f, fixed) / scale
        converged = residual < tolerance
        if (fresh or not energy.lagged) and tracker.update(x, residual, it):
            stalled = True
            break
        if it % 10 == 0:
            history.append((it, residual))
            if progress is not None and it % 50 == 0:
                progress(stage, it, residual)
    history.append((it, residual))
    x, residual, best_iteration = tracker.hand_over(x, residual, stalled)
    if not converged and not allow_unconverged:
        raise SolverError(f"solver did not converge at stage {stage}: residual {residual:.3g} "
                          f"> tolerance {tolerance:.3g} after {it} iterations "
                          "(raise solver.max_iterations, or set solver.allow_unconverged)")
    out = RelaxOutcome(x, it, residual, converged, history, time.perf_counter() - t0, stalled,
                       best_iteration)
    cast(Any, out).evaluations = evaluations     # not a RelaxOutcome field: L-BFGS only
    return out


def _two_loop(g, mem_s, mem_y, mem_rho, energy):
    """−H g by the L-BFGS two-loop recursion with H0 = γ P⁻¹ (γ = sᵀy / yᵀP⁻¹y of the newest
    pair: P carries the right relative stiffness per vertex, γ its overall scale)."""
    shape = g.shape
    q = g.ravel().copy()
    alphas = []
    for s, y, rho in zip(reversed(mem_s), reversed(mem_y), reversed(mem_rho)):
        a = rho * float(np.dot(s, q))
        alphas.append(a)
        q -= a * y
    r = energy.precondition(q.reshape(shape)).ravel()
    if mem_s:
        py = energy.precondition(mem_y[-1].reshape(shape)).ravel()
        gamma = float(np.dot(mem_s[-1], mem_y[-1])) / max(float(np.dot(mem_y[-1], py)), 1e-300)
        r *= gamma
    for (s, y, rho), a in zip(zip(mem_s, mem_y, mem_rho), reversed(alphas)):
        b = rho * float(np.dot(y, r))
        r += (a - b) * s
    return -r.reshape(shape)


# L-BFGS iterations without a 30 % fall of the residual before a fold phase hands over (FIRE:
# 1,000 iterations; an L-BFGS iteration moves much further).
STALL_WINDOW = 200


def relax_stage(problem: StageProblem, x: np.ndarray, *, method: str, lagged: bool,
                proximal: float, stall_window: int | None = None, **kw: Any) -> RelaxOutcome:
    """One relaxation of a stage by ``method``: "fire"/"explicit" (relax.relax, on forces) or
    "lbfgs" (:func:`minimise` on the frozen energies of ``problem``; ``lagged``: the stage has
    a fold drive to freeze; ``proximal``: β of H_S). Keyword arguments as relax.relax."""
    if method == "lbfgs" and lagged:
        # The fold drive has no energy, and the lagged continuation of energy.py does not
        # converge the fold phases (docs/solver.md, "Equilibrium by minimisation"): they stay
        # FIRE relaxations of the force field.
        method = "fire"
    if method != "lbfgs" and getattr(problem.model, "backend", None) == "drjit":
        # The whole relaxation on the drjit device (docs/backends.md), not drjit forces under
        # the host loop, which copies the state every iteration.
        from foldgen.solver.backend_drjit_relax import relax_device

        handover = kw.pop("handover", None)
        kw.pop("early_stall", None)     # the device loop keeps the full stall window
        kw.pop("stall_folded", None)    # ... and hands over its lowest-residual state
        if handover is None:
            return relax_device(problem, x, method=method, stall_window=stall_window, **kw)
        return _device_handover(relax_device, handover, problem, x, method=method,
                                stall_window=stall_window, **kw)
    if method != "lbfgs":
        out = relax(problem, x, method=method, stall_window=stall_window, **kw)
        cast(Any, out).method = method
        return out
    level = problem.level
    kw.pop("filter_every", None)
    # a loose hand-over and an early stall are a fold phase's, and fold phases are FIRE
    # relaxations (above)
    kw.pop("handover", None)
    kw.pop("early_stall", None)
    kw.pop("stall_folded", None)
    # The FIRE step limiter of after_step measures from the last force evaluation, which
    # minimise does not make: its own step cap (below) does that job.
    problem._x_prev = None
    energy = StageEnergy(problem, x, lagged=lagged, proximal=proximal)
    cap = level.step_cap
    window = None if stall_window is None else STALL_WINDOW
    kw.setdefault("refresh_every", 5)
    out = minimise(energy, x, step_cap=cap, stall_window=window,
                   after_step=problem.after_step, step_limit=problem.step_cap,
                   approach=_approach_of(level.self_contact), **kw)
    cast(Any, out).method = "lbfgs"
    return out


def _approach_of(layer: Any) -> Callable[[np.ndarray, np.ndarray], float] | None:
    """minimise's ``approach`` for the self-contact ``layer`` (or None): the directional gaps
    of its barrier (contact_barrier.DIRECTIONAL), None without them."""
    from foldgen.solver import contact_barrier

    if layer is None or not getattr(layer, "barrier", False) or not contact_barrier.DIRECTIONAL:
        return None

    def approach(x: np.ndarray, y: np.ndarray) -> float:
        ratio = contact_barrier.approach_ratio(layer, x, y)
        return 0.0 if ratio is None else float(ratio.max())

    return approach


def _device_handover(relax_device: Callable[..., RelaxOutcome], handover: Any,
                     problem: StageProblem, x: np.ndarray, **kw: Any) -> RelaxOutcome:
    """The guarded loose hand-over (staging.FoldHandover) of a drjit relaxation, whose loop
    runs on the device and cannot ask the guard: relax to the loose tolerance, and when that
    ended before the guard is armed (a flat start), go on to the stage's own tolerance."""
    tolerance, budget = kw.pop("tolerance"), kw.pop("max_iterations")
    first = relax_device(problem, x, tolerance=handover.tolerance, max_iterations=budget, **kw)
    if (not first.converged or first.residual < tolerance
            or handover.ready(first.positions, first.iterations)):
        return first
    rest = relax_device(problem, first.positions, tolerance=tolerance,
                        max_iterations=max(1, budget - first.iterations), **kw)
    rest.history = first.history + [(it + first.iterations, r) for it, r in rest.history]
    rest.iterations += first.iterations
    rest.seconds += first.seconds
    rest.restarts += first.restarts
    return rest
