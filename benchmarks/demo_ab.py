"""The demo after an install, for two or more source trees in one sitting (#15).

    .venv/bin/python benchmarks/demo_ab.py before=/tmp/before after=/tmp/after [--out DIR]
        [--repeat 2]

Each tree (e.g. ``git archive <commit> | tar -x -C /tmp/before``) gets an empty numba cache
(``NUMBA_CACHE_DIR``) and an empty ``HOME`` (so an empty ``~/.drjit``: a fresh machine), runs
``foldgen warmup --strict`` (the install's last step) and then ``foldgen demo`` ``--repeat``
times: the first is ``make demo`` after the install, the next ones a warm demo. Every run is a
fresh interpreter importing foldgen from its tree, with this venv's packages. Per run: wall and
process CPU seconds (rusage of the child), the Dr.Jit kernels it built (cache misses in Dr.Jit's
Info log) and their seconds, the load average before and after, the manifest's stage seconds
and the comparison sheet's image differences. Trees run one after the other, so their rows are
one sitting on this shared machine; compare CPU seconds (wall seconds follow the load).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

MISS = re.compile(r"cache miss, build: ([0-9.]+) (s|ms|us)")
UNIT = {"s": 1.0, "ms": 1e-3, "us": 1e-6}
TIMINGS = ("solve_total", "bake_total", "preview_expansion", "preview_folded", "turntable",
           "compare", "render_total", "total")
FIGURES = ("noise_floor", "lod_normal_map", "lod_bare", "lod_displaced")
CHILD = r"""
import sys
sys.path.insert(0, sys.argv[1])
from foldgen import cli  # foldgen first: it points Dr.Jit at its libLLVM
import drjit
drjit.set_log_level(drjit.LogLevel.Info)  # one line per kernel built or loaded
sys.exit(cli.main(sys.argv[2:]))
"""


def run(tree: Path, argv: list[str], log: Path, env: dict) -> dict:
    """``foldgen <argv>`` from ``tree`` in a fresh interpreter: seconds, Dr.Jit builds, load."""
    load = os.getloadavg()[0]
    t, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(log, "w") as fh:
        proc = subprocess.run([sys.executable, "-c", CHILD, str(tree), *argv], cwd=tree, env=env,
                              stdout=fh, stderr=subprocess.STDOUT)
    wall, r1 = time.perf_counter() - t, resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"foldgen {' '.join(argv)} in {tree} failed ({proc.returncode}); see {log}")
    builds = [float(v) * UNIT[u] for v, u in MISS.findall(log.read_text(errors="replace"))]
    return {"wall": round(wall, 2),
            "cpu": round(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime, 2),
            "drjit_builds": len(builds), "drjit_build_s": round(sum(builds), 2),
            "load": f"{load:.2f} -> {os.getloadavg()[0]:.2f}"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trees", nargs="+", metavar="NAME=PATH", help="source trees to compare")
    ap.add_argument("--out", type=Path, default=Path("/tmp/foldgen-bench-demo-ab"))
    ap.add_argument("--repeat", type=int, default=2, help="demos after each warm-up")
    args = ap.parse_args(argv)
    rows = []
    for spec in args.trees:
        name, _, path = spec.partition("=")
        tree = Path(path).resolve()
        base = args.out / name
        shutil.rmtree(base, ignore_errors=True)
        (base / "home").mkdir(parents=True)
        (base / "numba").mkdir()
        env = dict(os.environ, HOME=str(base / "home"), NUMBA_CACHE_DIR=str(base / "numba"))
        row = run(tree, ["-q", "warmup", "--strict"], base / "warmup.log", env)
        print(name, "warm-up", json.dumps(row), flush=True)
        for k in range(args.repeat):
            row = run(tree, ["-q", "demo", "-o", str(base / "out"), "--force"],
                      base / f"demo{k}.log", env)
            manifest = json.loads(next((base / "out").glob("tarp/*/manifest.json")).read_text())
            row.update({key: manifest["timings"].get(key) for key in TIMINGS})
            diff = ((manifest.get("render") or {}).get("compare") or {}).get("difference") or {}
            row["difference"] = {key: round(diff[key]["rms"], 4) for key in FIGURES
                                 if diff.get(key)}
            row["difference_spp"] = diff.get("spp")
            label = "after install" if k == 0 else "again"
            print(name, label, json.dumps(row), flush=True)
            rows.append({"tree": name, "run": label, **row})
    (args.out / "demo_ab.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
