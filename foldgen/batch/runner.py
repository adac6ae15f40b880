"""Batches of variants: parallel local processes or a Dask cluster, surviving failures.

Every variant is one job identified by (recipe file, overrides, variant id); a worker re-loads the
recipe, so jobs are small and picklable, and the worker writes straight into the output folder
(Dask workers must therefore share the output file system with the client: the documented
assumption of ``--executor dask``). A job that fails is reported with its error and its log file
while the others go on; finished variants are never redone, and the staged folders of
:mod:`foldgen.pipeline` make a killed batch resumable.

Local workers die with the batch: on Linux each asks the kernel for SIGKILL when its parent
dies (``prctl(PR_SET_PDEATHSIG)``), elsewhere a watchdog thread polls ``os.getppid()``; so a
killed ``foldgen batch`` leaves no worker finishing queued variants into the output.
A job's log ``<out>/<recipe>/logs/<variant-id>.log`` is a new file each run (what is at that
path is unlinked first and the file made with O_EXCL | O_NOFOLLOW, so the target of a symlink
or a hard link there is never written); a job whose variant is already finished writes none.
"""
from __future__ import annotations

import logging
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from foldgen.errors import FoldgenError, run_context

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


def plan_jobs(recipes: Iterable[tuple[Any, Sequence[str]]], out_root: str | Path, *,
              force: bool = False) -> list[Job]:
    """Jobs for every variant of every recipe (foldgen.recipe.Recipe objects)."""
    from foldgen.recipe import expand_variants

    jobs, seen = [], set()
    for recipe, overrides in recipes:
        with run_context(recipe.display, None, recipe.files, recipe.base_dir):
            variants = expand_variants(recipe)
        for variant in variants:
            if (recipe.name, variant.id) in seen:
                # Two sweep points that resolve to the same recipe are one variant.
                log.info("%s/%s: duplicate sweep point %s, run once", recipe.name, variant.id,
                         variant.params)
                continue
            seen.add((recipe.name, variant.id))
            jobs.append(Job(str(recipe.path), tuple(overrides), variant.id, recipe.name,
                            dict(variant.params), str(out_root), force))
    return jobs


class _JobLog(logging.StreamHandler):
    """A job's log file: always a new file (never a symlink's or hard link's target).

    A write that fails (a full disk) is dropped silently rather than printed as a logging
    traceback; the job's own record says what went wrong.
    """

    def __init__(self, path: Path):
        try:
            os.unlink(path)                 # a symlink, a hard link or an old log: not ours
        except FileNotFoundError:
            pass
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) \
            | getattr(os, "O_CLOEXEC", 0)
        fd = os.open(path, flags, 0o666)
        super().__init__(os.fdopen(fd, "w", encoding="utf-8"))
        self.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))

    failed = False

    def handleError(self, record):           # noqa: N802 (logging's name)
        self.failed = True

    def close(self):
        try:
            self.stream.close()
        except OSError:
            pass
        super().close()


def run_job(job: Job) -> dict:
    """Run one job (in a worker); never raises: failures come back as a record."""
    from foldgen.pipeline import run_variant
    from foldgen.pipeline.outputs import MANIFEST
    from foldgen.recipe import expand_variants, load_recipe

    root = logging.getLogger("foldgen")
    root.setLevel(logging.INFO)
    start = time.perf_counter()
    record = {"recipe": job.recipe_name, "variant_id": job.variant_id, "params": job.params,
              "log": str(job.log_path), "pid": os.getpid()}
    handler = None
    made_folder = not job.log_path.parent.exists()

    def open_log():
        nonlocal handler
        job.log_path.parent.mkdir(parents=True, exist_ok=True)
        handler = _JobLog(job.log_path)
        root.addHandler(handler)
        return handler

    display, files, base_dir = job.recipe_path, None, None
    try:
        with run_context(job.recipe_path, job.variant_id, where=job.log_path.parent.parent):
            finished = Path(job.out_root) / job.recipe_name / job.variant_id / MANIFEST
            if job.force or not finished.exists():
                open_log()                  # a finished variant is only looked up: no log
            recipe = load_recipe(job.recipe_path, list(job.overrides))
            display, files, base_dir = recipe.display, recipe.files, recipe.base_dir
        with run_context(display, job.variant_id, files, base_dir,
                         where=job.log_path.parent.parent):
            variants = {v.id: v for v in expand_variants(recipe)}
            if job.variant_id not in variants:
                raise FoldgenError(f"variant {job.variant_id} is no longer produced by "
                                   f"{job.recipe_path} (the recipe or an input file changed)")
        variant = variants[job.variant_id]
        with run_context(display, job.variant_id, variant.recipe.files, base_dir,
                         where=job.log_path.parent.parent):
            result = run_variant(variant, Path(job.out_root), force=job.force, progress=False)
        record.update(status=result.status, metrics=result.metrics, folder=str(result.folder),
                      stages_run=result.stages_run, stages_reused=result.stages_reused)
    except FoldgenError as exc:
        _log_failure(handler, open_log, str(exc))
        record.update(status="failed", error=str(exc))
    except Exception as exc:  # a bug: keep the traceback in the log, report the variant
        _log_failure(handler, open_log, traceback.format_exc())
        record.update(status="failed", error=f"internal error: {type(exc).__name__}: {exc}")
    finally:
        record["seconds"] = round(time.perf_counter() - start, 3)
        if handler is not None:
            root.removeHandler(handler)
            handler.close()
            if handler.failed:
                _drop_unwritten_log(job.log_path, made_folder, record)
        elif not job.log_path.is_file():
            record["log"] = None            # none could be made (and none is there)
    return record


def _drop_unwritten_log(path: Path, made_folder: bool, record: dict) -> None:
    """A log the disk refused (full, read-only) is not left behind empty."""
    try:
        if path.stat().st_size == 0:
            path.unlink()
            record["log"] = None
            if made_folder:
                path.parent.rmdir()
    except OSError:
        pass


def _log_failure(handler, open_log, text: str) -> None:
    """Log a job's failure, opening its log first where it was not (the log may be on the
    disk that failed: then the record alone carries the error)."""
    if handler is None:
        try:
            handler = open_log()
        except OSError:
            return
    log.error("%s", text)


def _die_with_parent(parent: int) -> None:
    """Make this worker end when ``parent`` (the batch that started it) does, even by SIGKILL;
    at once if it is gone already (killed while this worker was starting)."""
    if os.getppid() != parent:
        os._exit(1)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
                if os.getppid() != parent:      # the parent died before the prctl
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass

    def watch():
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, name="foldgen-parent-watchdog", daemon=True).start()


def _worker_init(threads: int, parent: int) -> None:
    _die_with_parent(parent)
    # Two processes on two cores: one compute thread each, or they fight over the cores.
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "DRJIT_NUM_THREADS"):
        os.environ.setdefault(var, str(threads))


def execute(jobs: Sequence[Job], *, workers: int = 1, executor: str = "local",
            scheduler: str | None = None, on_done: Callable[[dict], Any] | None = None
            ) -> list[dict]:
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
                                 initializer=_worker_init, initargs=(threads, os.getpid())) as pool:
            collect({pool.submit(run_job, job): i for i, job in enumerate(jobs)}, as_completed)
    else:
        raise FoldgenError(f"unknown executor {executor!r}; expected 'local' or 'dask'")
    return [records[i] for i in range(len(jobs))]
