"""Choosing a Mitsuba variant: the fastest one this machine can actually load (bake and render).

Mitsuba compiles several "variants" (back end × colour representation). ``cuda_ad_rgb`` needs an
NVIDIA driver and device, ``llvm_ad_rgb`` needs a libLLVM >= 16 (``foldgen/__init__`` points
drjit at one through ``DRJIT_LIBLLVM_PATH``, see :mod:`foldgen.mitsuba.llvm`; Python runs it
before any ``foldgen.*`` module, this one included, so no import here is needed), ``scalar_rgb``
always works but renders about half as fast as LLVM on two cores. We try them in order, log one
line per fallback, and remember the answer for the rest of the process.

The preference list is :data:`foldgen.settings.render.MITSUBA_VARIANTS`, declared once there
(the recipe's ``render.variants`` default); :data:`DEFAULT_PREFERENCES` is that tuple.

Importing :mod:`mitsuba` is deferred to the functions so that importing ``foldgen.render`` or
``foldgen.bake`` stays cheap and never runs before ``foldgen`` has set ``DRJIT_LIBLLVM_PATH``.
"""
from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator, Sequence

from foldgen.errors import RenderError
from foldgen.settings.render import MITSUBA_VARIANTS

__all__ = ["DEFAULT_PREFERENCES", "available_variants", "choose_variant", "clear_variant_cache",
           "use_variant", "variant_scope"]

log = logging.getLogger("foldgen.mitsuba")

# The one preference list (best first), under the name the render stage has always used.
DEFAULT_PREFERENCES = MITSUBA_VARIANTS

_CHOSEN: dict[tuple[str, ...], str] = {}


def _mitsuba():
    import mitsuba as mi

    return mi


def available_variants() -> list[str]:
    """Variants compiled into this Mitsuba build (loadable or not)."""
    return list(_mitsuba().variants())


def _explain(variant: str, exc: BaseException) -> str:
    """A short human reason for a failed ``mi.set_variant``, followed by Mitsuba's own words."""
    msg = " ".join(str(exc).split())
    low = msg.lower()
    if variant.startswith("cuda") and "cuda" in low:
        hint = "no usable CUDA device or driver"
    elif variant.startswith("llvm") and ("could not be found" in low or "unable to load" in low):
        hint = "LLVM library not found (set DRJIT_LIBLLVM_PATH to a libLLVM >= 16)"
    elif variant.startswith("llvm") and "llvm" in low:
        hint = "LLVM back end failed to start"
    else:
        hint = f"{type(exc).__name__}"
    return f"{hint}: {msg}"


def _check_known(names) -> None:
    known = available_variants()
    unknown = [v for v in names if v not in known]
    if unknown:
        raise RenderError(
            f"unknown Mitsuba variant{'s' if len(unknown) > 1 else ''} "
            f"{', '.join(repr(v) for v in unknown)}; this Mitsuba build has: {', '.join(known)}"
        )


def use_variant(variant: str) -> str:
    """Activate one named variant, or raise :class:`RenderError` saying why it cannot load.

    Returns the variant name. Unknown names list the variants this build has.
    """
    _check_known([variant])
    mi = _mitsuba()
    if mi.variant() == variant:
        return variant
    try:
        mi.set_variant(variant)
    except (ImportError, RuntimeError, AttributeError) as exc:
        raise RenderError(f"Mitsuba variant {variant!r} cannot be loaded: {_explain(variant, exc)}")
    return variant


def choose_variant(preferences: Sequence[str] = DEFAULT_PREFERENCES) -> str:
    """Activate and return the first variant of ``preferences`` that loads on this machine.

    Parameters
    ----------
    preferences : sequence of str
        Variant names, best first. Every name must be one this Mitsuba build has
        (``mitsuba.variants()``), otherwise :class:`RenderError` lists them.

    Returns
    -------
    str
        The variant now active. The choice is cached per process and per preference list: later
        calls re-activate it without retrying the ones that failed (see
        :func:`clear_variant_cache`).

    Raises
    ------
    RenderError
        An unknown name, an empty list, or no variant loads (the message gives each reason).
    """
    if isinstance(preferences, str):
        preferences = (preferences,)
    prefs = tuple(preferences)
    if not prefs:
        raise RenderError("choose_variant needs at least one Mitsuba variant name; got none")
    _check_known(prefs)
    mi = _mitsuba()
    cached = _CHOSEN.get(prefs)
    if cached is not None:
        if mi.variant() != cached:
            mi.set_variant(cached)
        return cached

    reasons = []
    for k, variant in enumerate(prefs):
        try:
            mi.set_variant(variant)
        except (ImportError, RuntimeError, AttributeError) as exc:
            reason = _explain(variant, exc)
            reasons.append(f"{variant}: {reason}")
            nxt = prefs[k + 1] if k + 1 < len(prefs) else None
            if nxt is not None:
                log.info("Mitsuba variant %s unavailable (%s); trying %s", variant, reason, nxt)
            continue
        _CHOSEN[prefs] = variant
        log.info("Mitsuba variant: %s", variant)
        return variant
    raise RenderError(
        "no Mitsuba variant could be loaded; tried:\n  " + "\n  ".join(reasons)
    )


def clear_variant_cache() -> None:
    """Forget cached choices, so the next :func:`choose_variant` tries again (and logs again)."""
    _CHOSEN.clear()


@contextlib.contextmanager
def variant_scope(variant: str | None = None, preferences: Sequence[str] = DEFAULT_PREFERENCES
                  ) -> Iterator[str]:
    """Run a block with ``variant`` (or the chosen one) active, then restore the previous one.

    Mitsuba's variant is process-global; a preview in ``scalar_rgb`` should not leave the bake's
    LLVM ray casting running in scalar mode afterwards. Yields the active variant name.
    """
    mi = _mitsuba()
    previous = mi.variant()
    name = use_variant(variant) if variant is not None else choose_variant(preferences)
    try:
        yield name
    finally:
        if previous is not None and mi.variant() != previous:
            mi.set_variant(previous)
