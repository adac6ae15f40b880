"""folds.frame = "balanced" (solver/world_frame.py): the in-plane stretch the fold filter is
re-tuned to, and the solve that uses it."""
from __future__ import annotations

import json

import numpy as np

from foldgen.pipeline.run import run_variant
from foldgen.recipe import expand_variants, load_recipe
from foldgen.solver import world_frame
from foldgen.surface.primitives import make_primitive
from tiny_recipe import NO_BAKE_NO_RENDER, SHEET

# The shared sheet at 8 edges per λ (441 vertices), pinned left and right: folds in a second.
SMALL = ('name = "small"\nseed = 2\n'
         + SHEET.replace("edge_length = 0.03", "edge_length = 0.015")
         .replace("factor = 1.2", "factor = 1.3")
         .replace("max_iterations = 60", "max_iterations = 4000")
         + "[folds]\nwavelength = 0.12\n[remesh]\nenabled = false\n" + NO_BAKE_NO_RENDER)


def run_small(tmp_path, frame):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    variant = expand_variants(load_recipe(path, [f"folds.frame={frame}"]))[0]
    result = run_variant(variant, tmp_path / "out", progress=False)
    return json.loads((result.folder / "manifest.json").read_text())


def _sheet():
    return make_primitive("grid", 0.02, size=(1.0, 1.0))


def _interior(v, margin=0.25):
    return np.all(np.abs(v[:, :2]) < 0.5 - margin, axis=1)


def test_a_uniform_stretch_along_the_growth_reads_as_that_stretch():
    sheet = _sheet()
    v = np.asarray(sheet.vertices, np.float64)
    d = np.tile([1.0, 0.0, 0.0], (len(v), 1))
    for factor in (0.8, 1.0, 1.25):
        folded = v * [factor, 1.0, 1.0]
        j = world_frame.in_plane_stretch(v, sheet.faces, folded, d, 0.1)
        np.testing.assert_allclose(j[_interior(v)], factor, rtol=2e-3)
    # across d it does not count: stretched along y only, J stays 1 along x
    j = world_frame.in_plane_stretch(v, sheet.faces, v * [1.0, 1.3, 1.0], d, 0.1)
    np.testing.assert_allclose(j[_interior(v)], 1.0, atol=2e-3)


def test_folds_alone_do_not_stretch_but_sliding_does():
    sheet = _sheet()
    v = np.asarray(sheet.vertices, np.float64)
    d = np.tile([1.0, 0.0, 0.0], (len(v), 1))
    lam = 0.1
    # folds at λ with their flanks' in-plane motion (period λ), no sliding: J ≈ 1
    folds = v + np.column_stack([0.01 * np.sin(4 * np.pi * v[:, 0] / lam), np.zeros(len(v)),
                                 0.03 * np.cos(2 * np.pi * v[:, 0] / lam)])
    j = world_frame.in_plane_stretch(v, sheet.faces, folds, d, lam)
    assert np.abs(j[_interior(v)] - 1.0).max() < 0.02
    # the same folds on a sheet that slid towards x = 0 (pushed together in the middle):
    # u = −0.05 sin(πx) → J = 1 − 0.05 π cos(πx), 0.84 at the centre (the smoothing above λ
    # keeps ~97 % of a 2 m wave; the sheet's free ends take a little more: 0.86 measured)
    slid = folds + np.column_stack([-0.05 * np.sin(np.pi * v[:, 0]), np.zeros((len(v), 2))])
    j = world_frame.in_plane_stretch(v, sheet.faces, slid, d, lam)
    centre = _interior(v, 0.45)
    expect = 1.0 - 0.05 * np.pi * np.cos(np.pi * v[centre, 0])
    np.testing.assert_allclose(j[centre], expect, atol=0.025)
    assert j[centre].mean() < 0.9            # guard: the measure is not 1 everywhere


def test_a_vertex_without_a_direction_reads_one():
    sheet = _sheet()
    v = np.asarray(sheet.vertices, np.float64)
    j = world_frame.in_plane_stretch(v, sheet.faces, v * 1.2, np.zeros((len(v), 3)), 0.1)
    assert np.array_equal(j, np.ones(len(v)))


def test_the_balanced_wavelength_splits_the_error_and_clips():
    lam = np.full(5, 0.1)
    j = np.array([0.25, 0.81, 1.0, 1.21, 4.0])
    out = world_frame.balanced_wavelength(lam, j)
    lo, hi = world_frame.STRETCH_RANGE
    np.testing.assert_allclose(out, 0.1 / np.sqrt(np.clip(j, lo, hi)))
    # seen: λ_f · J; material: λ_f; both within √J of λ where J is in range
    inside = (j >= lo) & (j <= hi)
    np.testing.assert_allclose((out * j)[inside] / 0.1, np.sqrt(j[inside]))


def test_a_balanced_solve_re_tunes_the_filter_once_and_converges(tmp_path):
    material, balanced = run_small(tmp_path, "material"), run_small(tmp_path, "balanced")
    phases = [h["phase"] for h in balanced["solver"]["history"]]
    assert phases.count("fold-balanced") == 1 and "fold-balanced" not in [
        h["phase"] for h in material["solver"]["history"]]
    assert phases.index("fold-balanced") < phases.index("settle")
    assert balanced["solver"]["converged"] and balanced["solver"]["residual"] < 1e-3
    assert balanced["stage_keys"]["solve"] != material["stage_keys"]["solve"]


def test_a_sheet_pinned_all_round_still_folds_when_balanced():
    """Flat, a sheet pinned all round is force-free, and a fold phase with a looser tolerance
    ended there at iteration 0 (area −33 %): the balanced solve's first fold phase keeps the
    stage's own tolerance."""
    import dataclasses

    from foldgen import robustness as R

    case = R.select(R.matrix(), "^angle00-bnd-refoff$")[0]
    r = R.run_case(dataclasses.replace(case, overrides=case.overrides + ("folds.frame=balanced",)),
                   quick=True, measure_world=False)
    assert r.status == "converged" and r.iterations > 100
    assert abs(r.area_error) < 0.03 and abs(r.lambda_error) < 0.1
