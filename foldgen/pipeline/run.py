"""Run a recipe: every variant through the solve, bake and render stages.

A variant folder ``<out>/<recipe>/<variant-id>/`` is assembled in a staged temporary folder
from the stages' content-addressed outputs (:mod:`foldgen.pipeline.cache`) and renamed into place
when all succeeded, so a failure (bad mesh, diverging solve, interrupt) leaves nothing that looks
finished, and a stage whose inputs did not change is re-used, not redone.
"""
from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import foldgen
from foldgen.pipeline import cache, outputs
from foldgen.pipeline.produce import STAGE_FUNCTIONS

log = logging.getLogger("foldgen")


@dataclass
class VariantResult:
    """What one variant produced, and which stages ran or were re-used."""

    recipe: str
    variant_id: str
    folder: Path
    status: str                       # "done" or "cached"
    params: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    seconds: float = 0.0
    stages_run: list = field(default_factory=list)
    stages_reused: list = field(default_factory=list)

    def summary_line(self) -> str:
        bits = [f"{self.recipe}/{self.variant_id}", self.status]
        if self.params:
            bits.append(" ".join(f"{k}={v}" for k, v in self.params.items()))
        m = self.metrics
        if m.get("wavelength") is not None:
            req = m.get("requested_wavelength")
            bits.append(f"λ={m['wavelength']:.4f} m" + (f" (asked {req:.4f})" if req else ""))
        if m.get("area_gain") is not None:
            bits.append(f"area×{m['area_gain']:.3f}")
        if self.seconds:
            bits.append(f"{self.seconds:.1f} s")
        bits.append(str(self.folder))
        return "  ".join(bits)


def run_recipe(recipe, out_root: Path, *, force: bool = False, progress: bool = True):
    """Run every variant of ``recipe`` (a foldgen.recipe.Recipe) in turn; return their results.

    The recipe's review page (``<out>/<recipe>/index.html``) is rewritten at the end.
    """
    from foldgen.recipe import expand_variants

    results = [run_variant(v, Path(out_root), force=force, progress=progress)
               for v in expand_variants(recipe)]
    write_review(Path(out_root) / recipe.name)
    return results


def write_review(recipe_root: Path):
    """(Re)write the review page of every finished variant under ``recipe_root``."""
    from foldgen.render.review import write_review_page

    if Path(recipe_root).is_dir():
        page = write_review_page(recipe_root)
        log.info("review page: %s", page)
        return page
    return None


def variant_folder(variant, out_root: Path) -> Path:
    return Path(out_root) / variant.recipe.name / variant.id


def run_variant(variant, out_root: Path, *, force: bool = False, progress: bool = True):
    """Run one variant end to end; skip it when its finished folder already exists."""
    from foldgen.recipe.variants import content_data

    recipe = variant.recipe
    folder = variant_folder(variant, out_root)
    if (folder / outputs.MANIFEST).exists() and not force:
        log.info("%s/%s: already done (use --force to re-run)", recipe.name, variant.id)
        manifest = json.loads((folder / outputs.MANIFEST).read_text())
        return VariantResult(recipe.name, variant.id, folder, "cached", variant.params,
                             manifest.get("metrics", {}))
    start = time.perf_counter()
    recipe_root = folder.parent
    keys = cache.stage_keys(content_data(recipe))
    records, ran, reused, memory = {}, [], [], {}
    try:
        for stage in cache.STAGE_ORDER:
            record = None if force else cache.cached_stage(recipe_root, stage, keys[stage])
            if record is None:
                record = _run_stage(stage, variant, recipe_root, keys, memory, progress)
                ran.append(stage)
            else:
                reused.append(stage)
            records[stage] = record
    except BaseException:
        _prune_empty(recipe_root)
        raise

    with outputs.staged_folder(folder, replace=True) as tmp:
        for stage in cache.STAGE_ORDER:
            cache.link_tree(cache.stage_dir(recipe_root, stage, keys[stage]), tmp)
        manifest = _manifest(variant, keys, records, ran, reused)
        manifest["files"] = sorted(outputs.list_files(tmp) + [outputs.MANIFEST])
        outputs.write_json(tmp / outputs.MANIFEST, manifest)
    return VariantResult(recipe.name, variant.id, folder, "done", variant.params,
                         manifest["metrics"], time.perf_counter() - start, ran, reused)


def _prune_empty(folder: Path) -> None:
    """Remove the empty folders a failed variant's staging left (never a file)."""
    for path in sorted(Path(folder).rglob("*"), key=lambda p: len(p.parts), reverse=True):
        if path.is_dir() and not any(path.iterdir()):
            path.rmdir()
    if Path(folder).is_dir() and not any(Path(folder).iterdir()):
        Path(folder).rmdir()


def _run_stage(stage, variant, recipe_root, keys, memory, progress) -> dict:
    """Run one stage into its content-addressed folder; returns its record."""
    final = cache.stage_dir(recipe_root, stage, keys[stage])
    upstream = {s: cache.stage_dir(recipe_root, s, keys[s]) for s in cache.STAGE_ORDER}
    with outputs.staged_folder(final, replace=True) as tmp:
        start = time.perf_counter()
        record = STAGE_FUNCTIONS[stage](variant, tmp, upstream, memory, progress=progress)
        record["seconds"] = round(time.perf_counter() - start, 4)
        record["key"] = keys[stage]
        outputs.write_json(tmp / cache.DONE, record)
    return record


def _manifest(variant, keys, records, ran, reused) -> dict:
    recipe = variant.recipe
    solve = records["solve"]
    timings = {}
    for stage in cache.STAGE_ORDER:
        timings.update(records[stage].get("timings", {}))
        timings[f"{stage}_total"] = records[stage].get("seconds")
    return {
        "foldgen": foldgen.__version__,
        "recipe": recipe.name,
        "recipe_file": str(recipe.path),
        "variant_id": variant.id,
        "variant_params": variant.params,
        "resolved_recipe": recipe.data,
        "packages": outputs.package_versions(),
        "mitsuba_variant": records["render"].get("mitsuba_variant") or records["bake"].get("mitsuba_variant"),
        "stage_keys": keys,
        "stages_run": ran,
        "stages_reused": reused,
        "surface": solve.get("surface"),
        "remesh": solve.get("remesh"),
        "solver": solve.get("solver"),
        "bake": records["bake"].get("bake"),
        "render": records["render"].get("render"),
        "timings": timings,
        "metrics": dict(solve.get("metrics", {}), **records["render"].get("metrics", {})),
    }
