"""Faults that must end as one `foldgen: error:` message with exit status 2 (issue #11).

Garbage and non-UTF-8 mesh files, TOML nested hundreds deep, over-long names, ``-o`` on a file,
read-only and full output disks, runtime errors naming the recipe file, variant and input key,
and nothing quoted from files that fail to parse. The CLI cases run ``foldgen`` as a subprocess
(the traceback, the exit status and what is left on disk are what matter). A full or read-only
disk is a tiny tmpfs where this user may mount one (root), else a simulated one.
"""
from __future__ import annotations

import builtins
import contextlib
import errno
import io
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tiny_recipe import NO_BAKE_NO_RENDER, tiny_recipe

ROOT = Path(__file__).resolve().parent.parent

TINY = tiny_recipe(tail=NO_BAKE_NO_RENDER.replace("[bake]", "[folds]\nwavelength = 0.25\n[bake]"))

# A recipe on a mesh file (boundary pinned: files have no left/right groups).
ON_FILE = TINY.replace('primitive = "grid"\nsize = [0.3, 0.3]\n', 'file = "MESH"\n').replace(
    'select = { groups = ["left", "right"] }', "select = { boundary = true }")


def on_file(mesh):
    return ON_FILE.replace("MESH", mesh)


def foldgen(*args, cwd):
    """Run the `foldgen` command; returns the CompletedProcess (text)."""
    return subprocess.run([sys.executable, "-m", "foldgen.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def assert_user_error(proc, *needles):
    """Exit status 2, at most one `foldgen: error:` message, no traceback, every needle in
    stderr (`validate` prints its recipe errors without the prefix)."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert proc.stderr.count("foldgen: error: ") <= 1, proc.stderr[-2000:]
    for needle in needles:
        assert needle in proc.stderr, (needle, proc.stderr)
    return proc.stderr


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def grid_obj_text():
    from foldgen.surface.io import save_mesh
    from foldgen.surface.primitives import make_primitive
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "g.obj"
        save_mesh(path, make_primitive("grid", 0.05, size=(0.3, 0.3)))
        return path.read_text()


# ------------------------------------------------------------------ mesh files
GARBAGE = b"root:x:0:0:root:/root:/bin/bash\n" + bytes(range(256)) * 2


@pytest.mark.parametrize("suffix, expected", [
    (".obj", "expected a Wavefront OBJ text file"),
    (".stl", "expected a binary STL"),
])
def test_garbage_mesh_is_a_mesh_error_naming_key_and_path_without_quoting(tmp_path, suffix,
                                                                          expected):
    (tmp_path / f"m{suffix}").write_bytes(GARBAGE)
    recipe = write(tmp_path, "r.toml", on_file(f"m{suffix}"))
    proc = foldgen("-q", "run", recipe, "-o", tmp_path / "out", cwd=tmp_path)
    err = assert_user_error(proc, "surface.file", f"m{suffix}", expected)
    assert "charset_normalizer" not in err
    assert "root:x:0" not in err and "/bin/bash" not in err    # nothing quoted from the file
    assert not (tmp_path / "out").exists()


def test_numbers_that_do_not_parse_are_not_quoted(tmp_path):
    from foldgen.errors import MeshError
    from foldgen.surface.io import load_mesh

    # A PLY header over a body of /etc/passwd-like text: numpy's complaint quotes it.
    path = tmp_path / "p.ply"
    path.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                     b"property float y\nproperty float z\nelement face 1\n"
                     b"property list uchar int vertex_indices\nend_header\n"
                     b"root:x:0:0:root:/root:/bin/bash\n")
    with pytest.raises(MeshError) as exc:
        load_mesh(path)
    assert "p.ply" in str(exc.value) and "expected a PLY file" in str(exc.value)
    assert "root:x" not in str(exc.value) and "bash" not in str(exc.value)


def test_latin1_obj_and_stl_load_without_charset_normalizer(tmp_path, monkeypatch):
    from foldgen.surface.io import load_mesh

    monkeypatch.setitem(sys.modules, "charset_normalizer", None)   # as on a fresh install
    text = grid_obj_text()
    lines = text.splitlines()
    v = [ln for ln in lines if ln.startswith("v ")]
    f = [ln for ln in lines if ln.startswith("f ")]
    half = len(f) // 2
    body = ("# modèle exporté\n" + "\n".join(v) + "\ng caf\u00e9\n" + "\n".join(f[:half])
            + "\ng other\n" + "\n".join(f[half:]) + "\n")
    obj = tmp_path / "latin.obj"
    obj.write_bytes(body.encode("latin-1"))
    surface, report = load_mesh(obj)
    assert surface.n_faces == len(f)
    assert set(surface.vertex_groups) == {"caf\u00e9", "other"}    # the name decoded right
    assert any("not UTF-8" in line for line in report)

    stl = tmp_path / "latin.stl"
    stl.write_bytes("solid pièce\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n"
                    "   vertex 1 0 0\n   vertex 0 1 0\n  endloop\n endfacet\nendsolid pièce\n"
                    .encode("latin-1"))
    surface, _ = load_mesh(stl, repair=False)
    assert surface.n_faces == 1

    # glTF's JSON must be UTF-8: a Latin-1 one is a MeshError, not a missing module.
    import struct

    from foldgen.errors import MeshError

    chunk = '{"asset": {"version": "2.0", "generator": "café"}}'.encode("latin-1")
    chunk += b" " * (-len(chunk) % 4)
    body = struct.pack("<I", len(chunk)) + b"JSON" + chunk
    glb = tmp_path / "latin.glb"
    glb.write_bytes(b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body)
    with pytest.raises(MeshError, match="latin.glb: not UTF-8 text"):
        load_mesh(glb)
    (tmp_path / "latin.gltf").write_bytes(chunk)
    with pytest.raises(MeshError, match=r"latin.gltf: not UTF-8 text \(byte \d+\); expected a glTF"):
        load_mesh(tmp_path / "latin.gltf")


def test_latin1_obj_runs_from_the_command_line(tmp_path):
    text = grid_obj_text()
    (tmp_path / "m.obj").write_bytes(("# créé à la main\n" + text).encode("latin-1"))
    recipe = write(tmp_path, "r.toml", on_file("m.obj"))
    proc = foldgen("-q", "run", recipe, "-o", tmp_path / "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert list((tmp_path / "out" / "tiny").glob("*/manifest.json"))


def test_text_given_as_image_is_not_quoted(tmp_path):
    (tmp_path / "mask.png").write_bytes(b"root:x:0:0:root:/root:/bin/bash\n" * 4)
    text = TINY.replace("factor = 1.2\n", 'factor = 1.2\nmagnitude = { type = "image", '
                        'file = "mask.png" }\n')
    recipe = write(tmp_path, "r.toml", text)
    proc = foldgen("-q", "run", recipe, "-o", tmp_path / "out", cwd=tmp_path)
    err = assert_user_error(proc, "mask.png")
    assert "root:x:0" not in err and "/bin/bash" not in err
    assert not (tmp_path / "out").exists()


def test_runtime_error_names_recipe_file_variant_and_input_key(tmp_path):
    from foldgen.errors import MeshError, run_context

    # From the command line: a solve that fails at run time names the recipe and variant.
    recipe = write(tmp_path, "r.toml", TINY.replace("allow_unconverged = true",
                                                    "allow_unconverged = false"))
    proc = foldgen("-q", "run", recipe.name, "-o", tmp_path / "out", "--set",
                   "solver.max_iterations=2", cwd=tmp_path)
    err = assert_user_error(proc)
    assert re.match(r"foldgen: error: r\.toml \[variant [0-9a-f]{10}\]: solver", err), err
    assert not (tmp_path / "out").exists()
    # A failing input file is named by its key, relative to the recipe's folder.
    mesh = tmp_path / "meshes" / "m.obj"
    with pytest.raises(MeshError) as exc:
        with run_context("recipes/x.toml", "abc123", {"surface.file": mesh}, tmp_path):
            raise MeshError(f"{mesh}: not a text OBJ file")
    assert str(exc.value).startswith(
        "recipes/x.toml [variant abc123]: surface.file = 'meshes/m.obj': ")
    assert exc.value.exit_status == 2


# ------------------------------------------------------------------ recipes
@pytest.mark.parametrize("tail", [
    "x = " + "[" * 500 + "]" * 500 + "\n",                      # too deep for tomllib itself
    "x = " + "{a = " * 500 + "1" + "}" * 500 + "\n",
    "[" + ".".join(["a"] * 500) + "]\n",                        # parses; deep for the rest
])
def test_toml_nested_500_deep_is_a_recipe_error(tmp_path, tail):
    recipe = write(tmp_path, "deep.toml", TINY + tail)
    for args in (("validate", recipe), ("run", recipe, "-o", tmp_path / "out")):
        proc = foldgen(*args, cwd=tmp_path)
        assert_user_error(proc, "deep.toml:", "nested", "expected at most 32")
    assert not (tmp_path / "out").exists()


def test_set_value_nested_500_deep_is_a_recipe_error(tmp_path):
    recipe = write(tmp_path, "r.toml", TINY)
    proc = foldgen("validate", recipe, "--set", "seed=" + "[" * 500 + "]" * 500, cwd=tmp_path)
    assert_user_error(proc, "--set", "nested")


def test_300_character_name_is_refused_at_load(tmp_path):
    recipe = write(tmp_path, "r.toml", TINY.replace('name = "tiny"', f'name = "{"a" * 300}"'))
    proc = foldgen("run", recipe, "-o", tmp_path / "out", cwd=tmp_path)
    assert_user_error(proc, "name = ", "300 characters", "at most 100")
    assert not (tmp_path / "out").exists()
    ok = write(tmp_path, "ok.toml", TINY.replace('name = "tiny"', f'name = "{"a" * 100}"'))
    assert foldgen("validate", ok, cwd=tmp_path).returncode == 0


@pytest.mark.parametrize("key", ["name", "description"])
def test_identity_keys_cannot_vary(tmp_path, key):
    recipe = write(tmp_path, "r.toml", TINY + f'[variants]\n{key} = ["a", "b"]\nseed = [1, 2]\n')
    proc = foldgen("run", recipe, "-o", tmp_path / "out", cwd=tmp_path)
    assert_user_error(proc, f"variants.{key}", f"'{key}' cannot vary", "merged into one")
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ the output folder
def test_out_on_a_regular_file(tmp_path):
    recipe = write(tmp_path, "r.toml", TINY)
    target = write(tmp_path, "afile", "keep me\n")
    for out in (target, target / "sub"):
        for cmd in ("run", "batch"):
            proc = foldgen(cmd, recipe, "-o", out, cwd=tmp_path)
            assert_user_error(proc, f"-o {out}", "afile", "is a file", "expected a folder")
    assert target.read_text() == "keep me\n"


@contextlib.contextmanager
def tmpfs(folder: Path, size: str):
    """A tmpfs of ``size`` mounted on ``folder``, or None where this user cannot mount."""
    folder.mkdir()
    if os.environ.get("FOLDGEN_TEST_NO_TMPFS") or os.geteuid() != 0:
        yield None
        return
    mount = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
                           capture_output=True)
    if mount.returncode != 0:
        yield None
        return
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def fill(folder: Path):
    """Fill the file system of ``folder`` to the last byte."""
    with open(folder / "filler", "wb", buffering=0) as fh:
        for chunk in (1 << 16, 4096, 512, 1):
            try:
                while True:
                    fh.write(b"\0" * chunk)
            except OSError as exc:
                assert exc.errno == errno.ENOSPC
    assert os.statvfs(folder).f_bavail == 0


def simulate_no_writes(monkeypatch, root: Path, code: int):
    """Every write, create or mkdir under ``root`` fails with ``code`` (in this process)."""
    root = str(root)

    def under(path):
        try:
            return os.path.abspath(os.fspath(path)).startswith(root)
        except TypeError:
            return False

    def failing(original, is_write):
        def wrapper(path, *args, **kwargs):
            if under(path) and is_write(*args, **kwargs):
                raise OSError(code, os.strerror(code), os.fspath(path))
            return original(path, *args, **kwargs)
        return wrapper

    def write_mode(mode="r", *a, **k):
        return any(c in mode for c in "wax+")

    def write_flags(flags, *a, **k):
        return bool(flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT))

    monkeypatch.setattr(builtins, "open", failing(builtins.open, write_mode))
    monkeypatch.setattr(io, "open", failing(io.open, write_mode))
    monkeypatch.setattr(os, "open", failing(os.open, write_flags))
    monkeypatch.setattr(os, "mkdir", failing(os.mkdir, lambda *a, **k: True))


def run_inprocess(capsys, *args):
    from foldgen.cli import main

    status = main([str(a) for a in args])
    return status, capsys.readouterr().err


def _runner(disk, capsys, tmp_path):
    """Run foldgen as a subprocess on a real (tmpfs) disk, in this process on a simulated one
    (the simulation patches this process only, so batches, whose workers write, need tmpfs)."""
    if disk is not None:
        return lambda *a: (lambda p: (p.returncode, p.stderr))(foldgen(*a, cwd=tmp_path))
    return lambda *a: run_inprocess(capsys, *a)


def _tree(out):
    return sorted(p.relative_to(out) for p in out.rglob("*"))


def test_full_disk_fails_only_runs_that_write(tmp_path, capsys, monkeypatch):
    recipe = write(tmp_path, "r.toml", TINY)
    with tmpfs(tmp_path / "disk", "8m") as disk:
        out = (disk or tmp_path / "disk") / "out"
        assert foldgen("-q", "run", recipe, "-o", out, cwd=tmp_path).returncode == 0
        assert foldgen("-q", "batch", recipe, "-o", out, cwd=tmp_path).returncode == 0
        before = _tree(out)
        if disk is not None:
            fill(disk)
        else:
            simulate_no_writes(monkeypatch, out.parent, errno.ENOSPC)
        run = _runner(disk, capsys, tmp_path)
        commands = ("run", "batch") if disk is not None else ("run",)
        # Everything cached: nothing needs writing, so a full disk is no error.
        for cmd in ("run", "batch"):
            status, err = run("-q", cmd, recipe, "-o", out)
            assert status == 0, err[-2000:]
        # A new variant must be written: one clear message, nothing half-written.
        for cmd in commands:
            status, err = run("-q", cmd, recipe, "-o", out, "--set", "seed=2")
            assert status == 2 and "Traceback" not in err, err[-2000:]
            assert "no space left on the device" in err and str(out) in err, err
            assert "expected free space" in err, err
        left = [str(p) for p in sorted(set(_tree(out)) - set(before))]
        assert left == [], f"a failed run left {left}"
        new = out.parent / "new"
        status, err = run("-q", "run", recipe, "-o", new)
        assert status == 2 and "Traceback" not in err, err[-2000:]
        assert err.startswith(f"foldgen: error: {recipe} [variant "), err
        assert "no space left on the device" in err and str(new) in err, err
        assert not new.exists()


def test_full_disk_leaves_no_temporary(tmp_path):
    recipe = write(tmp_path, "r.toml", TINY)
    with tmpfs(tmp_path / "disk", "2m") as disk:
        if disk is None:
            pytest.skip("needs a tmpfs (root)")
        fill(disk)
        proc = foldgen("-q", "run", recipe, "-o", disk / "out", cwd=tmp_path)
        assert_user_error(proc, "no space left on the device")
        assert not (disk / "out").exists(), [str(p) for p in (disk / "out").rglob("*")]


def test_read_only_output_folder(tmp_path, capsys, monkeypatch):
    recipe = write(tmp_path, "r.toml", TINY)
    with tmpfs(tmp_path / "disk", "8m") as disk:
        out = (disk or tmp_path / "disk") / "out"
        assert foldgen("-q", "run", recipe, "-o", out, cwd=tmp_path).returncode == 0
        before = _tree(out)
        if disk is not None:
            subprocess.run(["mount", "-o", "remount,ro", str(disk)], check=True)
        else:
            simulate_no_writes(monkeypatch, out.parent, errno.EROFS)
        run = _runner(disk, capsys, tmp_path)
        status, err = run("-q", "run", recipe, "-o", out)          # cached: reads only
        assert status == 0, err
        for cmd in ("run", "batch") if disk is not None else ("run",):
            status, err = run("-q", cmd, recipe, "-o", out, "--set", "seed=3")
            assert status == 2 and "Traceback" not in err, err[-2000:]
            assert "read-only file system" in err and str(out) in err, err
            assert "expected a writable output folder" in err, err
        new = out.parent / "new"
        status, err = run("-q", "run", recipe, "-o", new)
        assert status == 2 and "read-only file system" in err and str(new) in err, err
        assert not new.exists()
        assert _tree(out) == before
