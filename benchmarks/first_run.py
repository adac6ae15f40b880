"""First-run cost of the demo (issue #15): ``foldgen demo`` on a cold numba cache, then warm.

Each run is a fresh process (as ``foldgen demo`` is) with ``NUMBA_CACHE_DIR`` pointed at a
folder of its own: ``cold`` starts from an empty one, so every kernel compiles (the state right
after an install), ``warm`` re-uses the folder the cold run filled. ``--cold-drjit`` also gives
the cold run an empty Dr.Jit kernel cache (``HOME`` pointed at an empty folder: Dr.Jit keeps its
LLVM kernels in ``~/.drjit``); without it the renderer's kernels come from this machine's cache,
which earlier renders filled. Per run it prints the wall and CPU seconds of the process, the
stage seconds of the manifest, and the numba compilations (``numba:compile`` events of
numba.core.event; a kernel loaded from the cache raises none): per module, and per kernel
compiled from Python with its seconds including the callees and the numba library code
(``np.empty``, ``str()``, ...) compiled for it, and its signature, so a second type
specialisation of one kernel shows as a second row. The sha256 of folded.ply and the baked
maps are printed too: a change that only cuts compilation must leave them as they were.

``prewarm`` measures what a warm-up at install time would buy: on a fresh cache of its own
(and a fresh Dr.Jit cache with ``--cold-drjit``), the demo recipe at toy sizes
(``WARMUP_SET``: 41² vertices, 64² renders at 1 spp, one turntable frame, 64² maps), then the
demo. numba specialises on types, not sizes, so the toy run compiles what the demo needs; the
demo's time after it is the first run an install that ran the warm-up would see.

Run: ``.venv/bin/python benchmarks/first_run.py`` (``--runs cold warm prewarm``, ``--cold-drjit``,
``--keep DIR``, ``--top 40``). Figures for this machine are in docs/benchmarks.md ("First run").
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# Files whose sha256 a compile-only change must keep (the manifest's checksums).
COMPARED = ("folded.ply", "maps/normal.exr", "maps/displacement.exr",
            "maps/vector_displacement.exr", "lod.obj")
STAGES = ("remesh", "solve", "solve_total", "bake_total", "render_total", "total")
# The demo at toy sizes (prewarm): same stages and kernel types, a second or two of work.
WARMUP_SET = ("surface.edge_length=0.025", "folds.wavelength=0.2", "folds.regularity=0.1",
              "render.resolution=[64,64]", "render.spp=1", "render.turntable_frames=1",
              "bake.resolution=64", "bake.lod_faces=200")

# Run inside the child: the demo through foldgen.cli with a listener on numba:compile.
CHILD = r"""
import json, sys, time
from numba.core import event

records, stack = [], []

def name(ev):
    py = ev.data["dispatcher"].py_func
    return f"{py.__module__}.{py.__qualname__}"

class Compiles(event.Listener):
    def on_start(self, ev):
        stack.append([time.perf_counter(), 0.0, name(ev)])
    def on_end(self, ev):
        t0, inner, fn = stack.pop()
        total = time.perf_counter() - t0
        if stack:
            stack[-1][1] += total
        records.append({"function": fn, "top": not stack,
                        "signature": ", ".join(str(a) for a in ev.data["args"]),
                        "seconds": total - inner, "inclusive": total})

event.register("numba:compile", Compiles())
from foldgen import cli
status = cli.main(sys.argv[2:])
with open(sys.argv[1], "w") as fh:
    json.dump(records, fh)
sys.exit(status)
"""


def run_demo(out: Path, cache: Path, home: Path | None, log: Path,
             overrides: tuple[str, ...] = ()) -> dict:
    """One ``foldgen demo`` (with ``--set`` ``overrides``) in a fresh interpreter; returns wall
    and CPU seconds, compilations and the manifest."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    if home is not None:
        env["HOME"] = str(home)
    records = out.with_suffix(".compiles.json")
    t = time.perf_counter()
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(log, "w") as fh:
        sets = [a for o in overrides for a in ("--set", o)]
        proc = subprocess.run([sys.executable, "-c", CHILD, str(records), "-q", "demo",
                               "-o", str(out), "--force", *sets], env=env, cwd=ROOT,
                              stdout=fh, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - t
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"foldgen demo failed with status {proc.returncode}; see {log}")
    manifests = sorted(out.glob("*/*/manifest.json"))
    if len(manifests) != 1:
        raise SystemExit(f"expected one manifest.json under {out}, found {len(manifests)}")
    return {"wall": wall, "cpu": cpu, "compiles": json.loads(records.read_text()),
            "manifest": json.loads(manifests[0].read_text())}


def report(name: str, result: dict, top_n: int) -> None:
    m = result["manifest"]
    t = m["timings"]
    compiles = result["compiles"]
    total = sum(c["seconds"] for c in compiles)
    print(f"\n## {name}: {result['wall']:.1f} s wall, {result['cpu']:.1f} s CPU (process), "
          f"manifest total "
          f"{t['total']:.1f} s, {len(compiles)} compilations, {total:.1f} s compiling")
    print("  " + "  ".join(f"{s} {t.get(s, 0.0):.2f}" for s in STAGES))
    for f in COMPARED:
        print(f"  sha256 {f}: {m['checksums'].get(f, '-')}")
    # A top-level compilation is a kernel called from Python; its inclusive seconds hold the
    # callees and numba's own library code it pulled in (np.empty, str(), ...), which the
    # kernel's cache entry then holds too.
    top = [c for c in compiles if c["top"]]
    counts: dict[str, int] = {}
    for c in top:
        counts[c["function"]] = counts.get(c["function"], 0) + 1
    by_module: dict[str, float] = {}
    for c in top:
        module = c["function"].rsplit(".", 1)[0]
        by_module[module] = by_module.get(module, 0.0) + c["inclusive"]
    print("  | module | kernels | compile s |\n  |---|---:|---:|")
    for module, s in sorted(by_module.items(), key=lambda kv: -kv[1]):
        n = sum(1 for c in top if c["function"].rsplit(".", 1)[0] == module)
        print(f"  | {module} | {n} | {s:.2f} |")
    print("  | kernel (entry point) | compile s | specialisations | signature |\n"
          "  |---|---:|---:|---|")
    for c in sorted(top, key=lambda c: -c["inclusive"])[:top_n]:
        sig = c["signature"] if len(c["signature"]) < 120 else c["signature"][:117] + "..."
        print(f"  | {c['function']} | {c['inclusive']:.2f} | {counts[c['function']]} | {sig} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", default=["cold", "warm"],
                    choices=["cold", "warm", "prewarm"])
    ap.add_argument("--cold-drjit", action="store_true",
                    help="give the cold and prewarm runs an empty Dr.Jit kernel cache too "
                         "(HOME=empty; the warm run re-uses the cold run's)")
    ap.add_argument("--keep", type=Path, help="folder for the outputs and caches (default: a "
                    "temporary one, removed)")
    ap.add_argument("--top", type=int, default=40, help="compilations listed per run")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="foldgen-first-run-") as tmp:
        base = args.keep if args.keep is not None else Path(tmp)
        base.mkdir(parents=True, exist_ok=True)
        cache = base / "numba-cache"
        cache.mkdir(exist_ok=True)
        print(f"# python {sys.version.split()[0]}, load average "
              f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}, numba cache {cache}")
        results = {}
        for name in args.runs:
            # warm: the caches the cold run filled (Dr.Jit's too, with --cold-drjit)
            home = base / "home-cold" if args.cold_drjit and name == "warm" else None
            run_cache = cache if name != "prewarm" else base / "numba-cache-prewarm"
            run_cache.mkdir(exist_ok=True)
            if name in ("cold", "prewarm"):
                if any(run_cache.iterdir()):
                    raise SystemExit(f"{run_cache} is not empty: a {name} run needs an empty "
                                     "cache (use a new --keep folder)")
                if args.cold_drjit:
                    home = base / f"home-{name}"
                    home.mkdir(exist_ok=True)
            if name == "prewarm":
                warmup = run_demo(base / "warm-up", run_cache, home, base / "warm-up.log",
                                  WARMUP_SET)
                report("warm-up (toy demo, fresh caches)", warmup, args.top)
            results[name] = run_demo(base / name, run_cache, home, base / f"{name}.log")
            report(name if name != "prewarm" else "demo after the warm-up", results[name],
                   args.top)
        print(f"\n# load average at the end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        if len(results) > 1:
            sums = [r["manifest"]["checksums"] for r in results.values()]
            same = all(s.get(f) == sums[0].get(f) for s in sums for f in COMPARED)
            print(f"# {', '.join(results)} outputs {'identical' if same else 'DIFFER'} "
                  f"({', '.join(COMPARED)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
