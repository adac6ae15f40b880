"""Run a recipe: every variant through the solve, bake and render stages.

A variant folder ``<out>/<recipe>/<variant-id>/`` is assembled in a staged temporary folder
from the stages' content-addressed outputs (:mod:`foldgen.pipeline.cache`) and renamed into place
when all succeeded, so a failure (bad mesh, diverging solve, interrupt) leaves nothing that looks
finished, and a stage whose inputs did not change is re-used, not redone.

Concurrent runs (two ``foldgen run`` into one ``-o``, ``-j N``, Dask workers) share stages
safely: a stage is written only under its key's exclusive lock, and read under a shared one
(:mod:`foldgen.pipeline.locks`); a second run that needs a stage being written waits for it,
then re-uses it. A cached stage that fails verification is re-run, with a warning.
"""
from __future__ import annotations

import json
import logging
import os
import stat
import time
from typing import cast
from dataclasses import dataclass, field
from pathlib import Path

import foldgen
from foldgen.pipeline import cache, contracts, locks, outputs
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


def run_recipe(recipe, out_root: Path, *, force: bool = False, progress: bool = True,
               warm_start: bool = False):
    """Run every variant of ``recipe`` (a foldgen.recipe.Recipe) in turn; return their results.

    The recipe's review page (``<out>/<recipe>/index.html``) is rewritten at the end.
    """
    from foldgen.recipe import expand_variants

    results = [run_variant(v, Path(out_root), force=force, progress=progress,
                           warm_start=warm_start)
               for v in expand_variants(recipe)]
    write_review(Path(out_root) / recipe.name)
    return results


def write_review(recipe_root: Path):
    """(Re)write the review page of every finished variant under ``recipe_root``, and its
    ``variants.usda`` where variants wrote ``lod.usda`` (foldgen.bake.usd.write_batch_usd)."""
    from foldgen.bake.usd import write_batch_usd
    from foldgen.render.review import write_review_page

    if Path(recipe_root).is_dir():
        write_batch_usd(recipe_root)
        page = write_review_page(recipe_root)
        log.info("review page: %s", page)
        return page
    return None


def variant_folder(variant, out_root: Path) -> Path:
    return Path(out_root) / variant.recipe.name / variant.id


@dataclass
class _Plan:
    """A variant's stage inputs and keys, and how its solve is made (pipeline/warm.py)."""

    inputs: dict
    keys: dict
    digests: dict
    cold_key: str
    solve: object = None          # warm.SolvePlan when warm starts were asked for


def _plan(variant, recipe_root: Path, warm_start: bool) -> _Plan:
    from foldgen.pipeline import warm

    recipe = variant.recipe
    # Each stage's key is the hash of exactly what it receives (contracts.stage_keys).
    inputs = contracts.stage_inputs(recipe.model)
    keys = contracts.stage_keys(inputs, recipe.files)
    digests = warm.match_digests(contracts.solve_key_data(
        cast(contracts.SolveInput, inputs["solve"]), recipe.files))
    plan = _Plan(inputs, keys, digests, keys["solve"])
    if warm_start:
        plan.solve = warm.plan_solve(recipe_root, inputs["solve"], keys["solve"], digests)
        log.info("%s/%s: %s", recipe.name, variant.id, plan.solve.reason)
        plan.keys = contracts.stage_keys(inputs, recipe.files, solve_key=plan.solve.key)
    return plan


def _finished(folder: Path, warm_start: bool):
    """The manifest of a finished variant folder that answers the request, else None: a
    warm-started variant does not answer a cold request (pipeline/warm.py, cache keys)."""
    if not (folder / outputs.MANIFEST).exists():
        return None
    manifest = json.loads((folder / outputs.MANIFEST).read_text())
    if manifest.get("warm_start") and not warm_start:
        return None
    return manifest


def run_variant(variant, out_root: Path, *, force: bool = False, progress: bool = True,
                warm_start: bool = False):
    """Run one variant end to end; skip it when its finished folder already exists.

    ``warm_start``: a solve that is not cached starts from the nearest cached equilibrium of
    the same surface, constraints, colliders, loads and seed (:mod:`foldgen.pipeline.warm`);
    off, a variant folder that was warm-started is re-run cold."""
    recipe = variant.recipe
    folder = variant_folder(variant, out_root)
    _remove_dead_temporaries(folder.parent)
    manifest = None if force else _finished(folder, warm_start)
    if manifest is not None:
        log.info("%s/%s: already done (use --force to re-run)", recipe.name, variant.id)
        return VariantResult(recipe.name, variant.id, folder, "cached", variant.params,
                             manifest.get("metrics", {}))
    start = time.perf_counter()
    recipe_root = folder.parent
    plan = _plan(variant, recipe_root, warm_start)
    keys, inputs = plan.keys, plan.inputs
    upstream = contracts.Outputs({s: cache.stage_dir(recipe_root, s, keys[s])
                                  for s in cache.STAGE_ORDER})
    records: dict[str, dict] = {}
    ran: list[str] = []
    reused: list[str] = []
    held: list[locks.FolderLock] = []
    try:
        for stage in cache.STAGE_ORDER:
            record, did_run = _ensure_stage(stage, variant, recipe_root, plan, upstream,
                                            progress, force, held)
            (ran if did_run else reused).append(stage)
            records[stage] = record
        with locks.FolderLock(locks.variant_lock_path(recipe_root, variant.id),
                              f"{recipe.name}/{variant.id}"):
            manifest = None if force or ran else _finished(folder, warm_start)
            if manifest is not None:
                # Another run assembled it while this one waited: same stages, same folder.
                log.info("%s/%s: finished by another run", recipe.name, variant.id)
                return VariantResult(recipe.name, variant.id, folder, "cached",
                                     variant.params, manifest.get("metrics", {}),
                                     stages_reused=reused)
            with outputs.staged_folder(folder, replace=True, locked=True) as tmp:
                checksums = {}
                for stage in cache.STAGE_ORDER:
                    checksums.update(cache.deliver_tree(
                        cache.stage_dir(recipe_root, stage, keys[stage]), tmp,
                        records[stage]["files"]))
                manifest = _manifest(variant, keys, records, ran, reused)
                manifest["files"] = sorted(cache.file_list(tmp) + [outputs.MANIFEST])
                manifest["checksums"] = checksums
                outputs.write_json(tmp / outputs.MANIFEST, manifest)
    except BaseException:
        _release(held)
        _prune_empty(recipe_root)
        raise
    finally:
        _release(held)     # also when another run had finished the variant
    return VariantResult(recipe.name, variant.id, folder, "done", variant.params,
                         manifest["metrics"], time.perf_counter() - start, ran, reused)


def _remove_dead_temporaries(recipe_root: Path) -> None:
    """Killed runs' leftovers under ``recipe_root``, wherever their stage (never waits; a
    folder that cannot be changed, e.g. read-only, is left as it is)."""
    from foldgen.pipeline.maintenance import remove_dead_temporaries

    if Path(recipe_root).is_dir():
        try:
            remove_dead_temporaries(recipe_root)
        except OSError as exc:
            log.debug("%s: leftovers of earlier runs not removed: %s", recipe_root, exc)


def _release(held: list) -> None:
    while held:
        held.pop().release(remove=True)


def _prune_empty(folder: Path) -> None:
    """Remove the empty folders a failed variant's staging left (never a file, never a link).

    Best effort: it runs while an error propagates, and must never replace that error.
    """
    folder = Path(folder)
    try:
        paths = sorted(folder.rglob("*"), key=lambda p: len(p.parts), reverse=True)
    except OSError:
        return
    for path in paths + [folder]:
        try:
            if path.is_dir() and not path.is_symlink() and not any(path.iterdir()):
                path.rmdir()
        except OSError as exc:
            log.debug("clean-up after the failure: %s left: %s", path, exc)


def ensure_solve(variant, out_root: Path, *, progress: bool = True, warm_start: bool = False,
                 force: bool = False):
    """Only the solve stage of ``variant`` (re-used or run now, as :func:`run_variant` would):
    ``(folder, record, ran)``. ``foldgen watch`` renders its quick preview from it before the
    full stages run (which then re-use it)."""
    recipe_root = variant_folder(variant, out_root).parent
    _remove_dead_temporaries(recipe_root)
    plan = _plan(variant, recipe_root, warm_start)
    folder = cache.stage_dir(recipe_root, "solve", plan.keys["solve"])
    held: list = []
    try:
        record, ran = _ensure_stage("solve", variant, recipe_root, plan,
                                    contracts.Outputs({}), progress, force, held)
    except BaseException:
        _release(held)
        _prune_empty(recipe_root)
        raise
    _release(held)
    return folder, record, ran


def _ensure_stage(stage, variant, recipe_root, plan, upstream, progress, force, held):
    """A finished, verified stage folder, re-used or written now; its lock is left held shared
    (appended to ``held``) until the variant is assembled. Returns ``(record, ran)``."""
    key = plan.keys[stage]
    lock = locks.FolderLock(locks.stage_lock_path(recipe_root, stage, key),
                            f"{variant.recipe.name} {stage} {key}")
    if not force:
        lock.acquire(shared=True)
        record, _ = cache.check_stage(recipe_root, stage, key)
        if record is not None:
            held.append(lock)
            return record, False
        lock.release()
    lock.acquire(shared=False)
    try:
        record, problem = (None, None) if force else cache.check_stage(recipe_root, stage, key)
        ran = record is None
        if ran:
            if problem:
                log.warning("%s/%s: cached %s stage %s fails verification (%s); re-running it",
                            variant.recipe.name, variant.id, stage, key, problem)
            record = _run_stage(stage, variant, recipe_root, plan, upstream, progress)
        lock.downgrade()
    except BaseException:
        lock.release(remove=True)
        raise
    held.append(lock)
    return record, ran


def _run_stage(stage, variant, recipe_root, plan, upstream, progress) -> dict:
    """Run one stage into its content-addressed folder (its lock held); returns its record.

    The stage sees only its input and the upstream outputs, loaded from their stage folders
    (``upstream``), never this process's memory of them; a warm-started solve also its
    source's equilibrium (read under that stage's shared lock)."""
    keys = plan.keys
    final = cache.stage_dir(recipe_root, stage, keys[stage])
    with outputs.staged_folder(final, replace=True, locked=True) as tmp:
        start = time.perf_counter()
        extra = {}
        if stage == "solve" and plan.solve is not None and plan.solve.source is not None:
            extra["warm"] = _warm_source(recipe_root, plan.solve)
        record = STAGE_FUNCTIONS[stage](plan.inputs[stage], tmp, upstream, progress=progress,
                                        label=f"{variant.recipe.name}/{variant.id}", **extra)
        record["seconds"] = round(time.perf_counter() - start, 4)
        record["key"] = keys[stage]
        if stage == "solve":
            # What a later warm start looks for (pipeline/warm.py): this input's own key and
            # the digest of each of its sections.
            record["cold_key"] = plan.cold_key
            record["match"] = plan.digests
            record.setdefault("warm_start", None)
        record["files"] = cache.seal(tmp)
        outputs.write_json(tmp / cache.DONE, record)
        _read_only(tmp / cache.DONE)
    return record


def _warm_source(recipe_root, solve_plan):
    """The source equilibrium of a warm start (a ``warm.WarmSource``), loaded under the
    source stage's shared lock (so ``foldgen clean`` cannot remove it meanwhile)."""
    from foldgen.pipeline import warm

    lock = locks.FolderLock(locks.stage_lock_path(recipe_root, "solve", solve_plan.source),
                            f"warm start from solve {solve_plan.source}")
    lock.acquire(shared=True)
    try:
        return warm.load_source(solve_plan.source_folder, solve_plan.source)
    finally:
        lock.release()


def _read_only(path: Path) -> None:
    os.chmod(path, stat.S_IMODE(path.stat().st_mode) & ~0o222)


def _manifest(variant, keys, records, ran, reused) -> dict:
    recipe = variant.recipe
    solve = records["solve"]
    timings = {}
    for stage in cache.STAGE_ORDER:
        timings.update(records[stage].get("timings", {}))
        timings[f"{stage}_total"] = records[stage].get("seconds")
    # What the variant cost to make: its stages' own times, a re-used stage counted at what it
    # took when it ran (the review page's "total s"; "stages_reused" says which were re-used).
    timings["total"] = round(sum(records[s].get("seconds") or 0.0 for s in cache.STAGE_ORDER), 4)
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
        "stage_code": {stage: contracts.code_digest(stage) for stage in contracts.STAGE_ORDER},
        "warm_start": solve.get("warm_start"),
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
