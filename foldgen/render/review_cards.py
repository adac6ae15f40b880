"""The review page's HTML pieces: a variant's media, its card, its overview row, the A/B
viewer's image list and the filter bar (review.py assembles the page)."""
from __future__ import annotations

import html
import json
import os
from pathlib import Path
from typing import Any
from urllib.parse import quote

from foldgen.render import review_svg as svg
from foldgen.render.review_checks import (DIFFERENCES, checks, differences, number,
                                          params_text, solver_history, spectrum, stage_timings)

ANIMATIONS = ("renders/turntable/turntable.webp", "renders/turntable/turntable.gif",
              "renders/turntable.webp", "renders/turntable.gif")
THUMBNAILS = ("renders/turntable/frame_000.png", "renders/frame_000.png", "previews/folded.png")
GROWTH = ("renders/growth/growth.webp", "renders/growth/growth.gif")
PREVIEWS = (("expansion", "expansion field", "previews/expansion.png"),
            ("folded", "folded (preview)", "previews/folded.png"))
# Comparison panels: one camera, lights and seed for all (render.compare).
PANELS = (("base", "base surface"), ("folded", "folded high-res"),
          ("lod_normal_map", "LOD + normal map"), ("lod_displaced", "LOD displaced"))
FAR = (("far_folded", "high-res"), ("far_lod_normal_map", "LOD + normal map"),
       ("far_lod_displaced", "LOD displaced"), ("far_lod_bare", "bare LOD"))
SHEET = "renders/compare.png"
_PANEL_DIFF = {"folded": "noise_floor", "lod_normal_map": "lod_normal_map",
               "lod_displaced": "lod_displaced"}


def e(text: object) -> str:
    return html.escape(str(text), quote=True)


def rel(path: Path, root: Path) -> str:
    return quote(os.path.relpath(path, root).replace(os.sep, "/"))


def media(v: dict, root: Path) -> dict:
    """Relative paths (from the page) of the images the variant has on disk."""
    folder = Path(v["folder"])
    files = [str(f) for f in (v.get("files") or [])]
    render: Any = v.get("render") if isinstance(v.get("render"), dict) else {}

    def first(candidates, suffixes=()):
        for c in candidates:
            if c and (folder / c).is_file():
                return rel(folder / c, root)
        for f in files:
            if any(f.endswith(s) for s in suffixes) and (folder / f).is_file():
                return rel(folder / f, root)
        return None

    out = {"animation": first([(render.get("turntable") or {}).get("animation"), *ANIMATIONS],
                              ("turntable.webp", "turntable.gif")),
           "thumb": first(THUMBNAILS, ("frame_000.png",)),
           "growth": first([(render.get("growth") or {}).get("animation"), *GROWTH],
                           ("growth.webp", "growth.gif")),
           "previews": [], "panels": [], "far": [], "sheet": first([SHEET], ("compare.png",))}
    for key, label, path in PREVIEWS:
        src = first([path])
        if src:
            out["previews"].append((key, label, src))
    panel_dir = "renders/compare_panels"
    listed = (render.get("compare") or {}).get("panels") or []
    for key, label in PANELS:
        cands = [p for p in listed if Path(str(p)).stem == key] + [f"{panel_dir}/{key}.png"]
        src = first(cands)
        if src:
            out["panels"].append((key, label, src))
    for key, label in FAR:
        src = first([f"{panel_dir}/{key}.png"])
        if src:
            out["far"].append((key, label, src))
    return out


def ab_sources(vid: str, med: dict) -> list:
    """``(value, label, pixelated)`` for the A/B viewer's lists: panels share one camera,
    the far panels are the images the differences are measured on."""
    out = [(src, f"{vid} · {label}", False) for _, label, src in med["panels"]]
    out += [(src, f"{vid} · at a distance: {label}", True) for _, label, src in med["far"]]
    out += [(src, f"{vid} · {label}", False) for key, label, src in med["previews"]
            if key == "folded"]
    if med["thumb"]:
        out.append((med["thumb"], f"{vid} · turntable frame 0", False))
    return out


def _state_cell(c) -> str:
    icon = {"ok": "✓", "flag": "✗", "na": "–"}[c["state"]]
    return f'<span class="st {c["state"]}">{icon}</span>'


def status(v: dict, cks: list) -> str:
    if v.get("batch_status") == "failed":
        return "failed"
    if any(c["state"] == "flag" for c in cks):
        return "flagged"
    return "partial" if any(c["state"] == "na" for c in cks) else "pass"


def _badge(state: str, cks: list) -> str:
    n_flag = sum(c["state"] == "flag" for c in cks)
    n_na = sum(c["state"] == "na" for c in cks)
    text = {"pass": "pass", "failed": "failed", "partial": "no flag",
            "flagged": f"{n_flag} flag{'s' if n_flag != 1 else ''}"}[state]
    if n_na and state != "failed":
        text += f" · {n_na} not measured"
    return f'<span class="badge {state}">{e(text)}</span>'


def _param_attr(params) -> str:
    return e(json.dumps({k: json.dumps(val) for k, val in (params or {}).items()}))


def _checks_table(cks: list) -> str:
    rows = []
    for c in cks:
        rows.append(f'<tr class="{c["state"]}"><td>{_state_cell(c)}</td><th>{e(c["label"])}</th>'
                    f'<td class="val">{e(c["text"])}</td>'
                    f'<td class="tol" title="{e(c["source"])}">tol {e(c["tolerance"])}</td></tr>'
                    f'<tr class="detail"><td></td><td colspan="3">{e(c["detail"])}</td></tr>')
    return '<table class="checks">' + "".join(rows) + "</table>"


def _facts(v: dict) -> str:
    m: Any = v.get("metrics") or {}      # the manifest's JSON
    s = v.get("solver") or {}
    bits = []
    for label, x, spec in (("λ asked", m.get("requested_wavelength"), ".4g"),
                           ("λ measured", m.get("wavelength"), ".4g"),
                           ("λ world frame", m.get("wavelength_world"), ".4g"),
                           ("area gain", m.get("area_gain"), ".4g"),
                           ("height rms", m.get("height_rms"), ".3g"),
                           ("ridge coherence / Λ", m.get("ridge_coherence_over_regularity"), ".3g")):
        if number(x) is not None:
            bits.append(f"{label} <b>{format(float(x), spec)}</b>")
    if s.get("method"):
        bits.append(f"solver <b>{e(s['method'])}</b>, {e(s.get('stages', '?'))} stages")
    warm = v.get("warm_start")
    if isinstance(warm, dict) and warm.get("from"):
        bits.append(f"warm start from solve <code>{e(warm['from'])}</code>")
    sc = s.get("self_contact")
    if isinstance(sc, dict):
        bits.append(f"self-contact <b>{'on' if sc.get('self_contact') else 'off'}</b>")
    surf = v.get("surface") or {}
    if number(surf.get("faces")):
        bits.append(f"{int(surf['faces']):,} faces")
    lod = number((v.get("bake") or {}).get("lod_faces"))
    if lod:
        bits.append(f"LOD {int(lod):,} faces")
    if v.get("mitsuba_variant"):
        bits.append(e(v["mitsuba_variant"]))
    return '<p class="facts">' + " · ".join(bits) + "</p>"


def _ab_button(a, b, text) -> str:
    return (f'<button type="button" class="abbtn" data-a="{a}" data-b="{b}">'
            f"A/B: {e(text)}</button>")


def _panels(v, med, diff) -> str:
    if not med["panels"]:
        if med["sheet"]:
            return (f'<div class="sheet"><a href="{med["sheet"]}"><img src="{med["sheet"]}" '
                    f'alt="comparison sheet"></a></div>')
        return '<p class="plotnote">no comparison renders</p>'
    figs = []
    for key, label, src in med["panels"]:
        d = diff.get(_PANEL_DIFF.get(key, ""), None)
        what = ("noise floor" if key == "folded" else "RMS diff") if d is not None else ""
        cap = f"{e(label)}" + (f' <span class="num">{what} {d:.3f}</span>' if what else "")
        figs.append(f'<figure><a href="{src}"><img class="panel" src="{src}" alt="{e(label)}">'
                    f"</a><figcaption>{cap}</figcaption></figure>")
    far = []
    for key, label, src in med["far"]:
        d = diff.get(key[4:] if key != "far_folded" else "noise_floor")
        cap = e(label) + (f" {d:.3f}" if d is not None and key != "far_folded" else "")
        far.append(f'<figure class="far"><img src="{src}" alt="at a distance: {e(label)}">'
                   f"<figcaption>{cap}</figcaption></figure>")
    by = {k: s for k, _, s in med["panels"]}
    fb = {k: s for k, _, s in med["far"]}
    buttons = []
    if "folded" in by and "lod_normal_map" in by:
        buttons.append(_ab_button(by["folded"], by["lod_normal_map"], "high-res | LOD + NM"))
    if "folded" in by and "lod_displaced" in by:
        buttons.append(_ab_button(by["folded"], by["lod_displaced"], "high-res | displaced"))
    if "far_folded" in fb and "far_lod_normal_map" in fb:
        buttons.append(_ab_button(fb["far_folded"], fb["far_lod_normal_map"],
                                  "at a distance, high-res | LOD + NM"))
    far_html = ""
    if far:
        far_html = ('<div class="fars"><div class="farhead">at a distance (what the RMS '
                    'differences measure)</div>' + "".join(far) + "</div>")
    return ('<div class="panels">' + "".join(figs) + far_html
            + '<div class="abbtns">' + "".join(buttons) + "</div></div>")


def card(v: dict, root: Path) -> tuple[str, str, list, str]:
    """``(card html, overview row html, A/B sources, status)`` of one variant."""
    vid = str(v.get("variant_id"))
    if v.get("batch_status") == "failed" and not v.get("metrics"):
        return _failed_card(v, root)
    med = media(v, root)
    cks = checks(v)
    st = status(v, cks)
    diff = differences(v)
    timing = stage_timings(v)
    hist = solver_history(v)
    flags = [c for c in cks if c["state"] == "flag"]
    chips = "".join(f'<span class="chip">{e(c["label"])} {e(c["text"])} '
                    f'<span class="tolc">(tol {e(c["tolerance"])})</span></span>' for c in flags)
    total = timing["total"]
    head = (f'<header>{_badge(st, cks)}<code class="vid">{e(vid)}</code>'
            f'<span class="params">{e(params_text(v.get("variant_params")))}</span>{chips}'
            f'<span class="total">{"—" if total is None else f"{total:.1f} s"}</span></header>')
    if v.get("batch_status") == "failed":
        head += (f'<p class="error">last batch run failed: {e(v.get("batch_error"))}; the '
                 "outputs shown are from an earlier run</p>")
    col1 = []
    if med["animation"]:
        col1.append(f'<a href="{med["animation"]}"><img class="turntable" src="{med["animation"]}" '
                    f'alt="{e(vid)} turntable"></a>')
    elif med["thumb"]:
        col1.append(f'<img class="turntable" src="{med["thumb"]}" alt="{e(vid)} render">')
    shown = list(med["previews"])
    if med.get("growth"):
        shown.append(("growth", "growth (solver stages)", med["growth"]))
    prev = "".join(f'<figure><a href="{src}"><img class="preview" src="{src}" alt="{e(label)}">'
                   f"</a><figcaption>{e(label)}</figcaption></figure>"
                   for _, label, src in shown)
    if prev:
        col1.append(f'<div class="previews">{prev}</div>')
    if not col1:
        col1.append('<p class="plotnote">no renders</p>')
    spec = spectrum(v)
    body = (f'<div class="grid"><div class="media">{"".join(col1)}</div>'
            f'<div class="checkcol">{_checks_table(cks)}{_facts(v)}</div>'
            f'<div class="plots">{svg.wavelength_svg(v, spec)}{svg.residual_svg(hist)}</div>'
            f'<div class="plots">{svg.differences_svg(diff)}'
            f'<p class="verdict">{e(diff["verdict"])}</p>{svg.timings_svg(timing)}</div></div>')
    html_card = (f'<article class="card" id="v-{e(vid)}" data-vid="{e(vid)}" data-status="{st}" '
                 f'data-params="{_param_attr(v.get("variant_params"))}">{head}{body}'
                 f"{_panels(v, med, diff)}</article>")
    return html_card, _row(v, vid, st, cks, diff, total, med), ab_sources(vid, med), st


def _failed_card(v: dict, root: Path):
    """A failed variant without outputs: an item of the page's "Failed variants" list."""
    vid = str(v.get("variant_id"))
    log = v.get("batch_log") or ""
    try:
        log = Path(log).relative_to(root).as_posix()
    except ValueError:
        pass
    link = f' (<a href="{e(log)}">log</a>)' if log else ""
    attrs = (f'data-vid="{e(vid)}" data-status="failed" '
             f'data-params="{_param_attr(v.get("variant_params"))}"')
    item = (f'<li id="v-{e(vid)}" {attrs}><span class="badge failed">failed</span> '
            f'<code>{e(vid)}</code> {e(params_text(v.get("variant_params")))}: '
            f'<span class="error">{e(v.get("batch_error"))}</span>{link}</li>')
    cells = [f'<td data-sort="{e(vid)}"><a href="#v-{e(vid)}"><code>{e(vid)}</code></a></td>',
             f'<td class="params">{e(params_text(v.get("variant_params")))}</td>',
             '<td data-sort="3"><span class="badge failed">failed</span></td>']
    cells += ['<td class="num missing" data-sort="">—</td>'] * 8
    row = f'<tr {attrs}><td></td>{"".join(cells)}</tr>'
    return item, row, [], "failed-only"


OVERVIEW = ("", "variant", "parameters", "status", "λ error", "ridge", "area error",
            "self-int.", "converged", "missed texels", "LOD+NM · bare · noise", "total s")


def _row(v, vid, st, cks, diff, total, med) -> str:
    by = {c["key"]: c for c in cks}
    thumb = (f'<img class="mini" src="{med["thumb"]}" alt="">' if med["thumb"] else "")
    cells = [f"<td>{thumb}</td>",
             f'<td data-sort="{e(vid)}"><a href="#v-{e(vid)}"><code>{e(vid)}</code></a></td>',
             f'<td class="params">{e(params_text(v.get("variant_params")))}</td>',
             f'<td data-sort="{ {"pass": 0, "partial": 1, "flagged": 2}.get(st, 3) }">'
             f'<span class="badge {st}">{e(st)}</span></td>']
    for key in ("wavelength", "ridge", "area", "self_intersections", "converged",
                "missed_texels"):
        c = by[key]
        val = c["value"]
        sort = "" if val is None else repr(abs(float(val)))
        cells.append(f'<td class="num {c["state"]}" data-sort="{sort}" '
                     f'title="tolerance {e(c["tolerance"])}">{e(c["text"])}</td>')
    trio = [diff.get(k) for k in ("lod_normal_map", "lod_bare", "noise_floor")]
    text = " · ".join("n/m" if x is None else f"{x:.3f}" for x in trio)
    sort = "" if trio[0] is None else repr(trio[0])
    nm, noise = trio[0], trio[2]
    cls = "num good" if nm is not None and noise is not None and nm <= noise else "num"
    cells.append(f'<td class="{cls}" data-sort="{sort}" title="{e(diff["verdict"])}">{text}</td>')
    cells.append(f'<td class="num" data-sort="{"" if total is None else repr(total)}">'
                 f'{"—" if total is None else f"{total:.1f}"}</td>')
    return (f'<tr data-vid="{e(vid)}" data-status="{st}" '
            f'data-params="{_param_attr(v.get("variant_params"))}">{"".join(cells)}</tr>')


def filter_bar(variants: list) -> str:
    """Status and one list per parameter (its values across the variants)."""
    values: dict[str, list] = {}
    for v in variants:
        for k, val in (v.get("variant_params") or {}).items():
            j = json.dumps(val)
            if j not in values.setdefault(k, []):
                values[k].append(j)
    parts = ['<label>status <select id="f-status"><option value="">all</option>'
             '<option value="pass">pass</option><option value="partial">partial (no flag, some '
             'checks not measured)</option><option value="flagged">flagged</option>'
             '<option value="failed">failed</option></select></label>']
    for k in sorted(values):
        opts = "".join(f'<option value="{e(j)}">{e(j)}</option>'
                       for j in sorted(values[k], key=_sort_key))
        parts.append(f'<label>{e(k)} <select class="f-param" data-param="{e(k)}">'
                     f'<option value="">all</option>{opts}</select></label>')
    parts.append('<span id="f-count" class="small"></span>')
    parts.append('<button type="button" id="ab-open">A/B viewer</button>')
    return '<div id="filters">' + "".join(parts) + "</div>"


def _sort_key(j):
    try:
        x = json.loads(j)
        return (0, float(x), "") if isinstance(x, (int, float)) else (1, 0.0, j)
    except (ValueError, TypeError):
        return (1, 0.0, j)


def differences_legend() -> str:
    return "; ".join(f"{label}: {hint}" for _, label, hint in DIFFERENCES if hint)
