"""How the floor drape (Fig. 1 right), annulus (Fig. 7), brain (Fig. 10 left) and gathers (Fig. 6
right) look, in numbers (#12, item 5).

    .venv/bin/python benchmarks/figures.py [--recipe floor-drape annulus brain gathers]
        [--file RECIPE.toml] [--set KEY=VALUE ...]

Each recipe runs through the pipeline (bake and render off), every variant in turn, in this
process, and prints per variant: CPU seconds of the run, iterations, the manifest's area gain
against the rest lengths' and its self-intersecting pairs, then

- floor-drape: per horizontal band, top first, the spread of the heights (p90 − p10), the
  ridges per row rising 1 cm above the floor and the band's area gain
  (:func:`foldgen.analysis.figures.band_profile`);
- annulus: in the material frame (heights at the base positions) and the world frame (at the
  folded positions seen from above), the crests' angle to the radius (weighted median, share
  within 30°: :func:`~foldgen.analysis.figures.crest_orientation`), λ read round circles
  (:func:`~foldgen.analysis.figures.ring_wavelength`) against the asked λ, beside the
  manifest's ``wavelength`` and ``wavelength_world``, and the s.d. of the outer rim's radius
  (a scalloped rim);
- brain: in the world frame (the folded shape) and the material frame (its radial heights at
  the base directions), the crest orientation coherence length against λ, the structure
  tensor's coherence and the crest correlation at λ and 2λ
  (:func:`~foldgen.analysis.figures.sphere_crest_order`: parallel stripes read several λ, a
  labyrinth about one);
- gathers: in both frames, how far the ridges run out of the painted lines (ridge correlation
  1/e length; "saturated" when they hold to midway between lines), the distance where their
  amplitude falls to 1/e, and the amplitude at 0, ½, 1, 1.5 λ from the line
  (:func:`~foldgen.analysis.figures.gather_profile`).

``--file`` reads that recipe file instead of recipes/<recipe>.toml (one ``--recipe``: e.g. an
earlier version of the recipe, to compare). ``--set`` overrides go to every recipe (e.g. ``surface.edge_length=0.02`` for a quick look).
docs/gallery.md quotes the full-size figures.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
QUIET = ["bake.enabled=false", "render.enabled=false"]


def _floor(manifest: dict) -> float:
    colliders = manifest["resolved_recipe"].get("collider") or []
    return float(colliders[0]["point"][2]) if colliders else 0.0


def report_floor(manifest: dict, rest, folded) -> list[str]:
    from foldgen.analysis.figures import band_profile

    b = band_profile(rest.vertices, folded.faces, folded.vertices, floor=_floor(manifest))
    return [f"  band y {b.y_top[k]:+.2f}..{b.y_bottom[k]:+.2f}: spread {b.spread[k]:.4f} m, "
            f"{b.ridges[k]:.1f} ridges a row, area ×{b.area_gain[k]:.3f}"
            for k in range(len(b.spread))]


def report_annulus(manifest: dict, rest, folded) -> list[str]:
    from foldgen.analysis.figures import crest_orientation, ring_wavelength

    v0, v = rest.vertices, folded.vertices
    r0 = np.hypot(v0[:, 0], v0[:, 1])
    r_in, r_out = float(r0.min()), float(r0.max())
    m = manifest["metrics"]
    lam = m["requested_wavelength"]
    h = v[:, 2] - v0[:, 2]
    lines = [f"  manifest λ {m.get('wavelength') or float('nan'):.4f} (material), "
             f"{m.get('wavelength_world') or float('nan'):.4f} (world), asked {lam}"]
    for frame, points in (("material", v0[:, :2]), ("world", v[:, :2])):
        c = crest_orientation(points, folded.faces, h, r_in, r_out, lam)
        ring, per_ring = ring_wavelength(points, folded.faces, h, r_in, r_out)
        lines.append(f"  {frame}: crests {c.median_deg:.1f}° from radial (median), "
                     f"{100 * c.within_30:.0f} % within 30°; ring λ {ring:.4f} "
                     f"({100 * (ring / lam - 1):+.1f} %), per ring {np.round(per_ring, 3).tolist()}")
    rim = np.hypot(v[rest.vertex_groups["outer"], 0], v[rest.vertex_groups["outer"], 1])
    lines.append(f"  outer rim radius {rim.mean():.4f} ± {rim.std():.4f} m (s.d.)")
    return lines


def report_brain(manifest: dict, rest, folded) -> list[str]:
    from foldgen.analysis.figures import sphere_crest_order

    lam = manifest["metrics"]["requested_wavelength"]
    v0, v = rest.vertices, folded.vertices
    c = v - v.mean(axis=0)
    r = np.linalg.norm(c, axis=1)
    u0 = (v0 - v0.mean(axis=0)) / np.linalg.norm(v0 - v0.mean(axis=0), axis=1)[:, None]
    lines = [f"  folded radius {r.mean():.4f} m, heights p10..p90 {np.percentile(r - r.mean(), 10):+.4f}"
             f"..{np.percentile(r - r.mean(), 90):+.4f} m"]
    # world: the folded shape; material: its radial heights placed at the base directions
    for frame, points in (("world", v), ("material", u0 * r[:, None])):
        o = sphere_crest_order(points, folded.faces, lam)
        lines.append(f"  {frame}: crest orientation coherence length {o.length:.3f} m = "
                     f"{o.length / lam:.2f} λ{' (saturated)' if o.saturated else ''}, tensor "
                     f"coherence {o.coherence:.2f}, C(λ) {np.interp(lam, o.distance, o.correlation):.2f}, "
                     f"C(2λ) {np.interp(2 * lam, o.distance, o.correlation):.2f}")
    return lines


def gather_lines(manifest: dict, rest) -> np.ndarray:
    """y of the centres of the recipe's `bands` (axis v) magnitude on the base grid."""
    layer = manifest["resolved_recipe"]["expansion"][0]
    b = layer["magnitude"]
    lo, hi = rest.vertices[:, 1].min(), rest.vertices[:, 1].max()
    centres = b.get("offset", 0.0) + 0.5 * b["width"] + b["period"] * np.arange(-5, 6)
    centres = centres[(centres > 0) & (centres < 1)]
    return lo + centres * (hi - lo)


def report_gathers(manifest: dict, rest, folded) -> list[str]:
    from foldgen.analysis.figures import gather_profile

    lam = manifest["metrics"]["requested_wavelength"]
    ys = gather_lines(manifest, rest)
    width = manifest["resolved_recipe"]["expansion"][0]["magnitude"]["width"] * float(
        np.ptp(rest.vertices[:, 1]))
    h = folded.vertices[:, 2] - rest.vertices[:, 2]
    lines = [f"  lines at y {np.round(ys, 3).tolist()}, band width {width:.3f} m, λ {lam}"]
    for frame, points in (("material", rest.vertices[:, :2]), ("world", folded.vertices[:, :2])):
        g = gather_profile(points, folded.faces, h, ys, lam)
        at = [0.0, 0.5 * lam, lam, 1.5 * lam]
        amp = [np.interp(d, g.distance, g.amplitude) for d in at]
        lines.append(f"  {frame}: ridge length out of the line {g.ridge_length:.3f} m "
                     f"({g.ridge_length / width:.1f} band widths{', saturated' if g.saturated else ''}), amplitude 1/e at "
                     f"{g.decay_length:.3f} m ({g.decay_length / lam:.2f} λ); amplitude at 0, "
                     f"½, 1, 1.5 λ from the line "
                     f"{' '.join(f'{a:.4f}' for a in amp)} m")
    return lines


REPORTS = {"floor-drape": report_floor, "annulus": report_annulus, "brain": report_brain,
           "gathers": report_gathers}


def main(argv=None) -> int:
    from foldgen.pipeline.run import run_variant
    from foldgen.recipe import expand_variants, load_recipe
    from foldgen.surface.io import load_mesh

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recipe", nargs="*", default=list(REPORTS), choices=list(REPORTS))
    ap.add_argument("--file", type=Path, default=None,
                    help="a recipe file to read instead of recipes/<recipe>.toml (one recipe)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.recipe:
            path = args.file if args.file is not None else ROOT / "recipes" / f"{name}.toml"
            recipe = load_recipe(path, QUIET + args.set)
            for variant in expand_variants(recipe):
                cpu = time.process_time()
                result = run_variant(variant, Path(tmp), progress=False)
                cpu = time.process_time() - cpu
                manifest = json.loads((result.folder / "manifest.json").read_text())
                rest, _ = load_mesh(result.folder / "rest.ply", repair=False)
                folded, _ = load_mesh(result.folder / "folded.ply", repair=False)
                m, s = manifest["metrics"], manifest["solver"]
                print(f"{name} {variant.params or ''}: {cpu:.1f} CPU s, {s['iterations']:,} "
                      f"iterations, converged {s['converged']}, area ×{m['area_gain']:.3f} of "
                      f"×{m['expected_area_gain']:.3f} "
                      f"({100 * (m['area_gain'] / m['expected_area_gain'] - 1):+.1f} %), "
                      f"{m['self_intersections']} self-intersections")
                for line in REPORTS[name](manifest, rest, folded):
                    print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
