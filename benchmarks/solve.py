"""Fold solver benchmark: the paper's 1 m tarp (left/right edges pinned, ×1.5 growth along x)
at ~10k, 50k and 200k vertices, λ = 8 edge lengths.

    .venv/bin/python benchmarks/solve.py [--sizes 100 224 448] [--multilevel auto|0] [--method fire]
    .venv/bin/python benchmarks/solve.py --sizes 100 224 --self-contact off --profile
    .venv/bin/python benchmarks/solve.py --sizes 224 --self-contact off --blender
    .venv/bin/python benchmarks/solve.py --sizes 632 --self-contact off --max-iterations 2000

Prints vertices, iterations, seconds (setup + relax), final residual and the wavelength error
measured by foldgen.metrics, the cost of an iteration (ms per fine-level iteration and that per
1,000 vertices, so linearity in the vertex count shows down the column; ms per coarse-level
iteration) and the iterations per level (coarse-to-fine). ``--max-iterations`` caps each relaxation
(SolverParams.max_iterations: coarse levels and settle rounds get the fractions SolverParams
gives them) and lets the solve stop unconverged: for the per-iteration cost of sizes too slow
to equilibrium (the row says "capped").
``--profile`` adds, after each row, where that solve's time went (benchmarks/solve_profile.py:
the numba kernels, the fold filter's solves and factorisation, the Python-level steps).
``--blender`` adds after each size the peer row of Blender 4.5's cloth modifier on the same
sheet (benchmarks/blender_cloth.py, run by ``.venv-interop/bin/python`` in a subprocess, as
``make test-interop`` builds it): seconds per frame, whether it settled, and each foldgen row
of that size as a number of Blender frames. Without that venv the row says so and the rest
runs. Figures for this machine are in docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from foldgen import metrics
from foldgen.solver import SolverParams, solve
from foldgen.solver.constraints import Constraints, ConstraintSpec
from foldgen.solver.hierarchy import unsubdivide
from foldgen.surface.primitives import grid
from foldgen.surface.topology import mesh_edges

try:                    # run as a script: benchmarks/ is on sys.path
    from solve_profile import SolveProfile
except ImportError:     # imported as benchmarks.solve
    from benchmarks.solve_profile import SolveProfile

# iteration_cost's figures as printed: key, format, width; and their column titles
# (ms: wall clock; cpu: this process's CPU time; per fine-level iteration unless "c": coarse)
COST_COLUMNS = (("ms", ".2f", 7), ("ms_1k", ".3f", 8), ("cpu", ".2f", 7), ("cpu_1k", ".3f", 9),
                ("ms_coarse", ".2f", 7), ("cpu_coarse", ".2f", 7))
COST_TITLES = ("ms/it", "ms/it/1k", "cpu ms", "cpu ms/1k", "ms/it c", "cpu c")

HERE = Path(__file__).resolve().parent
INTEROP_PYTHON = HERE.parent / ".venv-interop" / "bin" / "python"


def tarp(cells, per_wavelength=8, factor=1.5):
    surface = grid(edge_length=1.0 / cells, size=(1.0, 1.0))
    v, f = np.asarray(surface.vertices), np.asarray(surface.faces)
    edges, _ = mesh_edges(f)
    e = v[edges[:, 1]] - v[edges[:, 0]]
    length = np.linalg.norm(e, axis=1)
    cos = e[:, 0] / length
    rest = length * np.sqrt(1.0 + (factor**2 - 1.0) * cos**2)
    pins = surface.vertex_groups["left"] | surface.vertex_groups["right"]
    return v, f, rest, pins, per_wavelength / cells


def cpu_model():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def per_level(res):
    """'vertices:iterations' per level, coarsest first, e.g. '12769:1502 50625:310'."""
    out = {}
    for h in res.history:
        out[h.get("vertices", 0)] = out.get(h.get("vertices", 0), 0) + h["iterations"]
    return " ".join(f"{n}:{it}" for n, it in sorted(out.items()))


@contextlib.contextmanager
def cpu_per_relaxation():
    """CPU seconds of each relaxation of the solves inside, in call order: [(iterations, s)].

    Wraps ``foldgen.solver.schedule.relax_stage`` (called once per ``SolveResult.history``
    entry) for the duration; no solver code changed. CPU, because on this shared machine the
    wall clock per iteration moves with the other jobs' load and the process's CPU time less.
    """
    from foldgen.solver import schedule

    original = schedule.relax_stage
    calls = []

    def timed(*args, **kwargs):
        c = time.process_time()
        out = original(*args, **kwargs)
        calls.append((out.iterations, time.process_time() - c))
        return out

    schedule.relax_stage = timed
    try:
        yield calls
    finally:
        schedule.relax_stage = original


def iteration_cost(res, vertices, cpu_calls=()):
    """Cost of an iteration from ``res.history`` (relax time, setup excluded; level 0 is fine).

    Returns a dict: ``ms`` wall ms per fine iteration, ``ms_1k`` that per 1,000 vertices,
    ``cpu`` and ``cpu_1k`` the same in CPU time (None unless ``cpu_calls``, from
    :func:`cpu_per_relaxation`, pairs one to one with the history), ``ms_coarse`` and
    ``cpu_coarse`` per coarse iteration (None without a coarse level).
    """
    pairs = len(cpu_calls) == len(res.history) and all(
        it == h["iterations"] for (it, _), h in zip(cpu_calls, res.history))
    out = {}
    for key, fine in (("", True), ("_coarse", False)):
        rows = [(h, c) for h, c in zip(res.history, cpu_calls if pairs else [None] * len(
            res.history)) if (h["level"] == 0) == fine]
        it = sum(h["iterations"] for h, _ in rows)
        out["ms" + key] = 1e3 * sum(h["seconds"] for h, _ in rows) / it if it else None
        out["cpu" + key] = 1e3 * sum(c[1] for _, c in rows) / it if it and pairs else None
    per_k = vertices / 1e3
    out["ms_1k"] = out["ms"] / per_k if out["ms"] is not None else None
    out["cpu_1k"] = out["cpu"] / per_k if out["cpu"] is not None else None
    return out


def blender_row(cells, frames, python=INTEROP_PYTHON):
    """Blender's cloth on the tarp of ``cells`` (benchmarks/blender_cloth.py's JSON row) or a
    string saying why there is none (no interop venv, or the script failed)."""
    if not Path(python).exists():
        return (f"no Blender row: {python} not found (`make test-interop` builds the venv with "
                "bpy 4.5)")
    cmd = [str(python), str(HERE / "blender_cloth.py"), "--cells", str(cells),
           "--frames", str(frames), "--growth", "1.5", "--json"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or not lines:
        tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
        return f"no Blender row: {' '.join(cmd)} exited {done.returncode}: {' | '.join(tail)}"
    return json.loads(lines[-1])


def print_blender(row, foldgen_seconds):
    """The peer row; foldgen_seconds maps a row label ('off', 'on') to its (wall, CPU) seconds.

    Wall seconds against wall seconds per frame is the ratio the issue asks for; CPU against
    CPU (Blender's cloth runs on every core, foldgen's solve mostly on one) says the same for
    the work done, and moves less with the machine's load."""
    if isinstance(row, str):
        print(f"# {row}", flush=True)
        return
    ratios = ", ".join(f"foldgen (sc {k}) = {wall / row['s_per_frame']:.1f} Blender frames "
                       f"({cpu / row['cpu_s_per_frame']:.1f} in CPU time)"
                       for k, (wall, cpu) in foldgen_seconds.items())
    print(f"# Blender {row['blender']} cloth (quality {row['quality']}, {row['cores']} cores): "
          f"{row['vertices']} vertices, {row['s_per_frame']:.3f} s per frame (mean of "
          f"{row['frames']} after {row['warmup_frames']} warm-up, median "
          f"{row['s_per_frame_median']:.3f}; CPU {row['cpu_s_per_frame']:.3f} s), last frame "
          f"moved {row['max_move_last']:.1e} m, "
          f"{'settled' if row['settled'] else 'not settled'} (tol {row['settle_tol']:.0e} m); "
          f"{ratios}", flush=True)


def row(cells, contact, run, profile_on):
    """Solve the tarp of ``cells`` once, print its row (and profile).

    Returns (wall seconds, CPU seconds of this process: the solve's threads together)."""
    case = tarp(cells)
    v, f, _, _, lam = case
    profile = SolveProfile() if profile_on else None
    t, cpu = time.perf_counter(), time.process_time()
    with cpu_per_relaxation() as calls, \
            profile if profile is not None else contextlib.nullcontext():
        res = run(case, contact)
    seconds, cpu = time.perf_counter() - t, time.process_time() - cpu
    x = res.vertex_position
    measured = metrics.dominant_wavelength(v, f, x, direction=(1.0, 0.0, 0.0))
    cost = iteration_cost(res, len(v), calls)
    figures = " ".join(f"{'-' if cost[k] is None else format(cost[k], spec):>{w}}"
                       for k, spec, w in COST_COLUMNS)
    capped = "" if res.converged else "  capped (not converged)"
    print(f"{len(v):>9} {lam:>7.4f} {res.stages:>6} {res.iterations:>10} {seconds:>8.1f} "
          f"{cpu:>6.1f} {res.timings['filter']:>8.1f} {figures} "
          f"{res.residual:>9.2e} {measured / lam - 1:>+10.1%} {metrics.area_gain(v, x, f):>9.3f} "
          f"{'on' if contact else 'off':>3} {metrics.self_intersections(x, f):>8}  "
          f"{per_level(res)}{capped}",
          flush=True)
    if profile is not None:
        print(profile.table(seconds, res), flush=True)
    return seconds, cpu


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 224, 448],
                    help="grid cells per side (vertices = (cells+1)^2)")
    ap.add_argument("--backend", default="numba", choices=["numba", "numpy"])
    ap.add_argument("--multilevel", default="auto",
                    help="SolverParams.multilevel: 'auto' or the number of coarse levels (0: off)")
    ap.add_argument("--method", default="fire", choices=["fire", "explicit"])
    ap.add_argument("--self-contact", default="both", choices=["on", "off", "both"],
                    help="solver.self_contact; 'both' times each size with and without it in "
                         "one run (rows marked sc)")
    ap.add_argument("--profile", action="store_true",
                    help="time every kernel, filter solve and Python-level step of each solve "
                         "and print the table after its row")
    ap.add_argument("--max-iterations", type=int, default=None,
                    help="SolverParams.max_iterations (each relaxation: the fine level's main "
                         "one, the coarse levels and settle rounds at the fractions SolverParams "
                         "gives them) and accept an unconverged solve: the per-iteration cost of "
                         "a size too slow to equilibrium")
    ap.add_argument("--blender", action="store_true",
                    help="after each size, Blender 4.5's cloth on the same sheet "
                         "(benchmarks/blender_cloth.py in .venv-interop)")
    ap.add_argument("--blender-frames", type=int, default=10,
                    help="timed Blender frames (after one warm-up frame)")
    ap.add_argument("--blender-python", type=Path, default=INTEROP_PYTHON,
                    help="the Python with bpy 4.5 (default: .venv-interop's)")
    args = ap.parse_args(argv)
    contact_modes = {"on": [True], "off": [False], "both": [False, True]}[args.self_contact]
    multilevel = args.multilevel if args.multilevel == "auto" else int(args.multilevel)
    print(f"# {cpu_model()}, python {platform.python_version()}, backend {args.backend}")
    print(f"{'vertices':>9} {'lambda':>7} {'stages':>6} {'iterations':>10} {'seconds':>8} "
          f"{'cpu s':>6} {'filter s':>8} "
          + " ".join(f"{title:>{w}}" for title, (_, _, w) in zip(COST_TITLES, COST_COLUMNS))
          + f" {'residual':>9} {'lambda err':>10} {'area gain':>9} {'sc':>3} {'self-int':>8}  "
          "iterations per level")

    cap = {} if args.max_iterations is None else {"max_iterations": args.max_iterations,
                                                   "allow_unconverged": True}

    def run(case, contact):
        v, f, rest, pins, lam = case
        d = np.tile([1.0, 0.0, 0.0], (len(v), 1))
        return solve(v, f, rest, vertex_direction=d, vertex_wavelength=lam,
                     vertex_regularity=lam, vertex_side=0.0,
                     params=SolverParams(backend=args.backend, multilevel=multilevel,
                                         method=args.method, self_contact=contact, **cap),
                     constraints=Constraints(v, [ConstraintSpec("pin", pins)]), seed=0)

    if args.profile:
        # The first call of each kernel in a process loads it from numba's cache (~0.5 s in
        # all); a small untimed solve first keeps that out of the per-call figures. Its mesh
        # is too small for a coarse level, so the hierarchy's kernels are loaded apart (after
        # a fresh install they compile there, +0.5 s the first time).
        small = tarp(16)
        unsubdivide(small[1], len(small[0]), small[0])
        for contact in contact_modes:
            run(small, contact)
    for cells in args.sizes:
        foldgen_seconds = {}
        for contact in contact_modes:
            foldgen_seconds["on" if contact else "off"] = row(cells, contact, run, args.profile)
        if args.blender:
            print_blender(blender_row(cells, args.blender_frames, args.blender_python),
                          foldgen_seconds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
