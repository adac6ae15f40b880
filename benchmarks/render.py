"""Benchmark: an 8-frame 512x512 turntable at 64 spp of a 200k-triangle folded asset, per variant.

    .venv/bin/python benchmarks/render.py [--variants llvm_ad_rgb scalar_rgb] [--frames 8]
        [--resolution 512] [--spp 64] [--faces 200000] [--scene studio clay old.xml ...]
        [--out /tmp/foldgen-bench-render] [--json results.json]

Every variant this Mitsuba build has and this machine can load is timed (cuda_ad_rgb,
llvm_ad_rgb, scalar_rgb by default) for every scene given (built-in names or XML files, so an
older template can be timed beside the current one in the same run); the variants that cannot
load are reported with the reason. Reports scene load time, seconds per frame, the total and
the process CPU time (target with llvm_ad_rgb on the 2-core development machine: 40 s or less
for the whole turntable). The machine is shared, so the load average before and after each row
is printed too: compare rows of one run only.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import foldgen  # noqa: F401  (LLVM set-up before drjit)
from foldgen.errors import RenderError
from foldgen.render.turntable import render_turntable
from foldgen.render.variants import DEFAULT_PREFERENCES, available_variants, use_variant

# The synthetic surfaces are test data (tests/helpers/), importable from the repository root.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.helpers.synthetic import folded_torus  # noqa: E402


def asset(faces):
    """A folded torus with about ``faces`` triangles (2 n_major n_minor)."""
    n_minor = max(16, int(round(math.sqrt(faces / 20))))
    n_major = max(32, int(round(faces / (2 * n_minor))))
    return folded_torus(n_major, n_minor, wavelength=0.05, amplitude=0.008)


def load_average():
    """The 1, 5 and 15 minute load averages as a string (as `uptime` prints them)."""
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def time_turntable(v, f, scene, variant, known, args):
    """Time one turntable of ``scene`` with ``variant``; returns the result row (a dict)."""
    label = f"{Path(scene).name if str(scene).endswith('.xml') else scene} {variant}"
    if variant not in known:
        print(f"{label:>28}: not in this Mitsuba build")
        return {"scene": str(scene), "variant": variant, "error": "not built"}
    try:
        use_variant(variant)
    except RenderError as exc:
        print(f"{label:>28}: unavailable ({exc})")
        return {"scene": str(scene), "variant": variant, "error": str(exc)}
    folder = f"{Path(str(scene)).stem}_{variant}"
    # A tiny render first, so that one-time start-up (LLVM, Embree) is not timed. The frame
    # kernel itself depends on the film size and spp, so the timed run still builds it once
    # (or loads it from drjit's kernel cache on a re-run).
    render_turntable(v, f, args.out / f"{folder}_warm", frames=1, resolution=(16, 16), spp=1,
                     scene=scene, material=args.material, variant=variant, progress=False,
                     animation=None)
    load_before = load_average()
    t, cpu = time.perf_counter(), time.process_time()
    res = render_turntable(v, f, args.out / folder, frames=args.frames,
                           resolution=(args.resolution, args.resolution), spp=args.spp,
                           scene=scene, material=args.material, variant=variant, progress=True)
    total, cpu = time.perf_counter() - t, time.process_time() - cpu
    # Each frame's seconds run from its render starting to its PNG written, and frame k's
    # denoising and PNG overlap frame k + 1's render: the whole divided by the frames is the
    # time a frame costs, min and max the latencies.
    per = np.asarray(res["frame_seconds"])
    row = {"scene": str(scene), "variant": variant, "total_s": total, "cpu_s": cpu,
           "load_s": res["load_seconds"], "frame_mean_s": total / args.frames,
           "frame_min_s": float(per.min()), "frame_max_s": float(per.max()),
           "coverage": res["coverage"][0], "frames_dir": str(args.out / folder),
           "load_average_before": load_before, "load_average_after": load_average()}
    print(f"{label:>28}: total {total:6.1f} s  (scene load {res['load_seconds']:.2f} s, "
          f"{total / args.frames:.2f} s/frame, latency min {per.min():.2f}, max {per.max():.2f}; "
          f"CPU {cpu:.1f} s; load average {load_before} -> {row['load_average_after']})")
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", nargs="+", default=list(DEFAULT_PREFERENCES))
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--faces", type=int, default=200_000)
    ap.add_argument("--scene", nargs="+", default=["studio"],
                    help="built-in scene names or XML files, timed one after the other")
    ap.add_argument("--material", default="cloth")
    ap.add_argument("--out", type=Path, default=Path("/tmp/foldgen-bench-render"))
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    v, f = asset(args.faces)
    print(f"asset: folded torus, {len(v)} vertices, {len(f)} triangles; "
          f"{args.frames} frames {args.resolution}x{args.resolution} at {args.spp} spp, "
          f"material {args.material}; {platform.node()}, {os.cpu_count()} CPUs, "
          f"load average {load_average()}")
    known = available_variants()
    results = []
    for scene in args.scene:
        for variant in args.variants:
            results.append(time_turntable(v, f, scene, variant, known, args))
    if args.json:
        args.json.write_text(json.dumps({"faces": int(len(f)), "frames": args.frames,
                                         "resolution": args.resolution, "spp": args.spp,
                                         "machine": platform.node(), "cpus": os.cpu_count(),
                                         "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
