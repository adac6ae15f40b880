"""How the floor drape (paper Fig. 1 right) and the annulus (Fig. 7) look, in numbers (#12, item 5).

    .venv/bin/python benchmarks/figures.py [--recipe floor-drape annulus] [--set KEY=VALUE ...]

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
  (a scalloped rim).

``--set`` overrides go to every recipe (e.g. ``surface.edge_length=0.02`` for a quick look).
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


REPORTS = {"floor-drape": report_floor, "annulus": report_annulus}


def main(argv=None) -> int:
    from foldgen.pipeline.run import run_variant
    from foldgen.recipe import expand_variants, load_recipe
    from foldgen.surface.io import load_mesh

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recipe", nargs="*", default=list(REPORTS), choices=list(REPORTS))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.recipe:
            recipe = load_recipe(ROOT / "recipes" / f"{name}.toml", QUIET + args.set)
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
