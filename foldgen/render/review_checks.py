"""What the review page judges a variant by: the tolerance table and the figures read from a
variant's ``manifest.json`` (plain data, no HTML).

:data:`TOLERANCES` is the one place the page's pass/flag limits live. Each value is the
project's stated target, with where it is stated:

* λ error ≤ 10 %: issue #3's acceptance ("dominant wavelength within ±10 % of the requested
  λ"), the solver tests.
* ridge error ≤ 10°: issue #3 ("ridges within 10° of the y axis"), README's status.
* area error ≤ 5 %: issue #3 ("area gain within 5 % of 1.5"), ``tests/test_folds.py`` and the
  tarp check of ``tests/test_recipes_run.py`` (``|area_gain / expected_area_gain − 1| < 0.05``).
* self-intersections = 0: issue #3 ("no self-intersections"), the tarp check.
* converged: the solver's own residual test (``solver.converged``; ``solver.tolerance``).
* missed texels ≤ 0.5 % of covered texels: docs/bake.md's bake targets ("misses ≤ 0.5 %").

A check whose figure the manifest lacks is ``"na"`` (shown as "not measured", with the
reason when the manifest gives one), never a pass.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, cast


@dataclass(frozen=True)
class Tolerance:
    label: str      # what the page calls the check
    limit: float    # the largest |value| that passes (converged: unused)
    shown: str      # the tolerance as printed beside the flag
    source: str     # where the project states it


TOLERANCES = {
    "wavelength": Tolerance("λ error", 0.10, "|err| ≤ 10 %", "issue #3; tests"),
    "ridge": Tolerance("ridge error", 10.0, "≤ 10°", "issue #3; README"),
    "area": Tolerance("area error", 0.05, "|err| ≤ 5 %", "issue #3; tests/test_folds.py"),
    "self_intersections": Tolerance("self-intersections", 0, "= 0", "issue #3; tests"),
    "converged": Tolerance("converged", 0, "residual ≤ tol", "solver residual test"),
    "missed_texels": Tolerance("missed texels", 0.005, "≤ 0.5 %", "docs/bake.md targets"),
}

# Image differences at a distance (render.compare.difference), in the order they are drawn.
DIFFERENCES = (("noise_floor", "noise floor", "two high-res renders, different seeds"),
               ("lod_normal_map", "LOD + normal map", ""),
               ("lod_displaced", "LOD displaced", ""),
               ("lod_bare", "bare LOD", "the LOD without its maps"))

STAGES = ("solve", "bake", "render")
_RENDER_STEPS = ("turntable", "compare")


def dig(data: Any, *keys: str) -> Any:
    for k in keys:
        if not isinstance(data, dict) or k not in data:
            return None
        data = data[k]
    return data


def number(value: Any) -> float | None:
    """A finite float, or None (bools, strings, NaN and missing values are not numbers)."""
    if isinstance(value, bool) or value is None:
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _pct(x, signed=True):
    return f"{x * 100:+.1f} %" if signed else f"{x * 100:.2f} %"


def _check(key, value, text, state, detail=""):
    tol = TOLERANCES[key]
    return {"key": key, "label": tol.label, "value": value, "text": text, "state": state,
            "tolerance": tol.shown, "source": tol.source, "detail": detail}


def _limit_state(value, limit):
    if value is None:
        return "na"
    return "ok" if abs(value) <= limit + 1e-12 else "flag"


def checks(manifest: dict) -> list[dict]:
    """One dict per row of :data:`TOLERANCES`: ``key, label, value`` (the number judged, or
    None), ``text`` (as shown), ``state`` (``ok``, ``flag`` or ``na``), ``tolerance``,
    ``source``, ``detail`` (the figures behind it)."""
    m = manifest.get("metrics") or {}
    solver = manifest.get("solver") or {}
    bake = manifest.get("bake") or {}
    reason = m.get("metrics_error") or ""
    out = []

    err = number(m.get("wavelength_error"))
    asked, got = number(m.get("requested_wavelength")), number(m.get("wavelength"))
    if err is None and asked and got is not None:
        err = got / asked - 1.0
    detail = (f"{_fmt(got)} m measured ({m.get('wavelength_method') or '?'}) for {_fmt(asked)} m"
              if got is not None and asked else reason)
    out.append(_check("wavelength", err, "not measured" if err is None else _pct(err),
                      _limit_state(err, TOLERANCES["wavelength"].limit), detail))

    ridge = number(m.get("ridge_direction_error_deg"))
    if ridge is None:
        why = ("no expected direction (radial or isotropic growth)"
               if m.get("expected_ridge_direction_deg") is None and not reason else reason)
        out.append(_check("ridge", None, "not measured", "na", why))
    else:
        out.append(_check("ridge", ridge, f"{ridge:.1f}°",
                          _limit_state(ridge, TOLERANCES["ridge"].limit),
                          f"ridges at {_fmt(m.get('ridge_direction_deg'), '.1f')}°, expected "
                          f"{_fmt(m.get('expected_ridge_direction_deg'), '.1f')}°"))

    gain, want = number(m.get("area_gain")), number(m.get("expected_area_gain"))
    area = gain / want - 1.0 if gain is not None and want else None
    out.append(_check("area", area, "not measured" if area is None else _pct(area),
                      _limit_state(area, TOLERANCES["area"].limit),
                      f"area ×{_fmt(gain, '.4g')} of ×{_fmt(want, '.4g')}" if gain else reason))

    # an artist mesh may cross itself at rest (the teapot's lid): the check reads the pairs
    # on crossing curves the solve made where the manifest has them (a curve of the input's
    # slides onto neighbouring faces as the surface moves), and shows the others beside them
    total = number(m.get("self_intersections"))
    created = number(m.get("self_intersections_created"))
    new = number(m.get("self_intersections_new_curves"))
    base = number(m.get("self_intersections_base"))
    si = next((c for c in (new, created, total) if c is not None), None)
    faces = number(dig(manifest, "surface", "faces"))
    note = f"intersecting triangle pairs of {int(faces):,} faces" if faces else ""
    if base:
        own = (f"{int(new):,} on crossing curves of the solve's own, " if new is not None
               else "")
        note = (own + f"{int(created or 0):,} not crossing at rest; {int(total or 0):,} in "
                f"all, {int(base):,} at rest" + (f" ({int(faces):,} faces)" if faces else ""))
    out.append(_check("self_intersections", si, "not measured" if si is None else f"{int(si):,}",
                      _limit_state(si, 0), note))

    conv = solver.get("converged")
    res = number(solver.get("residual", m.get("residual")))
    tol = number(dig(manifest, "resolved_recipe", "solver", "tolerance"))
    its = number(solver.get("iterations", m.get("iterations")))
    if isinstance(conv, bool):
        state, text = ("ok", "yes") if conv else ("flag", "no")
    else:
        state, text = "na", "not recorded"
    detail = f"residual {_fmt(res, '.2e')}" + (f" (tol {tol:.0e})" if tol else "")
    if its is not None:
        detail += f", {int(its):,} iterations"
    out.append(_check("converged", conv, text, state, detail))

    missed, covered = number(bake.get("missed_texels")), number(bake.get("covered_texels"))
    frac = number(bake.get("miss_fraction"))
    if frac is None and missed is not None and covered:
        frac = missed / covered
    if not bake:
        out.append(_check("missed_texels", None, "no bake", "na", "bake disabled or not run"))
    else:
        out.append(_check("missed_texels", frac,
                          "not measured" if frac is None else _pct(frac, signed=False),
                          _limit_state(frac, TOLERANCES["missed_texels"].limit),
                          f"{int(missed):,} of {int(covered):,} covered texels"
                          if missed is not None and covered else ""))
    return out


def _fmt(x, spec=".4g"):
    x = number(x)
    return "—" if x is None else format(x, spec)


def differences(manifest: dict) -> dict:
    """RMS image differences at a distance from the high-res render: ``{key: value or None}``
    for :data:`DIFFERENCES`, plus ``verdict`` (a sentence: how the normal-mapped LOD compares
    with the bare LOD and the noise floor) and ``measured`` (any figure present)."""
    diff = dig(manifest, "render", "compare", "difference") or {}
    m = manifest.get("metrics") or {}
    out = {}
    for key, _, _ in DIFFERENCES:
        value = number(dig(diff, key, "rms"))
        if value is None:
            value = number(m.get(f"render_difference_{key}"))
        out[key] = value
    out["measured"] = any(out[k] is not None for k, _, _ in DIFFERENCES)
    out["verdict"] = _verdict(out["lod_normal_map"], out["lod_bare"], out["noise_floor"])
    out["spp"] = number(diff.get("spp"))
    out["distance"] = number(diff.get("distance"))
    return out


def _verdict(nm, bare, noise):
    if nm is None:
        return "LOD + normal map not measured"
    if noise is None:
        tail = "" if bare is None else (" (below the bare LOD's)" if nm < bare else
                                        " (not below the bare LOD's)")
        return f"noise floor not measured: LOD + normal map {nm:.3f}{tail} cannot be judged"
    if nm <= noise:
        return f"LOD + normal map within noise ({nm:.3f} ≤ {noise:.3f})"
    if bare is None:
        return f"LOD + normal map {nm - noise:.3f} above noise; bare LOD not measured"
    if bare <= noise:
        return "bare LOD already within noise: the normal map has nothing to recover"
    gain = (bare - nm) / (bare - noise)
    if gain <= 0:
        return (f"normal map does not help: LOD + normal map {nm:.3f} ≥ bare LOD {bare:.3f} "
                f"(noise {noise:.3f})")
    return (f"normal map recovers {gain * 100:.0f} % of the bare LOD's excess over noise "
            f"(bare +{bare - noise:.3f}, with the map +{nm - noise:.3f})")


def stage_timings(manifest: dict) -> dict:
    """``total`` (s; ``timings.total``, else the sum of the stages, with ``total_summed``),
    and ``stages``: ``[(stage, seconds or None, reused, [(step, seconds), ...]), ...]``.

    The manifest's ``timings`` is flat: ``<stage>_total`` per stage, ``bake_*`` steps, render
    steps (``preview_*``, ``turntable``, ``compare``) and the solve stage's steps (the rest).
    """
    t = manifest.get("timings") or {}
    reused = set(manifest.get("stages_reused") or [])
    steps: dict[str, list[tuple[str, float]]] = {s: [] for s in STAGES}
    for k, v in t.items():
        x = number(v)
        if x is None or k == "total" or k.endswith("_total"):
            continue
        if k.startswith("bake_"):
            steps["bake"].append((k[5:], x))
        elif k.startswith(("preview_", "render_")) or k in _RENDER_STEPS:
            steps["render"].append((k, x))
        else:
            steps["solve"].append((k, x))
    stages = []
    for s in STAGES:
        x = number(t.get(f"{s}_total"))
        if x is None and steps[s]:
            x = sum(v for _, v in steps[s])
        stages.append((s, x, s in reused, sorted(steps[s], key=lambda kv: -kv[1])))
    total = number(t.get("total"))
    summed = total is None
    if summed:
        known = [x for _, x, _, _ in stages if x is not None]
        total = sum(known) if known else None
    return {"total": total, "total_summed": summed and total is not None, "stages": stages}


def solver_history(manifest: dict) -> dict:
    """The solver's per-stage record for the residual plot: ``entries`` (stage, phase,
    iterations, residual, converged, cumulative iterations at its end) and ``tolerance``."""
    hist = dig(manifest, "solver", "history") or []
    entries, total = [], 0
    for e in hist:
        if not isinstance(e, dict):
            continue
        its = number(e.get("iterations")) or 0
        total += int(its)
        res = number(e.get("residual"))
        entries.append({"stage": e.get("stage"), "phase": str(e.get("phase") or ""),
                        "level": e.get("level"), "iterations": int(its), "end": total,
                        "residual": res, "converged": e.get("converged"),
                        "method": e.get("method")})
    return {"entries": entries,
            "tolerance": number(dig(manifest, "resolved_recipe", "solver", "tolerance")),
            "final": number(dig(manifest, "solver", "residual"))}


def spectrum(manifest: dict) -> list[tuple[float, float]] | None:
    """The fold spectrum, if the manifest records one: ``metrics.spectrum`` as
    ``{"wavelength": [m, ...], "power": [...]}`` (or ``"k"`` in cycles per metre instead of
    ``"wavelength"``). None when absent: today's manifests record only the peak (``wavelength``)."""
    s = dig(manifest, "metrics", "spectrum")
    if not isinstance(s, dict):
        return None
    power = s.get("power")
    lam = s.get("wavelength")
    if lam is None and isinstance(s.get("k"), list):
        lam = [1.0 / k if number(k) else None for k in s["k"]]
    if not isinstance(lam, list) or not isinstance(power, list) or len(lam) != len(power):
        return None
    pts = [(number(a), number(b)) for a, b in zip(lam, power)]
    pts = sorted((a, b) for a, b in pts if a and a > 0 and b is not None)
    # the filter above leaves no None in pts
    return cast(list[tuple[float, float]], pts) if len(pts) >= 3 else None


def params_text(params: Any) -> str:
    if not params:
        return "(base recipe)"
    return ", ".join(f"{k} = {v}" for k, v in sorted(params.items()))
