"""Render every recipe in recipes/ and write docs/gallery.md with modest-size images.

Each recipe runs through the whole pipeline (bake off; one studio frame at 320², 16 spp
denoised, instead of a turntable; at most 60,000 iterations a stage — the bending square needs
38k — so a recipe that does not converge fails in minutes, not hours), then its first frame is
copied to docs/gallery/<recipe>.png beside a line with the paper figure it reproduces (from the
recipe's header), what the solve measured and the commit it was rendered from.

Why 16 spp denoised (Intel Open Image Denoise, ``render.denoise``): on the tarp's frame it is
as close to a 1024-spp reference as 128 spp denoised and 4 times closer than 128 spp plain
(sRGB RMS 0.0069, 0.0067, 0.0273; docs/benchmarks.md, "Denoised look-dev"), for an eighth of
the samples.

Run: .venv/bin/python scripts/gallery.py [-o out/gallery] [RECIPE ...]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
OVERRIDES = ["bake.enabled=false", "render.turntable_frames=1", "render.resolution=[320,320]",
             "render.spp=16", "render.denoise=true", "render.compare=false"]


def commit() -> str:
    """The short hash of HEAD, with ``+changes`` when the tree differs from it (the gallery
    shows what was rendered, which other people's commits change)."""
    def git(*args):
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True,
                              text=True).stdout.strip()

    head = git("rev-parse", "--short", "HEAD") or "unknown"
    dirty = git("status", "--porcelain", "--untracked-files=no", "--", "foldgen", "recipes",
                "scenes")
    return head + ("+changes" if dirty else "")


def header(recipe_path: Path) -> str:
    """The recipe's header comment as one line (the paper figure it reproduces)."""
    lines = []
    for line in recipe_path.read_text().splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("# ").strip())
    return " ".join(lines)


def _save_row(images: Path, name, head, image, figures) -> None:
    (images / f"{name}.json").write_text(json.dumps([name, head, image, figures, commit()]))


def main(argv=None) -> int:
    from foldgen.errors import FoldgenError
    from foldgen.pipeline import run_variant
    from foldgen.recipe import expand_variants, load_recipe

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recipes", nargs="*", type=Path)
    ap.add_argument("-o", "--out", type=Path, default=ROOT / "out" / "gallery")
    ap.add_argument("--max-iterations", type=int, default=60000,
                    help="iteration cap per stage (a recipe that needs more is reported failed)")
    args = ap.parse_args(argv)
    overrides = OVERRIDES + [f"solver.max_iterations={args.max_iterations}"]
    paths = args.recipes or sorted((ROOT / "recipes").glob("*.toml"))
    images = ROOT / "docs" / "gallery"
    images.mkdir(parents=True, exist_ok=True)
    for path in paths:
        recipe = load_recipe(path, overrides)
        variant = expand_variants(recipe)[0]
        start = time.perf_counter()
        try:
            res = run_variant(variant, args.out, progress=False)
        except FoldgenError as exc:
            _save_row(images, path.stem, header(path), None, f"**failed**: {exc}")
            print(f"{path.stem}: failed: {exc}", file=sys.stderr)
            continue
        manifest = json.loads((res.folder / "manifest.json").read_text())
        frame = res.folder / "renders" / "turntable" / "frame_000.png"
        target = images / f"{path.stem}.png"
        Image.open(frame).convert("RGB").save(target, optimize=True)
        m, s = manifest["metrics"], manifest["solver"]
        bits = [f"{manifest['surface']['vertices']:,} vertices",
                f"{s['iterations']:,} iterations", f"residual {s['residual']:.1e}",
                f"{time.perf_counter() - start:.0f} s"]
        if m.get("wavelength"):
            # the material frame's reading, then the band spectrum's (curved bases with UVs)
            # and the world frame's: what a viewer measures in the folded shape
            lam = f"λ {m['wavelength']:.3f} m"
            if m.get("wavelength_bands"):
                lam += f" UV chart, {m['wavelength_bands']:.3f} band spectrum"
            if m.get("wavelength_world"):
                lam += f", {m['wavelength_world']:.3f} world frame"
            bits.append(f"{lam} (asked {m['requested_wavelength']:.3f})")
        if m.get("area_gain"):
            bits.append(f"area ×{m['area_gain']:.2f} (rest ×{m.get('expected_area_gain') or 0:.2f})")
        bits.append(f"{m.get('self_intersections', '?')} self-intersections")
        _save_row(images, path.stem, header(path), target.relative_to(ROOT / "docs").as_posix(),
                  ", ".join(bits))
        print(f"{path.stem}: {', '.join(bits)}")
    # Rows of earlier runs (one JSON file a recipe) are kept, so recipes can be run apart.
    rows = [json.loads(p.read_text()) for p in sorted(images.glob("*.json"))]
    lines = ["# Gallery", "",
             "Every recipe in `recipes/`, rendered by `scripts/gallery.py` (studio scene, one "
             "turntable frame at 320², 16 spp denoised; the variant shown is each recipe's "
             "first). Each line names the paper figure the recipe reproduces, what its solve "
             "measured on this 2-core machine and the commit it was rendered from. The "
             "seconds are the wall time of the whole variant (solve, preview, render) on a "
             "machine shared with other jobs, first-use compilation included.", ""]
    for name, head, image, figures, *rest in rows:
        lines += [f"## {name}", "", head, ""]
        if image is not None:
            lines += [f"![{name}]({image})", ""]
        lines += [figures + (f" (commit {rest[0]})" if rest else ""), ""]
    (ROOT / "docs" / "gallery.md").write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
