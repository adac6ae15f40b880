"""Small inline SVG plots for the review page (no plotting library, no script): the fold
wavelength against the asked λ (the spectrum when the manifest records one), the solver's
residual per stage, the image differences against the noise floor, and the stage times.

Every function returns one ``<svg>`` element as a string (or a short ``<p>`` saying why there
is nothing to plot); hovering a mark shows its exact figure (``<title>``).
"""
from __future__ import annotations

import html
import math

from foldgen.render.review_checks import DIFFERENCES, TOLERANCES, number

W, H = 300, 118            # plot size in CSS pixels
OK, FLAG, INK, GREY, BAND = "#2e7d32", "#c62828", "#333", "#999", "#e3f1e4"
_STAGE_COLOURS = ("#5b8def", "#f0a640", "#58b06b", "#b07cd8", "#d46a6a", "#4bb5c1")


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def _svg(body: list, label: str, height=H) -> str:
    return (f'<svg class="plot" viewBox="0 0 {W} {height}" width="{W}" height="{height}" '
            f'role="img" aria-label="{_e(label)}" xmlns="http://www.w3.org/2000/svg">'
            + "".join(body) + "</svg>")


def _text(x, y, s, cls="", anchor="start", fill=None):
    f = f' style="fill:{fill}"' if fill else ""   # a CSS rule would beat a fill attribute
    c = f' class="{cls}"' if cls else ""
    return f'<text x="{x:.1f}" y="{y:.1f}" text-anchor="{anchor}"{c}{f}>{_e(s)}</text>'


def _note(text) -> str:
    return f'<p class="plotnote">{_e(text)}</p>'


def _fmt_len(x):
    return f"{x * 100:.3g} cm" if x < 1 else f"{x:.3g} m"


def wavelength_svg(manifest: dict, spectrum: list[tuple[float, float]] | None = None) -> str:
    """λ measured against λ asked and its ±10 % band; with ``spectrum`` (``[(λ, power)]``)
    the spectrum's curve over the same axis."""
    m = manifest.get("metrics") or {}
    asked, got = number(m.get("requested_wavelength")), number(m.get("wavelength"))
    if not asked:
        return _note("no λ asked: nothing to compare")
    tol = TOLERANCES["wavelength"].limit
    marks: list[tuple[str, float | None, str | None]] = [("measured", got, None)]
    for key, name in (("wavelength_radial", "radial"), ("wavelength_world", "world frame")):
        x = number(m.get(key))
        if x is not None and (got is None or abs(x - got) > 1e-9):
            marks.append((name, x, GREY))
    xs = [asked * (1 - 2 * tol), asked * (1 + 2 * tol)] + [x for _, x, _ in marks if x]
    if spectrum:
        xs += [spectrum[0][0], spectrum[-1][0]]
    lo, hi = min(xs) / 1.08, max(xs) * 1.08
    left, right, top, base = 10, W - 10, 24, H - 34
    if spectrum:
        lo, hi = max(lo, asked / 4), min(hi, asked * 4)

    def px(x):  # log axis: ratios read alike on both sides of λ
        return left + (right - left) * (math.log(x) - math.log(lo)) / (math.log(hi) - math.log(lo))

    inside = got is not None and abs(got / asked - 1) <= tol + 1e-12
    body = [_text(left, 12, "fold wavelength λ", "ptitle"),
            f'<rect x="{px(asked * (1 - tol)):.1f}" y="{top}" '
            f'width="{px(asked * (1 + tol)) - px(asked * (1 - tol)):.1f}" height="{base - top}" '
            f'fill="{BAND if inside or got is None else "#fbe3e3"}">'
            f"<title>tolerance: λ asked ± {tol * 100:.0f} %</title></rect>",
            f'<line x1="{left}" y1="{base}" x2="{right}" y2="{base}" stroke="{INK}"/>']
    if spectrum:
        pts = [(a, b) for a, b in spectrum if lo <= a <= hi]
        peak = max((b for _, b in pts), default=0) or 1.0
        path = " ".join(f"{px(a):.1f},{base - (base - top - 4) * b / peak:.1f}" for a, b in pts)
        body.append(f'<polyline points="{path}" fill="none" stroke="#5b8def" stroke-width="1.5">'
                    "<title>power spectrum of the heights across the ridges</title></polyline>")
    for k in range(-9, 31):      # ticks every 10 % of the asked λ
        r = 1 + k * tol
        if k == 0 or r <= 0 or not lo <= asked * r <= hi:
            continue
        xt = px(asked * r)
        body += [f'<line x1="{xt:.1f}" y1="{base}" x2="{xt:.1f}" y2="{base + 3}" stroke="{INK}"/>',
                 _text(xt, base + 11, f"{k * tol * 100:+.0f}%", "tiny", "middle")]
    x0 = px(asked)
    body += [f'<line x1="{x0:.1f}" y1="{top - 4}" x2="{x0:.1f}" y2="{base + 4}" stroke="{INK}" '
             f'stroke-dasharray="4 3"><title>λ asked {asked:.4g} m</title></line>',
             _text(x0, base + 20, f"asked {_fmt_len(asked)}", "small halo", "middle")]
    row = 0
    for name, x, colour in marks:
        if x is None or not lo <= x <= hi:
            continue
        c = colour or (OK if inside else FLAG)
        xp = px(x)
        body.append(f'<line x1="{xp:.1f}" y1="{top}" x2="{xp:.1f}" y2="{base}" stroke="{c}" '
                    f'stroke-width="{2.5 if colour is None else 1.2}">'
                    f"<title>λ {name} {x:.4g} m ({(x / asked - 1) * 100:+.1f} %)</title></line>")
        label = f"{name} {_fmt_len(x)} ({(x / asked - 1) * 100:+.1f} %)"
        width = 5.4 * len(label)
        anchor, tx = ("start", xp + 4) if xp + 4 + width <= right else ("end", xp - 4)
        body.append(_text(tx, top + 11 + 13 * row, label, "small halo", anchor, c))
        row += 1
    note = ("spectrum: metrics.spectrum" if spectrum else
            "spectrum not recorded in the manifest")
    body.append(_text(left, H - 4, f"log axis; band: asked ±{tol * 100:.0f} %; {note}", "tiny"))
    return _svg(body, "fold wavelength against the asked λ")


def residual_svg(history: dict) -> str:
    """Residual (log) at the end of each solver stage and phase, against the cumulative
    iterations, with the residual tolerance."""
    entries = [e for e in history.get("entries", []) if e["residual"] is not None
               and e["residual"] > 0]
    if not entries:
        return _note("no solver history in the manifest")
    tol = history.get("tolerance")
    ys = [e["residual"] for e in entries] + ([tol] if tol else [])
    lo = 10 ** math.floor(math.log10(min(ys)) - 0.2)
    hi = 10 ** math.ceil(math.log10(max(ys)) + 0.2)
    left, right, top, base = 40, W - 8, 20, H - 30
    xmax = max(entries[-1]["end"], 1)

    def px(x):
        return left + (right - left) * x / xmax

    def py(y):
        span = math.log10(hi) - math.log10(lo)
        return base - (base - top) * (math.log10(y) - math.log10(lo)) / span

    body = [_text(4, 12, f"solver residual per stage ({xmax:,} iterations)", "ptitle"),
            f'<line x1="{left}" y1="{base}" x2="{right}" y2="{base}" stroke="{INK}"/>',
            f'<line x1="{left}" y1="{top}" x2="{left}" y2="{base}" stroke="{INK}"/>']
    for d in range(int(round(math.log10(lo))), int(round(math.log10(hi))) + 1):
        y = py(10.0 ** d)
        body += [f'<line x1="{left - 3}" y1="{y:.1f}" x2="{right}" y2="{y:.1f}" stroke="#eee"/>',
                 _text(left - 5, y + 3, f"1e{d}", "tiny", "end")]
    if tol:
        y = py(tol)
        body += [f'<line x1="{left}" y1="{y:.1f}" x2="{right}" y2="{y:.1f}" stroke="{OK}" '
                 f'stroke-dasharray="5 3"><title>tolerance {tol:g}</title></line>',
                 _text(left + 3, y - 3, f"tol {tol:g}", "tiny halo", "start", OK)]
    stages = sorted({str(e["stage"]) for e in entries})
    colour = {s: _STAGE_COLOURS[i % len(_STAGE_COLOURS)] for i, s in enumerate(stages)}
    prev = None
    start = 0
    for e in entries:
        x, y = px(e["end"]), py(e["residual"])
        c = colour[str(e["stage"])]
        if prev is not None:
            body.append(f'<line x1="{prev[0]:.1f}" y1="{prev[1]:.1f}" x2="{x:.1f}" y2="{y:.1f}" '
                        f'stroke="#bbb"/>')
        # the span of iterations this entry ran, under the axis
        body.append(f'<rect x="{px(start):.1f}" y="{base + 1}" width="{max(x - px(start), 1):.1f}" '
                    f'height="4" fill="{c}"/>')
        bad = e["converged"] is False
        body.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{4 if bad else 3}" '
                    f'fill="{FLAG if bad else c}" '
                    f'stroke="#fff"><title>stage {e["stage"]} {e["phase"]}'
                    f'{" (" + e["method"] + ")" if e.get("method") else ""}: residual '
                    f'{e["residual"]:.3g} after {e["iterations"]:,} iterations'
                    f'{" — not converged" if bad else ""}</title></circle>')
        prev, start = (x, y), e["end"]
    x = left
    for s in stages[:6]:
        body.append(_text(x, H - 14, f"■ stage {s}", "tiny", fill=colour[s]))
        x += 44
    body.append(_text(left, H - 3, "dot: residual at a phase's end; red: that phase unconverged",
                      "tiny"))
    return _svg(body, "solver residual per stage")


def differences_svg(diff: dict) -> str:
    """Horizontal bars of the RMS differences at a distance, the noise floor drawn through
    all of them."""
    if not diff.get("measured"):
        return _note("no image differences in the manifest (render.compare.difference)")
    vals = [diff[k] for k, _, _ in DIFFERENCES if diff[k] is not None]
    top_v = max(vals) * 1.15
    left, right, row = 112, W - 44, 19
    height = 22 + row * len(DIFFERENCES) + 16
    noise = diff.get("noise_floor")

    def px(x):
        return left + (right - left) * x / top_v

    body = [_text(4, 12, "RMS difference from high-res, at a distance", "ptitle")]
    for i, (key, name, hint) in enumerate(DIFFERENCES):
        y = 20 + row * i
        v = diff[key]
        body.append(_text(left - 6, y + 12, name, "small", "end"))
        if v is None:
            body.append(_text(left + 2, y + 12, "not measured", "small", fill=FLAG))
            continue
        fill = GREY if key == "noise_floor" else (
            OK if noise is not None and v <= noise else "#5b8def")
        body += [f'<rect x="{left}" y="{y + 3}" width="{max(px(v) - left, 1):.1f}" height="12" '
                 f'fill="{fill}"><title>{_e(name)}: {v:.4f}{" — " + _e(hint) if hint else ""}'
                 f"</title></rect>",
                 _text(px(v) + 4, y + 13, f"{v:.3f}", "small")]
    if noise is not None:
        x = px(noise)
        body.append(f'<line x1="{x:.1f}" y1="18" x2="{x:.1f}" y2="{20 + row * len(DIFFERENCES)}" '
                    f'stroke="{INK}" stroke-dasharray="3 2"><title>noise floor {noise:.4f}</title>'
                    "</line>")
    sub = "dashed: noise floor; green: within noise"
    if diff.get("spp"):
        sub += f"; {diff['spp']:.0f} spp, ×{diff.get('distance') or 0:g} distance"
    body.append(_text(4, height - 4, sub, "tiny"))
    return _svg(body, "image differences against the noise floor", height)


def timings_svg(timing: dict) -> str:
    """One stacked bar of the stages' seconds (a re-used stage hatched: its time when it
    ran), and a small table: each stage's seconds, share and largest steps."""
    stages = [(s, x, r, steps) for s, x, r, steps in timing["stages"] if x]
    total = timing.get("total")
    if not stages or not total:
        return _note("no stage timings in the manifest")
    span = max(total, sum(x for _, x, _, _ in stages))
    left, right, height = 4, W - 4, 40
    body = [_text(4, 12, f"time: {total:.1f} s in all" + (" (sum of stages)"
                                                          if timing.get("total_summed") else ""),
                  "ptitle"),
            '<defs><pattern id="reused" width="6" height="6" patternUnits="userSpaceOnUse" '
            'patternTransform="rotate(45)"><rect width="3" height="6" fill="#fff" '
            'fill-opacity="0.55"/></pattern></defs>']
    x = left
    rows = []
    for i, (s, sec, reused, steps) in enumerate(stages):
        w = (right - left) * sec / span
        c = _STAGE_COLOURS[i % len(_STAGE_COLOURS)]
        top = ", ".join(f"{k} {v:.1f}" for k, v in steps[:3])
        tip = f"{s}: {sec:.2f} s{' (re-used: the time when it ran)' if reused else ''}; {top}"
        body.append(f'<rect x="{x:.1f}" y="18" width="{max(w, 1):.1f}" height="16" fill="{c}">'
                    f"<title>{_e(tip)}</title></rect>")
        if reused:
            body.append(f'<rect x="{x:.1f}" y="18" width="{max(w, 1):.1f}" height="16" '
                        'fill="url(#reused)"/>')
        if w > 6.2 * len(s) + 6:
            body.append(_text(x + 3, 30, s, "small", fill="#fff"))
        x += w
        rows.append(f'<tr><th style="color:{c}">■ {_e(s)}</th><td class="num">{sec:.1f} s</td>'
                    f'<td class="num">{sec / span * 100:.0f} %</td><td>'
                    f'{"re-used; " if reused else ""}{_e(top)}</td></tr>')
    return (_svg(body, "time per stage", height)
            + '<table class="times">' + "".join(rows) + "</table>")
