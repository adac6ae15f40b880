"""Batch throughput: a 12-variant sweep with -j 1 and -j 2, and a fully cached re-run.

Run: .venv/bin/python benchmarks/batch.py [--edge 0.02]
Prints a table; the -j1/-j2 ratio is measured in one run (the machine is shared and noisy).
Rendering and baking are off so the figure is about the batch machinery and the solves.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from foldgen.batch import execute, plan_jobs
from foldgen.recipe import load_recipe

RECIPE = """
name = "bench-sweep"
[surface]
primitive = "grid"
size = [0.5, 0.5]
edge_length = {edge}
[[expansion]]
factor = 1.4
[[constraint]]
select = {{ groups = ["left", "right"] }}
[bake]
enabled = false
[render]
enabled = false
[variants]
seed = [0, 1, 2, 3]
"folds.wavelength" = [0.08, 0.1, 0.12]
"""


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--edge", type=float, default=0.00625, help="edge length of the tarp")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        path = tmp / "sweep.toml"
        path.write_text(RECIPE.format(edge=args.edge))
        recipe = load_recipe(path)
        rows = []
        for workers in (1, 2):
            out = tmp / f"out-j{workers}"
            jobs = plan_jobs([(recipe, [])], out)
            t0 = time.perf_counter()
            recs = execute(jobs, workers=workers)
            rows.append((f"-j {workers}", len(jobs), time.perf_counter() - t0,
                         sum(r["status"] == "done" for r in recs)))
            for r in recs:
                if r["status"] == "failed":
                    print(f"failed: {r['params']}: {r.get('error')}", file=sys.stderr)
        t0 = time.perf_counter()
        recs = execute(plan_jobs([(recipe, [])], tmp / "out-j2"), workers=2)
        rows.append(("-j 2 cached re-run", len(recs), time.perf_counter() - t0,
                     sum(r["status"] == "done" for r in recs)))
    print(f"{'run':<20} {'variants':>8} {'seconds':>9} {'solved':>7}")
    for name, n, sec, done in rows:
        print(f"{name:<20} {n:>8} {sec:>9.2f} {done:>7}")
    print(f"speed-up -j2 over -j1: {rows[0][2] / rows[1][2]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
