"""Typed stage contracts (foldgen.pipeline.contracts): keys from what a stage receives, outputs
read back by ``load`` on both paths, pins carried by the solve."""
from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pytest

from foldgen.pipeline import contracts
from foldgen.pipeline.run import run_variant
from foldgen.recipe import expand_variants, load_recipe
from tests.tiny_recipe import SHEET

BAKE_ONLY = """[bake]
resolution = 64
lod_faces = 60
formats = ["glb"]
[render]
enabled = false
"""


def _recipe(tmp_path, text, overrides=()):
    path = tmp_path / "r.toml"
    path.write_text('name = "c"\nseed = 1\n' + text)
    return load_recipe(path, list(overrides))


def _keys(recipe):
    return contracts.stage_keys(contracts.stage_inputs(recipe.model), recipe.files)


def test_each_key_moves_with_exactly_what_its_stage_receives(tmp_path):
    base = _keys(_recipe(tmp_path, SHEET + BAKE_ONLY))
    cases = {
        # the bake's ray caster uses render.variants: it is in the bake's input (and key)
        "render.variants=['llvm_ad_rgb']": {"bake", "render"},
        "render.spp=8": {"render"},
        "bake.padding=4": {"bake", "render"},
        "folds.wavelength=0.04": {"solve", "bake", "render"},
        "solver.tolerance=0.002": {"solve", "bake", "render"},
        "description='words'": set(),
        "limits.max_variants=10": set(),
    }
    for override, moved in cases.items():
        keys = _keys(_recipe(tmp_path, SHEET + BAKE_ONLY, [override]))
        changed = {s for s in contracts.STAGE_ORDER if keys[s] != base[s]}
        assert changed == moved, override


def test_an_input_file_enters_the_key_by_content_not_by_path(tmp_path):
    from PIL import Image

    text = SHEET.replace("factor = 1.2", 'factor = 1.2\nmagnitude = { type = "image", '
                         'file = "m.png" }') + BAKE_ONLY
    Image.fromarray(np.full((4, 4), 200, np.uint8)).save(tmp_path / "m.png")
    first = _keys(_recipe(tmp_path, text))
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    shutil.copy(tmp_path / "m.png", moved / "m.png")
    (moved / "r.toml").write_text('name = "c"\nseed = 1\n' + text)
    assert _keys(load_recipe(moved / "r.toml"))["solve"] == first["solve"]
    Image.fromarray(np.full((4, 4), 100, np.uint8)).save(tmp_path / "m.png")
    assert _keys(_recipe(tmp_path, text))["solve"] != first["solve"]


def test_solve_output_round_trips_with_its_pins(tmp_path):
    from foldgen.surface.primitives import make_primitive

    surface = make_primitive("grid", 0.1, size=(0.3, 0.3))
    rng = np.random.default_rng(3)
    folded = surface.vertices + rng.normal(scale=1e-3, size=surface.vertices.shape)
    fixed = surface.vertex_groups["left"].copy()
    out = contracts.SolveOutput(surface=surface, folded=folded,
                                vertex_factor=np.full(surface.n_vertices, 1.5),
                                height=folded[:, 2], fixed=fixed)
    out.save(tmp_path, rest_attributes={"expansion_factor": out.vertex_factor},
             folded_attributes={"height": out.height})
    back = contracts.SolveOutput.load(tmp_path)
    np.testing.assert_array_equal(back.folded, folded)          # float64 on disk
    np.testing.assert_array_equal(back.surface.faces, surface.faces)
    np.testing.assert_array_equal(back.fixed, fixed)
    assert back.fixed.dtype == bool and back.fixed.any()
    none = contracts.SolveOutput(surface=surface, folded=folded, vertex_factor=None,
                                 height=None, fixed=None)
    none.save(tmp_path / "free")
    assert contracts.SolveOutput.load(tmp_path / "free").fixed is None


def _stage_files(folder):
    """sha256 of every file of a stage folder; bake.json without its timings."""
    out = {}
    for path in sorted(folder.rglob("*")):
        if not path.is_file() or path.name == "stage.json":
            continue
        rel = path.relative_to(folder).as_posix()
        if path.name == "bake.json":
            data = json.loads(path.read_text())
            data.pop("timings", None)
            out[rel] = json.dumps(data, sort_keys=True)
        else:
            out[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_bake_from_a_cached_solve_equals_a_bake_in_the_same_process(tmp_path):
    recipe = _recipe(tmp_path, SHEET + BAKE_ONLY)
    (variant,) = expand_variants(recipe)
    out = tmp_path / "out"
    first = run_variant(variant, out, progress=False)
    assert first.stages_run == ["solve", "bake", "render"]
    keys = _keys(recipe)
    stages = out / "c" / ".stages"
    bake_dir = stages / "bake" / keys["bake"]
    in_process = _stage_files(bake_dir)
    assert {"lod.glb", "maps/normal.exr", "maps/normal.png"} <= set(in_process)

    # The pins travel with the solve: the simplifier saw them on both paths.
    solved = contracts.SolveOutput.load(stages / "solve" / keys["solve"])
    groups = solved.surface.vertex_groups
    assert solved.fixed is not None
    np.testing.assert_array_equal(solved.fixed, groups["left"] | groups["right"])

    # Bake again from the cached solve (a new process would do the same: load from disk).
    shutil.rmtree(bake_dir)
    shutil.rmtree(out / "c" / variant.id)
    again = run_variant(variant, out, progress=False)
    assert "solve" in again.stages_reused and again.stages_run == ["bake"]
    assert _stage_files(bake_dir) == in_process


def test_stage_keys_follow_the_code_each_stage_runs(tmp_path, monkeypatch):
    """A cache filled by other code is not served: each stage's key holds a digest of its
    sources (contracts.STAGE_CODE), and only the stages that run the edited code move."""
    from pathlib import Path

    import foldgen

    package = Path(foldgen.__file__).resolve().parent
    for entries in contracts.STAGE_CODE.values():
        for entry in entries:
            assert (package / entry).exists(), entry          # a renamed module must be listed anew
    copy = tmp_path / "foldgen"
    shutil.copytree(package, copy, ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    before = {s: contracts.code_digest(s, copy) for s in contracts.STAGE_ORDER}
    assert before == {s: contracts.code_digest(s) for s in contracts.STAGE_ORDER}
    assert len(set(before.values())) == 3
    with open(copy / "bake" / "uv.py", "a") as fh:
        fh.write("\n# edited\n")
    after = {s: contracts.code_digest(s, copy) for s in contracts.STAGE_ORDER}
    assert after["solve"] == before["solve"] and after["render"] == before["render"]
    assert after["bake"] != before["bake"]
    with open(copy / "solver" / "relax.py", "a") as fh:
        fh.write("\n# edited\n")
    assert contracts.code_digest("solve", copy) != before["solve"]

    recipe = _recipe(tmp_path, SHEET + BAKE_ONLY)
    keys = _keys(recipe)
    real = contracts.code_digest
    monkeypatch.setattr(contracts, "code_digest",
                        lambda stage, root=None: "other" if stage == "bake" else real(stage))
    moved = _keys(recipe)
    assert moved["solve"] == keys["solve"]
    assert moved["bake"] != keys["bake"] and moved["render"] != keys["render"]   # chained
