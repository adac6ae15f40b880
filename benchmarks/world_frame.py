"""λ as seen: ``folds.frame = "material"`` (the default) against ``"balanced"`` on the tarp
(issue #12, "In space, folds do not keep the asked spacing").

    .venv/bin/python benchmarks/world_frame.py [--cases default angle30 lambda05 factor2]

Each case runs recipes/tarp.toml (1 m, left/right edges pinned, ×1.5 along x, λ 0.1; bake and
render off) through the pipeline with both frames, in this process, one after the other, and
prints per run: CPU seconds of the solve stage, iterations, the material-frame λ (the
manifest's ``wavelength``), the world-frame spectral λ (``wavelength_world``), the local crest
spacing seen in the world (p10 / p50 / p90 of ``crest_spacing_world``), each as an error
against the asked λ, the area gain and self-intersecting pairs. docs/solver.md, "λ in the
world frame", has the figures of this machine.
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TARP = ROOT / "recipes" / "tarp.toml"
QUIET = ["bake.enabled=false", "render.enabled=false"]
CASES = {
    "default": [],
    "angle30": ["expansion[0].direction.uv_angle=30"],
    "lambda05": ["folds.wavelength=0.05"],
    "factor2": ["expansion[0].factor=2.0"],
}


def run(overrides, out: Path) -> dict:
    from foldgen.pipeline.run import run_variant
    from foldgen.recipe import expand_variants, load_recipe

    variant = expand_variants(load_recipe(TARP, QUIET + overrides))[0]
    cpu = time.process_time()
    result = run_variant(variant, out, progress=False)
    cpu = time.process_time() - cpu
    m = json.loads((result.folder / "manifest.json").read_text())
    return {"cpu": cpu, "iterations": m["solver"]["iterations"], **m["metrics"]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="foldgen-frame-"))
    print("| case | frame | CPU s | iterations | λ material | λ world (spectral) | crest seen "
          "p10 / p50 / p90 | area gain | self-int. |\n|---|---|---:|---:|---:|---:|---:|---:|---:|",
          flush=True)
    try:
        for name in args.cases:
            for frame in ("material", "balanced"):
                r = run(CASES[name] + [f"folds.frame={frame}"], work / f"{name}-{frame}")
                lam = r["requested_wavelength"]

                def err(v):
                    return "—" if v is None else f"{100 * (v / lam - 1):+.1f} %"

                crest = " / ".join(err(r.get(f"crest_spacing_world_{q}"))
                                   for q in ("p10", "p50", "p90"))
                print(f"| {name} | {frame} | {r['cpu']:.1f} | {r['iterations']:,} | "
                      f"{err(r['wavelength'])} | {err(r.get('wavelength_world'))} | {crest} | "
                      f"{r['area_gain']:.3f} | {r.get('self_intersections')} |", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
