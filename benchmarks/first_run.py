"""First-run cost of the demo (issue #15): ``foldgen demo`` on a cold numba cache, then warm.

Each run is a fresh process (as ``foldgen demo`` is) with ``NUMBA_CACHE_DIR`` pointed at a
folder of its own: ``cold`` starts from an empty one, so every kernel compiles (the state right
after an install without the warm-up), ``warm`` re-uses the folder the cold run filled.
``--cold-drjit`` also gives the cold run an empty Dr.Jit kernel cache (``HOME`` pointed at an
empty folder: Dr.Jit keeps its LLVM kernels in ``~/.drjit``); without it the renderer's kernels
come from this machine's cache, which earlier renders filled. Per run it prints the wall and CPU
seconds of the process, the stage seconds of the manifest, the numba compilations
(``numba:compile`` events of numba.core.event; a kernel loaded from the cache raises none): per
module, and per kernel compiled from Python with its seconds including the callees and the numba
library code (``np.empty``, ``str()``, ...) compiled for it, and its signature, so a second type
specialisation of one kernel shows as a second row; and the Dr.Jit kernels built (not found in
``~/.drjit``) with their build seconds, read from Dr.Jit's own log (level Info: "cache miss,
build: ..."). The sha256 of folded.ply and the baked maps are printed too: a change that only
cuts compilation must leave them as they were.

``prewarm`` measures what the install's warm-up buys: on fresh caches of its own (numba, and
Dr.Jit with ``--cold-drjit``), ``foldgen warmup`` (:mod:`foldgen.pipeline.warmup`: the demo
recipe at the toy sizes of its ``WARMUP_SET``), then the demo. The demo's time after it is the
first run an install that ran the warm-up sees.

Run: ``.venv/bin/python benchmarks/first_run.py`` (``--runs cold warm prewarm``, ``--cold-drjit``,
``--keep DIR``, ``--top 40``). Figures for this machine are in docs/benchmarks.md ("First run").
"""
from __future__ import annotations

import argparse
import json
import os
import re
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
# Dr.Jit's Info-level line for a kernel it had to compile ("cache hit, load: ..." otherwise).
DRJIT_MISS = re.compile(r"cache miss, build: ([0-9.]+) (s|ms|us)")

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
from foldgen import cli  # foldgen first: it points Dr.Jit at its libLLVM
import drjit
drjit.set_log_level(drjit.LogLevel.Info)  # one line per kernel built or loaded, in the log
status = cli.main(sys.argv[2:])
with open(sys.argv[1], "w") as fh:
    json.dump(records, fh)
sys.exit(status)
"""


def drjit_builds(log: Path) -> list[float]:
    """Seconds of every Dr.Jit kernel built (a cache miss) in a run's log."""
    scale = {"s": 1.0, "ms": 1e-3, "us": 1e-6}
    return [float(v) * scale[u] for v, u in DRJIT_MISS.findall(log.read_text(errors="replace"))]


def run_child(argv: list[str], records: Path, cache: Path, home: Path | None,
              log: Path) -> dict:
    """``foldgen <argv>`` in a fresh interpreter; returns wall and CPU seconds, the numba
    compilations and the Dr.Jit builds."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    if home is not None:
        env["HOME"] = str(home)
    t = time.perf_counter()
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(log, "w") as fh:
        proc = subprocess.run([sys.executable, "-c", CHILD, str(records), *argv], env=env,
                              cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - t
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(f"foldgen {argv[1]} failed with status {proc.returncode}; see {log}")
    return {"wall": wall, "cpu": cpu, "compiles": json.loads(records.read_text()),
            "drjit": drjit_builds(log), "manifest": None}


def run_demo(out: Path, cache: Path, home: Path | None, log: Path) -> dict:
    """One ``foldgen demo`` in a fresh interpreter: :func:`run_child`'s record and the
    manifest."""
    result = run_child(["-q", "demo", "-o", str(out), "--force"],
                       out.with_suffix(".compiles.json"), cache, home, log)
    manifests = sorted(out.glob("*/*/manifest.json"))
    if len(manifests) != 1:
        raise SystemExit(f"expected one manifest.json under {out}, found {len(manifests)}")
    result["manifest"] = json.loads(manifests[0].read_text())
    return result


def run_warmup(base: Path, cache: Path, home: Path | None) -> dict:
    """``foldgen warmup --strict`` (the install's step) in a fresh interpreter."""
    return run_child(["-q", "warmup", "--strict"], base / "warm-up.compiles.json", cache, home,
                     base / "warm-up.log")


def report(name: str, result: dict, top_n: int) -> None:
    m = result["manifest"]
    compiles = result["compiles"]
    total = sum(c["seconds"] for c in compiles)
    built = result["drjit"]
    head = f"\n## {name}: {result['wall']:.1f} s wall, {result['cpu']:.1f} s CPU (process), "
    if m is not None:
        head += f"manifest total {m['timings']['total']:.1f} s, "
    print(head + f"{len(compiles)} numba compilations, {total:.1f} s compiling; "
          f"{len(built)} Dr.Jit kernels built, {sum(built):.1f} s")
    if m is not None:
        t = m["timings"]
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
                report("foldgen warmup (fresh caches)", run_warmup(base, run_cache, home),
                       args.top)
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
