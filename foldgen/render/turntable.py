"""Turntables: N views around the asset from one loaded look-dev scene, as PNGs and an animation.

The scene is loaded once (:class:`~foldgen.render.scenes.LookdevScene`); each frame moves the
camera to azimuth ``a_k = a_0 - k 360 / N`` and turns the scene's light rig with it, so frame k
shows the asset turned by ``+k 360 / N`` degrees about the vertical axis (counter-clockwise seen
from above) under unchanged lighting, as on a physical turntable. Every frame uses the same
sampler seed, so the noise pattern stays put on screen instead of boiling.

:func:`render_growth_turntable` shows the folds forming: frame k is the growth sequence (the
base, then each solver stage's equilibrium) blended linearly at ``k / (N - 1)`` of the way
through it, seen from the turntable's azimuth k. Positions change every frame, so the scene is
built per frame, with one framing and ground height (the bounds of the whole sequence) so the
camera and the shadow stay put while the sheet grows (docs/lookdev.md, "Growth animation").
"""
from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

import numpy as np

from foldgen.errors import RenderError
from foldgen.render import reuse
from foldgen.render.denoise import finish_view, finishing_pool, render_passes
from foldgen.render.preview import atomic_save_png
from foldgen.render.scenes import Asset, LookdevScene

log = logging.getLogger("foldgen.render")

ANIMATION_FORMATS = ("webp", "gif")
#: Lossless WebP effort: method 0 at quality 50 encodes the demo's eight 384² frames in 0.10
#: CPU-s against 0.82 s for the former method 3 at quality 80, for a file of 735 against 510 kB
#: (the same pixels; docs/lookdev.md, "Timings").
WEBP_METHOD, WEBP_QUALITY = 0, 50
#: zlib level of the frame PNGs: 1 writes a 384² frame 3.5 times faster than Pillow's default 6,
#: for a file a quarter larger (the same pixels).
FRAME_PNG_LEVEL = 1


def orbit_azimuths(frames, start=-60.0):
    """Camera azimuths (degrees) of an N-frame turntable: ``start - k 360 / N``."""
    return [float(start) - 360.0 * k / int(frames) for k in range(int(frames))]


def write_animation(frame_paths, out_path, *, frame_seconds=0.25):
    """Write PNG frames as an animated WebP (lossless) or GIF, chosen by the file suffix.

    Written to a temporary name and renamed into place. Returns the path.
    """
    from PIL import Image

    out = Path(out_path)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in ANIMATION_FORMATS:
        raise RenderError(f"animation must end in .webp or .gif; got {out.name!r}")
    frames = []
    for p in frame_paths:
        with Image.open(p) as im:
            frames.append(im.convert("RGB"))
    if not frames:
        raise RenderError("an animation needs at least one frame; got none")
    tmp = out.with_name(f".{out.name}.tmp")
    duration = int(round(1000 * frame_seconds))
    if fmt == "webp":
        frames[0].save(tmp, format="WEBP", save_all=True, append_images=frames[1:],
                       duration=duration, loop=0, lossless=True, method=WEBP_METHOD,
                       quality=WEBP_QUALITY)
    else:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:],
                       duration=duration, loop=0, optimize=False)
    tmp.replace(out)
    return out


def render_turntable(vertices, faces, out_dir, *, frames=8, resolution=(512, 512), spp=64,
                     elevation=25.0, fov=35.0, scene="studio", material="cloth", variant=None,
                     overrides=None, start_azimuth=None, animation="webp", seed=0,
                     progress=True, normals=None, denoise=False):
    """Render a turntable of a mesh into ``out_dir``.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    out_dir : str or Path
        Receives ``frame_000.png`` ... and ``turntable.webp`` (or ``.gif``); created.
    frames : int
        Number of views, evenly spaced over 360 degrees.
    resolution : (width, height)
    spp : int
    elevation, fov : float
        Degrees; the bounding sphere fills the frame's smaller side at distance 1.
    scene, material : str or Path
        Built-in names (:data:`~foldgen.render.scenes.SCENES`, :data:`~foldgen.render.scenes.
        MATERIALS`) or XML files.
    variant : str, sequence of str or None
        Mitsuba variant or preference list; the one used is returned.
    overrides : dict, optional
        See :class:`~foldgen.render.scenes.LookdevScene`.
    start_azimuth : float, optional
        Azimuth of frame 0 (default ``overrides["camera"]["azimuth"]`` or -60).
    animation : "webp", "gif" or None
    seed : int
        Sampler seed of every frame.
    progress : bool
        Draw a tqdm bar on stderr.
    normals : (n, 3) float, optional
    denoise : bool
        Denoise every frame (:func:`~foldgen.render.denoise.render_denoised`).

    Returns
    -------
    dict
        ``frames`` (list of str), ``animation`` (str or None), ``variant``, ``seconds`` (total),
        ``load_seconds``, ``frame_seconds`` (list: each frame's render start to its PNG;
        frames overlap, see :func:`_render_frames`), ``azimuths``, ``coverage`` (fraction of
        pixels whose centre ray hits the asset, per frame), ``scene``, ``material``,
        ``resolution``, ``spp``, ``elevation``, ``fov``, ``denoised`` (every frame) and
        ``denoise`` (frame 0's denoiser record).
    """
    start = time.perf_counter()
    count = int(frames)
    if count < 1:
        raise RenderError(f"frames must be at least 1; got {frames!r}")
    if animation not in (None, *ANIMATION_FORMATS):
        raise RenderError(f"animation must be one of {ANIMATION_FORMATS} or None; got {animation!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lookdev = LookdevScene([Asset(vertices, faces, normals=normals)], scene=scene,
                           material=material, resolution=resolution, spp=spp,
                           elevation=elevation, fov=fov, variant=variant, overrides=overrides)
    load_seconds = time.perf_counter() - start
    az0 = lookdev.azimuth if start_azimuth is None else float(start_azimuth)
    azimuths = orbit_azimuths(count, az0)
    coverage, records = [], []

    reuse.clear()

    def frame(k):
        # The mask before the render: the first mask builds a second scene, and new shapes
        # change the render kernel, which frame 1 would then compile again (0.25 s).
        coverage.append(float(lookdev.asset_mask(azimuths[k]).mean()))
        return render_passes(lookdev, azimuth=azimuths[k], seed=seed, denoise=denoise)

    def finish(k, passes):
        pixels, record, rgba = finish_view(passes)
        records.append(record)
        if k == 0:  # the comparison sheet's folded panel, when it is the same view
            reuse.publish(reuse.key(lookdev, azimuth=azimuths[0], seed=seed, denoise=denoise),
                          pixels, record, rgba)
        return pixels

    paths, seconds, anim = _render_frames(
        count, frame, finish, out, "frame",
        animation and f"turntable.{animation}", desc=f"turntable ({lookdev.variant})",
        progress=progress)
    total = time.perf_counter() - start
    log.info("turntable: %d frames %dx%d at %d spp with %s in %.1f s", count, lookdev.width,
             lookdev.height, lookdev.spp, lookdev.variant, total)
    return {
        "frames": paths, "animation": anim, "variant": lookdev.variant, "seconds": total,
        "load_seconds": load_seconds, "frame_seconds": seconds, "azimuths": azimuths,
        "coverage": coverage, "scene": str(scene), "material": str(material),
        "resolution": [lookdev.width, lookdev.height], "spp": lookdev.spp,
        "elevation": lookdev.elevation, "fov": lookdev.fov,
        "denoised": all(r["denoised"] for r in records), "denoise": records[0],
    }


def growth_frame(frames, s):
    """Positions ``s`` in [0, 1] of the way through the sequence ``frames`` (each (n, 3)),
    linear between neighbours, the same time per step. Returns (n, 3) float64."""
    seq = [np.asarray(f, dtype=np.float64) for f in frames]
    if len(seq) == 1:
        return seq[0].copy()
    x = min(max(float(s), 0.0), 1.0) * (len(seq) - 1)
    k = min(int(np.floor(x)), len(seq) - 2)
    w = x - k
    return (1.0 - w) * seq[k] + w * seq[k + 1]


def render_growth_turntable(frames_in, faces, out_dir, *, frames=16, resolution=(384, 384),
                            spp=16, elevation=25.0, fov=35.0, scene="studio", material="cloth",
                            variant=None, overrides=None, start_azimuth=None, turns=1.0,
                            animation="webp", seed=0, progress=True, denoise=False):
    """A turntable during which the surface grows through ``frames_in``.

    Parameters
    ----------
    frames_in : sequence of (n, 3) float
        The growth sequence of one mesh, in time order (at least one).
    faces : (m, 3) int
    out_dir : str or Path
        Receives ``growth_000.png`` ... and ``growth.webp`` (or ``.gif``); created.
    frames : int
        Rendered frames: frame k shows ``growth_frame(frames_in, k / (frames - 1))``.
    turns : float
        Turns of the turntable over the animation (0: a fixed camera).
    resolution, spp, elevation, fov, scene, material, variant, overrides, start_azimuth,
    animation, seed, progress, denoise
        As :func:`render_turntable`.

    Returns
    -------
    dict
        ``frames`` (list of str), ``animation``, ``variant``, ``seconds``, ``frame_seconds``,
        ``azimuths``, ``growth`` (the fraction of the sequence per frame), ``keyframes``,
        ``resolution``, ``spp``, ``denoised``.
    """
    start = time.perf_counter()
    count = int(frames)
    seq = [np.asarray(f, dtype=np.float64) for f in frames_in]
    if count < 1 or not seq:
        raise RenderError(f"a growth turntable needs frames >= 1 and a growth sequence; got "
                          f"frames={frames!r} and {len(seq)} position sets")
    if any(f.shape != seq[0].shape for f in seq):
        raise RenderError(f"the growth sequence's position sets differ in shape "
                          f"({sorted({f.shape for f in seq})}); expected one mesh's vertices")
    if animation not in (None, *ANIMATION_FORMATS):
        raise RenderError(f"animation must be one of {ANIMATION_FORMATS} or None; got {animation!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lo = np.min([f.min(axis=0) for f in seq], axis=0)
    hi = np.max([f.max(axis=0) for f in seq], axis=0)
    growth = [k / (count - 1) if count > 1 else 1.0 for k in range(count)]
    azimuths, used, denoised = [], [], []

    def render(k):
        lookdev = LookdevScene([Asset(growth_frame(seq, growth[k]), faces)], scene=scene,
                               material=material, resolution=resolution, spp=spp,
                               elevation=elevation, fov=fov, variant=variant,
                               overrides=overrides, frame_bounds=(lo, hi), ground_z=float(lo[2]))
        az0 = lookdev.azimuth if start_azimuth is None else float(start_azimuth)
        azimuths.append(az0 - 360.0 * float(turns) * k / count)
        used.append(lookdev.variant)
        return render_passes(lookdev, azimuth=azimuths[-1], seed=seed, denoise=denoise)

    def finish(k, passes):
        pixels, record, _ = finish_view(passes)
        denoised.append(record["denoised"])
        return pixels

    paths, seconds, anim = _render_frames(count, render, finish, out, "growth",
                                          animation and f"growth.{animation}",
                                          desc="growth turntable", progress=progress)
    name = used[-1] if used else None
    total = time.perf_counter() - start
    log.info("growth turntable: %d frames over %d keyframes with %s in %.1f s", count,
             len(seq), name, total)
    return {"frames": paths, "animation": anim, "variant": name, "seconds": total,
            "frame_seconds": seconds, "azimuths": azimuths, "growth": growth,
            "keyframes": len(seq), "resolution": [int(r) for r in resolution], "spp": int(spp),
            "denoised": all(denoised)}


def _render_frames(count, render, finish, out, stem, animation, *, desc, progress):
    """Frames saved as ``<stem>_<k>.png`` in ``out``, then the animation file named
    ``animation`` (None: none). Returns ``(paths, seconds, animation path or None)``.

    ``render(k)`` (the Mitsuba passes, :func:`~foldgen.render.denoise.render_passes`) runs in
    this thread, one frame after the other; ``finish(k, passes)`` ((h, w, 3) uint8: OIDN and
    the sRGB encoding) and the PNG write run in one worker thread, frame k there while frame
    k + 1 renders here. Both sides release the GIL for their heavy parts and each uses both
    cores, so the steps that are single-threaded (the sRGB encoding, the PNG write, Python
    between kernels) overlap the other side's work instead of leaving a core idle. The
    results are those of the same steps one after the other (each frame's inputs are its own;
    tests/test_lookdev_turntable.py). ``seconds[k]``: from frame k's render starting to its PNG
    being written (the frames overlap, so they add up to more than the whole).
    """
    from tqdm import tqdm

    paths: list = [None] * count
    seconds: list = [0.0] * count
    bar = tqdm(total=count, desc=desc, unit="frame", disable=not progress, leave=False,
               file=sys.stderr)

    def done(k, passes, t):
        pixels = finish(k, passes)
        paths[k] = str(atomic_save_png(pixels, out / f"{stem}_{k:03d}.png",
                                       compress_level=FRAME_PNG_LEVEL))
        seconds[k] = time.perf_counter() - t
        bar.update(1)

    pending = []
    try:
        with finishing_pool("frames") as pool:
            for k in range(count):
                t = time.perf_counter()
                passes = render(k)
                # At most two frames' images wait or are in the worker (memory stays bounded
                # when OIDN is slower than the renders).
                while len(pending) >= 2:
                    pending.pop(0).result()
                pending.append(pool.submit(done, k, passes, t))
            for fut in pending:
                fut.result()  # raises what the worker raised
    finally:
        bar.close()
    anim = str(write_animation(paths, out / animation)) if animation else None
    return paths, seconds, anim


def rotate_z(vertices, degrees, centre=None):
    """Vertices turned by ``degrees`` about the vertical axis through ``centre`` (default the
    bounding-box centre). Returns a new (n, 3) float64 array."""
    v = np.asarray(vertices, dtype=np.float64)
    c = 0.5 * (v.min(axis=0) + v.max(axis=0)) if centre is None else np.asarray(centre, float)
    a = np.radians(degrees)
    rot = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return (v - c) @ rot.T + c
