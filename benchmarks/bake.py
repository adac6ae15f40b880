"""Benchmark of the bake stage: 2048² normal + displacement maps from a 500k-triangle folded
sheet onto a 5k-triangle LOD, with the time of each part, and the fidelity figures.

    .venv/bin/python benchmarks/bake.py [--n 500] [--resolution 2048] [--lod-faces 5000] [--repeat 2]

The first repeat includes one-time costs (numba kernels loading from cache, Mitsuba's kernel
compilation); the table reports the best repeat and the first one.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import foldgen  # noqa: F401  (sets up drjit's libLLVM)
from foldgen.bake import bake
from foldgen.bake.fidelity import displacement_fidelity, normal_fidelity

# The synthetic surfaces are test data (tests/helpers/), importable from the repository root.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.helpers.synthetic import folded_sheet  # noqa: E402

PARTS = ("scene", "simplify", "unwrap", "tangents", "rasterise", "distance", "cast", "encode", "pad", "write")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=500, help="grid vertices per side (500 -> 498k triangles)")
    ap.add_argument("--resolution", type=int, default=2048)
    ap.add_argument("--lod-faces", type=int, default=5000)
    ap.add_argument("--padding", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--no-fidelity", action="store_true")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args(argv)

    folded, _, faces, _ = folded_sheet(args.n)
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            out = Path(tmp) / f"run{k}"
            t = time.perf_counter()
            res = bake(folded, faces, out_dir=out, lod_faces=args.lod_faces, resolution=args.resolution,
                       padding=args.padding, formats=("glb",))
            runs.append((time.perf_counter() - t, res.timings))
        best = min(runs, key=lambda r: r[0])
        figures = {"triangles": int(len(faces)), "lod_faces": int(len(res.lod_faces)),
                   "resolution": args.resolution, "variant": res.variant,
                   "covered_texels": res.covered_texels, "missed_texels": res.missed_texels,
                   "miss_fraction": res.miss_fraction, "max_distance": res.max_distance,
                   "charts": res.chart_count, "best_total_s": best[0], "first_total_s": runs[0][0],
                   "parts_best_s": {p: best[1].get(p, 0.0) for p in PARTS},
                   "parts_first_s": {p: runs[0][1].get(p, 0.0) for p in PARTS}}
        if not args.no_fidelity:
            figures["displacement_scalar"] = displacement_fidelity(res, folded, faces, kind="scalar", level=4)
            figures["displacement_vector"] = displacement_fidelity(res, folded, faces, kind="vector", level=4)
            figures["displacement_none"] = displacement_fidelity(res, folded, faces, kind="none", level=4)
            figures["normal_glb"] = normal_fidelity(res, folded, faces, source="glb")
            figures["normal_exr"] = normal_fidelity(res, folded, faces, source="exr")

    print(f"bake: {figures['triangles']} triangles -> LOD {figures['lod_faces']} faces, "
          f"{args.resolution}² maps, Mitsuba {figures['variant']}")
    print(f"{'part':<10} {'best s':>8} {'first s':>8}")
    for p in PARTS:
        print(f"{p:<10} {figures['parts_best_s'][p]:8.3f} {figures['parts_first_s'][p]:8.3f}")
    print(f"{'total':<10} {figures['best_total_s']:8.3f} {figures['first_total_s']:8.3f}   (target <= 5 s)")
    print(f"covered texels {figures['covered_texels']} ({figures['covered_texels'] / args.resolution ** 2:.1%}), "
          f"missed {figures['missed_texels']} ({figures['miss_fraction']:.4%}), charts {figures['charts']}, "
          f"max distance {figures['max_distance'] * 1000:.2f} mm")
    if not args.no_fidelity:
        for k in ("displacement_none", "displacement_scalar", "displacement_vector"):
            d = figures[k]
            print(f"{k:<20} RMS {d['rms'] * 1000:.3f} mm = {d['relative']:.4%} of diagonal "
                  f"(misses {d['miss_to_hi']:.2%} / {d['miss_from_hi']:.2%})")
        for k in ("normal_glb", "normal_exr"):
            d = figures[k]
            print(f"{k:<20} median {d['median_deg']:.2f} deg, p95 {d['p95_deg']:.2f} deg "
                  f"(Sample-Viewer decode: {d['viewer_median_deg']:.2f} / {d['viewer_p95_deg']:.2f})")
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2))
    return figures


if __name__ == "__main__":
    main()
