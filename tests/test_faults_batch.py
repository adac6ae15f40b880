"""Batch faults (issue #11): workers die with a killed batch, logs never follow links, and
[variants] may not vary what names a variant's output."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from tiny_recipe import NO_BAKE_NO_RENDER, tiny_recipe

from foldgen.recipe import expand_variants, load_recipe

SWEEP = tiny_recipe("sweep", seed=None, tail=NO_BAKE_NO_RENDER + "[variants]\nseed = [0, 1, 2, 3]\n")


def _recipe(tmp_path, text=SWEEP, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _batch(*args, cwd):
    return subprocess.run([sys.executable, "-m", "foldgen.cli", "-q", "batch", *map(str, args)],
                          cwd=cwd, capture_output=True, text=True, timeout=300)


def _finished(out):
    root = Path(out) / "sweep"
    return sorted(p.name for p in root.glob("*/manifest.json")) if root.is_dir() else []


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_sigkill_of_the_batch_kills_its_workers(tmp_path):
    # Long solves, so the workers are mid-variant when the batch dies.
    path = _recipe(tmp_path, SWEEP.replace("max_iterations = 60", "max_iterations = 20000"))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "foldgen.cli", "-q", "batch", str(path),
                             "-o", str(out), "-j", "2"], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    children = []
    try:
        batch = psutil.Process(proc.pid)
        logs = out / "sweep" / "logs"
        deadline = time.time() + 120
        # A worker is running a variant once it has opened that variant's log.
        while time.time() < deadline and not (logs.is_dir() and any(logs.iterdir())):
            assert proc.poll() is None, "the batch ended before any worker ran"
            time.sleep(0.05)
        assert logs.is_dir() and any(logs.iterdir()), "no worker started within 120 s"
        children = batch.children(recursive=True)
        workers = [c for c in children if "multiprocessing" in " ".join(c.cmdline())]
        assert len(workers) >= 2, [c.cmdline() for c in children]
        done_at_kill = _finished(out)
        proc.send_signal(signal.SIGKILL)            # the batch only, not its process group
        proc.wait()
        gone, alive = psutil.wait_procs(children, timeout=5)
        assert not alive, f"still running 5 s after the batch was killed: {alive}"
        assert _finished(out) == done_at_kill      # no worker finished a variant afterwards
    finally:
        for child in children:
            try:
                child.kill()
            except psutil.NoSuchProcess:
                pass        # teardown only: a child that already exited needs no kill
        if proc.poll() is None:
            proc.kill()


def _first_variant_id(path):
    return expand_variants(load_recipe(path))[0].id


@pytest.mark.parametrize("link", ["symlink", "hardlink"])
def test_job_log_never_writes_through_a_link(tmp_path, link):
    path = _recipe(tmp_path, SWEEP.replace("seed = [0, 1, 2, 3]", "seed = [0]"))
    out = tmp_path / "out"
    victim = tmp_path / "precious.txt"
    victim.write_text("precious\n")
    log = out / "sweep" / "logs" / f"{_first_variant_id(path)}.log"
    log.parent.mkdir(parents=True)
    (os.symlink if link == "symlink" else os.link)(victim, log)
    proc = _batch(path, "-o", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert victim.read_text() == "precious\n"
    assert not log.is_symlink() and log.stat().st_ino != victim.stat().st_ino
    assert "solving" in log.read_text()                 # the job's own log, in a new file


def test_finished_variant_keeps_its_log(tmp_path):
    path = _recipe(tmp_path, SWEEP.replace("seed = [0, 1, 2, 3]", "seed = [0]"))
    out = tmp_path / "out"
    assert _batch(path, "-o", out, cwd=tmp_path).returncode == 0
    log = out / "sweep" / "logs" / f"{_first_variant_id(path)}.log"
    first = log.read_text()
    assert "solving" in first
    batch_json = out / "sweep" / "batch.json"
    stamp = batch_json.stat().st_mtime_ns
    proc = _batch(path, "-o", out, cwd=tmp_path)
    assert proc.returncode == 0 and "cached" in proc.stderr, proc.stderr[-2000:]
    assert log.read_text() == first                     # not replaced by "already done"
    assert batch_json.stat().st_mtime_ns == stamp       # nothing new: not rewritten


@pytest.mark.parametrize("table", [
    '[variants]\nname = ["a", "b"]\nseed = [0, 1]\n',
    '[variants]\nzip = [["name", "seed"]]\nname = ["a", "b"]\nseed = [0, 1]\n',
])
def test_batch_refuses_name_in_variants(tmp_path, table):
    text = SWEEP[:SWEEP.index("[variants]")] + table
    path = _recipe(tmp_path, text)
    proc = _batch(path, "-o", tmp_path / "out", "-j", "2", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert "variants.name" in proc.stderr and "'name' cannot vary" in proc.stderr
    assert "sweep.toml" in proc.stderr
    assert not (tmp_path / "out").exists()
