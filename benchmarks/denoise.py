"""Benchmark: denoised look-dev renders (#15) against a 1024-spp reference, and their cost.

    .venv/bin/python benchmarks/denoise.py [--ply FOLDED.ply] [--resolution 512]
        [--spp 16 32 64 128] [--reference-spp 1024] [--turntables 16d 32d 128]
        [--frames 8] [--variant llvm_ad_rgb] [--sampler multijitter] [--images docs/images]
        [--out /tmp/foldgen-bench-denoise] [--json results.json]

The asset is the default tarp's folded surface (``recipes/tarp.toml`` solved here, bake and
render off, unless ``--ply`` names a folded.ply), in the studio scene with the cloth material,
frame 0 of the turntable (azimuth -60, elevation 25). For every spp the frame is rendered plain
and denoised (:func:`foldgen.render.denoise.render_denoised`), and both are compared with a
render of the same frame at ``--reference-spp`` (another sampler seed; cached under ``--out``):
RMS of the 8-bit sRGB values (in [0, 1]) over the whole frame and over the asset's pixels.
Then whole turntables are timed with ``render_turntable`` (``16d``: 16 spp denoised, ``128``:
128 spp plain), each after an untimed one that builds the render kernels. ``--images`` writes
160-pixel crops of frame 0 (plain, denoised, reference) and a labelled sheet of them.

Note that foldgen's sampler depends on spp (``preview._sampler_for``): low-discrepancy at 16,
64, 256 and 1024, independent at 32 and 128 (not powers of four), which is noisier;
``--sampler`` replaces that choice for every render but the reference (e.g. ``multijitter``,
which takes any count), to see how much of a row is the sampler's.
The machine is shared: the load average is printed beside every timing.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import foldgen  # noqa: F401  (LLVM set-up before drjit)
from foldgen.render.denoise import QUALITY, render_denoised
from foldgen.render.preview import _sampler_for, composite_srgb, contact_sheet
from foldgen.render.scenes import Asset, LookdevScene
from foldgen.render.turntable import render_turntable

ROOT = Path(__file__).resolve().parents[1]


def load_average():
    """The 1, 5 and 15 minute load averages as a string (as `uptime` prints them)."""
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def tarp_surface(args):
    """(vertices (n, 3), faces (m, 3)) of the folded tarp: ``--ply`` or a fresh solve."""
    from foldgen.io.ply import read_ply

    path = args.ply
    if path is None:
        from foldgen.pipeline import run_variant
        from foldgen.recipe import expand_variants, load_recipe

        recipe = load_recipe(ROOT / "recipes" / "tarp.toml",
                             ["render.enabled=false", "bake.enabled=false"])
        t = time.perf_counter()
        res = run_variant(expand_variants(recipe)[0], args.out / "solve", progress=False)
        path = res.folder / "folded.ply"
        print(f"solved the tarp in {time.perf_counter() - t:.1f} s: {path}")
    v, f, _, _ = read_ply(path)
    return v, f


def scene(v, f, args, spp):
    return LookdevScene([Asset(v, f)], scene="studio", material="cloth",
                        resolution=(args.resolution, args.resolution), spp=spp,
                        variant=args.variant)


def reference(v, f, args):
    """The reference frame, (h, w, 3) uint8 sRGB, rendered once and cached by mesh and size."""
    key = hashlib.sha256(np.ascontiguousarray(v).tobytes() + np.ascontiguousarray(f).tobytes())
    path = args.out / f"reference_{args.resolution}_{args.reference_spp}_{key.hexdigest()[:12]}.npy"
    if path.exists():
        print(f"reference: {path} (cached)")
        return np.load(path)
    sc = scene(v, f, args, args.reference_spp)
    t = time.perf_counter()
    pixels = composite_srgb(sc.render_linear(seed=1000), sc.background)
    print(f"reference: {args.reference_spp} spp in {time.perf_counter() - t:.1f} s "
          f"(load {load_average()})")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, pixels)
    return pixels


def rms(a, b, mask=None):
    """RMS of the difference of two uint8 sRGB images, in [0, 1], optionally over ``mask``."""
    d = (np.asarray(a, np.float64) - np.asarray(b, np.float64)) / 255.0
    return float(np.sqrt(np.mean((d if mask is None else d[mask]) ** 2)))


def frame_rows(v, f, args, ref):
    """Plain and denoised frame 0 at every ``--spp``: RMS against ``ref`` and seconds."""
    rows, images, mask = [], {}, None
    for spp in args.spp:
        sc = scene(v, f, args, spp)
        if mask is None:
            mask = sc.asset_mask()
        # Untimed, with the timed renders' seed: it builds both render kernels (the sampler
        # seed is part of a kernel, so another seed would compile them again).
        render_denoised(sc, seed=0, denoise=True)
        row = {"spp": spp, "sampler": _sampler_for(spp), "load_average": load_average()}
        for denoise in (False, True):
            t = time.perf_counter()
            pixels, record = render_denoised(sc, seed=0, denoise=denoise)
            label = "denoised" if denoise else "plain"
            row[f"{label}_s"] = time.perf_counter() - t
            row[f"{label}_rms"], row[f"{label}_rms_asset"] = rms(pixels, ref), rms(pixels, ref, mask)
            row[f"{label}_record"] = record
            images[spp, denoise] = pixels
        rows.append(row)
        print(f"{spp:5d} spp ({row['sampler']:>11}): plain RMS {row['plain_rms']:.4f} "
              f"(asset {row['plain_rms_asset']:.4f}) {row['plain_s']:.2f} s | denoised RMS "
              f"{row['denoised_rms']:.4f} (asset {row['denoised_rms_asset']:.4f}) "
              f"{row['denoised_s']:.2f} s | load {row['load_average']}", flush=True)
    return rows, images, mask


def turntable_rows(v, f, args):
    """Whole ``--frames`` turntables, e.g. ``16d`` (16 spp denoised) or ``128`` (plain)."""
    rows = []
    for spec in args.turntables:
        denoise = spec.endswith("d")
        spp = int(spec.rstrip("d"))
        kw = dict(frames=args.frames, resolution=(args.resolution, args.resolution), spp=spp,
                  scene="studio", material="cloth", variant=args.variant, denoise=denoise,
                  progress=False)
        # Untimed first: the frame kernels depend on the film size and spp.
        render_turntable(v, f, args.out / f"warm_{spec}", **dict(kw, frames=1), animation=None)
        before = load_average()
        t, cpu = time.perf_counter(), time.process_time()
        res = render_turntable(v, f, args.out / f"turntable_{spec}", **kw)
        total, cpu = time.perf_counter() - t, time.process_time() - cpu
        row = {"spp": spp, "denoised": res["denoised"], "total_s": total, "cpu_s": cpu,
               # The whole divided by the frames: render_turntable overlaps frame k's
               # denoising with frame k + 1's render, so its per-frame seconds (each frame's
               # render start to PNG) add up to more than the whole.
               "frame_mean_s": total / args.frames,
               "load_average_before": before, "load_average_after": load_average()}
        rows.append(row)
        print(f"turntable {args.frames} x {args.resolution}² at {spp} spp "
              f"{'denoised' if denoise else 'plain'}: {total:.1f} s "
              f"({row['frame_mean_s']:.2f} s a frame, process CPU {cpu:.1f} s; load "
              f"{before} -> {row['load_average_after']})", flush=True)
    return rows


def write_crops(images, ref, mask, folder, size=160):
    """160-pixel crops of frame 0 below the asset's centre (its front edge and the ground's
    contact shadow: both the asset's and the ground's noise show), and a labelled sheet."""
    ys, xs = np.nonzero(mask)
    cy = int(np.clip(ys.mean() + 3 * size // 8, size // 2, mask.shape[0] - size // 2))
    cx = int(np.clip(xs.mean(), size // 2, mask.shape[1] - size // 2))
    box = np.s_[cy - size // 2:cy + size // 2, cx - size // 2:cx + size // 2]
    wanted = [((16, False), "denoise-16spp.png", "16 spp"),
              ((16, True), "denoise-16spp-denoised.png", "16 spp denoised"),
              ((32, True), "denoise-32spp-denoised.png", "32 spp denoised"),
              ((128, False), "denoise-128spp.png", "128 spp"),
              (None, "denoise-reference.png", "1024 spp reference")]
    from PIL import Image

    folder.mkdir(parents=True, exist_ok=True)
    paths, labels = [], []
    for key, name, label in wanted:
        pixels = ref if key is None else images.get(key)
        if pixels is None:
            continue
        path = folder / name
        Image.fromarray(np.ascontiguousarray(pixels[box])).save(path, optimize=True)
        paths.append(path)
        labels.append(label)
    sheet = contact_sheet(paths, folder / "denoise-crops.png", labels, columns=len(paths))
    with Image.open(sheet) as im:
        im.load()
    im.save(sheet, optimize=True)  # the docs' images stay small (contact_sheet does not optimise)
    for p in [*paths, sheet]:
        print(f"{p.relative_to(ROOT) if p.is_relative_to(ROOT) else p}: "
              f"{p.stat().st_size / 1024:.0f} kB")


def print_table(rows, turns, args):
    # One frame's seconds swing by 2x on this shared machine (they are in the JSON); the
    # turntables' per-frame means are the timing to read.
    print("\n| spp | sampler | plain RMS (frame / asset) | denoised RMS (frame / asset) |\n"
          "|---:|---|---:|---:|")
    for r in rows:
        print(f"| {r['spp']} | {r['sampler']} | {r['plain_rms']:.4f} / {r['plain_rms_asset']:.4f} "
              f"| {r['denoised_rms']:.4f} / {r['denoised_rms_asset']:.4f} |")
    print(f"\n| {args.frames}-frame turntable | total s | s a frame | process CPU s | load before "
          f"→ after |\n|---|---:|---:|---:|---|")
    for r in turns:
        kind = "denoised" if r["denoised"] else "plain"
        print(f"| {r['spp']} spp {kind} | {r['total_s']:.1f} | {r['frame_mean_s']:.2f} | "
              f"{r['cpu_s']:.1f} | {r['load_average_before']} → {r['load_average_after']} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ply", type=Path, help="a folded.ply (default: solve recipes/tarp.toml)")
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--spp", type=int, nargs="+", default=[16, 32, 64, 128])
    ap.add_argument("--reference-spp", type=int, default=1024)
    ap.add_argument("--turntables", nargs="*", default=["16d", "32d", "128"],
                    help="turntables to time: spp, with a trailing d for denoised")
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--variant", default="llvm_ad_rgb")
    ap.add_argument("--sampler", help="Mitsuba sampler for every render but the reference "
                    "(default: foldgen's choice by spp)")
    ap.add_argument("--images", type=Path, help="write the crops here (e.g. docs/images)")
    ap.add_argument("--out", type=Path, default=Path("/tmp/foldgen-bench-denoise"))
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, python "
          f"{platform.python_version()}, OIDN quality {QUALITY!r}, load {load_average()}")
    v, f = tarp_surface(args)
    print(f"asset: {len(v):,} vertices, {len(f):,} faces; {args.resolution}² studio/cloth, "
          f"{args.variant}")
    ref = reference(v, f, args)
    if args.sampler:
        import foldgen.render.scenes as scenes

        scenes._sampler_for = lambda spp: args.sampler  # the look-dev scenes' one choice
        globals()["_sampler_for"] = scenes._sampler_for
    rows, images, mask = frame_rows(v, f, args, ref)
    if args.images is not None:
        write_crops(images, ref, mask, args.images)
    turns = turntable_rows(v, f, args)
    print_table(rows, turns, args)
    if args.json is not None:
        args.json.write_text(json.dumps({"frames": rows, "turntables": turns}, indent=1,
                                        default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
