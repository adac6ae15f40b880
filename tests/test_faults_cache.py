"""Faults of the stage cache and of concurrent runs (issue #11).

* concurrent runs of one recipe into one ``-o`` (real processes) both succeed, one consistent
  variant folder;
* a temporary is never removed while its owner lives; a dead owner's is (``foldgen clean``,
  or the next run);
* the cache is verified on re-use (a deleted stage file, a corrupt ``stage.json`` → the stage
  is re-run) and cannot be changed through a delivered file; ``foldgen verify`` finds what
  the cheap check cannot (content changed, mtime kept);
* a symlink under ``out/<recipe>/`` does not hide a run's real error.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tiny_recipe import tiny_recipe

from foldgen.cli import main
from foldgen.pipeline import locks, outputs

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX locks and signals")

# Every stage on, each tiny: 60 solver iterations, a 32-texel bake, 48 px renders at 1 spp.
TINY = tiny_recipe(tail="""[bake]
resolution = 32
lod_faces = 50
padding = 2
[render]
resolution = [48, 48]
spp = 1
turntable_frames = 4
compare = false
variants = ["llvm_ad_rgb"]
""")


def _sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _variants(out: Path) -> list[Path]:
    root = Path(out) / "tiny"
    return sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")
                  and p.name != "logs")


def _spp2_variants(out: Path) -> list[Path]:
    """The variant folders of the ``--set render.spp=2`` re-runs. (Picking "the variant that
    ran stages" instead chose the copied first run's folder whenever its id sorted first: its
    manifest lists the stages it ran too.)"""
    return [v for v in _variants(out)
            if json.loads((v / "manifest.json").read_text())["resolved_recipe"]["render"]["spp"] == 2]


def _stage(out: Path, stage: str) -> Path:
    (folder,) = [p for p in (Path(out) / "tiny" / ".stages" / stage).iterdir()
                 if not p.name.startswith(".")]
    return folder


def _leftovers(out: Path) -> list[Path]:
    root = Path(out) / "tiny"
    return sorted(list(root.rglob(".*.tmp-*")) + list(root.rglob(".*.old-*"))
                  + list(root.rglob(".*.lock")))


def _assert_consistent(variant: Path) -> dict:
    """Every file the manifest lists is there with the delivered hash, and is the cache's."""
    manifest = json.loads((variant / "manifest.json").read_text())
    stage_seconds = [manifest["timings"][f"{s}_total"] for s in manifest["stage_keys"]]
    assert all(t > 0 for t in stage_seconds), manifest["timings"]
    assert manifest["timings"]["total"] == pytest.approx(sum(stage_seconds), abs=1e-3)
    on_disk = sorted(p.relative_to(variant).as_posix() for p in variant.rglob("*") if p.is_file())
    assert on_disk == manifest["files"]
    assert set(manifest["checksums"]) == set(manifest["files"]) - {"manifest.json"}
    for rel, digest in manifest["checksums"].items():
        assert _sha(variant / rel) == digest, rel
    recorded = {}
    for stage, key in manifest["stage_keys"].items():
        record = json.loads((variant.parent / ".stages" / stage / key / "stage.json").read_text())
        recorded.update({rel: f["sha256"] for rel, f in record["files"].items()})
    assert recorded == manifest["checksums"]
    return manifest


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """One finished run of TINY (in this process: warms the JIT for the other tests)."""
    base = tmp_path_factory.mktemp("built")
    recipe = base / "tiny.toml"
    recipe.write_text(TINY)
    assert main(["-q", "run", str(recipe), "-o", str(base / "out")]) == 0
    return recipe, base / "out"


@pytest.fixture
def out(built, tmp_path):
    """A private copy of the finished output folder (mtimes and modes kept)."""
    recipe, source = built
    shutil.copytree(source, tmp_path / "out", symlinks=True)
    return recipe, tmp_path / "out"


# --- concurrent runs -------------------------------------------------------------------------

def test_two_concurrent_runs_into_one_folder_both_succeed_with_one_consistent_variant(tmp_path):
    recipe = tmp_path / "tiny.toml"
    recipe.write_text(TINY.replace("turntable_frames = 4", "turntable_frames = 6"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "foldgen.cli", "run", str(recipe), "-o", str(out)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    results = [p.communicate(timeout=240) for p in procs]
    for proc, (_, err) in zip(procs, results):
        assert proc.returncode == 0, err[-3000:]
        assert "Traceback" not in err
    (variant,) = _variants(out)
    manifest = _assert_consistent(variant)
    frames = [f for f in manifest["files"] if "/frame_" in f]
    assert frames == [f"renders/turntable/frame_{i:03d}.png" for i in range(6)]
    assert _leftovers(out) == []
    assert main(["verify", "-o", str(out)]) == 0


def test_a_second_writer_does_not_delete_a_live_writers_temporary(tmp_path):
    """Before: staged_folder removed every ``.<key>.tmp-*`` beside its own, a live one too."""
    final = tmp_path / "stage" / "abc"
    with outputs.staged_folder(final, locked=True) as first:
        (first / "frame_000.png").write_bytes(b"one")
        # A second writer of the same folder (as if its lock did not work): ours is alive.
        with pytest.raises(RuntimeError):
            with outputs.staged_folder(final, locked=True):
                assert (first / "frame_000.png").read_bytes() == b"one"
                raise RuntimeError("second writer gives up")
        # Without the lock nothing but its own temporary is ever removed.
        with pytest.raises(RuntimeError):
            with outputs.staged_folder(final):
                raise RuntimeError("another")
        assert (first / "frame_000.png").read_bytes() == b"one"
    assert (final / "frame_000.png").read_bytes() == b"one"
    assert not (final / locks.OWNER).exists()
    assert outputs.stale_temporaries(final) == []


_HOLDER = """
import sys, time
from foldgen.pipeline.locks import FolderLock
lock = FolderLock(sys.argv[1])
lock.acquire()
print("held", flush=True)
time.sleep(float(sys.argv[2]))
"""


def _hold(path: Path, seconds: float) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", _HOLDER, str(path), str(seconds)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_lock_is_free_as_soon_as_its_owner_dies_and_names_its_owner(tmp_path):
    path = tmp_path / ".k.lock"
    proc = _hold(path, 60)
    try:
        lock = locks.FolderLock(path)
        assert not lock.acquire(blocking=False)
        owner = locks.read_owner(path)
        assert owner["pid"] == proc.pid and owner["host"] == locks.HOST
        assert locks.owner_alive(owner) is True
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert locks.owner_alive(owner) is False
    assert lock.acquire(blocking=False)
    lock.release(remove=True)
    assert not path.exists()


def test_a_run_waits_for_the_stage_owner_then_reuses_its_stage(out):
    recipe, out = out
    solve = _stage(out, "solve")
    lock_path = solve.parent / f".{solve.name}.lock"
    proc = _hold(lock_path, 3)
    start = time.monotonic()
    try:
        # A new variant (render key changed) needs the solve the other process holds.
        assert main(["-q", "run", str(recipe), "-o", str(out), "--set", "render.spp=2"]) == 0
    finally:
        proc.wait()
    assert time.monotonic() - start >= 2.5
    new = _spp2_variants(out)
    manifest = _assert_consistent(new[0])
    assert manifest["stages_reused"] == ["solve", "bake"] and manifest["stages_run"] == ["render"]


# --- temporaries of dead runs ----------------------------------------------------------------

def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _temporary(parent: Path, key: str, owner: dict) -> Path:
    temp = parent / f".{key}.tmp-test"
    temp.mkdir(parents=True)
    (temp / "frame_000.png").write_bytes(b"x")
    (temp / locks.OWNER).write_text(json.dumps(owner))
    return temp


def test_clean_removes_a_dead_runs_temporary_and_keeps_a_live_ones(tmp_path, capsys):
    out = tmp_path / "out"
    stages = out / "tiny" / ".stages" / "render"
    dead = _temporary(stages, "dead", dict(locks.owner_record(), pid=_dead_pid(), start="1"))
    live_owner = _hold(stages / ".live.lock", 60)
    try:
        live = _temporary(stages, "live", locks.read_owner(stages / ".live.lock"))
        # Lock free but the owner file names a live process here (locks not working): kept.
        ours = _temporary(stages, "ours", locks.owner_record())
        variant_temp = _temporary(out / "tiny", "0123456789", dict(locks.owner_record(),
                                                                   pid=_dead_pid(), start="1"))
        assert main(["clean", "-o", str(out)]) == 0
        printed = capsys.readouterr().out
        assert not dead.exists() and not variant_temp.exists()
        assert live.exists() and ours.exists()
        assert f"removed {dead}" in printed and f"kept {live}" in printed
        assert f"pid {live_owner.pid}" in printed
    finally:
        live_owner.send_signal(signal.SIGKILL)
        live_owner.wait()
    assert main(["clean", "-o", str(out)]) == 0
    assert not live.exists() and ours.exists()
    assert not list(stages.glob(".*.lock"))


def test_the_next_run_removes_dead_runs_temporaries_even_when_everything_is_cached(out):
    recipe, out = out
    dead = _temporary(_stage(out, "bake").parent, "feedface",
                      dict(locks.owner_record(), pid=_dead_pid(), start="1"))
    assert main(["-q", "run", str(recipe), "-o", str(out)]) == 0
    assert not dead.exists()


def test_clean_stages_removes_only_stages_no_variant_uses(out):
    recipe, out = out
    spare = _stage(out, "render").parent / "0000000000000000"
    shutil.copytree(_stage(out, "render"), spare)
    assert main(["clean", "-o", str(out)]) == 0
    assert spare.is_dir()
    assert main(["clean", "-o", str(out), "--stages"]) == 0
    assert not spare.exists() and _stage(out, "render").is_dir()
    assert main(["verify", "-o", str(out)]) == 0


# --- the cache is verified, and cannot be changed through a delivered file -------------------

def test_editing_a_delivered_file_leaves_the_cache_and_later_variants_alone(out):
    recipe, out = out
    (variant,) = _variants(out)
    delivered = variant / "maps" / "normal.png"
    cached = _stage(out, "bake") / "maps" / "normal.png"
    original = cached.read_bytes()
    assert not os.path.samestat(delivered.stat(), cached.stat())
    assert stat.S_IMODE(cached.stat().st_mode) & 0o222 == 0          # cache read-only
    assert stat.S_IMODE(delivered.stat().st_mode) & 0o200            # delivery writable
    with open(delivered, "r+b") as fh:                               # edit in place
        fh.write(b"edited by hand")
    assert cached.read_bytes() == original
    os.utime(_stage(out, "solve") / "folded.ply")   # a new mtime alone: hashed, not re-solved
    assert main(["-q", "run", str(recipe), "-o", str(out), "--set", "render.spp=2"]) == 0
    (later,) = [v for v in _variants(out) if v != variant]
    assert (later / "maps" / "normal.png").read_bytes() == original
    assert _assert_consistent(later)["stages_reused"] == ["solve", "bake"]


def test_a_deleted_stage_file_makes_the_stage_run_again(out, caplog):
    recipe, out = out
    bake = _stage(out, "bake")
    (bake / "lod.glb").unlink()
    with caplog.at_level(logging.WARNING, logger="foldgen"):
        assert main(["-q", "run", str(recipe), "-o", str(out), "--set", "render.spp=2"]) == 0
    assert "fails verification" in caplog.text and "lod.glb: missing" in caplog.text
    assert (bake / "lod.glb").is_file()
    new = _spp2_variants(out)
    manifest = _assert_consistent(new[0])
    assert "lod.glb" in manifest["files"]
    assert manifest["stages_run"] == ["bake", "render"]
    assert main(["verify", "-o", str(out)]) == 0


def test_a_corrupt_stage_json_is_not_cached_and_gives_no_traceback(out, caplog):
    recipe, out = out
    done = _stage(out, "solve") / "stage.json"
    os.chmod(done, 0o644)
    done.write_text('{"files": {"rest.ply": ')
    with caplog.at_level(logging.WARNING, logger="foldgen"):
        assert main(["-q", "run", str(recipe), "-o", str(out), "--set", "render.spp=2"]) == 0
    assert "stage.json unreadable" in caplog.text
    record = json.loads(done.read_text())
    assert "rest.ply" in record["files"]
    new = _spp2_variants(out)
    assert json.loads((new[0] / "manifest.json").read_text())["stages_run"] == ["solve", "render"]


def test_verify_finds_what_the_cheap_check_cannot(out, capsys):
    recipe, out = out
    assert main(["verify", "-o", str(out)]) == 0
    assert "ok:" in capsys.readouterr().out
    folded = _stage(out, "solve") / "folded.ply"
    before = folded.stat()
    os.chmod(folded, 0o644)
    data = bytearray(folded.read_bytes())
    data[-1] ^= 0xFF
    folded.write_bytes(bytes(data))
    os.utime(folded, ns=(before.st_atime_ns, before.st_mtime_ns))    # same size, same mtime
    (variant,) = _variants(out)
    (variant / "rest.ply").unlink()
    with open(variant / "bake.json", "a") as fh:
        fh.write(" ")
    assert main(["verify", "-o", str(out), "tiny"]) == 2
    printed = capsys.readouterr().out
    assert f"{folded.parent}: folded.ply: content differs" in printed
    assert f"{variant}: rest.ply: missing" in printed
    assert f"{variant}: bake.json: content differs" in printed
    assert main(["verify", "-o", str(out), "nosuchrecipe"]) == 2


# --- clean-up after a failure ----------------------------------------------------------------

def test_a_symlink_under_the_recipe_folder_does_not_hide_the_real_error(tmp_path, capsys):
    recipe = tmp_path / "tiny.toml"
    recipe.write_text(TINY)
    out = tmp_path / "out"
    (out / "tiny").mkdir(parents=True)
    (tmp_path / "empty").mkdir()
    (out / "tiny" / "link").symlink_to(tmp_path / "empty")
    status = main(["run", str(recipe), "-o", str(out), "--set", "solver.allow_unconverged=false",
                   "--set", "solver.max_iterations=2"])
    err = capsys.readouterr().err
    assert status == 2, err
    assert "iteration" in err.lower() and "NotADirectoryError" not in err
    assert (out / "tiny" / "link").is_symlink() and (tmp_path / "empty").is_dir()
    assert _leftovers(out) == []
