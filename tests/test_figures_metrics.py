"""Known answers of the brain and gathers figure measures (foldgen.analysis.figures).

- :func:`sphere_crest_order` (paper Fig. 10 left, recipes/brain.toml) must tell parallel
  stripes on a sphere from a labyrinth: latitude stripes at λ keep their crest direction over
  several λ, a random isotropic pattern at λ (a sum of plane waves of wavenumber 2π/λ in random
  directions, seen on the sphere) loses it within about one λ.
- :func:`gather_profile` (paper Fig. 6 right, recipes/gathers.toml) must tell ridges that run
  out of a gathering line (gathers) from bumps confined to the band.
"""
from __future__ import annotations

import numpy as np
import pytest

from foldgen.analysis.figures import gather_profile, sphere_crest_order
from foldgen.surface.primitives import grid, sphere

LAM = 0.08


@pytest.fixture(scope="module")
def unit_sphere():
    s = sphere(edge_length=0.015, radius=0.3)
    v = np.asarray(s.vertices, np.float64)
    return v / np.linalg.norm(v, axis=1)[:, None], np.asarray(s.faces)


def _on_sphere(u, h):
    return u * (0.3 + 0.01 * h)[:, None]


def test_stripes_read_long_and_a_labyrinth_short(unit_sphere):
    u, f = unit_sphere
    stripes = sphere_crest_order(_on_sphere(u, np.sin(2 * np.pi * 0.3 * u[:, 2] / LAM)), f, LAM)
    rng = np.random.default_rng(1)
    k = rng.normal(size=(200, 3))
    k *= 2 * np.pi / LAM / np.linalg.norm(k, axis=1)[:, None]
    waves = np.cos(0.3 * u @ k.T + rng.uniform(0, 2 * np.pi, 200)).sum(axis=1)
    maze = sphere_crest_order(_on_sphere(u, np.tanh(waves / 5)), f, LAM)
    # measured: stripes 5.6 λ, the random pattern 0.85 λ; neither is saturated
    assert stripes.length > 4.0 * LAM and not stripes.saturated
    assert 0.6 * LAM < maze.length < 1.2 * LAM and not maze.saturated
    assert stripes.coherence > 0.9 > 0.6 > maze.coherence
    assert stripes.correlation[0] > 0.95 and maze.correlation[0] > 0.9   # same crest nearby


def test_crest_order_does_not_depend_on_the_sphere_size_or_place(unit_sphere):
    u, f = unit_sphere
    h = np.sin(2 * np.pi * 0.3 * u[:, 0] / LAM)
    a = sphere_crest_order(_on_sphere(u, h), f, LAM)
    b = sphere_crest_order(2.0 * _on_sphere(u, h) + [1.0, -2.0, 0.5], f, 2 * LAM)
    assert b.length == pytest.approx(2 * a.length, rel=0.1)


def _sheet():
    s = grid(edge_length=0.01, size=(1.0, 0.6))
    return np.asarray(s.vertices, np.float64), np.asarray(s.faces)


def test_gather_profile_tells_ridges_from_bumps():
    v, f = _sheet()
    x, y = v[:, 0], v[:, 1]
    lam, line = 0.06, 0.0
    # ridges across the line (along y), falling off over 0.1 m away from it
    ridges = np.cos(2 * np.pi * x / lam) * np.exp(-np.abs(y - line) / 0.1)
    # bumps confined to a band 0.05 wide about the line
    bumps = np.cos(2 * np.pi * x / lam) * np.cos(2 * np.pi * y / lam) * (np.abs(y - line) < 0.025)
    g = gather_profile(v[:, :2], f, ridges, [line], lam, max_distance=0.25)
    b = gather_profile(v[:, :2], f, bumps, [line], lam, max_distance=0.25)
    assert g.ridge_length == pytest.approx(0.25, abs=0.01)      # the same ridges all along
    assert g.decay_length == pytest.approx(0.1, rel=0.15)
    assert b.ridge_length < 0.03 and b.decay_length < 0.03
    assert g.amplitude[0] == pytest.approx(2 * np.cos(2 * np.pi * 0.1) * 1.0, rel=0.2)


def test_gathers_ridges_run_out_of_the_lines(tmp_path):
    """recipes/gathers.toml, reduced (edge 0.015, remesher off): ridges across each line whose
    amplitude falls off over more than 0.05 m, the same ridges all the way (their correlation
    holds to midway between lines), and flat fabric midway. Measured at this size (material,
    world): amplitude 0.026, 0.025 m on the line, 1/e at 0.070 m, 0.002 m at 0.1 m; the
    hard-edged band of the recipe before (#12): 1/e at 0.035 m and the ridges' correlation
    lost at 0.067 m."""
    import json
    from pathlib import Path

    from foldgen.pipeline import run_variant
    from foldgen.recipe import expand_variants, load_recipe
    from foldgen.surface.io import load_mesh

    recipe = load_recipe(Path(__file__).resolve().parents[1] / "recipes" / "gathers.toml",
                         ["bake.enabled=false", "render.enabled=false", "remesh.enabled=false",
                          "surface.edge_length=0.015"])
    result = run_variant(expand_variants(recipe)[0], tmp_path, progress=False)
    manifest = json.loads((result.folder / "manifest.json").read_text())
    assert manifest["solver"]["converged"]
    rest, _ = load_mesh(result.folder / "rest.ply", repair=False)
    folded, _ = load_mesh(result.folder / "folded.ply", repair=False)
    h = folded.vertices[:, 2] - rest.vertices[:, 2]
    for points in (rest.vertices[:, :2], folded.vertices[:, :2]):     # material, world
        g = gather_profile(points, folded.faces, h, [-0.2, 0.0, 0.2], 0.06)
        assert g.amplitude[0] > 0.02, g.amplitude[0]
        assert g.decay_length > 0.05, g.decay_length
        assert g.saturated, g.correlation
        assert np.interp(0.1, g.distance, g.amplitude) < 0.15 * g.amplitude[0]
