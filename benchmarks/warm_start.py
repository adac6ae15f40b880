"""Warm against cold re-solves of the tarp (issue #16: warm <= 30 % of the cold time, same λ
within 3 %).

Three edits an artist makes in ``foldgen watch``, each solved twice through the pipeline
(``run_variant`` with bake and render off, so the figures are the solve stage's):
- ``λ 0.10 → 0.11``: ``folds.wavelength`` of recipes/tarp.toml (and ``λ 0.10 → 0.09``, the
  other way: the similar start reads beyond the old sheet's edge there);
- ``factor 1.5 → 1.6``: ``expansion[0].factor``;
- ``texture edit``: the tarp with ``magnitude`` read from a 64² PNG (w = 0.7 … 1.0 along v),
  edited to w = 1 in a soft disk of radius 0.2 m around (0.25, 0.25) m.

Warm: the edited recipe with ``warm_start=True`` in an output folder that holds the solve of
the unedited recipe (solved cold first). Cold: the edited recipe in an empty output folder.
Reported per case: the solve stage's seconds (surface, expansion, remesh, solver, metrics,
files), the warm / cold ratio, the solver iterations, and the
measured λ in both frames (``metrics.wavelength``: material frame; ``wavelength_world``) with
the warm result's difference from the cold one. Times are CPU seconds of this process (the
solve is single-threaded: numba kernels serial, BLAS held to one thread), steadier than wall
time on a shared machine; the stage's wall seconds are printed beside them. For scale, the edited recipe is also solved
cold with ``seed = 1``: the λ difference between two cold solves that differ only in the seed
is how far two equally valid equilibria of one recipe are apart. With ``--repeat N`` each case is run N times
(interleaved) and the medians are printed: the machine is shared, times wander.

Run: ``.venv/bin/python benchmarks/warm_start.py`` (``--repeat 3``, ``--keep DIR``).
"""
from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TARP = ROOT / "recipes" / "tarp.toml"
QUIET = ["bake.enabled=false", "render.enabled=false"]
CASES = {
    "λ 0.10 → 0.11": ["folds.wavelength=0.11"],
    "λ 0.10 → 0.09": ["folds.wavelength=0.09"],
    "factor 1.5 → 1.6": ["expansion[0].factor=1.6"],
    "texture edit": None,
}


def textures(folder: Path):
    """The texture case's recipe and its two images (before, after the edit), as PNG bytes."""
    from PIL import Image

    n = 64
    v = (np.arange(n)[:, None] + 0.5) / n * np.ones((1, n))
    before = 0.7 + 0.3 * (1.0 - v)                    # row 0 is v = 1 (the file's top)
    x = (np.arange(n)[None, :] + 0.5) / n - 0.5       # metres on the 1 m tarp
    y = 0.5 - (np.arange(n)[:, None] + 0.5) / n
    r = np.hypot(x - 0.25, y - 0.25)
    after = np.maximum(before, np.clip((0.22 - r) / 0.04, 0.0, 1.0))
    out = []
    for image in (before, after):
        path = folder / "tmp.png"
        Image.fromarray(np.round(255 * image).astype(np.uint8)).save(path)
        out.append(path.read_bytes())
    text = TARP.read_text().replace(
        'direction = { uv_angle = 0 }',
        'direction = { uv_angle = 0 }\nmagnitude = { type = "image", file = "growth.png" }')
    recipe = folder / "tarp-texture.toml"
    recipe.write_text(text)
    return recipe, out


def solve(recipe, out, overrides, *, warm):
    """One solve through the pipeline; its manifest figures."""
    from foldgen.pipeline.run import run_variant
    from foldgen.recipe import expand_variants, load_recipe

    variant = expand_variants(load_recipe(recipe, QUIET + list(overrides)))[0]
    cpu = time.process_time()
    result = run_variant(variant, out, progress=False, warm_start=warm)
    cpu = time.process_time() - cpu
    m = json.loads((result.folder / "manifest.json").read_text())
    t, metrics = m["timings"], m["metrics"]
    return {"stage": t["solve_total"], "solver": t["solve"], "cpu": cpu,
            "iterations": m["solver"]["iterations"],
            "lam": metrics.get("wavelength"), "lam_world": metrics.get("wavelength_world"),
            "warm_start": m.get("warm_start"), "area_gain": metrics.get("area_gain"),
            "history": [(h["phase"], h["iterations"]) for h in m["solver"]["history"]],
            "key": m["stage_keys"]["solve"]}


def run_case(name, work: Path, tarp_source: Path):
    """Source (cold, copied from ``tarp_source`` for the tarp cases), warm, cold."""
    warm_root, cold_root = work / "warm", work / "cold"
    work.mkdir(parents=True, exist_ok=True)
    if CASES[name] is None:
        recipe, (before, after) = textures(work)
        (work / "growth.png").write_bytes(before)
        source = solve(recipe, warm_root, [], warm=False)
        (work / "growth.png").write_bytes(after)
        overrides = []
    else:
        recipe, overrides = TARP, CASES[name]
        shutil.copytree(tarp_source, warm_root / "tarp" / ".stages", dirs_exist_ok=True)
        source = None
    warm = solve(recipe, warm_root, overrides, warm=True)
    cold = solve(recipe, cold_root, overrides, warm=False)
    seed = solve(recipe, cold_root, overrides + ["seed=1"], warm=False)
    assert warm["warm_start"] is not None, f"{name}: the warm solve did not warm-start"
    return {"source": source, "warm": warm, "cold": cold, "seed": seed}


def table(rows):
    head = ("| edit | cold: CPU s (wall s) | warm: CPU s (wall s) | warm / cold CPU | "
            "iterations cold → warm | λ cold → warm | λ world cold → warm | "
            "cold seed 1: λ, λ world | area gain cold → warm | transfer |\n"
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    lines = [head]

    def change(a, b):
        return f"{100 * (b / a - 1):+.1f} %"

    for name, runs in rows.items():
        med = {k: {f: statistics.median(r[k][f] for r in runs)
                   for f in ("stage", "cpu", "iterations", "lam", "lam_world", "area_gain")}
               for k in ("cold", "warm", "seed")}
        c, w, s = med["cold"], med["warm"], med["seed"]
        lines.append(
            f"| {name} | {c['cpu']:.1f} ({c['stage']:.1f}) | {w['cpu']:.1f} "
            f"({w['stage']:.1f}) | {100 * w['cpu'] / c['cpu']:.0f} % | {c['iterations']:,.0f} → "
            f"{w['iterations']:,.0f} | {c['lam']:.4f} → {w['lam']:.4f} "
            f"({change(c['lam'], w['lam'])}) | {c['lam_world']:.4f} → {w['lam_world']:.4f} "
            f"({change(c['lam_world'], w['lam_world'])}) | {change(c['lam'], s['lam'])}, "
            f"{change(c['lam_world'], s['lam_world'])} | {c['area_gain']:.3f} → "
            f"{w['area_gain']:.3f} | {runs[0]['warm']['warm_start']['transfer']} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--keep", type=Path, help="work folder to keep (default: a temporary one)")
    args = parser.parse_args(argv)
    work = args.keep or Path(tempfile.mkdtemp(prefix="foldgen-warm-"))
    rows = {name: [] for name in CASES}
    try:
        for r in range(args.repeat):
            # the unedited tarp, solved cold once per round: the tarp cases' start
            base = work / f"r{r}" / "tarp-source"
            source = solve(TARP, base, [], warm=False)
            print(f"round {r + 1}: tarp source (cold) {source['cpu']:.1f} s CPU, "
                  f"{source['iterations']} iterations, λ {source['lam']:.4f}", flush=True)
            for name in CASES:
                out = run_case(name, work / f"r{r}" / name.split()[0], base / "tarp" / ".stages")
                rows[name].append(out)
                w, c = out["warm"], out["cold"]
                print(f"  {name}: cold {c['cpu']:.1f} s CPU ({c['iterations']} it, λ "
                      f"{c['lam']:.4f}, world {c['lam_world']:.4f}); warm {w['cpu']:.1f} s CPU "
                      f"({w['iterations']} it, λ {w['lam']:.4f}, world {w['lam_world']:.4f}; "
                      f"{w['warm_start']['transfer']})", flush=True)
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    print(table(rows))


if __name__ == "__main__":
    main()
