"""Opt-in repair of non-manifold input meshes (foldgen.surface.repair, surface.repair_nonmanifold)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from foldgen.cli import main
from foldgen.errors import MeshError, RecipeError
from foldgen.surface.checks import check_surface, nonmanifold_edges, nonmanifold_vertices
from foldgen.surface.io import load_mesh, save_mesh
from foldgen.surface.mesh import Surface
from foldgen.surface.primitives import make_primitive
from foldgen.surface.repair import SPLIT_STEP, repair_nonmanifold

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "meshes"
SHARED = ROOT.parent / "shared" / "meshes"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(),
                                  reason=f"{SHARED} is absent (shared/ is not beside this checkout)")
HINT = "set surface.repair_nonmanifold = true to split/drop them"


def _bowtie():
    # Two triangles touching at vertex 0 only.
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]], float)
    return v, np.array([[0, 1, 2], [0, 3, 4]], np.int32)


def _fin():
    # Three triangles on the edge 0-1: 0 runs it 0->1, 1 runs it 1->0, 2 (the fin) 0->1.
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]], float)
    return v, np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]], np.int32)


def _passes_checks(v, f):
    s = Surface(v, f)
    out, report = check_surface(s, repair=False)
    assert out is s
    assert all("connected components" in line for line in report)
    assert len(nonmanifold_edges(f)) == 0 and len(nonmanifold_vertices(f)) == 0


def test_two_triangles_touching_at_a_vertex_split_it_and_drop_nothing():
    v, f = _bowtie()
    v2, f2, report = repair_nonmanifold(v, f)
    assert f2.dtype == np.int32 and v2.dtype == np.float64
    assert f2.tolist() == [[0, 1, 2], [5, 3, 4]]
    centroid = v[[0, 3, 4]].mean(axis=0)
    assert np.allclose(v2[:5], v)
    assert np.allclose(v2[5], v[0] + SPLIT_STEP * (centroid - v[0]))
    assert len(report) == 1
    assert report[0].startswith("split 1 non-manifold (bow-tie) vertex at vertex ids 0: 1 fan")
    assert not any("dropped" in line for line in report)
    _passes_checks(v2, f2)


def test_three_faces_on_an_edge_drop_the_one_beyond_the_oriented_pair():
    v, f = _fin()
    v2, f2, report = repair_nonmanifold(v, f)
    assert f2.tolist() == [[0, 1, 2], [1, 0, 3]]
    assert np.array_equal(v2, v[:4])                  # vertex 4 lost its only face
    assert report[0].startswith("dropped 1 face beyond the consistently oriented pair kept on "
                                "1 edge shared by more than two faces (edges 0–1; face ids 2,")
    assert report[1] == "dropped 1 vertex left without faces (vertex ids 4)"
    _passes_checks(v2, f2)


def test_the_kept_partner_runs_the_edge_the_other_way_even_when_it_comes_later():
    v, f = _fin()
    f = f[[0, 2, 1]]                                  # the fin before the opposite face
    _, f2, _ = repair_nonmanifold(v, f)
    assert f2.tolist() == [[0, 1, 2], [1, 0, 3]]


def test_dropping_a_face_that_joined_two_fans_splits_the_bowtie_it_leaves():
    v, f = _fin()
    v = np.vstack([v, [[0.0, -0.5, 1.0]]])
    f = np.vstack([f, [[0, 4, 5]]]).astype(np.int32)   # hangs on the fin at vertex 0
    v2, f2, report = repair_nonmanifold(v, f)
    assert f2.tolist() == [[0, 1, 2], [1, 0, 3], [6, 4, 5]]
    assert [line.split(" ")[0] for line in report] == ["dropped", "split"]
    assert "vertex ids 0:" in report[1]
    _passes_checks(v2, f2)


def test_inputs_are_not_mutated():
    for v, f in (_bowtie(), _fin()):
        v0, f0 = v.copy(), f.copy()
        v.flags.writeable = False
        f.flags.writeable = False
        repair_nonmanifold(v, f)
        assert np.array_equal(v, v0) and np.array_equal(f, f0)


def test_a_manifold_mesh_comes_back_unchanged_with_an_empty_report():
    s = make_primitive("sphere", 0.2)
    v2, f2, report = repair_nonmanifold(s.vertices, s.faces)
    assert report == []
    assert np.array_equal(v2, s.vertices) and np.array_equal(f2, s.faces)


def test_bad_arrays_are_refused():
    v, f = _bowtie()
    with pytest.raises(MeshError, match="vertices must have shape"):
        repair_nonmanifold(v[:, :2], f)
    with pytest.raises(MeshError, match="face indices must lie in"):
        repair_nonmanifold(v, f + 10)


def test_check_surface_carries_groups_attributes_and_uvs_to_the_split_vertex():
    v, f = _bowtie()
    uv = np.arange(12, dtype=float).reshape(2, 3, 2)
    s = Surface(v, f, corner_uv=uv, vertex_groups={"tip": np.array([1, 0, 0, 0, 0], bool)},
                vertex_attributes={"w": np.arange(5.0)})
    with pytest.raises(MeshError, match=HINT):
        check_surface(s)
    out, report = check_surface(s, repair_nonmanifold=True)
    assert out.n_vertices == 6 and out.faces.tolist() == [[0, 1, 2], [5, 3, 4]]
    assert out.vertex_groups["tip"].tolist() == [True, False, False, False, False, True]
    assert out.vertex_attributes["w"].tolist() == [0, 1, 2, 3, 4, 0]
    assert np.array_equal(out.corner_uv, uv)
    assert any(line.startswith("split 1 non-manifold") for line in report)


def test_load_mesh_repairs_only_when_asked_and_the_refusal_says_how():
    for name, what in (("nonmanifold_vertex.obj", "non-manifold vertex"),
                       ("nonmanifold_edge.obj", "non-manifold edge")):
        with pytest.raises(MeshError, match=f"{what}.*{HINT}"):
            load_mesh(DATA / name)
        s, _ = load_mesh(DATA / name, repair_nonmanifold=True)
        assert len(nonmanifold_edges(s.faces)) == 0 and len(nonmanifold_vertices(s.faces)) == 0


def test_a_repaired_mesh_survives_the_bake_stages_reload(tmp_path):
    # The solve stage writes rest.ply and the bake stage reads it back with repair=False: the
    # split copies must not come back as duplicates (why they are moved, not copied in place).
    s, _ = load_mesh(DATA / "nonmanifold_vertex.obj", repair_nonmanifold=True)
    save_mesh(tmp_path / "rest.ply", s)
    back, report = load_mesh(tmp_path / "rest.ply", repair=False)
    assert back.n_vertices == s.n_vertices and np.array_equal(back.faces, s.faces)


@needs_shared
def test_teapot_loads_with_repair_and_passes_the_checks():
    with pytest.raises(MeshError, match=f"vertex ids 373.*{HINT}"):
        load_mesh(SHARED / "teapot.obj")
    s, report = load_mesh(SHARED / "teapot.obj", repair_nonmanifold=True)
    assert not any(line.startswith("dropped") for line in report)
    assert [line for line in report if line.startswith("split")] == [
        "split 1 non-manifold (bow-tie) vertex at vertex ids 373: 1 fan given its own vertex, "
        "moved 2% of the way to the fan's centroid so that it is not merged back as a duplicate"]
    assert (s.n_vertices, s.n_faces) == (3242, 6320)
    assert check_surface(s, repair=False)[0] is s
    assert len(nonmanifold_edges(s.faces)) == 0 and len(nonmanifold_vertices(s.faces)) == 0


@needs_shared
def test_suzanne_loads_with_repair_and_passes_the_checks():
    with pytest.raises(MeshError, match=f"non-manifold edge.*vertex ids 70, 138.*{HINT}"):
        load_mesh(SHARED / "suzanne.obj")
    s, report = load_mesh(SHARED / "suzanne.obj", repair_nonmanifold=True)
    dropped = [line for line in report if line.startswith("dropped")]
    split = [line for line in report if line.startswith("split")]
    assert len(dropped) == 1 and dropped[0].startswith("dropped 1 face ") and "edges 70–138" in dropped[0]
    assert len(split) == 1 and split[0].startswith("split 2 non-manifold (bow-tie) vertices")
    assert (s.n_vertices, s.n_faces) == (507, 966)
    assert check_surface(s, repair=False)[0] is s
    assert len(nonmanifold_edges(s.faces)) == 0 and len(nonmanifold_vertices(s.faces)) == 0


# --------------------------------------------------------------------------- the recipe key
def _recipe(tmp_path, value):
    path = tmp_path / "r.toml"
    path.write_text(f'[surface]\nfile = "{DATA / "nonmanifold_vertex.obj"}"\n'
                    f"repair_nonmanifold = {value}\n[render]\nenabled = false\n")
    return path


def test_validate_accepts_repair_nonmanifold_true(tmp_path, capsys):
    assert main(["validate", str(_recipe(tmp_path, "true"))]) == 0


def test_validate_refuses_the_nonmanifold_mesh_with_the_hint_by_default(tmp_path, capsys):
    assert main(["validate", str(_recipe(tmp_path, "false"))]) == 2
    assert HINT in capsys.readouterr().err


def test_validate_refuses_a_non_bool_repair_nonmanifold_naming_the_key(tmp_path, capsys):
    from foldgen.recipe import load_recipe

    recipe = _recipe(tmp_path, "3")
    assert main(["validate", str(recipe)]) == 2
    assert "surface.repair_nonmanifold" in capsys.readouterr().err
    with pytest.raises(RecipeError, match="surface.repair_nonmanifold"):
        load_recipe(recipe)


def test_the_surface_stage_reports_the_repair(tmp_path):
    from foldgen.pipeline.stages import build_surface
    from foldgen.settings import SurfaceSettings

    surface, report = build_surface(SurfaceSettings(file=str(DATA / "nonmanifold_edge.obj"),
                                                    edge_length=10.0, repair_nonmanifold=True))
    assert any(line.startswith("dropped 1 face beyond") for line in report)
    assert len(nonmanifold_edges(surface.faces)) == 0


def test_the_manifest_records_the_repair_in_surface_report(tmp_path, capsys):
    import json

    recipe = tmp_path / "nm.toml"
    recipe.write_text(f'name = "nm"\nseed = 1\n[surface]\nfile = "{DATA / "nonmanifold_vertex.obj"}"\n'
                      "edge_length = 0.25\nrepair_nonmanifold = true\n[remesh]\nenabled = false\n"
                      "[folds]\nwavelength = 0.5\n[[expansion]]\nfactor = 1.2\n[solver]\n"
                      "allow_unconverged = true\nmax_iterations = 60\n[bake]\nenabled = false\n"
                      "[render]\nenabled = false\n")
    assert main(["run", str(recipe), "-o", str(tmp_path / "out")]) == 0
    (manifest,) = (tmp_path / "out" / "nm").glob("*/manifest.json")
    report = json.loads(manifest.read_text())["surface"]["report"]
    assert any(line.startswith("split 1 non-manifold (bow-tie) vertex at vertex ids 0") for line in report)
