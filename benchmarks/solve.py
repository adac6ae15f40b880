"""Fold solver benchmark: the paper's 1 m tarp (left/right edges pinned, ×1.5 growth along x)
at ~10k, 50k and 200k vertices, λ = 8 edge lengths.

    .venv/bin/python benchmarks/solve.py [--sizes 100 224 448] [--multilevel auto|0] [--method fire]
    .venv/bin/python benchmarks/solve.py --sizes 100 224 --self-contact off --profile

Prints vertices, iterations, seconds (setup + relax), final residual and the wavelength error
measured by foldgen.metrics, and the iterations per level (coarse-to-fine). ``--profile`` adds,
after each row, where that solve's time went (benchmarks/solve_profile.py: the numba kernels,
the fold filter's solves and factorisation, the Python-level steps). Figures for this machine
are in docs/benchmarks.md.
"""
from __future__ import annotations

import argparse
import contextlib
import platform
import subprocess
import sys
import time

import numpy as np

from foldgen import metrics
from foldgen.solver import SolverParams, solve
from foldgen.solver.constraints import Constraints, ConstraintSpec
from foldgen.surface.primitives import grid
from foldgen.surface.topology import mesh_edges

try:                    # run as a script: benchmarks/ is on sys.path
    from solve_profile import SolveProfile
except ImportError:     # imported as benchmarks.solve
    from benchmarks.solve_profile import SolveProfile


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
    args = ap.parse_args(argv)
    contact_modes = {"on": [True], "off": [False], "both": [False, True]}[args.self_contact]
    multilevel = args.multilevel if args.multilevel == "auto" else int(args.multilevel)
    print(f"# {cpu_model()}, python {platform.python_version()}, backend {args.backend}")
    print(f"{'vertices':>9} {'lambda':>7} {'stages':>6} {'iterations':>10} {'seconds':>8} "
          f"{'filter s':>8} {'residual':>9} {'lambda err':>10} {'area gain':>9} {'sc':>3} "
          f"{'self-int':>8}  iterations per level")

    def run(case, contact):
        v, f, rest, pins, lam = case
        d = np.tile([1.0, 0.0, 0.0], (len(v), 1))
        return solve(v, f, rest, vertex_direction=d, vertex_wavelength=lam,
                     vertex_regularity=lam, vertex_side=0.0,
                     params=SolverParams(backend=args.backend, multilevel=multilevel,
                                         method=args.method, self_contact=contact),
                     constraints=Constraints(v, [ConstraintSpec("pin", pins)]), seed=0)

    if args.profile:
        # The first call of each kernel in a process loads it from numba's cache (~0.5 s in
        # all); a small untimed solve first keeps that out of the per-call figures.
        for contact in contact_modes:
            run(tarp(16), contact)
    for cells, contact in ((c, m) for c in args.sizes for m in contact_modes):
        case = tarp(cells)
        v, f, _, _, lam = case
        profile = SolveProfile() if args.profile else None
        t = time.perf_counter()
        with profile if profile is not None else contextlib.nullcontext():
            res = run(case, contact)
        seconds = time.perf_counter() - t
        x = res.vertex_position
        measured = metrics.dominant_wavelength(v, f, x, direction=(1.0, 0.0, 0.0))
        print(f"{len(v):>9} {lam:>7.4f} {res.stages:>6} {res.iterations:>10} {seconds:>8.1f} "
              f"{res.timings['filter']:>8.1f} {res.residual:>9.2e} "
              f"{measured / lam - 1:>+10.1%} {metrics.area_gain(v, x, f):>9.3f} "
              f"{'on' if contact else 'off':>3} {metrics.self_intersections(x, f):>8}  "
              f"{per_level(res)}",
              flush=True)
        if profile is not None:
            print(profile.table(seconds, res), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
