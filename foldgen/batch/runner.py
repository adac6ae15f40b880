"""Batches of variants: parallel local processes or a Dask cluster, surviving failures.

Every variant is one job identified by (recipe file, overrides, variant id); a worker re-loads the
recipe, so jobs are small and picklable, and the worker writes straight into the output folder
(Dask workers must therefore share the output file system with the client: the documented
assumption of ``--executor dask``). A job that fails is reported with its error and its log file
while the others go on; finished variants are never redone, and the staged folders of
:mod:`foldgen.pipeline` make a killed batch resumable.
"""
from __future__ import annotations

import logging
import os
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

from foldgen.errors import FoldgenError

log = logging.getLogger("foldgen")


@dataclass(frozen=True)
class Job:
    """One variant to run: enough to rebuild it in another process."""

    recipe_path: str
    overrides: tuple
    variant_id: str
    recipe_name: str
    params: dict
    out_root: str
    force: bool = False

    @property
    def log_path(self) -> Path:
        return Path(self.out_root) / self.recipe_name / "logs" / f"{self.variant_id}.log"


def plan_jobs(recipes, out_root, *, force=False):
    """Jobs for every variant of every recipe (foldgen.recipe.Recipe objects)."""
    from foldgen.recipe import expand_variants

    jobs, seen = [], set()
    for recipe, overrides in recipes:
        for variant in expand_variants(recipe):
            if (recipe.name, variant.id) in seen:
                # Two sweep points that resolve to the same recipe are one variant.
                log.info("%s/%s: duplicate sweep point %s, run once", recipe.name, variant.id,
                         variant.params)
                continue
            seen.add((recipe.name, variant.id))
            jobs.append(Job(str(recipe.path), tuple(overrides), variant.id, recipe.name,
                            dict(variant.params), str(out_root), force))
    return jobs


def run_job(job: Job) -> dict:
    """Run one job (in a worker); never raises: failures come back as a record."""
    from foldgen.pipeline import run_variant
    from foldgen.recipe import expand_variants, load_recipe

    job.log_path.parent.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(job.log_path, mode="w")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    root = logging.getLogger("foldgen")
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    start = time.perf_counter()
    record = {"recipe": job.recipe_name, "variant_id": job.variant_id, "params": job.params,
              "log": str(job.log_path), "pid": os.getpid()}
    try:
        recipe = load_recipe(job.recipe_path, list(job.overrides))
        variants = {v.id: v for v in expand_variants(recipe)}
        if job.variant_id not in variants:
            raise FoldgenError(f"variant {job.variant_id} is no longer produced by "
                               f"{job.recipe_path} (the recipe or an input file changed)")
        result = run_variant(variants[job.variant_id], Path(job.out_root), force=job.force,
                             progress=False)
        record.update(status=result.status, metrics=result.metrics, folder=str(result.folder),
                      stages_run=result.stages_run, stages_reused=result.stages_reused)
    except FoldgenError as exc:
        log.error("%s", exc)
        record.update(status="failed", error=str(exc))
    except Exception as exc:  # a bug: keep the traceback in the log, report the variant
        log.error("%s", traceback.format_exc())
        record.update(status="failed", error=f"internal error: {type(exc).__name__}: {exc}")
    finally:
        record["seconds"] = round(time.perf_counter() - start, 3)
        root.removeHandler(handler)
        handler.close()
    return record


def _worker_init(threads: int) -> None:
    # Two processes on two cores: one compute thread each, or they fight over the cores.
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "DRJIT_NUM_THREADS"):
        os.environ.setdefault(var, str(threads))


def execute(jobs, *, workers=1, executor="local", scheduler=None, on_done=None):
    """Run jobs; call ``on_done(record)`` as each finishes; return records in job order."""
    records = {}

    def collect(futures, completed):
        for future in completed(futures):
            rec = future.result()
            records[futures[future]] = rec
            if on_done:
                on_done(rec)

    if executor == "dask":
        from distributed import Client, as_completed as dask_completed

        if not scheduler:
            raise FoldgenError("--executor dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as exc:
            raise FoldgenError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc
        try:
            collect({client.submit(run_job, job, pure=False, key=f"foldgen-{job.variant_id}-{i}"): i
                     for i, job in enumerate(jobs)}, dask_completed)
        finally:
            client.close()
    elif executor == "local":
        threads = max(1, (os.cpu_count() or 1) // max(1, workers))
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                                 initializer=_worker_init, initargs=(threads,)) as pool:
            collect({pool.submit(run_job, job): i for i, job in enumerate(jobs)}, as_completed)
    else:
        raise FoldgenError(f"unknown executor {executor!r}; expected 'local' or 'dask'")
    return [records[i] for i in range(len(jobs))]
