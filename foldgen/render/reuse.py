"""A render the render stage made twice, made once: the turntable's frame 0 stands in for the
comparison sheet's "folded high-res" panel when the two are the same picture.

The turntable's first view and the comparison's folded panel are the same scene when the
recipe's film size and spp are the comparison's (the demo: 384², 16 spp, denoised), and the
comparison's ground (the lowest point of all its panels' meshes) is the folded surface's own
lowest point: same mesh, normalisation, ground, camera (azimuth ``-60``, the recipe's
elevation and fov), seed and denoiser. The demo's two PNGs were bit-identical before this
module (docs/benchmarks.md), so the comparison rendered the beauty, the AOV pass and the OIDN
filter of that view a second time (about 1 CPU-s of the demo's render stage).

:func:`publish` keeps one view's results (``render_turntable`` publishes its frame 0, after
clearing what an earlier turntable left); :func:`lookup` returns them for a scene and view whose
:meth:`~foldgen.render.scenes.LookdevScene.view_key` is the same, else None. The key digests
every input of the render (files, parameters, arrays, pose, seed, denoise settings), so a hit is
exactly the picture a render would give (renders are deterministic: the same inputs give
bit-identical images, tests/test_lookdev_reuse.py). Only one view is kept, so memory stays at one
frame; a turntable that starts clears it, so repeated stage runs in one process (benchmarks)
render their own frames. ``FOLDGEN_RENDER_REUSE=0`` turns it off.
"""
from __future__ import annotations

import os
import threading

import numpy as np

from foldgen.render.denoise import AOV_SPP, AOVS, QUALITY

_LOCK = threading.Lock()
_KEPT: dict[str, tuple] = {}


def enabled() -> bool:
    """False when ``FOLDGEN_RENDER_REUSE`` is ``0`` (or ``false``/``no``/``off``)."""
    return os.environ.get("FOLDGEN_RENDER_REUSE", "1").strip().lower() not in ("0", "false",
                                                                                "no", "off")


def key(scene, *, seed, denoise, azimuth=None, elevation=None) -> str:
    """The scene's :meth:`view_key` for :func:`~foldgen.render.denoise.render_view`'s output
    (the denoiser's settings included)."""
    return scene.view_key(azimuth, elevation, seed, denoise=bool(denoise), quality=QUALITY,
                          aovs=AOVS, aov_spp=AOV_SPP)


def clear() -> None:
    """Forget the kept view."""
    with _LOCK:
        _KEPT.clear()


def publish(view_key: str, pixels, record, rgba) -> None:
    """Keep one view's ``render_view`` results (copies), replacing any kept before."""
    if not enabled():
        return
    entry = (np.array(pixels, copy=True), dict(record), np.array(rgba, copy=True))
    with _LOCK:
        _KEPT.clear()
        _KEPT[view_key] = entry


def lookup(scene, *, seed, denoise, azimuth=None, elevation=None):
    """``(pixels, record, rgba)`` (copies) kept for this scene's view, or None."""
    if not enabled():
        return None
    with _LOCK:
        if not _KEPT:
            return None  # no digest to compute
    k = key(scene, seed=seed, denoise=denoise, azimuth=azimuth, elevation=elevation)
    with _LOCK:
        entry = _KEPT.get(k)
    if entry is None:
        return None
    pixels, record, rgba = entry
    return np.array(pixels, copy=True), dict(record, reused=True), np.array(rgba, copy=True)
