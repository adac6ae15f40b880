"""The review page: ``out/<recipe>/index.html``, one sortable row per variant.

Each row shows a variant's parameters, a thumbnail, its turntable animation, its comparison
sheet and its figures (wavelength asked and measured, area gain asked and reached, residual,
the LOD's image difference, timings), read from the variant's ``manifest.json``. The page is one
self-contained file: inline CSS and script, images by relative paths (``<variant-id>/renders/
...``), so it works opened straight from the file system or copied with its folder. Clicking
a column heading sorts by it (numbers numerically, missing values last). When the page has
loaded, ``<body>`` carries ``data-images`` and ``data-broken-images`` counts (what the headless
browser test reads).
"""
from __future__ import annotations

import html
import json
import os
import tempfile
from pathlib import Path
from urllib.parse import quote

from foldgen.errors import RenderError

MANIFEST = "manifest.json"
THUMBNAILS = ("renders/turntable/frame_000.png", "renders/frame_000.png", "previews/folded.png")
ANIMATIONS = ("renders/turntable/turntable.webp", "renders/turntable/turntable.gif",
              "renders/turntable.webp", "renders/turntable.gif")
COMPARISONS = ("renders/compare.png",)

# (heading, how to get the value from a manifest, number format)
COLUMNS = (
    ("λ asked (m)", ("metrics", "requested_wavelength"), "{:.4g}"),
    ("λ measured (m)", ("metrics", "wavelength"), "{:.4g}"),
    ("λ error", ("metrics", "wavelength_error"), "{:.3g}"),
    ("area gain asked", ("metrics", "expected_area_gain"), "{:.4g}"),
    ("area gain", ("metrics", "area_gain"), "{:.4g}"),
    ("residual", ("metrics", "residual"), "{:.3g}"),
    ("self-intersections", ("metrics", "self_intersections"), "{:d}"),
    ("LOD+NM diff", ("render", "compare", "difference", "lod_normal_map", "rms"), "{:.4f}"),
    ("total s", ("timings", "total"), "{:.1f}"),
)


def _dig(data, keys):
    for k in keys:
        if not isinstance(data, dict) or k not in data:
            return None
        data = data[k]
    return data


def _number(value):
    if isinstance(value, bool) or value is None:
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if x == x else None  # NaN counts as missing


def _rel(path: Path, root: Path) -> str:
    return quote(os.path.relpath(path, root).replace(os.sep, "/"))


def _find(folder: Path, files, candidates, suffixes=()):
    for rel in candidates:
        if (folder / rel).is_file():
            return folder / rel
    for rel in files:
        if any(str(rel).endswith(s) for s in suffixes) and (folder / rel).is_file():
            return folder / rel
    return None


def load_variant(recipe_folder: Path, entry) -> dict:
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


def _params_text(params) -> str:
    if not params:
        return "(base recipe)"
    return "\n".join(f"{k} = {json.dumps(v) if not isinstance(v, str) else v}"
                     for k, v in sorted(params.items()))


def _timings_text(timings) -> str:
    if not isinstance(timings, dict):
        return ""
    return ", ".join(f"{k} {float(v):.1f} s" for k, v in timings.items()
                     if _number(v) is not None and k != "total")


def _img(src, alt, cls):
    return f'<a href="{src}"><img class="{cls}" src="{src}" alt="{html.escape(alt)}" loading="lazy"></a>'


def _row(v, root: Path) -> str:
    folder = v["folder"]
    files = [str(f) for f in (v.get("files") or [])]
    vid = html.escape(str(v.get("variant_id")))
    thumb = _find(folder, files, THUMBNAILS, ("frame_000.png",))
    anim = _find(folder, files, ANIMATIONS, ("turntable.webp", "turntable.gif"))
    sheet = _find(folder, files, COMPARISONS, ("compare.png",))
    cells = [f'<td data-sort="{vid}"><code>{vid}</code><br>'
             f'<span class="small">{html.escape(str(v.get("mitsuba_variant") or "—"))}</span></td>',
             f'<td data-sort="{html.escape(_params_text(v.get("variant_params")))}">'
             f'<pre>{html.escape(_params_text(v.get("variant_params")))}</pre></td>']
    for media, cls in ((thumb, "thumb"), (anim, "turntable"), (sheet, "sheet")):
        if media is None:
            cells.append('<td class="missing">—</td>')
        else:
            cells.append(f"<td>{_img(_rel(media, root), f'{vid} {cls}', cls)}</td>")
    for _, keys, fmt in COLUMNS:
        x = _number(_dig(v, keys))
        if x is None:
            cells.append('<td class="num missing" data-sort="">—</td>')
        else:
            text = fmt.format(int(x)) if fmt == "{:d}" else fmt.format(x)
            cells.append(f'<td class="num" data-sort="{x!r}">{text}</td>')
    cells.append(f'<td class="small">{html.escape(_timings_text(v.get("timings")))}</td>')
    return "<tr>" + "".join(cells) + "</tr>"


_STYLE = """
body{font:14px system-ui,sans-serif;margin:1.5em;color:#222;background:#fafafa}
table{border-collapse:collapse}th,td{border:1px solid #ccc;padding:4px 6px;vertical-align:top}
th{background:#eee;cursor:pointer;user-select:none;position:sticky;top:0}
th.asc::after{content:" ▲"}th.desc::after{content:" ▼"}
td.num{text-align:right;font-variant-numeric:tabular-nums}td.missing{color:#999;text-align:center}
img.thumb{width:160px}img.turntable{width:200px}img.sheet{width:420px}
pre{margin:0;font-size:12px}.small{font-size:11px;color:#666}
"""

_SCRIPT = """
(function(){
  function key(td){var s=td.getAttribute('data-sort');if(s===null)s=td.textContent;
    if(s==='')return null;var x=Number(s);return isNaN(x)?s.toLowerCase():x;}
  document.querySelectorAll('th').forEach(function(th,col){
    th.addEventListener('click',function(){
      var body=th.closest('table').tBodies[0],rows=Array.prototype.slice.call(body.rows);
      var asc=!th.classList.contains('asc');
      th.parentNode.querySelectorAll('th').forEach(function(h){h.classList.remove('asc','desc');});
      th.classList.add(asc?'asc':'desc');
      rows.sort(function(a,b){var x=key(a.cells[col]),y=key(b.cells[col]);
        if(x===null)return y===null?0:1;if(y===null)return -1;
        if(x<y)return asc?-1:1;if(x>y)return asc?1:-1;return 0;});
      rows.forEach(function(r){body.appendChild(r);});
    });
  });
  window.addEventListener('load',function(){
    var imgs=Array.prototype.slice.call(document.images);
    var broken=imgs.filter(function(i){return !(i.complete&&i.naturalWidth>0);});
    document.body.setAttribute('data-images',String(imgs.length));
    document.body.setAttribute('data-broken-images',String(broken.length));
    document.body.setAttribute('data-broken-list',broken.map(function(i){return i.getAttribute('src');}).join(' '));
  });
})();
"""


def _failed_section(root: Path) -> list:
    """Variants that failed in the last batches (from ``batch.json``), with error and log."""
    import json

    path = root / "batch.json"
    if not path.is_file():
        return []
    failed = [e for e in json.loads(path.read_text()).get("variants", [])
              if e.get("status") == "failed"]
    if not failed:
        return []
    items = []
    for e in failed:
        log = e.get("log") or ""
        try:
            log = Path(log).relative_to(root).as_posix()
        except ValueError:
            pass
        params = ", ".join(f"{k}={v}" for k, v in (e.get("params") or {}).items())
        items.append(f"<li><code>{html.escape(e['variant_id'])}</code> {html.escape(params)}: "
                     f"{html.escape(str(e.get('error')))} (<a href=\"{html.escape(log)}\">log</a>)</li>")
    return [f"<h2>Failed variants ({len(failed)})</h2>", "<ul>", *items, "</ul>"]


def write_review_page(recipe_folder, variants=None, *, title=None) -> Path:
    """Write ``recipe_folder/index.html`` for the given variants (default: every sub-folder
    holding a manifest.json).

    Parameters
    ----------
    recipe_folder : str or Path
        ``out/<recipe>``.
    variants : list of dict, optional
        Each with ``variant_id`` (or ``folder``); the variant's ``manifest.json`` (keys
        ``variant_id``, ``variant_params``, ``metrics``, ``timings``, ``files``,
        ``mitsuba_variant``, optional ``render``) supplies the rest.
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
    rows = [load_variant(root, e) for e in variants]
    name = title or root.name
    head = ["variant", "parameters", "thumbnail", "turntable", "comparison",
            *[c[0] for c in COLUMNS], "timings"]
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(name)} — foldgen review</title>", f"<style>{_STYLE}</style>",
        "</head><body>", f"<h1>{html.escape(name)}</h1>",
        f'<p class="small">{len(rows)} variant{"s" if len(rows) != 1 else ""}; click a heading '
        "to sort. Comparison sheets: base | folded high-res | LOD + normal map | LOD displaced. "
        "LOD+NM diff: RMS sRGB difference from the high-res render at a distance.</p>",
        '<table id="variants"><thead><tr>' + "".join(f"<th>{html.escape(h)}</th>" for h in head)
        + "</tr></thead><tbody>",
        *[_row(v, root) for v in rows],
        "</tbody></table>", *_failed_section(root), f"<script>{_SCRIPT}</script>",
        "</body></html>",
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
