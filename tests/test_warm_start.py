"""Warm starts (pipeline/warm.py, solve(initial_position=...)): the solver goes straight to the
last stage on the fine mesh from the given positions; the pipeline picks the start among cached
solves of the same surface, constraints, colliders, loads and seed, carries it onto the new
rest mesh, and keys the result apart from the cold one."""
from __future__ import annotations

import json

import numpy as np
import pytest

from foldgen.errors import SolverError
from foldgen.pipeline import contracts, warm
from foldgen.pipeline.run import run_variant
from foldgen.pipeline.stages import prepare_solve
from foldgen.recipe import expand_variants, load_recipe
from foldgen.solver.solve import Solver
from tiny_recipe import NO_BAKE_NO_RENDER, SHEET, tiny_recipe

# The shared sheet, fine enough to fold and small enough to converge in about a second: 441
# vertices, 8 edges per λ, no remesh.
SMALL = ('name = "small"\nseed = 2\n'
         + SHEET.replace("edge_length = 0.03", "edge_length = 0.015")
         .replace("factor = 1.2", "factor = 1.3")
         .replace("max_iterations = 60", "max_iterations = 4000")
         + "[folds]\nwavelength = 0.12\n[remesh]\nenabled = false\n" + NO_BAKE_NO_RENDER)


def _prepared(tmp_path, overrides=()):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    recipe = load_recipe(path, list(overrides))
    prep = prepare_solve(contracts.stage_inputs(recipe.model)["solve"])
    return prep, Solver(prep.surface.vertices, prep.surface.faces, prep.edge_rest_length,
                        **prep.solve_kwargs())


def test_warm_start_solves_the_last_stage_on_the_fine_mesh_only(tmp_path):
    prep, solver = _prepared(tmp_path)
    cold = solver.run()
    assert cold.stages >= 2 and not cold.warm_start
    # the same problem from its own equilibrium: nothing left to do but confirm it
    again = solver.run(initial_position=cold.vertex_position)
    assert again.warm_start
    assert {h["stage"] for h in again.history} == {cold.stages}
    assert {h["level"] for h in again.history} == {0}
    # the fold phase has little to do; the settle phase (which anneals the pressure from its
    # full value) costs what it costs after any fold phase
    def fold(result):
        return sum(h["iterations"] for h in result.history if h["phase"] == "fold")

    assert fold(again) < fold(cold) / 3
    assert again.iterations < cold.iterations
    # a bigger factor from the old equilibrium: same statistics as a cold solve
    prep2, solver2 = _prepared(tmp_path, ["expansion[0].factor=1.35"])
    cold2 = solver2.run()
    warm2 = solver2.run(initial_position=cold.vertex_position)
    assert warm2.converged == cold2.converged
    assert warm2.iterations < cold2.iterations

    def area(x):
        f = prep2.surface.faces
        return 0.5 * np.linalg.norm(np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]]),
                                    axis=1).sum()

    assert area(warm2.vertex_position) == pytest.approx(area(cold2.vertex_position), rel=0.01)


def test_initial_position_must_be_one_finite_position_per_vertex(tmp_path):
    _, solver = _prepared(tmp_path)
    n = len(solver.vertices)
    with pytest.raises(SolverError, match=rf"initial_position must be \({n}, 3\).*got shape"):
        solver.run(initial_position=np.zeros((n - 1, 3)))
    bad = solver.vertices.copy()
    bad[3, 1] = np.nan
    with pytest.raises(SolverError, match="non-finite"):
        solver.run(initial_position=bad)


def test_transfer_copies_the_same_mesh_and_interpolates_on_a_refined_one():
    from foldgen.surface.primitives import make_primitive
    from foldgen.surface.refine import refine_to_edge_length

    coarse = make_primitive("grid", 0.1, size=(0.4, 0.4))
    folded = coarse.vertices + np.column_stack(
        [0.01 * coarse.vertices[:, 1], np.zeros(coarse.n_vertices),
         0.05 * np.sin(8 * coarse.vertices[:, 0])])
    same, info = warm.transfer_positions(coarse, folded, coarse)
    assert info["transfer"] == "same mesh" and np.array_equal(same, folded)
    fine, levels = refine_to_edge_length(coarse, 0.075)   # diagonals 0.141 / 2
    assert levels == 1
    moved, info = warm.transfer_positions(coarse, folded, fine)
    assert info["transfer"] == "barycentric" and info["max_distance"] < 1e-12
    # 1-to-4 subdivision keeps the old vertices and puts the new ones at edge midpoints,
    # where a piecewise-linear map is the mean of the two ends
    old = {tuple(np.round(v, 12)): i for i, v in enumerate(coarse.vertices)}
    for i, v in enumerate(fine.vertices):
        j = old.get(tuple(np.round(v, 12)))
        if j is not None:
            np.testing.assert_allclose(moved[i], folded[j], atol=1e-12)
    from foldgen.surface.topology import mesh_edges

    edges, _ = mesh_edges(coarse.faces)
    mid = 0.5 * (coarse.vertices[edges[:, 0]] + coarse.vertices[edges[:, 1]])
    expect = 0.5 * (folded[edges[:, 0]] + folded[edges[:, 1]])
    where = {tuple(np.round(v, 12)): i for i, v in enumerate(fine.vertices)}
    for m, e in zip(mid, expect):
        np.testing.assert_allclose(moved[where[tuple(np.round(m, 12))]], e, atol=1e-12)


def _run(tmp_path, text, overrides=(), *, warm_start=True, name="r.toml"):
    path = tmp_path / name
    path.write_text(text)
    variant = expand_variants(load_recipe(path, list(overrides)))[0]
    result = run_variant(variant, tmp_path / "out", progress=False, warm_start=warm_start)
    return result, json.loads((result.folder / "manifest.json").read_text())


def test_the_pipeline_warm_starts_from_a_matching_solve_and_keys_it_apart(tmp_path):
    text = tiny_recipe("w")
    _, cold = _run(tmp_path, text, warm_start=False)
    source = cold["stage_keys"]["solve"]
    # a new factor: warm from the cold solve, under a key of its own that chains downstream
    _, m = _run(tmp_path, text, ["expansion[0].factor=1.25"])
    assert m["warm_start"]["from"] == source and m["warm_start"]["transfer"] == "same mesh"
    edited = load_recipe(tmp_path / "r.toml", ["expansion[0].factor=1.25"])
    own = contracts.stage_keys(contracts.stage_inputs(edited.model), edited.files)
    assert m["stage_keys"]["solve"] == warm.warm_key(own["solve"], source)
    assert m["stage_keys"]["bake"] != own["bake"]
    record = json.loads((tmp_path / "out" / "w" / ".stages" / "solve" / m["stage_keys"]["solve"]
                         / "stage.json").read_text())
    assert record["cold_key"] == own["solve"] and record["warm_start"]["from"] == source
    # asked again: the same warm result is re-used
    again, m2 = _run(tmp_path, text, ["expansion[0].factor=1.25"])
    assert again.status == "cached" and m2["stage_keys"] == m["stage_keys"]
    # a cold request does not take the warm-started variant: it solves cold
    coldres, m3 = _run(tmp_path, text, ["expansion[0].factor=1.25"], warm_start=False)
    assert coldres.stages_run[0] == "solve" and m3["warm_start"] is None
    assert m3["stage_keys"]["solve"] == own["solve"]
    # and from then on the cold result is what a warm request gets
    plan = warm.plan_solve(tmp_path / "out" / "w", None, own["solve"], {})
    assert plan.key == own["solve"] and plan.source is None


@pytest.mark.parametrize("change", ["seed=5", "constraint[0].select.groups=['left']",
                                    "solver.plasticity=0.1"])
def test_no_warm_start_across_seeds_pins_or_with_plasticity(tmp_path, change):
    text = tiny_recipe("w")
    _run(tmp_path, text, warm_start=False)
    _, m = _run(tmp_path, text, ["expansion[0].factor=1.25", change])
    assert m["warm_start"] is None


def test_a_lambda_edit_on_a_remeshed_sheet_starts_from_the_similar_pattern(tmp_path):
    """With remeshing the refined mesh follows λ: the old folds are carried onto the new mesh
    through the rest configuration, scaled by the λ ratio (a flat base)."""
    text = tiny_recipe("w")
    _, cold = _run(tmp_path, text, warm_start=False)
    _, m = _run(tmp_path, text, ["folds.wavelength=0.04"])
    assert m["surface"]["vertices"] != cold["surface"]["vertices"]
    assert m["warm_start"]["transfer"] == "similar"
    assert m["warm_start"]["scale"] == pytest.approx(
        0.04 / cold["metrics"]["requested_wavelength"], rel=1e-9)
    assert m["metrics"]["requested_wavelength"] == pytest.approx(0.04)


def _pattern(vertices, wavelength, centre):
    """A fold pattern of wavelength λ about ``centre``: d(p) = λ f((p − c) / λ), in and out of
    the plane (what a self-similar equilibrium looks like)."""
    u = (vertices[:, 0] - centre[0]) / wavelength
    w = (vertices[:, 1] - centre[1]) / wavelength
    d = np.column_stack([0.05 * np.sin(2 * np.pi * u), 0.02 * np.cos(np.pi * w),
                         0.2 * np.cos(2 * np.pi * u) * (1 + 0.1 * w)])
    return vertices + wavelength * d


@pytest.mark.parametrize("scale", [1.1, 0.9])
def test_the_similar_transfer_carries_a_self_similar_pattern_to_the_new_wavelength(scale):
    from foldgen.surface.primitives import make_primitive

    sheet = make_primitive("grid", 0.005, size=(1.0, 1.0))
    v = np.asarray(sheet.vertices, np.float64)
    pins = np.abs(v[:, 0]) > 0.499
    pins[np.argmax(v[:, 1])] = True     # an uneven pin set: the centre is the pins' centroid
    centre = v[pins].mean(axis=0)
    old = _pattern(v, 0.1, centre)
    new, sim = warm.transfer_positions(sheet, old, sheet, scale=scale, old_fixed=pins)
    assert sim["transfer"] == "similar" and sim["scale"] == scale
    expect = _pattern(v, 0.1 * scale, centre)
    inside = np.all(np.abs(centre[:2] + (v[:, :2] - centre[:2]) / scale) < 0.5, axis=1)
    # linear interpolation of the old pattern on a λ/20 grid: h²/8 · |d″| ≈ 2e-4 m here
    err = np.linalg.norm(new - expect, axis=1)
    assert err[inside].max() < 5e-4 and inside.sum() > 0.7 * len(v)
    # the plain transfer is what it was: the old pattern, 10 % off the new one
    plain, info = warm.transfer_positions(sheet, old, sheet)
    assert info["transfer"] == "same mesh" and np.array_equal(plain, old)
    assert np.linalg.norm(plain - expect, axis=1)[inside].max() > 10 * err[inside].max()
    assert np.isfinite(new).all()
    # λ down reads beyond the old boundary (clamped onto it, and said); λ up stays inside
    assert (sim["max_distance"] > 0.01) == (scale < 1)


def test_a_curved_base_gets_the_plain_transfer_and_says_why():
    from foldgen.surface.primitives import make_primitive

    sphere = make_primitive("sphere", 0.2, radius=0.5)
    folded = np.asarray(sphere.vertices) * 1.01
    moved, info = warm.transfer_positions(sphere, folded, sphere, scale=1.2)
    assert info["transfer"] == "same mesh" and np.array_equal(moved, folded)
    assert "not flat" in info["similar_skipped"]
    # a λ change too small to matter is carried plainly, with nothing to say
    same, info = warm.transfer_positions(sphere, folded, sphere, scale=1.001)
    assert info == {"transfer": "same mesh", "max_distance": 0.0}


def test_a_stage_record_names_its_sections_for_the_scan(tmp_path):
    _, m = _run(tmp_path, tiny_recipe("w"), warm_start=False)
    record = json.loads((tmp_path / "out" / "w" / ".stages" / "solve" / m["stage_keys"]["solve"]
                         / "stage.json").read_text())
    assert set(record["match"]) == set(warm.MATCH_SECTIONS + warm.NEAR_SECTIONS)
    assert record["cold_key"] == m["stage_keys"]["solve"] and record["warm_start"] is None
