"""End-to-end behaviour of the `foldgen` command: exit statuses, outputs, nothing half-written."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from foldgen.cli import main

ROOT = Path(__file__).resolve().parent.parent

TINY = """
name = "tiny"
seed = 1
[surface]
primitive = "grid"
size = [0.4, 0.4]
edge_length = 0.02
[[expansion]]
type = "unidirectional"
factor = 1.3
direction = { uv_angle = 0 }
[folds]
wavelength = 0.12
regularity = 0.05
[[constraint]]
type = "pin"
select = { groups = ["left", "right"] }
[render]
enabled = false
"""


def _write(tmp_path, text, name="tiny.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_version_prints_package_version(capsys):
    import foldgen

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"foldgen {foldgen.__version__}"


def test_console_script_entry_point_runs():
    proc = subprocess.run([sys.executable, "-m", "foldgen.cli", "validate", str(ROOT / "recipes" / "tarp.toml")],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "tarp.toml: ok" in proc.stdout


def test_validate_bad_recipe_exits_2_and_names_key(tmp_path, capsys):
    bad = _write(tmp_path, TINY.replace("wavelength = 0.12", "wavelenght = 0.12"))
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "folds.wavelenght" in err and "did you mean 'folds.wavelength'" in err
    assert str(bad.name) in err


def test_run_bad_recipe_writes_nothing(tmp_path, capsys):
    bad = _write(tmp_path, TINY.replace("factor = 1.3", "factor = -1.3"))
    out = tmp_path / "out"
    assert main(["run", str(bad), "-o", str(out)]) == 2
    assert "expansion[0].factor" in capsys.readouterr().err
    assert not out.exists()


def test_run_writes_variant_folder_with_manifest(tmp_path):
    recipe = _write(tmp_path, TINY)
    out = tmp_path / "out"
    assert main(["-q", "run", str(recipe), "-o", str(out)]) == 0
    folders = [p for p in (out / "tiny").iterdir() if p.is_dir() and not p.name.startswith(".")]
    assert (out / "tiny" / "index.html").is_file()           # the review page
    assert len(folders) == 1
    folder = folders[0]
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["variant_id"] == folder.name
    for name in ("folded.ply", "rest.ply", "manifest.json"):
        assert name in manifest["files"] and (folder / name).is_file()
    assert manifest["metrics"]["area_gain"] > 1.05      # it grew: area goes up
    assert manifest["solver"]["residual"] <= manifest["resolved_recipe"]["solver"]["tolerance"]
    assert not list((out / "tiny").glob(".*tmp-*"))     # no temporary folder left
    # Second run is cached: nothing re-done, same folder.
    assert main(["-q", "run", str(recipe), "-o", str(out)]) == 0
    assert json.loads((folder / "manifest.json").read_text()) == manifest


def test_same_recipe_and_seed_give_identical_folded_ply(tmp_path):
    recipe = _write(tmp_path, TINY)
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["-q", "run", str(recipe), "-o", str(a)]) == 0
    assert main(["-q", "run", str(recipe), "-o", str(b)]) == 0
    fa = next((a / "tiny").glob("*/folded.ply")).read_bytes()
    fb = next((b / "tiny").glob("*/folded.ply")).read_bytes()
    assert fa == fb


def test_failed_solve_exits_2_and_leaves_no_output(tmp_path, capsys):
    recipe = _write(tmp_path, TINY)
    out = tmp_path / "out"
    status = main(["run", str(recipe), "-o", str(out), "--set", "solver.max_iterations=2"])
    assert status == 2
    err = capsys.readouterr().err
    assert "iteration" in err.lower()
    assert not out.exists()


def test_set_override_changes_variant_id(tmp_path):
    from foldgen.recipe import expand_variants, load_recipe

    recipe = _write(tmp_path, TINY)
    a = expand_variants(load_recipe(recipe))[0].id
    b = expand_variants(load_recipe(recipe, ["folds.wavelength=0.1"]))[0].id
    assert a != b and len(a) == len(b) == 10
    assert np.isclose(load_recipe(recipe, ["folds.wavelength=0.1"]).data["folds"]["wavelength"], 0.1)


@pytest.mark.parametrize("mesh,expected", [
    ("nonmanifold_edge.obj", "non-manifold edge"),
    ("nan_vertex.obj", "NaN or infinite coordinates"),
    ("nonmanifold_vertex.obj", "non-manifold"),
])
def test_bad_mesh_exits_2_with_its_problem_and_writes_nothing(tmp_path, capsys, mesh, expected):
    path = ROOT / "tests" / "data" / "meshes" / mesh
    recipe = _write(tmp_path, f'[surface]\nfile = "{path}"\n[render]\nenabled = false\n')
    out = tmp_path / "out"
    assert main(["run", str(recipe), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert mesh in err and expected in err
    assert not out.exists()


def test_outputs_get_the_usual_permissions_not_owner_only(tmp_path):
    import os
    import stat

    recipe = _write(tmp_path, TINY)
    out = tmp_path / "out"
    old = os.umask(0o022)
    try:
        assert main(["-q", "run", str(recipe), "-o", str(out)]) == 0
    finally:
        os.umask(old)
    folder = next(p for p in (out / "tiny").iterdir() if p.is_dir() and not p.name.startswith("."))
    assert stat.S_IMODE(folder.stat().st_mode) == 0o755
    assert stat.S_IMODE((folder / "manifest.json").stat().st_mode) == 0o644
