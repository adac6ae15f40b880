"""Growth as animation: the solver's stage equilibria (keep_stages), glTF morph targets with a
linear animation (pygltflib, and the Khronos validator where `make test-interop` installed it),
USD time samples (usd-core), the growth turntable, and the pipeline keys that turn them on."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from foldgen.io.gltf import write_glb
from foldgen.render.turntable import growth_frame
from tiny_recipe import SHEET

ROOT = Path(__file__).resolve().parent.parent
VALIDATOR = Path(os.environ.get("GLTF_VALIDATOR", ROOT / ".venv-interop" / "node" /
                                "node_modules" / "gltf-validator"))


def _sheet(n=6):
    """A small wavy sheet: base (flat), two later shapes, faces, and unit normals."""
    from foldgen.surface.primitives import make_primitive
    from foldgen.surface.topology import vertex_normals

    g = make_primitive("grid", 1.0 / n, size=(1.0, 1.0))
    base = g.vertices
    frames = [base, base + [0, 0, 0.02] * np.sin(6 * base[:, :1]),
              base + [0, 0, 0.05] * np.sin(6 * base[:, :1]) + [0.01, 0, 0]]
    return frames, g.faces, [vertex_normals(f, g.faces) for f in frames]


def _accessor(gltf, blob, index):
    acc = gltf.accessors[index]
    view = gltf.bufferViews[acc.bufferView]
    width = {"SCALAR": 1, "VEC3": 3}[acc.type]
    data = np.frombuffer(blob, "<f4", count=acc.count * width,
                         offset=(view.byteOffset or 0) + (acc.byteOffset or 0))
    return data.reshape(acc.count, width) if width > 1 else data


def test_morph_targets_hold_each_shape_and_the_animation_passes_through_them(tmp_path):
    pygltflib = pytest.importorskip("pygltflib")
    frames, faces, normals = _sheet()
    path = write_glb(tmp_path / "g.glb", frames[0], faces, normals=normals[0],
                     morph_targets=frames[1:], morph_normals=normals[1:],
                     morph_names=["stage_1", "stage_2"], morph_times=[0.0, 1.0, 2.0])
    gltf = pygltflib.GLTF2().load(str(path))
    blob = gltf.binary_blob()
    prim = gltf.meshes[0].primitives[0]
    assert len(prim.targets) == 2 and gltf.meshes[0].weights == [0.0, 0.0]
    assert gltf.meshes[0].extras == {"targetNames": ["stage_1", "stage_2"]}
    base = _accessor(gltf, blob, prim.attributes.POSITION)
    for k, target in enumerate(prim.targets):
        delta = _accessor(gltf, blob, target["POSITION"])
        want = frames[k + 1][:, [0, 2, 1]] * [1, 1, -1]        # foldgen z up -> glTF y up
        np.testing.assert_allclose(base + delta, want, atol=1e-6)
        acc = gltf.accessors[target["POSITION"]]
        assert acc.min is not None and acc.max is not None
        assert "NORMAL" in target
    (anim,) = gltf.animations
    sampler = anim.samplers[0]
    assert sampler.interpolation == "LINEAR"
    assert anim.channels[0].target.path == "weights"
    np.testing.assert_array_equal(_accessor(gltf, blob, sampler.input), [0, 1, 2])
    weights = _accessor(gltf, blob, sampler.output).reshape(3, 2)
    np.testing.assert_array_equal(weights, [[0, 0], [1, 0], [0, 1]])


@pytest.mark.skipif(shutil.which("node") is None or not VALIDATOR.is_dir(),
                    reason="Khronos glTF validator not installed (make test-interop installs it "
                           "under .venv-interop/node; or set GLTF_VALIDATOR)")
def test_the_growth_glb_passes_the_khronos_validator(tmp_path):
    frames, faces, normals = _sheet()
    path = write_glb(tmp_path / "g.glb", frames[0], faces, normals=normals[0],
                     morph_targets=frames[1:], morph_normals=normals[1:],
                     morph_names=["a", "b"], morph_times=[0.0, 0.5, 1.5])
    out = subprocess.run(["node", str(ROOT / "tests" / "interop" / "validate_gltf.js"), str(path)],
                         env=dict(os.environ, GLTF_VALIDATOR=str(VALIDATOR)), text=True,
                         capture_output=True, timeout=120, check=True)
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["numErrors"] == 0 and report["numWarnings"] == 0, report["messages"]


def test_bad_morph_inputs_are_refused(tmp_path):
    from foldgen.errors import FoldgenError

    frames, faces, normals = _sheet()
    with pytest.raises(FoldgenError, match=r"morph target 0 has shape \(3, 3\)"):
        write_glb(tmp_path / "a.glb", frames[0], faces, morph_targets=[frames[1][:3]])
    with pytest.raises(FoldgenError, match="morph_times must be 3 increasing"):
        write_glb(tmp_path / "b.glb", frames[0], faces, morph_targets=frames[1:],
                  morph_times=[0.0, 2.0, 1.0])
    with pytest.raises(FoldgenError, match="morph_normals need the base normals"):
        write_glb(tmp_path / "c.glb", frames[0], faces, morph_targets=frames[1:],
                  morph_normals=normals[1:])
    assert not any(tmp_path.iterdir())


def test_usd_time_samples_interpolate_between_the_stages(tmp_path):
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom

    from foldgen.bake.usd import write_growth_usd

    frames, faces, _ = _sheet()
    path = write_growth_usd(tmp_path / "g.usda", faces, frames, [0.0, 1.0, 2.0],
                            names=["base", "stage_1", "stage_2"])
    stage = Usd.Stage.Open(str(path))
    assert stage.GetTimeCodesPerSecond() == 24 and stage.GetEndTimeCode() == 48
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/foldgen/growth"))
    points = mesh.GetPointsAttr()
    assert points.GetTimeSamples() == [0.0, 24.0, 48.0]
    for code, frame in zip((0, 24, 48), frames):
        np.testing.assert_allclose(np.array(points.Get(code)), frame, atol=1e-6)
    half = np.array(points.Get(36))
    np.testing.assert_allclose(half, 0.5 * (frames[1] + frames[2]), atol=1e-6)
    assert len(mesh.GetExtentAttr().GetTimeSamples()) == 3
    assert list(mesh.GetPrim().GetCustomDataByKey("foldgen:growth_frames")) == [
        "base", "stage_1", "stage_2"]


def test_growth_frame_blends_neighbouring_stages():
    frames = [np.zeros((2, 3)), np.ones((2, 3)), 3 * np.ones((2, 3))]
    assert growth_frame(frames, 0.0).max() == 0 and growth_frame(frames, 1.0).min() == 3
    np.testing.assert_allclose(growth_frame(frames, 0.25), 0.5)
    np.testing.assert_allclose(growth_frame(frames, 0.75), 2.0)


def test_keep_stages_hands_out_every_stage_and_changes_no_bit():
    from foldgen.solver.solve import Solver
    from foldgen.surface.primitives import make_primitive
    from foldgen.surface.topology import mesh_edges

    g = make_primitive("grid", 0.025, size=(0.3, 0.3))
    edges, _ = mesh_edges(g.faces)
    rest = 1.3 * np.linalg.norm(g.vertices[edges[:, 1]] - g.vertices[edges[:, 0]], axis=1)
    n = g.n_vertices
    kwargs = dict(vertex_direction=np.tile([1.0, 0, 0], (n, 1)), vertex_wavelength=0.15,
                  vertex_regularity=0.15, vertex_side=0.0, seed=3)

    def run(**extra):
        from foldgen.solver.constraints import Constraints, ConstraintSpec
        from foldgen.solver.params import SolverParams

        pins = Constraints(g.vertices, [ConstraintSpec(type="pin", vertex_mask=g.vertex_groups[
            "left"] | g.vertex_groups["right"])], faces=g.faces)
        params = SolverParams(max_iterations=400, allow_unconverged=True)
        return Solver(g.vertices, g.faces, rest, params=params, constraints=pins,
                      **kwargs).run(**extra)

    plain, kept = run(), run(keep_stages=True)
    assert plain.stage_positions is None
    assert np.array_equal(plain.vertex_position, kept.vertex_position)
    assert len(kept.stage_positions) == kept.stages + 1
    assert np.array_equal(kept.stage_positions[0], g.vertices)
    assert np.array_equal(kept.stage_positions[-1], kept.vertex_position)


GROWTH_TAIL = """[bake]
resolution = 32
lod_faces = 60
formats = ["glb", "usd"]
growth_animation = true
[render]
resolution = [48, 48]
spp = 2
turntable_frames = 0
compare = false
growth_frames = 3
"""


def test_the_pipeline_writes_the_growth_files_when_asked(tmp_path):
    pytest.importorskip("pxr")
    from foldgen.pipeline import contracts
    from foldgen.pipeline.run import run_variant
    from foldgen.recipe import expand_variants, load_recipe

    path = tmp_path / "g.toml"
    path.write_text('name = "g"\nseed = 1\n' + SHEET + GROWTH_TAIL)
    recipe = load_recipe(path)
    plain = load_recipe(path, ["bake.growth_animation=false", "render.growth_frames=0"])
    keys = contracts.stage_keys(contracts.stage_inputs(recipe.model), recipe.files)
    off = contracts.stage_keys(contracts.stage_inputs(plain.model), plain.files)
    assert keys["solve"] != off["solve"]        # the solve keeps its stages only when asked
    result = run_variant(expand_variants(recipe)[0], tmp_path / "out", progress=False)
    folder = result.folder
    for name in ("growth.glb", "growth.usda", "growth.npz", "renders/growth/growth.webp",
                 "renders/growth/growth_002.png"):
        assert (folder / name).is_file(), name
    manifest = json.loads((folder / "manifest.json").read_text())
    growth = manifest["bake"]["growth"]
    assert growth["files"] == ["growth.glb", "growth.usda"]
    assert growth["keyframes"][0] == "base" and len(growth["keyframes"]) == 2
    assert manifest["render"]["growth"]["keyframes"] == 2
    with np.load(folder / "growth.npz") as data:
        assert data["positions"].shape[0] == 2
