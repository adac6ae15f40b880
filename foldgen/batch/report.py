"""The batch manifest (``out/<recipe>/batch.json``) and the closing summary table."""
from __future__ import annotations

import json
from pathlib import Path

from foldgen.pipeline.outputs import write_json


def update_batch_manifest(out_root: Path, records: list[dict]) -> list[Path]:
    """Merge records into each recipe's batch.json (keyed by variant id); return the paths
    written.

    A recipe whose records are all ``cached`` and already listed as finished in its batch.json
    is left as it is (nothing changed), so a batch that had nothing to do does not fail on a
    full or read-only disk.
    """
    by_recipe: dict[str, list[dict]] = {}
    for rec in records:
        by_recipe.setdefault(rec["recipe"], []).append(rec)
    paths = []
    for recipe, recs in by_recipe.items():
        path = Path(out_root) / recipe / "batch.json"
        entries = {}
        if path.exists():
            entries = {e["variant_id"]: e for e in json.loads(path.read_text()).get("variants", [])}
        if all(rec["status"] == "cached" and entries.get(rec["variant_id"], {}).get("status")
               in ("done", "cached") for rec in recs):
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        for rec in recs:
            entry = {k: rec.get(k) for k in ("variant_id", "params", "status", "seconds",
                                             "metrics", "stages_run", "stages_reused",
                                             "error", "log", "folder")}
            if rec.get("folder"):
                manifest = Path(rec["folder"]) / "manifest.json"
                if manifest.exists():
                    entry["timings"] = json.loads(manifest.read_text()).get("timings")
            entries[rec["variant_id"]] = entry
        before = set(path.parent.glob(f".{path.name}.*"))
        try:
            write_json(path, {"recipe": recipe, "variants": sorted(entries.values(),
                                                                   key=lambda e: e["variant_id"])})
        except BaseException:
            for tmp in set(path.parent.glob(f".{path.name}.*")) - before:
                tmp.unlink(missing_ok=True)     # write_json's temporary file of a failed write
            raise
        paths.append(path)
    return paths


def _fmt(value, spec):
    return "-" if value is None else format(value, spec)


def summary_table(records: list[dict]) -> str:
    """A plain-text table: one row per variant with status, λ asked/measured, area, time."""
    header = ("recipe", "variant", "status", "params", "λ asked", "λ measured", "area×", "s")
    rows = [header]
    for rec in records:
        m = rec.get("metrics") or {}
        params = " ".join(f"{k}={v}" for k, v in (rec.get("params") or {}).items())
        rows.append((rec["recipe"], rec["variant_id"], rec["status"], params or "-",
                     _fmt(m.get("requested_wavelength"), ".4f"), _fmt(m.get("wavelength"), ".4f"),
                     _fmt(m.get("area_gain"), ".3f"), _fmt(rec.get("seconds"), ".1f")))
    widths = [max(len(str(r[i])) for r in rows) for i in range(len(header))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(r, widths)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    failed = [r for r in records if r["status"] == "failed"]
    for rec in failed:
        lines.append(f"FAILED {rec['recipe']}/{rec['variant_id']}: {rec.get('error')} "
                     + (f"(log: {rec.get('log')})" if rec.get("log") else ""))
    counts: dict[str, int] = {}
    for rec in records:
        counts[rec["status"]] = counts.get(rec["status"], 0) + 1
    lines.append(", ".join(f"{n} {s}" for s, n in sorted(counts.items())))
    return "\n".join(lines)
