"""Batches: sweeps, caching by stage, failures that do not stop the others, resume, Dask."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tiny_recipe import NO_BAKE_NO_RENDER, tiny_recipe

from foldgen.batch import execute, plan_jobs, update_batch_manifest
from foldgen.cli import main
from foldgen.recipe import load_recipe

SWEEP = tiny_recipe("sweep", seed=None, tail=NO_BAKE_NO_RENDER + '[variants]\nseed = [0, 1, 2]\n'
                    '"folds.wavelength" = [0.1, 0.2]\n')


def _recipe(tmp_path, text=SWEEP, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _run(path, out, overrides=(), workers=1, **kw):
    jobs = plan_jobs([(load_recipe(path, list(overrides)), list(overrides))], out)
    return execute(jobs, workers=workers, **kw)


def _finished(out, name="sweep"):
    root = Path(out) / name
    return sorted(p.name for p in root.iterdir()
                  if p.is_dir() and not p.name.startswith(".") and (p / "manifest.json").exists())


def test_sweep_gives_six_distinct_variants_and_a_rerun_does_no_work(tmp_path):
    path, out = _recipe(tmp_path), tmp_path / "out"
    first = _run(path, out, workers=2)
    assert [r["status"] for r in first] == ["done"] * 6
    ids = {r["variant_id"] for r in first}
    assert len(ids) == 6 and set(_finished(out)) == ids
    assert all(r["stages_run"] == ["solve", "bake", "render"] for r in first)
    second = _run(path, out)
    assert [r["status"] for r in second] == ["cached"] * 6
    assert all(not r.get("stages_run") for r in second)
    update_batch_manifest(out, first)
    batch = json.loads((out / "sweep" / "batch.json").read_text())
    assert len(batch["variants"]) == 6
    assert {e["params"]["seed"] for e in batch["variants"]} == {0, 1, 2}


def test_changing_a_render_key_rerenders_without_resolving(tmp_path):
    path, out = _recipe(tmp_path, SWEEP.replace('seed = [0, 1, 2]\n"folds.wavelength" = [0.1, 0.2]\n', "seed = [0]\n")), tmp_path / "out"
    (first,) = _run(path, out)
    (second,) = _run(path, out, overrides=["render.spp=4"])
    assert second["variant_id"] != first["variant_id"]
    assert second["stages_reused"] == ["solve", "bake"] and second["stages_run"] == ["render"]
    a = Path(first["folder"]) / "folded.ply"
    b = Path(second["folder"]) / "folded.ply"
    assert a.read_bytes() == b.read_bytes()


def test_failing_variant_does_not_stop_the_others_and_exit_status_is_2(tmp_path, capsys):
    text = SWEEP.replace('seed = [0, 1, 2]\n"folds.wavelength" = [0.1, 0.2]\n',
                         'zip = [["solver.allow_unconverged", "seed"]]\n'
                         '"solver.allow_unconverged" = [true, false, true]\nseed = [0, 0, 1]\n')
    path, out = _recipe(tmp_path, text), tmp_path / "out"
    status = main(["batch", str(path), "-o", str(out), "-j", "2"])
    assert status == 2
    captured = capsys.readouterr()
    assert "1 failed" in captured.out and "2 done" in captured.out
    assert "did not converge" in captured.out
    batch = json.loads((out / "sweep" / "batch.json").read_text())
    failed = [e for e in batch["variants"] if e["status"] == "failed"]
    assert len(failed) == 1 and Path(failed[0]["log"]).is_file()
    assert "did not converge" in Path(failed[0]["log"]).read_text()
    assert len(_finished(out)) == 2
    page = (out / "sweep" / "index.html").read_text()      # the review page reads batch.json
    assert "Failed variants (1)" in page and failed[0]["variant_id"] in page


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_killed_batch_resumes_without_redoing_finished_variants(tmp_path):
    text = SWEEP.replace("max_iterations = 60", "max_iterations = 400")
    path, out = _recipe(tmp_path, text), tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "foldgen.cli", "-q", "batch", str(path),
                             "-o", str(out), "-j", "1"], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(_finished(out) if (out / "sweep").exists() else []) < 2:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = set(_finished(out))
    assert 2 <= len(done_before) < 6, "the kill should land mid-batch"
    records = _run(path, out)
    status = {r["variant_id"]: r["status"] for r in records}
    assert all(status[v] == "cached" for v in done_before)
    assert sum(s == "done" for s in status.values()) == 6 - len(done_before)
    assert len(_finished(out)) == 6
    assert not list((out / "sweep").glob(".*tmp-*"))


def test_dask_local_cluster_runs_a_small_sweep(tmp_path):
    distributed = pytest.importorskip("distributed")
    text = SWEEP.replace('seed = [0, 1, 2]\n"folds.wavelength" = [0.1, 0.2]\n', "seed = [0, 1]\n")
    path, out = _recipe(tmp_path, text), tmp_path / "out"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        records = _run(path, out, executor="dask", scheduler=cluster.scheduler_address)
    assert [r["status"] for r in records] == ["done", "done"]
    assert len({r["pid"] for r in records}) >= 1
    assert len(_finished(out)) == 2


def test_dask_without_scheduler_is_a_clear_error(tmp_path, capsys):
    path = _recipe(tmp_path)
    assert main(["batch", str(path), "-o", str(tmp_path / "o"), "--executor", "dask"]) == 2
    assert "--scheduler" in capsys.readouterr().err
