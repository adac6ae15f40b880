"""Denoised look-dev renders: Intel Open Image Denoise (OIDN) on the CPU, guided by Mitsuba AOVs.

A render at 16-32 samples per pixel plus a cheap second pass of arbitrary output variables
(AOVs: the visible surface's albedo and shading normal, Mitsuba's ``aov`` integrator) is
filtered by OIDN's ``RT`` filter, which keeps the edges and texture the AOVs show and removes
the sampling noise between them; measured on the tarp (docs/benchmarks.md, "Denoised
look-dev"), the denoised 16-spp frame is closer to a 1024-spp reference than the plain 128-spp
one, for a fraction of the time.

Why OIDN through ``pyoidn``: OIDN is the production CPU denoiser (Blender, Cycles, Arnold),
runs on any x86-64 or ARM CPU with no GPU, and ``pyoidn`` (OIDN 2.5) ships it as a wheel that
takes numpy arrays; the older ``oidn`` binding (OIDN 1.4) does not load (its wheel lacks the
``libtbb.so.12`` name its library asks for). Mitsuba 3.9's own denoiser is OptiX, CUDA only.

Why the AOVs are a separate pass: 3.9.1's ``aov`` integrator, given the scene's integrator as a
child, renders that child once for the image and again inside its own sampling loop, about 4
times the plain render's cost (measured); on its own it costs one ray cast and one BSDF lookup
per sample, and :data:`AOV_SPP` samples are enough for surfaces seen directly (no depth of
field or motion blur, so the AOVs are noise-free up to edge antialiasing: ``cleanAux``).

The denoiser is optional at run time: when ``pyoidn`` is missing or OIDN fails, a warning is
logged once and the plain render is used, never an error; every result says whether it was
denoised (:func:`render_denoised` returns the record that goes into the manifest).
"""
from __future__ import annotations

import contextlib
import logging
import os
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from foldgen.errors import RenderError
from foldgen.mitsuba.variants import variant_scope
from foldgen.render.colormap import linear_to_srgb, srgb_to_linear
from foldgen.render.composite import composite_srgb

log = logging.getLogger("foldgen.render")

#: The AOVs the denoiser is guided by: diffuse albedo and shading normal of the first hit
#: (Mitsuba 3.9.1 ``aov`` integrator types; channels albedo.R/G/B then nn.X/Y/Z).
AOVS = "albedo:albedo,nn:sh_normal"
#: Samples per pixel of the AOV pass (at most the render's own count).
AOV_SPP = 4
#: OIDN filter quality ("fast", "balanced" or "high"). On the tarp at 512² and 16 spp, "fast"
#: is within 4 % of "balanced"'s RMS error at half its time (docs/benchmarks.md).
QUALITY = "fast"

_WARNED: set[str] = set()
_INTEGRATORS: dict[str, object] = {}


def _oidn():
    """The ``pyoidn`` module; ImportError/OSError when it or the OIDN library cannot load."""
    import pyoidn

    return pyoidn


def denoiser_problem() -> str | None:
    """None when OIDN loads here, else why not (one line, for the warning and the record)."""
    try:
        _oidn()
    except (ImportError, OSError) as exc:
        return f"Open Image Denoise unavailable ({type(exc).__name__}: {exc}); install pyoidn"
    return None


def _warn_once(reason: str) -> None:
    if reason not in _WARNED:
        _WARNED.add(reason)
        log.warning("denoise: %s; rendering without denoising", reason)


def _image(name, array, shape=None):
    a = np.asarray(array, dtype=np.float32)
    if a.ndim != 3 or a.shape[2] != 3 or (shape is not None and a.shape != shape):
        want = f"{shape}" if shape is not None else "(height, width, 3)"
        raise RenderError(f"denoise: {name} must be a float image of shape {want}; "
                          f"got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise RenderError(f"denoise: {name} has NaN or infinite values; expected finite ones")
    return np.ascontiguousarray(a)


def denoise_image(color, albedo=None, normal=None, *, clean_aux=True, quality=QUALITY):
    """OIDN's ``RT`` filter on one HDR image.

    Parameters
    ----------
    color : (h, w, 3) float
        Linear radiance (any non-negative range: OIDN is run in HDR mode).
    albedo : (h, w, 3) float, optional
        Diffuse albedo in [0, 1]; with ``normal``, what keeps texture and edges sharp.
    normal : (h, w, 3) float, optional
        Shading normals in [-1, 1], any consistent space, need not be unit (pixel averages).
        OIDN takes a normal only together with an albedo.
    clean_aux : bool
        The auxiliary images are noise-free (OIDN then trusts them fully); set False for AOVs
        with noise of their own (depth of field, motion blur, few samples through glass).
    quality : str
        "fast", "balanced" or "high".

    Returns
    -------
    (h, w, 3) float32

    Raises
    ------
    RenderError
        Wrong shapes or non-finite values.
    ImportError, OSError, RuntimeError
        OIDN could not load or failed (:func:`render_denoised` turns these into a fallback).
    """
    c = _image("color", color)
    a = None if albedo is None else _image("albedo", albedo, c.shape)
    n = None if normal is None else _image("normal", normal, c.shape)
    if n is not None and a is None:
        raise RenderError("denoise: a normal image needs an albedo image too (OIDN's rule); "
                          "got a normal only")
    oidn = _oidn()
    out = oidn.denoise(np.maximum(c, 0.0), albedo=a, normal=n, hdr=True,
                       clean_aux=bool(clean_aux and a is not None), quality=quality)
    return np.asarray(out, dtype=np.float32)


def aov_integrator(variant):
    """Mitsuba's ``aov`` integrator for :data:`AOVS` in ``variant`` (made once per variant)."""
    if variant not in _INTEGRATORS:
        with variant_scope(variant):
            import mitsuba as mi

            _INTEGRATORS[variant] = mi.load_dict({"type": "aov", "aovs": AOVS})
    return _INTEGRATORS[variant]


def aov_spp(spp) -> int:
    """Samples per pixel of the AOV pass for a render at ``spp``."""
    return max(1, min(int(spp), AOV_SPP))


def denoise_rgba(rgba, aovs, background):
    """Denoise a premultiplied render over its background.

    Parameters
    ----------
    rgba : (h, w, 4) float
        Linear premultiplied RGB and coverage alpha (what the look-dev scenes render).
    aovs : (h, w, 6) float
        Albedo RGB then shading normal XYZ (the :data:`AOVS` pass; zero where rays miss).
    background : (3,) float
        sRGB colour behind the asset.

    Returns
    -------
    (h, w, 3) float32
        Denoised linear RGB of the composited image.
    """
    rgba = np.asarray(rgba, dtype=np.float32)
    aovs = np.asarray(aovs, dtype=np.float32)
    if rgba.ndim != 3 or rgba.shape[2] != 4 or aovs.shape != rgba.shape[:2] + (6,):
        raise RenderError(f"denoise: expected an (h, w, 4) render and (h, w, 6) AOVs of the "
                          f"same size; got {rgba.shape} and {aovs.shape}")
    bg = srgb_to_linear(np.asarray(background, dtype=np.float64)).astype(np.float32)
    empty = 1.0 - np.clip(rgba[..., 3:4], 0.0, 1.0)
    # Denoise what is shown: the background composited in first, so the asset's silhouette is
    # an edge of the image, and the albedo of uncovered pixels is the background's own colour.
    color = rgba[..., :3] + empty * bg
    albedo = np.clip(aovs[..., :3] + empty * bg, 0.0, 1.0)
    return denoise_image(color, albedo, aovs[..., 3:6])


def render_denoised(scene, *, seed=0, denoise=True, **view):
    """Render one view of a look-dev or preview scene, denoised when asked and possible.

    :func:`render_view` without the plain render it returns as well.

    Parameters
    ----------
    scene : LookdevScene or PreviewScene
        Anything with ``variant``, ``spp``, ``background``, ``render_srgb(seed=..., **view)``
        and ``render_linear(seed=..., integrator=..., spp=..., **view)``.
    seed : int
    denoise : bool
        False: exactly the plain render (``scene.render_srgb``, no AOV pass).
    **view
        The scene's view keywords (``azimuth``, ``elevation``).

    Returns
    -------
    pixels : (h, w, 3) uint8
        sRGB over the scene's background.
    record : dict
        ``denoised`` (bool), ``spp``, and when denoised ``aov_spp``, ``quality``, ``denoiser``;
        ``reason`` when asked but not done.
    """
    pixels, record, _ = render_view(scene, seed=seed, denoise=denoise, **view)
    return pixels, record


def render_view(scene, *, seed=0, denoise=True, **view):
    """One view, denoised when asked and possible, with the plain render it was made from.

    Parameters and the first two results as :func:`render_denoised`; the third is the plain
    render, (h, w, 4) float32 linear premultiplied RGB and alpha (``scene.render_linear``), for
    figures that must not see the denoiser (the comparison sheet's image differences).
    :func:`render_passes` then :func:`finish_view`.
    """
    return finish_view(render_passes(scene, seed=seed, denoise=denoise, **view))


def render_passes(scene, *, seed=0, denoise=True, **view):
    """The Mitsuba part of :func:`render_view`: the plain render and, when denoising is asked
    and OIDN loads, the AOV pass.

    A turntable renders frame k + 1 with this while another thread runs :func:`finish_view`
    (OIDN, sRGB) on frame k: Dr.Jit and OIDN each release the GIL and each use both cores, so
    the single-threaded steps between renders no longer leave a core idle. Only this function
    touches Mitsuba, so only one thread does.

    Returns
    -------
    dict
        ``rgba`` ((h, w, 4) float32), ``aovs`` ((h, w, 6) float32 or None), ``record`` (as
        :func:`render_denoised`'s, without the denoiser's fields yet), ``reason`` (why not
        denoised, or None), ``background`` (the scene's).
    """
    record = {"denoised": False, "spp": int(scene.spp)}
    reason = denoiser_problem() if denoise else None
    rgba = scene.render_linear(seed=seed, **view)
    aovs = None
    if denoise and reason is None:
        try:
            aovs = scene.render_linear(seed=seed, integrator=aov_integrator(scene.variant),
                                       spp=aov_spp(scene.spp), **view)
        except Exception as exc:  # noqa: BLE001 -- a denoiser failure must never cost the render
            reason = f"Open Image Denoise failed ({type(exc).__name__}: {exc})"
    return {"rgba": rgba, "aovs": aovs, "record": record, "reason": reason,
            "background": scene.background}


def finish_view(passes):
    """:func:`render_view`'s three results from :func:`render_passes`'s: OIDN and the sRGB
    encoding. Touches no Mitsuba object, so it may run in another thread than the renders."""
    rgba, aovs, record = passes["rgba"], passes["aovs"], dict(passes["record"])
    reason = passes["reason"]
    if aovs is not None and reason is None:
        try:
            linear = denoise_rgba(rgba, aovs, passes["background"])
            record.update(denoised=True, aov_spp=aov_spp(record["spp"]), quality=QUALITY,
                          denoiser=f"Open Image Denoise {_oidn().version.oidn_version}")
            # The background is in already (alpha 1): what is left is the sRGB encoding.
            return np.round(linear_to_srgb(linear) * 255.0).astype(np.uint8), record, rgba
        except Exception as exc:  # noqa: BLE001 -- a denoiser failure must never cost the render
            reason = f"Open Image Denoise failed ({type(exc).__name__}: {exc})"
    if reason is not None:
        _warn_once(reason)
        record["reason"] = reason
    # What the scenes' render_srgb does with the same render.
    return composite_srgb(rgba, passes["background"]), record, rgba


class _Inline:
    """An executor that runs each job at ``submit`` in the calling thread."""

    def submit(self, fn, *args, **kwargs):
        fut: Future = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 -- handed to the caller by result()
            fut.set_exception(exc)
        return fut


@contextlib.contextmanager
def finishing_pool(name):
    """Where the turntable and the comparison run :func:`finish_view` and their PNG writes:
    one worker thread beside the renders, or, with ``FOLDGEN_RENDER_OVERLAP=0``, this thread
    (each job at submit: the same results, one step after the other, so that a profiler can
    charge every call its own seconds)."""
    if os.environ.get("FOLDGEN_RENDER_OVERLAP", "1").strip().lower() in ("0", "false", "no",
                                                                          "off"):
        yield _Inline()
        return
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"foldgen-{name}") as pool:
        yield pool
