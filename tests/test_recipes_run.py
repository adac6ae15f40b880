"""Every recipe of recipes/ runs to equilibrium through the pipeline and does its job.

Each case runs a reduced-size variant (coarser mesh and larger λ through ``--set`` overrides,
bake and render off) so that it takes a few seconds, asserts that the solver converged and
checks one figure that shows the recipe reproduced its paper figure (area gain, contact,
rigid bands, side of the blisters, ...). The full-size recipes run under ``-m slow``.
Recipes that do not reach equilibrium yet are marked ``xfail(strict=True)`` with the failure
measured, so a fix shows up as an unexpected pass.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from foldgen.errors import SolverError

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
OFF = ["bake.enabled=false", "render.enabled=false"]


def _run(tmp_path, name, overrides=()):
    """Run recipe ``name`` with ``overrides``; returns [(manifest, rest, folded)] per variant."""
    from foldgen.pipeline.run import run_recipe
    from foldgen.recipe import load_recipe
    from foldgen.surface.io import load_mesh

    recipe = load_recipe(RECIPES / f"{name}.toml", list(OFF) + list(overrides))
    out = []
    for result in run_recipe(recipe, tmp_path, progress=False):
        manifest = json.loads((result.folder / "manifest.json").read_text())
        rest, _ = load_mesh(result.folder / "rest.ply", repair=False)
        folded, _ = load_mesh(result.folder / "folded.ply", repair=False)
        out.append((manifest, rest, folded))
    return out


def _area_gain_near_expected(manifest, rest, folded, rtol):
    m = manifest["metrics"]
    assert abs(m["area_gain"] / m["expected_area_gain"] - 1) < rtol, (
        m["area_gain"], m["expected_area_gain"])


def check_tarp(manifest, rest, folded):
    _area_gain_near_expected(manifest, rest, folded, 0.05)
    assert manifest["metrics"]["self_intersections"] == 0


def check_gathers(manifest, rest, folded):
    _area_gain_near_expected(manifest, rest, folded, 0.08)


def check_blisters(manifest, rest, folded):
    # side = "out" along the grid's +z normal: the blisters rise, the sheet never sinks much
    z = folded.vertices[:, 2]
    grown = rest.vertex_attributes["expansion_factor"] > 1.1
    assert z[grown].mean() > 0.01, z[grown].mean()
    assert np.percentile(z, 95) > 3 * abs(np.percentile(z, 5)), np.percentile(z, [5, 95])


def check_floor_drape(manifest, rest, folded):
    # the ground plane is z = -0.04 with a 0.002 margin: nothing below it
    assert folded.vertices[:, 2].min() > -0.04 - 1e-6


def check_annulus(manifest, rest, folded):
    _area_gain_near_expected(manifest, rest, folded, 0.15)
    inner = rest.vertex_groups["inner"]
    np.testing.assert_allclose(folded.vertices[inner], rest.vertices[inner], atol=1e-12)


def _ring_wavelength(rest, folded, tube_angle, major=0.3):
    """Period (m of base arc) of the heights along one ring of the torus, pleat scale only."""
    v = rest.vertices
    rho = np.hypot(v[:, 0], v[:, 1])
    tube = np.arctan2(v[:, 2], rho - major)
    off = np.abs(np.angle(np.exp(1j * (tube - tube_angle))))
    near = off < off.min() + 1e-6                 # the primitive's ring nearest that angle
    angle = np.arctan2(v[near, 1], v[near, 0])
    order = np.argsort(angle)
    grid = np.linspace(-np.pi, np.pi, 2048, endpoint=False)
    h = np.interp(grid, angle[order], folded.vertex_attributes["height"][near][order],
                  period=2 * np.pi)
    power = np.abs(np.fft.rfft(h - h.mean())) ** 2
    power[:12] = 0.0            # the bunches (4-8 round the ring) are not the pleats
    radius = float(np.mean(rho[near]))
    return 2 * np.pi * radius / int(np.argmax(power))


def check_scrunchie(manifest, rest, folded):
    from foldgen.solver.colliders import Torus

    core = Torus(major_radius=0.3, minor_radius=0.065)
    assert core.signed_distance(folded.vertices).min() > 0.0
    _area_gain_near_expected(manifest, rest, folded, 0.15)
    # the gathers pack against each other without passing through (self-contact); a few
    # triangle pairs one edge apart may cross in creases sharper than the mesh
    # (measured: 76 of 4,916 faces on this reduced mesh, 21 of 18,864 at full size; 3,541
    # without self-contact)
    assert manifest["metrics"]["self_intersections"] <= 0.02 * len(folded.faces)
    # the gathers have the requested wavelength along the ring (measured on the top ring; the
    # UV-chart metric reads them ~30 % long, docs/solver.md). Full size: 0.063 for 0.06.
    lam = manifest["metrics"]["requested_wavelength"]
    assert abs(_ring_wavelength(rest, folded, np.pi / 2) / lam - 1) < 0.15


def check_sleeve(manifest, rest, folded):
    # the rigid bands move rigidly: each vertex keeps its distance from the band's centre
    # (measured in 3D — a band may tilt, which foreshortens its radius seen along z)
    for lo, hi in ((-0.14, -0.12), (0.12, 0.14)):
        band = (rest.vertices[:, 2] >= lo) & (rest.vertices[:, 2] <= hi)
        p, p0 = folded.vertices[band], rest.vertices[band]
        r = np.linalg.norm(p - p.mean(axis=0), axis=1)
        r0 = np.linalg.norm(p0 - p0.mean(axis=0), axis=1)
        np.testing.assert_allclose(r, r0, rtol=1e-6)
    assert manifest["metrics"]["area_gain"] > 1.3


def check_brain(manifest, rest, folded):
    assert manifest["metrics"]["area_gain"] >= 1.5
    r0 = np.linalg.norm(rest.vertices, axis=1).mean()
    r = np.linalg.norm(folded.vertices - folded.vertices.mean(axis=0), axis=1).mean()
    assert abs(r / r0 - 1) < 0.10, (r, r0)


def check_bending_square(manifest, rest, folded):
    # a free square: the grown band bends it as a whole, its flanks turned 61° from each other
    # (measured at 4bc7f18; 30° before, with λ = Λ = 1 m and the left edge pinned). Where the
    # free sheet drifts is not asserted.
    from foldgen.analysis.figures import flank_bend

    assert flank_bend(rest.vertices, rest.faces, folded.vertices) > 45.0
    assert manifest["metrics"]["self_intersections"] == 0


def check_paint_strokes(manifest, rest, folded):
    # The layer folds along the strokes and stays put elsewhere (it sits on the nut).
    m = manifest["metrics"]
    assert m["area_gain"] - 1 > 0.3 * (m["expected_area_gain"] - 1), m
    moved = np.linalg.norm(folded.vertices - rest.vertices, axis=1)
    painted = rest.vertex_attributes["expansion_factor"] > 1.1
    assert painted.any() and (~painted).any()
    assert moved[painted].mean() > 3 * moved[~painted].mean(), (moved[painted].mean(),
                                                                moved[~painted].mean())


CASES = [
    pytest.param("tarp", ["surface.edge_length=0.025", "folds.wavelength=0.2",
                          "remesh.enabled=false"], check_tarp, id="tarp"),
    pytest.param("tarp-regular", ["surface.edge_length=0.025", "remesh.enabled=false"],
                 check_tarp, id="tarp-regular"),
    pytest.param("gathers", ["surface.edge_length=0.015", "folds.wavelength=0.1",
                             "remesh.enabled=false"], check_gathers, id="gathers"),
    pytest.param("blisters", ["surface.edge_length=0.025", "folds.wavelength=0.2",
                              "remesh.enabled=false"], check_blisters, id="blisters"),
    pytest.param("floor-drape", ["surface.edge_length=0.025", "folds.wavelength=0.2",
                                 "remesh.enabled=false", "solver.max_iterations=3000"],
                 check_floor_drape, id="floor-drape"),
    # 8,000: with edge–edge contact the random variant's final settle needs 2,499 FIRE
    # iterations after settle rounds of 666 (at 3,000 the rounds get 250 each and the settle
    # stopped at residual 0.0076; measured at 42162e0). 12,000: the radial-folds recipe of
    # 4cacc19 took 7,657 of 8,000.
    pytest.param("annulus", ["surface.edge_length=0.025", "remesh.enabled=false",
                             "solver.max_iterations=12000"],
                 check_annulus, id="annulus"),
    pytest.param("scrunchie", ["surface.edge_length=0.02", "folds.wavelength=0.12",
                               "remesh.enabled=false", "solver.max_iterations=3000"],
                 check_scrunchie, id="scrunchie"),
    pytest.param("sleeve-bands", ["surface.edge_length=0.02", "folds.wavelength=0.12",
                                  "remesh.enabled=false", "solver.max_iterations=3000"],
                 check_sleeve, id="sleeve-bands"),
    # Reduced at ×1.3: at the recipe's ×1.5 this coarse sphere (2.8k vertices, λ 0.12)
    # inflated by 17 % (k_f 0.03) to 43 % (k_f 0.15); the full recipe inflates by 5.7 %.
    pytest.param("brain", ["surface.edge_length=0.02", "folds.wavelength=0.12",
                           "remesh.enabled=false", "solver.max_iterations=4000",
                           "expansion[0].factor=1.3"],
                 check_brain, id="brain"),
    # already small (1,681 vertices; λ = 1 m): run as the recipe is
    pytest.param("bending-square", [], check_bending_square, id="bending-square"),
    pytest.param("paint-strokes", ["surface.edge_length=0.05", "folds.wavelength=0.12",
                                   "remesh.enabled=false", "solver.max_iterations=3000"],
                 check_paint_strokes, id="paint-strokes"),
]


@pytest.mark.parametrize("name, overrides, check", CASES)
def test_reduced_recipe_converges_and_does_its_job(tmp_path, name, overrides, check):
    runs = _run(tmp_path, name, overrides)
    assert runs
    for manifest, rest, folded in runs:
        assert manifest["solver"]["converged"], manifest["solver"]
        assert manifest["solver"]["residual"] < manifest["resolved_recipe"]["solver"]["tolerance"]
        check(manifest, rest, folded)


def test_every_recipe_has_a_case():
    names = {p.values[0] for p in CASES}
    assert names == {p.stem for p in RECIPES.glob("*.toml")}


# Recipes whose reduced run passes but whose full-size run does not yet (measured by
# scripts/gallery.py and the solver work; not strict: the full runs take minutes).
FULL_SIZE_OPEN = {
}


@pytest.mark.slow
@pytest.mark.parametrize("name, overrides, check", CASES)
def test_full_recipe_converges_and_does_its_job(tmp_path, request, name, overrides, check):
    if name in FULL_SIZE_OPEN:
        request.applymarker(pytest.mark.xfail(reason=FULL_SIZE_OPEN[name], strict=False))
    for manifest, rest, folded in _run(tmp_path, name):
        assert manifest["solver"]["converged"], manifest["solver"]
        check(manifest, rest, folded)


def test_fold_direction_for_metrics_is_none_when_the_growth_turns():
    from foldgen.analysis.variant import mean_direction

    t = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    around = np.c_[-np.sin(t), np.cos(t), 0 * t]          # annulus / torus: no one axis
    assert mean_direction(around, None) is None
    d = mean_direction(np.tile([0.6, -0.8, 0.0], (10, 1)), None)   # sign-free axis
    np.testing.assert_allclose(np.abs(d), [0.6, 0.8, 0.0], atol=1e-12)
    assert mean_direction(np.zeros((5, 3)), None) is None
