"""drjit solver backend against numba (issue #15): per-iteration force cost, the fold filter's
solve (host LU against a drjit Jacobi-preconditioned CG), and a whole tarp solve.

    .venv/bin/python benchmarks/drjit_backend.py [--sizes 100 224] [--solve 100] [--reps 20]

Rows, for each size of benchmarks/solve.py's tarp (cells per side; 100 → 10,201 vertices,
224 → 50,625), measured in one run with the two backends interleaved (the machine is shared):

* ``force``: one force evaluation at a folded-looking state (geometry + total force):
  numba (kernels.py), drjit on the device (arrays stay there), drjit through the host API
  (numpy in and out, as relax.py's FIRE uses it);
* ``fire step``: one whole device FIRE iteration (force, reductions, update, step cap, pins)
  against relax.py's iteration with numba forces, from 200 iterations of each after a
  20-iteration warm-up (compilation);
* ``filter``: one fold-filter application: scipy's LU on the host (what both backends use)
  against a warm-started Jacobi-preconditioned CG on drjit to rtol 1e-4;
* ``solve``: the tarp of ``--solve`` cells to the default tolerance (self-contact off),
  numba against drjit with the whole relaxation on the device (lbfgs.relax_stage's dispatch
  to backend_drjit_relax.relax_device), with
  seconds, iterations, λ error and residual.

Prints the device, drjit's thread count, the CPU and the load. Figures: docs/backends.md.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
import time

import numpy as np

import foldgen  # noqa: F401  (points drjit at a libLLVM before it is imported)
from foldgen import metrics
from foldgen.solver import SolverParams, solve
from foldgen.solver.backend_drjit import DeviceCSR, DrjitForceModel, Types, device_backend
from foldgen.solver.constraints import Constraints, ConstraintSpec
from foldgen.solver.diffusion import BandPassFilter
from foldgen.solver.forces import ForceModel
from foldgen.solver.rest import RestModel

sys.path.insert(0, os.path.dirname(__file__))
from solve import cpu_model, tarp  # noqa: E402


def _ms(samples, cpu=None):
    out = f"{np.median(samples) * 1e3:8.2f} ms (min {np.min(samples) * 1e3:7.2f})"
    if cpu is not None:
        out += f", CPU {np.median(cpu) * 1e3:7.2f} ms"
    return out


def _timed(fn):
    """(wall, process CPU) seconds of one call; CPU counts drjit's worker threads too, and
    is what a loaded machine does not inflate."""
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


def _state(cells, seed=1):
    """The tarp's base mesh with its grown rest lengths and a wavy state near its folds."""
    v, f, rest, pins, lam = tarp(cells)
    rng = np.random.default_rng(seed)
    x = v.copy()
    x[:, 2] = 0.02 * np.sin(2 * np.pi * v[:, 0] / lam) + rng.normal(scale=0.05 / cells,
                                                                  size=len(v))
    return v, f, rest, pins, lam, x


def _models(v, f, rest_len, lam):
    rest = RestModel(v, f, rest_len)
    args = dict(stretch_stiffness=1.0, incompressibility=0.5, curvature_stiffness=1.0,
                pressure=1.0, vertex_wavelength=lam, vertex_bias=0.1)
    return ForceModel(rest, backend="numba", **args), DrjitForceModel(rest, **args)


def bench_force(cells, reps):
    v, f, rest_len, _, lam, x = _state(cells)
    numba, drjit = _models(v, f, rest_len, lam)
    t, k = drjit.types, drjit.kernels
    dr = k.dr
    kstar = np.random.default_rng(2).normal(size=len(v))
    drive = numba.fold_drive(kstar)
    xd, kd, cd = t.vec(x), t.float(kstar), t.float(drjit.drive_coefficient(drive))

    def run_numba():
        numba.total(numba.geometry(x), kstar, drive)

    def run_device():
        k.total(k.geometry(xd), kd, cd, drjit.curv_coef)
        dr.sync_thread()

    def run_host_api():
        drjit.total(drjit.geometry(x), kstar, drive)

    runs = {"numba": run_numba, "drjit device": run_device, "drjit host API": run_host_api}
    times = {name: ([], []) for name in runs}
    for fn in runs.values():
        fn()
        fn()
    for _ in range(reps):
        for name, fn in runs.items():
            wall, cpu = _timed(fn)
            times[name][0].append(wall)
            times[name][1].append(cpu)
    for name, (wall, cpu) in times.items():
        print(f"{len(v):>8} force      {name:<16} {_ms(wall, cpu)}")
    return times


def device_cg(matrix, rhs, x0, t, rtol=1e-4, max_iter=2000):
    """Jacobi-preconditioned CG on drjit for the fold filter's SPD system (measured only)."""
    import drjit as dr

    inv_diag = t.float(1.0 / matrix.diagonal())
    a = DeviceCSR(matrix, t)

    def matvec(u):      # DeviceCSR works on Array3: carry the scalar in x, zeros elsewhere
        zero = dr.zeros(t.Float, dr.width(u))
        return a.matvec(t.Vec(u, zero, zero)).x

    x = t.float(x0)
    b = t.float(rhs)
    r = b - matvec(x)
    z = inv_diag * r
    p = dr.copy(z)
    rz = float(dr.sum(r * z).numpy()[0])
    bnorm = float(dr.sqrt(dr.sum(b * b)).numpy()[0])
    for it in range(max_iter):
        if float(dr.sqrt(dr.sum(r * r)).numpy()[0]) <= rtol * bnorm:
            return x, it
        ap = matvec(p)
        alpha = rz / float(dr.sum(p * ap).numpy()[0])
        x = x + dr.opaque(t.Float, alpha) * p
        r = r - dr.opaque(t.Float, alpha) * ap
        z = inv_diag * r
        rz_new = float(dr.sum(r * z).numpy()[0])
        p = z + dr.opaque(t.Float, rz_new / rz) * p
        rz = rz_new
        dr.eval(x, r, p)
    return x, max_iter


def bench_filter(cells, reps):
    v, f, _, _, lam, x = _state(cells)
    d = np.tile([1.0, 0.0, 0.0], (len(v), 1))
    filt = BandPassFilter(v, f, d, lam, 0.1)
    numba, _ = _models(v, f, tarp(cells)[2], lam)
    kappa = numba.geometry(x).kappa
    t = Types.of()
    previous = filt.apply(kappa * 0.98)        # a warm start: the last refresh's κ*
    lu, cg, its = [], [], []
    for _ in range(max(3, reps // 4)):
        t0 = time.perf_counter()
        ref = filt.apply(kappa)
        lu.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        got, n = device_cg(filt.matrix, filt.mass * kappa, previous, t)
        got = got.numpy()
        cg.append(time.perf_counter() - t0)
        its.append(n)
    err = np.linalg.norm(got - ref) / np.linalg.norm(ref)
    print(f"{len(v):>8} filter     {'host LU':<16} {_ms(lu)}")
    print(f"{len(v):>8} filter     {'drjit PCG':<16} {_ms(cg)}  {its[-1]} iterations, "
          f"relative error {err:.1e} against the LU")


def bench_fire_step(cells, iterations=200):
    """Seconds per FIRE iteration, relax.py (numba) against relax_device, from the same start."""
    v, f, rest, pins, lam = tarp(cells)
    cons = Constraints(v, [ConstraintSpec("pin", pins)])
    out = {}
    # the second pass is the one printed: the first (20 iterations) compiles the numba and
    # most drjit kernels (a fresh solve still builds a dozen drjit variants, ~0.1 s each)
    for backend, count in (("numba", 20), ("drjit", 20), ("numba", iterations),
                           ("drjit", iterations)):
        params = SolverParams(backend=backend, self_contact=False, multilevel=0, settle=False,
                              stages=1, max_iterations=count, allow_unconverged=True)
        c0 = time.process_time()
        res = solve(v, f, rest, vertex_direction=np.tile([1.0, 0.0, 0.0], (len(v), 1)),
                    vertex_wavelength=lam, vertex_regularity=0.1, vertex_side=0.0,
                    params=params, constraints=cons)
        cpu = time.process_time() - c0
        h = res.history[-1]
        if backend not in out:
            out[backend] = None
            continue
        out[backend] = h["seconds"] / max(h["iterations"], 1)
        print(f"{len(v):>8} fire step  {backend:<16} {out[backend] * 1e3:8.2f} ms "
              f"({h['iterations']} iterations, filter every 5 included; whole call "
              f"{cpu:.2f} s CPU incl. setup)")
    return out


def bench_solve(cells):
    v, f, rest, pins, lam = tarp(cells)
    cons = Constraints(v, [ConstraintSpec("pin", pins)])
    for backend in ("numba", "drjit"):
        t0, c0 = time.perf_counter(), time.process_time()
        with contextlib.nullcontext():
            res = solve(v, f, rest, vertex_direction=np.tile([1.0, 0.0, 0.0], (len(v), 1)),
                        vertex_wavelength=lam,
                        vertex_regularity=0.1, vertex_side=0.0, constraints=cons,
                        params=SolverParams(backend=backend, self_contact=False))
        sec, cpu = time.perf_counter() - t0, time.process_time() - c0
        got = metrics.dominant_wavelength(v, f, res.vertex_position, direction=(1.0, 0.0, 0.0))
        print(f"{len(v):>8} solve      {backend:<16} {sec:8.2f} s (CPU {cpu:.2f} s)  "
              f"{res.iterations} iterations, "
              f"residual {res.residual:.2e}, converged {res.converged}, "
              f"λ error {got / lam - 1:+.1%}, filter {res.timings.get('filter', 0):.2f} s")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[100, 224],
                    help="tarp cells per side for the force / step / filter rows")
    ap.add_argument("--solve", type=int, default=100, help="cells of the whole solve (0: none)")
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--no-filter", action="store_true", help="skip the filter rows")
    ap.add_argument("--threads", type=int, default=None,
                    help="drjit's thread pool size (default: drjit's, one per core)")
    args = ap.parse_args(argv)
    import drjit as dr

    if args.threads is not None:
        dr.set_thread_count(args.threads)

    print(f"device drjit-{device_backend()}, drjit {dr.__version__}, "
          f"{dr.thread_count()} drjit threads; CPU {cpu_model()}, {os.cpu_count()} cores; "
          f"load {os.getloadavg()[0]:.1f} at the start")
    print(f"{'vertices':>8} {'row':<10} {'backend':<16} time")
    for cells in args.sizes:
        bench_force(cells, args.reps)
        bench_fire_step(cells)
        if not args.no_filter:
            bench_filter(cells, args.reps)
    if args.solve:
        bench_solve(args.solve)
    print(f"load {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
