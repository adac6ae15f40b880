"""A whole FIRE relaxation on drjit arrays (``solver.backend = "drjit"``, issue #15).

:func:`relax_device` is :func:`foldgen.solver.relax.relax` with the positions, velocities,
forces and masses kept on the device: each iteration is the force kernels of backend_drjit.py,
the FIRE power and update, the step cap and the pin / axis / plane constraints, all as drjit
arrays; the host sees three sums and the residual per iteration (the FIRE branch and the
stopping test need them) and, every ``filter_every`` iterations, κ and C_a for the fold
filter, whose LU solve stays on the host (scipy). Same constants, same branches, same stall,
divergence and convergence rules as relax.py; the sums run in drjit's order, not numba's, so
the path agrees with the numba one to round-off per step, not bit for bit.

lbfgs.relax_stage (what the schedule calls) dispatches drjit stages to :func:`relax_device`;
:func:`relax_stage_on_host` is the host loop the benchmark's and test's "host API" rows use.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import numpy.typing as npt

from foldgen.errors import SolverError
from foldgen.solver import relax as host_relax
from foldgen.solver.backend_drjit import DeviceCSR, DrjitForceModel, to_numpy
from foldgen.solver.relax import (DIVERGENCE_FACTOR, EXPLICIT_DAMPING, EXPLICIT_DT,
                                  FIRE_ALPHA0, FIRE_DT_MAX, FIRE_DT_START, FIRE_F_ALPHA,
                                  FIRE_F_DEC, FIRE_F_INC, FIRE_N_DELAY, STALL_FACTOR,
                                  RelaxOutcome, _check)

if TYPE_CHECKING:
    from foldgen.solver.problem import StageProblem


class DeviceStage:
    """What one relaxation of a :class:`StageProblem` needs on the device.

    Parameters
    ----------
    problem : StageProblem
        Its model must be a :class:`DrjitForceModel`; its level's constraints (pins, axis,
        plane), foundation and the problem's settle bending are copied to the device.
    """

    def __init__(self, problem: StageProblem) -> None:
        model = problem.model
        if not isinstance(model, DrjitForceModel):
            raise SolverError("relax_device needs a stage built with solver.backend = 'drjit'")
        self.problem, self.model, self.level = problem, model, problem.level
        k = model.kernels
        self.dr, self.t, self.k = k.dr, k.t, k
        t, n = self.t, k.n
        self.free = t.bool(np.asarray(problem.free, bool))
        self.inv_mass = t.float(np.asarray(problem.inv_mass, np.float64))
        self.membrane_diag = t.float(np.asarray(problem._membrane_diag, np.float64))
        self.step_cap = t.float(np.asarray(self.level.step_cap, np.float64))
        self.extra_diag = np.zeros(n)
        self.bending = None
        if problem.bending is not None:
            b = problem.bending
            self.bending = (DeviceCSR(b.laplacian, t), DeviceCSR(b._lt, t), t.vec(b.reference),
                            t.float(np.asarray(b.weight, np.float64)))
            self.extra_diag += b.diag
        self.foundation = None
        if self.level.foundation is not None:
            f = self.level.foundation
            self.foundation = (t.vec(f.base), t.vec(f.normal), t.float(f.diag))
            self.extra_diag += f.diag
        self.extra = t.float(self.extra_diag)
        self._constraints(self.level.constraints, n)
        self.kstar = self.coef = None
        self.x_prev: Any = None

    def _constraints(self, cons: Any, n: int) -> None:
        """Per-vertex kind (0 free, 1 axis, 2 plane, 3 fixed), direction and rest position."""
        t = self.t
        self.kind = None
        if cons is None:
            return
        kind = np.zeros(n, dtype=np.uint32)
        direction = np.zeros((n, 3))
        kind[cons._axis_index] = 1
        direction[cons._axis_index] = cons._axis_dir
        kind[cons._plane_index] = 2
        direction[cons._plane_index] = cons._plane_normal
        kind[cons._fixed_index] = 3
        self.kind = t.index(kind)
        self.direction = t.vec(direction)
        self.rest = t.vec(cons.rest_positions)

    def project(self, d: Any) -> Any:
        """Constraints.project_displacement of an Array3 (forces, velocities)."""
        if self.kind is None:
            return d
        dr, a = self.dr, self.direction
        along = (d.x * a.x + d.y * a.y + d.z * a.z)
        out = dr.select(self.kind == 1, a * along, dr.select(self.kind == 2, d - a * along, d))
        return dr.select(self.kind == 3, 0.0, out)

    def apply(self, x: Any) -> Any:
        """Constraints.apply on positions (Array3)."""
        if self.kind is None:
            return x
        dr, a, r = self.dr, self.direction, self.rest
        d = x - r
        along = (d.x * a.x + d.y * a.y + d.z * a.z)
        out = dr.select(self.kind == 1, r + a * along,
                        dr.select(self.kind == 2, x - a * along, x))
        return dr.select(self.kind == 3, r, out)

    def force(self, x: Any, refresh: bool) -> Any:
        """StageProblem.force on the device (Array3 in, Array3 out)."""
        dr, t, k, level, model = self.dr, self.t, self.k, self.level, self.model
        problem = self.problem
        self.x_prev = x
        geom = k.geometry(x, energy=False)
        if refresh or level.kstar is None or self.coef is None:
            dr.eval(geom.kappa, geom.compression, geom.weight_sum)
            dr.sync_thread()        # the geometry's kernels are not the filter's time
            tic = time.perf_counter()
            ca = to_numpy(geom.compression)
            if refresh or level.kstar is None:
                level.kstar = level.filter.apply(to_numpy(geom.kappa)
                                                 - model.rest.vertex_kappa0)
                problem.drive = model.fold_drive(level.kstar, ca)
            elif problem.drive is None:
                problem.drive = model.fold_drive(level.kstar, ca)
            self.kstar = t.float(level.kstar)
            self.coef = t.float(model.drive_coefficient(problem.drive))
            level.filter_seconds += time.perf_counter() - tic
            if refresh or self.inv_mass is None:
                self._update_mass(geom)
        f = k.total(geom, self.kstar, self.coef, model.curv_coef)
        if self.bending is not None:
            lap, lap_t, ref, weight = self.bending
            f = f - lap_t.matvec(weight * (lap.matvec(x) - ref))
        if self.foundation is not None:
            base, normal, diag = self.foundation
            d = x - base
            f = f - normal * (diag * (d.x * normal.x + d.y * normal.y + d.z * normal.z))
        f = self.project(f)
        dr.eval(f)
        return f

    def _update_mass(self, geom: Any) -> None:
        """StageProblem._update_mass: stretch and curvature stiffen the FIRE masses."""
        dr = self.dr
        md = self.membrane_diag
        stretch = dr.maximum(1.0, 1.5 * (1.0 - geom.compression) - 0.5)
        diag = md * stretch + 0.5 * self.model.curv_coef * geom.weight_sum + self.extra
        self.inv_mass = 1.0 / dr.maximum(diag, md)
        dr.eval(self.inv_mass)

    def after_step(self, x: Any, v: Any) -> tuple[Any, Any]:
        """StageProblem.after_step: the step cap, then the constraints (positions and v)."""
        dr = self.dr
        if self.x_prev is not None:
            d = x - self.x_prev
            step = dr.sqrt(d.x * d.x + d.y * d.y + d.z * d.z)
            over = step > self.step_cap
            shrink = dr.select(over, self.step_cap / dr.select(over, step, 1.0), 1.0)
            x = dr.select(over, self.x_prev + d * shrink, x)
            v = dr.select(over, v * shrink, v)
        return self.apply(x), self.project(v)

    def measure(self, f: Any, x: Any, v: Any) -> tuple[float, ...]:
        """(max free |F|, Σ x, F·v, |v|², |F/m|²) in one synchronisation: the residual, the
        finiteness test and the next FIRE step's power (kernels.fire_power)."""
        dr = self.dr
        a = f * self.inv_mass
        sums = (dr.max(dr.select(self.free, f.x * f.x + f.y * f.y + f.z * f.z, 0.0)),
                dr.sum(x.x + x.y + x.z), dr.sum(f.x * v.x + f.y * v.y + f.z * v.z),
                dr.sum(v.x * v.x + v.y * v.y + v.z * v.z),
                dr.sum(a.x * a.x + a.y * a.y + a.z * a.z))
        dr.eval(*sums)
        out = [float(s.numpy()[0]) for s in sums]
        out[0] = math.sqrt(out[0])
        return tuple(out)


class _FireControl:
    """FIRE's scalar state of one relaxation (relax.py's constants and branches): from the
    power F·v, |v|² and |a|² of a step, the half step back on a restart and the velocity
    mixing v <- c_v v + c_a a + dt a."""

    def __init__(self) -> None:
        self.dt, self.alpha, self.n_pos = FIRE_DT_START, FIRE_ALPHA0, 0
        self.storm = _storm()

    def advance(self, power: float, vv: float, aa: float, it: int
                ) -> tuple[float | None, float, float, float]:
        """(step back along v or None, c_v, c_a, dt) for iteration ``it``."""
        back = None
        if power > 0.0:
            self.n_pos += 1
            if self.n_pos > FIRE_N_DELAY:
                self.dt = min(self.dt * FIRE_F_INC, self.storm.dt_max)
                self.alpha *= FIRE_F_ALPHA
            mix = self.alpha
        else:            # restart: half a step back (FIRE 2.0), velocity zeroed
            self.n_pos = 0
            self.dt = min(self.dt * FIRE_F_DEC, self.storm.restart(it))
            self.alpha = FIRE_ALPHA0
            back, vv, mix = 0.5 * self.dt, 0.0, 0.0
        kscale = math.sqrt(vv / aa) if aa > 0.0 else 0.0
        return back, 1.0 - mix, mix * kscale, self.dt


def _record(tracker: _Tracker, x: Any, residual: float, it: int, history: list,
            progress: Callable[..., Any] | None, stage: int) -> bool:
    """One iteration's bookkeeping as relax.py keeps it: the stall test (True: stalled), the
    curve and the progress call every 50 iterations."""
    if tracker.update(x, residual, it):
        return True
    if it % 50 == 0:
        history.append((it, residual))
        if progress is not None:
            progress(stage, it, residual)
    return False


def _diverged(residual: float, start: float, stage: int, it: int) -> None:
    """relax.py's divergence rule: SolverError past DIVERGENCE_FACTOR × the start (and > 1)."""
    if residual > DIVERGENCE_FACTOR * start and residual > 1.0:
        raise SolverError(f"solver diverged at stage {stage}, iteration {it} (drjit): "
                          f"residual {residual:.3g} grew from {start:.3g}")


class _FixedStep:
    """FIRE's step limit where relax.py has no restart-storm rule: FIRE_DT_MAX."""

    def __init__(self) -> None:
        self.dt_max, self.count = FIRE_DT_MAX, 0

    def restart(self, it: int) -> float:
        self.count += 1
        return self.dt_max


def _storm() -> Any:
    """relax.py's step-limit rule of one relaxation (restart storms, #12), so both loops
    take the same branches."""
    return getattr(host_relax, "_RestartStorm", _FixedStep)()


class _Tracker:
    """relax.StallTracker on device positions."""

    def __init__(self, x: Any, residual: float, window: int | None, dr: Any) -> None:
        self.window, self.dr = window, dr
        self.best, self.best_it = residual, 0
        self.x = dr.copy(x) if window is not None else None
        self.residual: float = residual if window is not None else math.inf
        self.iteration: int | None = 0 if window is not None else None

    def update(self, x: Any, residual: float, it: int) -> bool:
        if self.x is not None and residual < self.residual:
            self.x = self.dr.copy(x)
            self.residual, self.iteration = residual, it
        if residual < STALL_FACTOR * self.best:
            self.best, self.best_it = residual, it
            return False
        return self.window is not None and it - self.best_it >= self.window


def relax_device(problem: StageProblem, x0: npt.ArrayLike, *, tolerance: float,
                 max_iterations: int, allow_unconverged: bool = False, method: str = "fire",
                 stage: int = 1, filter_every: int = 5, progress: Callable[..., Any] | None = None,
                 stall_window: int | None = None) -> RelaxOutcome:
    """relax.relax of a drjit stage with its state on the device (module docstring).

    Parameters and result as :func:`foldgen.solver.relax.relax`: ``x0`` (n,3), a
    RelaxOutcome whose ``positions`` are (n,3) numpy; it also carries ``method`` and
    ``backend`` ("drjit-llvm" / "drjit-cuda"). Raises SolverError on NaN or divergence, and
    when unconverged and not allowed.
    """
    if method not in ("fire", "explicit"):
        raise SolverError(f"solver.method must be 'fire' or 'explicit'; received {method!r}")
    t0 = time.perf_counter()
    ds = DeviceStage(problem)
    dr, t = ds.dr, ds.t
    with dr.scoped_set_flag(dr.JitFlag.FastMath, False):
        return _relax_device(ds, problem, x0, tolerance=tolerance,
                             max_iterations=max_iterations,
                             allow_unconverged=allow_unconverged, method=method, stage=stage,
                             filter_every=filter_every, progress=progress,
                             stall_window=stall_window, t0=t0)


def _relax_device(ds: DeviceStage, problem: StageProblem, x0: npt.ArrayLike, *,
                  tolerance: float, max_iterations: int, allow_unconverged: bool, method: str,
                  stage: int, filter_every: int, progress: Callable[..., Any] | None,
                  stall_window: int | None, t0: float) -> RelaxOutcome:
    """The body of :func:`relax_device`, with drjit's fast-math flag off."""
    dr, t = ds.dr, ds.t
    scale = problem.force_scale
    x = t.vec(np.asarray(x0, dtype=np.float64))
    v = dr.zeros(t.Vec, ds.k.n)
    force = ds.force(x, True)
    m = ds.measure(force, x, v)
    residual = m[0] / scale
    start = max(residual, 1e-30)
    history = [(0, residual)]
    fire = _FireControl()
    it = 0
    converged = residual < tolerance
    stalled = False
    tracker = _Tracker(x, residual, stall_window, dr)
    while not converged and it < max_iterations:
        it += 1
        a = force * ds.inv_mass
        # opaque scalars: literals would make every new dt a new kernel to compile
        if method == "fire":
            back, c_v, c_a, c_dt = fire.advance(m[2], m[3], m[4], it)
            if back is not None:
                x = x - dr.opaque(t.Float, back) * v
                v = dr.zeros(t.Vec, ds.k.n)
            c_v, c_a, c_dt = (dr.opaque(t.Float, c) for c in (c_v, c_a, c_dt))
            v = c_v * v + c_a * a + c_dt * a
        else:
            c_dt = EXPLICIT_DT
            v = (1.0 - EXPLICIT_DAMPING) * v + c_dt * a
        x, v = ds.after_step(x + c_dt * v, v)
        dr.eval(x, v)
        force = ds.force(x, it % filter_every == 0)
        m = ds.measure(force, x, v)         # one synchronisation per iteration
        _check(m[1], stage, it, history[-1][1], "a vertex position")
        residual = m[0] / scale
        _check(residual, stage, it, history[-1][1], "the residual")
        _diverged(residual, start, stage, it)
        if residual < tolerance:
            # Confirm with a fresh fold filter: a stale κ* must not pass for equilibrium.
            force = ds.force(x, True)
            m = ds.measure(force, x, v)
            residual = m[0] / scale
            converged = residual < tolerance
        stalled = _record(tracker, x, residual, it, history, progress, stage)
        if stalled:
            break
    history.append((it, residual))
    best_iteration = None
    if stalled and tracker.residual < residual:
        x, residual, best_iteration = tracker.x, tracker.residual, tracker.iteration
    positions = to_numpy(x)
    _check(float(np.sum(positions)), stage, it, residual, "a vertex position")
    if not converged and not allow_unconverged:
        raise SolverError(f"solver did not converge at stage {stage} (drjit): residual "
                          f"{residual:.3g} > tolerance {tolerance:.3g} after {it} iterations "
                          "(raise solver.max_iterations, or set solver.allow_unconverged)")
    # the host-side problem sees the device's last masses (a later host relaxation goes on)
    problem.inv_mass[:] = to_numpy(ds.inv_mass)
    out = RelaxOutcome(positions, it, residual, converged, history, time.perf_counter() - t0,
                       stalled, best_iteration)
    for name, value in (("restarts", fire.storm.count), ("dt_max", fire.storm.dt_max)):
        if hasattr(out, name):
            setattr(out, name, value)
    cast(Any, out).method = method
    cast(Any, out).backend = cast(DrjitForceModel, problem.model).device
    return out


def relax_stage_on_host(problem: StageProblem, x: np.ndarray, *, method: str, lagged: bool,
                        proximal: float, stall_window: int | None = None,
                        **kw: Any) -> RelaxOutcome:
    """A stage relaxed by relax.py's host loop whatever its backend: for a drjit stage, the
    drjit forces with positions and forces copied every iteration (the benchmark's and the
    test's "host API" path; lbfgs.relax_stage keeps a drjit stage on the device)."""
    out = host_relax.relax(problem, x, method=method, stall_window=stall_window, **kw)
    cast(Any, out).method = method
    return out
