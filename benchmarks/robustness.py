"""Robustness matrix of issue #12 (item 4): every case of foldgen.robustness, one table.

    .venv/bin/python benchmarks/robustness.py [--quick] [--cases REGEX] [--wall 90]
                                              [--max-iterations N] [--out table.md]
                                              [--clock wall|cpu] [--restart-limit N|none]

Budget rule: a case passes when it converges within 30 s per 20,000 vertices (30 s at or below
20k, linear above; wall time on this machine, shared), with |λ error| ≤ 10 % (material frame,
the manifest's figure), |area error| ≤ 3 % (against the attainable area: the rest lengths'
with pinned or rigid edges at their held lengths; the rest lengths' own is beside it) and 0
self-intersecting triangle pairs. Each case is capped at --wall seconds of solve (then
"stalled") and at --max-iterations per stage (default: the recipe's 20,000; then
"unconverged"). The world-frame λ is reported beside the material one. --quick runs the
reduced sizes (λ 0.2 on a 1,681-vertex tarp; meshes at λ 0.16) that tests/test_robustness.py
uses. Prints a markdown table (and writes it to --out) with the machine and load average.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import platform
import subprocess
import sys
import time

from foldgen import robustness as R


def machine_line():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        model = next((l.split(":", 1)[1].strip() for l in out.splitlines()
                      if l.startswith("Model name")), platform.processor())
    except OSError:
        model = platform.processor() or "unknown"
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    return (f"{model}, {os.cpu_count()} CPUs, load average {load}, python "
            f"{platform.python_version()}, {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="reduced sizes (the test suite's)")
    ap.add_argument("--cases", default=None, help="regular expression on case ids")
    ap.add_argument("--wall", type=float, default=R.DEFAULT_WALL_S,
                    help="wall-time cap per case, seconds of solve (then 'stalled')")
    ap.add_argument("--max-iterations", type=int, default=None,
                    help="solver.max_iterations per stage (default: the recipe's)")
    ap.add_argument("--list", action="store_true", help="list the case ids and exit")
    ap.add_argument("--out", default=None, help="also write the table here")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an extra recipe override for every case (repeatable), e.g. "
                         "solver.method=fire to compare methods")
    ap.add_argument("--no-warmup", action="store_true", help="skip the untimed warm-up cases")
    ap.add_argument("--restart-limit", default=None, metavar="N|none",
                    help="foldgen.solver.relax.RESTART_LIMIT for this run (FIRE restarts per "
                         "RESTART_WINDOW iterations that lower dt_max); 'none' never lowers it, "
                         "the behaviour before #12's restart-storm fix (before/after runs)")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="what --wall caps and the seconds column counts: wall time, or this "
                         "process's CPU time (the solve is single-threaded, so on a machine "
                         "shared with other jobs its CPU time is what the wall time would be "
                         "alone)")
    args = ap.parse_args(argv)
    if args.restart_limit is not None:
        from foldgen.solver import relax

        relax.RESTART_LIMIT = (None if args.restart_limit.lower() == "none"
                               else int(args.restart_limit))
    cases = [dataclasses.replace(c, overrides=c.overrides + tuple(args.set))
             for c in R.select(R.matrix(), args.cases)]
    if args.list:
        print("\n".join(c.id for c in cases))
        return 0
    print(f"# {machine_line()}", flush=True)
    from foldgen.solver import relax

    print(f"# {len(cases)} cases, {'quick' if args.quick else 'full'} sizes, wall cap "
          f"{args.wall:.0f} s ({args.clock} time), budget 30 s per 20k vertices, "
          f"relax.RESTART_LIMIT {relax.RESTART_LIMIT}", flush=True)
    # warm-up: numba compiles the kernels on the first solve of a process (seconds); not timed
    # and the remesher on its first pass; both warm-up cases are discarded
    for warm in (() if args.no_warmup else ("^angle00-bnd-refoff$", "^angle45-bnd-refon$")):
        R.run_case(R.select(R.matrix(), warm)[0], quick=True, measure_world=False)
    results = []
    start = time.perf_counter()
    print(R.table([]), flush=True)
    for case in cases:
        r = R.run_case(case, quick=args.quick, wall_s=args.wall, clock=args.clock,
                       max_iterations=args.max_iterations)
        results.append(r)
        print(R.table_row(r), flush=True)
    passed = sum(r.passed for r in results)
    footer = (f"\n{passed} of {len(results)} cases pass; "
              f"{time.perf_counter() - start:.0f} s in all. {R.world_summary(results)}.")
    print(footer)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(f"{machine_line()}\n\n{R.table(results)}\n{footer}\n")
    return 0 if passed == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
