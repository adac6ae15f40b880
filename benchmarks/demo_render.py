"""Where the demo's render stage spends its time (#15): process CPU and Dr.Jit kernels per call.

    .venv/bin/python benchmarks/demo_render.py [--stages OUT/tarp/.stages] [--repeat 2]
        [--set render.spp=16 ...] [--out /tmp/foldgen-bench-demo-render] [--log drjit.log]
        [--keep DIR] [--json results.json]

Runs ``foldgen.pipeline.produce.render_stage`` of the demo recipe (``recipes/tarp.toml`` with
``--set`` overrides) on a solve and bake that are already on disk: ``--stages`` is an
``out/<recipe>/.stages`` folder with one ``solve/*`` and one ``bake/*`` (a ``foldgen demo -o
OUT`` leaves one); without it the script runs the demo recipe with the render off first. The
render stage runs ``--repeat`` times in this one process; the first repeat builds or loads the
Dr.Jit kernels (the warm demo finds them in ``~/.drjit``), later ones find them in memory.

For every instrumented call (the previews, the look-dev scenes' construction, each
``mi.render`` (beauty, AOV, difference renders), the asset masks, the OIDN filter, the
normal-map re-expression and displaced LOD, the PNG writes) it prints the calls, their process
CPU and wall seconds, and the Dr.Jit kernels they launched: how many launches, how many were
built (a cache miss: LLVM compilation, seconds summed), loaded from the on-disk cache, or found
in memory. The Dr.Jit log (level Info) is read from ``sys.stdout``, through which Dr.Jit's Python
binding writes it, pointed at ``--log`` while the stage runs (markers written there delimit the
calls).
"""
from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import re
import shutil
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import foldgen  # noqa: F401  (LLVM set-up before drjit)

ROOT = Path(__file__).resolve().parents[1]
MARK = "@@foldgen-call"
LAUNCH = re.compile(r"-> launching [0-9a-f]+ \(n=(\d+)")
MISS = re.compile(r"cache miss, build: ([0-9.]+) (s|ms|us)")
HIT = re.compile(r"cache hit, load")
UNIT = {"s": 1.0, "ms": 1e-3, "us": 1e-6}


def load_average():
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


class Calls:
    """Process CPU, wall seconds and call counts per label; nested calls are charged to the
    innermost label only (an outer label's figures exclude its instrumented callees)."""

    def __init__(self):
        self.seq = 0
        self.reset()

    def reset(self):
        self.stats = defaultdict(lambda: {"calls": 0, "cpu": 0.0, "wall": 0.0})
        self.stack = []

    def _mark(self, text):
        # Dr.Jit's Python binding writes its log through sys.stdout: the markers go there too.
        sys.stdout.write(f"\n{MARK} {text}\n")

    def wrap(self, owner, name, label):
        """Replace ``owner.name`` by a timed wrapper; ``label`` is a string or a callable of
        the call's arguments."""
        fn = getattr(owner, name)

        @functools.wraps(fn)
        def wrapped(*a, **k):
            self.seq += 1
            text = label(*a, **k) if callable(label) else label
            token = f"{text}#{self.seq}"
            self._enter(token)
            try:
                return fn(*a, **k)
            finally:
                self._leave(text, token)

        setattr(owner, name, wrapped)
        return fn

    def _enter(self, token):
        now = (time.process_time(), time.perf_counter())
        if self.stack:  # pause the enclosing call
            outer = self.stack[-1]
            outer["cpu"] += now[0] - outer["t"][0]
            outer["wall"] += now[1] - outer["t"][1]
        self.stack.append({"token": token, "t": now, "cpu": 0.0, "wall": 0.0})
        self._mark(f"begin {token}")

    def _leave(self, label, token):
        now = (time.process_time(), time.perf_counter())
        top = self.stack.pop()
        s = self.stats[label]
        s["calls"] += 1
        s["cpu"] += top["cpu"] + now[0] - top["t"][0]
        s["wall"] += top["wall"] + now[1] - top["t"][1]
        self._mark(f"end {token}")
        if self.stack:
            self.stack[-1]["t"] = now
            self._mark(f"resume {self.stack[-1]['token']}")


def instrument(calls):
    """Wrap the render stage's expensive calls (see the module docstring)."""
    import foldgen.render.compare as compare
    import foldgen.render.denoise as denoise
    import foldgen.render.preview as preview
    import foldgen.render.scenes as scenes
    import foldgen.render.turntable as turntable

    def render_label(scene, *a, integrator=None, spp=None, **k):
        # mi.render is lazy: the kernels run when render_linear reads the image back.
        kind = type(scene).__name__.replace("Scene", "")
        spp = int(spp or scene.spp)
        what = "AOV" if integrator is not None else "beauty"
        return f"{kind} {what} {scene.width}x{scene.height} {spp} spp"

    calls.wrap(scenes.LookdevScene, "render_linear", render_label)
    calls.wrap(preview.PreviewScene, "render_linear", render_label)
    calls.wrap(scenes.LookdevScene, "__init__", "LookdevScene build")
    calls.wrap(scenes.LookdevScene, "asset_mask", "LookdevScene.asset_mask")
    calls.wrap(preview.PreviewScene, "__init__", "PreviewScene build")
    calls.wrap(denoise, "denoise_image", "OIDN filter")
    calls.wrap(compare, "mikk_to_mitsuba", "normal map re-expressed")
    calls.wrap(compare, "displaced_lod", "displaced LOD")
    calls.wrap(compare, "contact_sheet", "contact sheet")
    for module in (preview, compare, turntable):
        calls.wrap(module, "atomic_save_png", "PNG writes")
    calls.wrap(turntable, "write_animation", "turntable.webp")
    import foldgen.pipeline.produce as produce  # noqa: F401


def parse_log(text):
    """Per label: launches, kernels built (and their seconds), loaded from disk."""
    out = defaultdict(lambda: {"launches": 0, "built": 0, "build_s": 0.0, "loaded": 0})
    current = None
    stack = []
    for line in text.splitlines():
        if line.startswith(MARK):
            _, what, token = line.split(" ", 2)
            label = token.rsplit("#", 1)[0]
            if what == "begin":
                stack.append(label)
            elif what == "end":
                stack.pop()
            current = stack[-1] if stack else None
            continue
        key = current or "(not instrumented)"
        if LAUNCH.search(line):
            out[key]["launches"] += 1
        m = MISS.search(line)
        if m:
            out[key]["built"] += 1
            out[key]["build_s"] += float(m.group(1)) * UNIT[m.group(2)]
        if HIT.search(line):
            out[key]["loaded"] += 1
    return out


def stage_folders(args):
    """(solve folder, bake folder) of the demo recipe, solving and baking it if asked to."""
    base = args.stages
    if base is None:
        from foldgen.pipeline import run_variant
        from foldgen.recipe import expand_variants, load_recipe

        recipe = load_recipe(ROOT / "recipes" / "tarp.toml", ["render.enabled=false"])
        res = run_variant(expand_variants(recipe)[0], args.out / "stages", progress=False)
        base = res.folder.parent / ".stages"
    solve = sorted((base / "solve").glob("*/"))
    bake = sorted((base / "bake").glob("*/"))
    if len(solve) != 1 or len(bake) != 1:
        raise SystemExit(f"expected one solve and one bake folder under {base}; found "
                         f"{len(solve)} and {len(bake)}")
    return solve[0], bake[0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stages", type=Path, help="out/<recipe>/.stages of a demo run")
    ap.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="KEY=VALUE", help="recipe overrides (e.g. render.spp=32)")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("/tmp/foldgen-bench-demo-render"))
    ap.add_argument("--log", type=Path, help="Dr.Jit's log (default: under --out)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--keep", type=Path, help="keep the last repeat's render folder here "
                    "(replaced)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    from foldgen.pipeline.contracts import Outputs, stage_inputs
    from foldgen.pipeline.produce import render_stage
    from foldgen.recipe import expand_variants, load_recipe

    solve, bake = stage_folders(args)
    recipe = load_recipe(ROOT / "recipes" / "tarp.toml", args.overrides)
    inp = stage_inputs(expand_variants(recipe)[0].recipe.model)["render"]
    log_path = args.log or args.out / "drjit.log"
    import drjit as dr

    results = []
    calls = Calls()
    instrument(calls)
    for r in range(args.repeat):
        calls.reset()
        with open(log_path, "w") as fh, contextlib.redirect_stdout(fh):
            dr.set_log_level(dr.LogLevel.Info)
            with tempfile.TemporaryDirectory(dir=args.out) as tmp:
                before = load_average()
                t, cpu = time.perf_counter(), time.process_time()
                record = render_stage(inp, Path(tmp), Outputs({"solve": solve, "bake": bake}),
                                      progress=False)
                wall, cpu = time.perf_counter() - t, time.process_time() - cpu
                if args.keep is not None:
                    shutil.rmtree(args.keep, ignore_errors=True)
                    shutil.copytree(tmp, args.keep)
            dr.set_log_level(dr.LogLevel.Warn)
        kernels = parse_log(log_path.read_text(errors="replace"))
        results.append(report(r, calls, kernels, record, wall, cpu, before))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=str))
    return 0


def report(r, calls, kernels, record, wall, cpu, before):
    stats = calls.stats
    labels = sorted(set(stats) | set(kernels), key=lambda k: -stats.get(k, {"cpu": 0})["cpu"]
                    if k in stats else 0)
    print(f"\nrepeat {r}: render stage {wall:.2f} s wall, {cpu:.2f} s process CPU (load "
          f"{before} -> {load_average()}); stage timings "
          + ", ".join(f"{k} {v:.2f}" for k, v in record["timings"].items()))
    diff = record["render"].get("compare", {}).get("difference", {})
    if diff:
        print("  differences: " + ", ".join(
            f"{k} {diff[k]['rms']:.4f}" for k in ("noise_floor", "lod_normal_map", "lod_bare",
                                                  "lod_displaced") if diff.get(k)))
    print("| call | calls | CPU s | wall s | launches | built (s) | loaded |\n"
          "|---|---:|---:|---:|---:|---:|---:|")
    rows = []
    for k in labels:
        s = stats.get(k, {"calls": 0, "cpu": 0.0, "wall": 0.0})
        kk = kernels.get(k, {"launches": 0, "built": 0, "build_s": 0.0, "loaded": 0})
        rows.append({"call": k, **s, **kk})
        print(f"| {k} | {s['calls']} | {s['cpu']:.2f} | {s['wall']:.2f} | {kk['launches']} | "
              f"{kk['built']} ({kk['build_s']:.2f}) | {kk['loaded']} |")
    return {"repeat": r, "wall": wall, "cpu": cpu, "timings": record["timings"],
            "difference": diff, "rows": rows}


if __name__ == "__main__":
    sys.exit(main())
