"""Benchmark: an 8-frame 512x512 turntable at 64 spp of a 200k-triangle folded asset, per variant.

    .venv/bin/python benchmarks/render.py [--variants llvm_ad_rgb scalar_rgb] [--frames 8]
        [--resolution 512] [--spp 64] [--faces 200000] [--out /tmp/foldgen-bench-render]
        [--json results.json]

Every variant this Mitsuba build has and this machine can load is timed (cuda_ad_rgb,
llvm_ad_rgb, scalar_rgb by default); the ones that cannot load are reported with the reason.
Reports scene load time, seconds per frame and the total (target with llvm_ad_rgb on the
2-core development machine: 40 s or less for the whole turntable).
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

import foldgen  # noqa: F401  (LLVM set-up before drjit)
from foldgen.bake.synthetic import folded_torus
from foldgen.errors import RenderError
from foldgen.render.turntable import render_turntable
from foldgen.render.variants import DEFAULT_PREFERENCES, available_variants, use_variant


def asset(faces):
    """A folded torus with about ``faces`` triangles (2 n_major n_minor)."""
    n_minor = max(16, int(round(math.sqrt(faces / 20))))
    n_major = max(32, int(round(faces / (2 * n_minor))))
    return folded_torus(n_major, n_minor, wavelength=0.05, amplitude=0.008)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", nargs="+", default=list(DEFAULT_PREFERENCES))
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--faces", type=int, default=200_000)
    ap.add_argument("--scene", default="studio")
    ap.add_argument("--material", default="cloth")
    ap.add_argument("--out", type=Path, default=Path("/tmp/foldgen-bench-render"))
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    v, f = asset(args.faces)
    print(f"asset: folded torus, {len(v)} vertices, {len(f)} triangles; "
          f"{args.frames} frames {args.resolution}x{args.resolution} at {args.spp} spp, "
          f"scene {args.scene}, material {args.material}; {platform.node()}")
    known = available_variants()
    results = []
    for variant in args.variants:
        if variant not in known:
            print(f"{variant:>12}: not in this Mitsuba build")
            results.append({"variant": variant, "error": "not built"})
            continue
        try:
            use_variant(variant)
        except RenderError as exc:
            print(f"{variant:>12}: unavailable ({exc})")
            results.append({"variant": variant, "error": str(exc)})
            continue
        # A tiny render first, so that kernel compilation of a cold cache is not timed.
        render_turntable(v, f, args.out / f"{variant}_warm", frames=1,
                         resolution=(16, 16), spp=1, scene=args.scene, material=args.material,
                         variant=variant, progress=False, animation=None)
        t = time.perf_counter()
        res = render_turntable(v, f, args.out / variant, frames=args.frames,
                               resolution=(args.resolution, args.resolution), spp=args.spp,
                               scene=args.scene, material=args.material, variant=variant,
                               progress=True)
        total = time.perf_counter() - t
        per = np.asarray(res["frame_seconds"])
        row = {"variant": variant, "total_s": total, "load_s": res["load_seconds"],
               "frame_mean_s": float(per.mean()), "frame_min_s": float(per.min()),
               "frame_max_s": float(per.max()), "coverage": res["coverage"][0],
               "frames_dir": str(args.out / variant)}
        results.append(row)
        print(f"{variant:>12}: total {total:6.1f} s  (scene load {res['load_seconds']:.2f} s, "
              f"{per.mean():.2f} s/frame, min {per.min():.2f}, max {per.max():.2f})")
    if args.json:
        args.json.write_text(json.dumps({"faces": int(len(f)), "frames": args.frames,
                                         "resolution": args.resolution, "spp": args.spp,
                                         "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
