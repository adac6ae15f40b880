"""The review page: ``out/<recipe>/index.html``, what a supervisor decides a recipe's variants
from.

The page, top to bottom: a sticky filter bar (status: pass, flagged, failed; one list per
variant parameter); an overview table, one sortable row per variant, with every judged figure
coloured by its tolerance (sorting it also orders the cards); the A/B viewer (two images under
one camera — high-res vs LOD, or one variant against another — with a wipe slider, side by side,
and a live |A − B|); then one card per variant: status and flags with their tolerances, the
turntable, the expansion-field and folded previews, the checks table
(:data:`foldgen.render.review_checks.TOLERANCES`), the fold wavelength against the asked λ,
the solver residual per stage, the LOD image differences beside the bare LOD and the noise
floor, the time per stage, and the comparison panels with their figures.

Everything is read from each variant's ``manifest.json`` (and ``batch.json`` for failed
variants). The page is one self-contained file: inline CSS, SVG and script, images by relative
paths (``<variant-id>/renders/...``), so it works opened straight from the file system or copied
with its folder. Once loaded, ``<body>`` carries ``data-images``, ``data-broken-images``,
``data-console-errors`` and ``data-ready`` (what the headless browser test reads).
"""
from __future__ import annotations

import html
import json
import os
import tempfile
from pathlib import Path

from foldgen.errors import RenderError
from foldgen.render import review_cards as cards
from foldgen.render.review_checks import TOLERANCES
from foldgen.render.review_static import EARLY_SCRIPT, SCRIPT, STYLE

MANIFEST = "manifest.json"


def load_variant(recipe_folder: Path, entry: dict) -> dict:
    """One variant's manifest, with ``folder`` (Path) added.

    ``entry`` is a dict with ``variant_id`` (folder ``recipe_folder/variant_id``) or ``folder``;
    its other keys fill in what the manifest on disk lacks (the file wins).
    """
    if not isinstance(entry, dict):
        raise RenderError(f"review page: each variant must be a dict with variant_id or folder; "
                          f"got {entry!r}")
    if entry.get("folder") is not None:
        folder = Path(entry["folder"])
        if not folder.is_absolute():
            folder = recipe_folder / folder
    elif entry.get("variant_id"):
        folder = recipe_folder / str(entry["variant_id"])
    else:
        raise RenderError(f"review page: variant entry has neither variant_id nor folder: {entry!r}")
    data = dict(entry)
    path = folder / MANIFEST
    if path.is_file():
        try:
            data.update(json.loads(path.read_text()))
        except (OSError, json.JSONDecodeError) as exc:
            raise RenderError(f"review page: cannot read {path}: {exc}") from None
    data.setdefault("variant_id", folder.name)
    data["folder"] = folder
    return data


def _batch_entries(root: Path) -> dict:
    """``batch.json``'s entries by variant id ({} without one)."""
    path = root / "batch.json"
    if not path.is_file():
        return {}
    try:
        entries = json.loads(path.read_text()).get("variants", [])
    except (OSError, json.JSONDecodeError, AttributeError):
        return {}
    return {str(e["variant_id"]): e for e in entries if isinstance(e, dict) and e.get("variant_id")}


def _with_batch(rows: list, batch: dict, root: Path) -> list:
    """Mark variants whose last batch run failed; add failed ones that have no folder."""
    seen = set()
    for v in rows:
        vid = str(v.get("variant_id"))
        seen.add(vid)
        b = batch.get(vid)
        if b:
            v["batch_status"] = b.get("status")
            if b.get("status") == "failed":
                v["batch_error"], v["batch_log"] = b.get("error"), b.get("log")
    for vid, b in sorted(batch.items()):
        if vid not in seen and b.get("status") == "failed":
            rows.append({"variant_id": vid, "folder": root / vid, "batch_status": "failed",
                         "batch_error": b.get("error"), "batch_log": b.get("log"),
                         "variant_params": b.get("params") or {}})
    return rows


def _ab_section(sources: list) -> list:
    if not sources:
        return []
    px_attr = ' data-px="1"'
    opts = "".join(f'<option value="{src}"{px_attr if px else ""}>{cards.e(label)}</option>'
                   for src, label, px in sources)
    first_a = sources[0][0]
    # default: the first variant's high-res against its LOD + normal map (same camera)
    b_index = next((i for i, (_, label, _) in enumerate(sources)
                    if label.endswith("LOD + normal map")), min(1, len(sources) - 1))
    b_opts = opts.replace(f'<option value="{sources[b_index][0]}"',
                          f'<option selected value="{sources[b_index][0]}"', 1)
    a_default = next((s for s, label, _ in sources if label.endswith("folded high-res")), first_a)
    a_opts = opts.replace(f'<option value="{a_default}"', f'<option selected value="{a_default}"', 1)
    b_src = sources[b_index][0]
    return [
        '<dialog id="ab"><div class="abhead"><b>A/B: two images under the same camera, wipe and '
        'side by side</b><button type="button" id="ab-close">close (Esc)</button></div>'
        '<div class="abctl">',
        f'<label>A <select id="ab-a">{a_opts}</select></label>',
        f'<label>B <select id="ab-b">{b_opts}</select></label>',
        '<button type="button" id="ab-swap">swap</button>',
        '<label>wipe <input type="range" id="ab-wipe" min="0" max="100" value="50"></label>',
        '<label><input type="checkbox" id="ab-diff"> show |A − B|</label>',
        '<span class="small">drag on the left image to move the wipe (A left of the line); the '
        "panels of one variant share camera, lights and seed, the same panel of two variants "
        "the render settings</span></div>",
        '<div class="abrow"><div class="abview" id="ab-view" data-wipe="50">',
        f'<img class="b" src="{b_src}" alt="B">',
        f'<div class="abtop" id="ab-top"><img class="a" src="{a_default}" alt="A"></div>',
        '<div class="abline"></div><span class="ablabel a"></span><span class="ablabel b"></span>'
        "</div>",
        f'<figure><img class="a" src="{a_default}" alt="A"><figcaption class="abcap a">A'
        "</figcaption></figure>",
        f'<figure><img class="b" src="{b_src}" alt="B"><figcaption class="abcap b">B'
        "</figcaption></figure></div></dialog>"]


def _tolerance_note() -> str:
    parts = [f"{t.label} {t.shown} ({t.source})" for t in TOLERANCES.values()]
    return ("Tolerances: " + "; ".join(parts) + ". “not measured” is neither a pass nor a flag. "
            "Image differences: RMS of sRGB differences from the high-res render at a distance; "
            + cards.differences_legend() + ".")


def write_review_page(recipe_folder: str | Path, variants: list[dict] | None = None, *,
                      title: str | None = None) -> Path:
    """Write ``recipe_folder/index.html`` for the given variants (default: every sub-folder
    holding a manifest.json, plus the failed variants ``batch.json`` lists).

    Parameters
    ----------
    recipe_folder : str or Path
        ``out/<recipe>``.
    variants : list of dict, optional
        Each with ``variant_id`` (or ``folder``); the variant's ``manifest.json`` (keys
        ``variant_id``, ``variant_params``, ``metrics``, ``solver``, ``bake``, ``render``,
        ``timings``, ``stages_reused``, ``files``, ``mitsuba_variant``) supplies the rest.
    title : str, optional
        Default the folder's name.

    Returns
    -------
    Path
        The page, written through a temporary file renamed into place.
    """
    root = Path(recipe_folder).absolute()   # relative folders broke the variant paths
    if not root.is_dir():
        raise RenderError(f"review page: recipe folder not found: {root}")
    if variants is None:
        variants = [{"folder": p.parent} for p in sorted(root.glob(f"*/{MANIFEST}"))]
    rows = _with_batch([load_variant(root, e) for e in variants], _batch_entries(root), root)
    made = [cards.card(v, root) for v in rows]
    counts = {s: sum(m[3] in (s, f"{s}-only") for m in made)
              for s in ("pass", "partial", "flagged", "failed")}
    failed = [m[0] for m in made if m[3] == "failed-only"]
    sources = [s for m in made for s in m[2]]
    name = title or root.name
    summary = ", ".join(f"{n} {s}" for s, n in counts.items() if n) or "no variants"
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<script>{EARLY_SCRIPT}</script>",
        f"<title>{html.escape(name)} — foldgen review</title>", f"<style>{STYLE}</style>",
        "</head><body>", f"<h1>{html.escape(name)} <span class=\"small\">{len(rows)} "
        f"variant{'s' if len(rows) != 1 else ''}: {html.escape(summary)}</span></h1>",
        f'<p class="small">{html.escape(_tolerance_note())}</p>',
        cards.filter_bar(rows),
        '<table class="overview"><thead><tr>'
        + "".join(f"<th>{html.escape(h)}</th>" for h in cards.OVERVIEW)
        + "</tr></thead><tbody>", *[m[1] for m in made], "</tbody></table>",
        '<p class="small">Click a heading to sort (the cards follow); a red cell is outside its '
        "tolerance (hover for it). The A/B viewer (button above, or a card's A/B buttons) "
        "compares two images under one camera with a wipe.</p>",
        *_ab_section(sources),
        *([f'<section id="failed"><h2>Failed variants ({len(failed)})</h2><ul>', *failed,
           "</ul></section>"] if failed else []),
        '<div id="cards">', *[m[0] for m in made if m[3] != "failed-only"], "</div>",
        f"<script>{SCRIPT}</script>", "</body></html>",
    ]
    out = root / "index.html"
    fd, tmp = tempfile.mkstemp(prefix=".index.", suffix=".html.tmp", dir=root)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write("\n".join(parts) + "\n")
        os.chmod(tmp, 0o644)
        os.replace(tmp, out)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return out
