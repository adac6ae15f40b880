"""Refinement before the solve: fine only where folds will be, invariants on every recipe,
and the solve's independence from the base resolution (paper §4.2, §4.3)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from foldgen import metrics
from foldgen.pipeline.adapt import adapt_surface
from foldgen.pipeline.stages import build_expansion, build_surface
from foldgen.recipe import load_recipe
from foldgen.remesh import check_invariants
from foldgen.remesh.state import RemeshState, corner_angles, face_lengths_3d

ROOT = Path(__file__).resolve().parent.parent
RECIPES = sorted((ROOT / "recipes").glob("*.toml"))

BAND_TARP = ROOT / "tests" / "data" / "recipes" / "band-tarp.toml"


def _adapted(path, overrides=()):
    recipe = load_recipe(path, list(overrides))
    surface, _ = build_surface(recipe.model.surface)
    expansion = build_expansion(surface, recipe.model)
    refined, stats = adapt_surface(surface, expansion,
                                   recipe.model.remesh.model_copy(update={"strict": True}))
    return surface, refined, stats


def _solve_on(surface, recipe, params=None):
    """The recipe's expansion, constraints and solve on ``surface`` (a solver-level run)."""
    from foldgen.pipeline.stages import build_constraints
    from foldgen.solver.solve import solve

    expansion = build_expansion(surface, recipe.model)
    e = surface.edges
    rest = np.linalg.norm(surface.vertices[e[:, 1]] - surface.vertices[e[:, 0]], axis=1)
    return solve(surface.vertices, surface.faces, rest * expansion.edge_growth,
                 vertex_direction=expansion.vertex_direction,
                 vertex_wavelength=expansion.vertex_wavelength,
                 vertex_regularity=expansion.vertex_regularity,
                 vertex_side=expansion.vertex_side, vertex_anisotropy=expansion.vertex_anisotropy,
                 constraints=build_constraints(surface, recipe.model.constraint), params=params)


def _min_angle_fraction(surface, degrees=20.0):
    angles = corner_angles(face_lengths_3d(surface.vertices, surface.faces))
    return float(np.mean(angles.min(axis=1) >= np.radians(degrees)))


@pytest.mark.parametrize("path", RECIPES, ids=[p.stem for p in RECIPES])
def test_every_recipe_refines_with_strict_invariants_and_good_triangles(path):
    base, refined, stats = _adapted(path)
    state = RemeshState(refined.vertices, refined.faces,
                        np.linalg.norm(np.diff(refined.vertices[refined.edges], axis=1)[:, 0], axis=1))
    assert check_invariants(state) == []
    assert _min_angle_fraction(refined) >= 0.99
    assert refined.n_faces >= base.n_faces * 0.9      # refinement, not a coarsening
    # Groups that constraints select by name survive refinement.
    assert set(refined.vertex_groups) == set(base.vertex_groups)
    for name, mask in refined.vertex_groups.items():
        assert mask.any() == base.vertex_groups[name].any()


def test_refinement_stays_where_the_surface_grows(tmp_path):
    base, refined, stats = _adapted(BAND_TARP)
    x = refined.vertices[:, 0]
    edges = refined.edges
    length = np.linalg.norm(refined.vertices[edges[:, 1]] - refined.vertices[edges[:, 0]], axis=1)
    mid = 0.5 * (x[edges[:, 0]] + x[edges[:, 1]])
    inside = np.abs(mid) < 0.12
    outside = np.abs(mid) > 0.35
    h = 0.03 / 8
    assert np.median(length[inside]) < 1.6 * h
    assert np.median(length[outside]) > 10 * h          # the unexpanded sides stay coarse
    uniform_vertices = (1.0 / h + 1) ** 2
    # Grading (h rises by at most 0.5 per metre) widens the fine band; measured 0.60.
    assert refined.n_vertices < 0.65 * uniform_vertices, (refined.n_vertices, uniform_vertices)


@pytest.mark.slow
def test_coarse_tarp_refined_for_small_wavelength_folds_at_that_wavelength(tmp_path):
    recipe = load_recipe(BAND_TARP)
    _, refined, _ = _adapted(BAND_TARP)
    result = _solve_on(refined, recipe)
    inside = np.abs(refined.vertices[:, 0]) < 0.15
    heights = (result.vertex_position - refined.vertices)[:, 2]
    assert np.ptp(heights[inside]) > 0.005               # it folded where it grew
    lam = metrics.dominant_wavelength(refined.vertices, refined.faces, result.vertex_position,
                                      direction=(1.0, 0.0), max_wavelength=0.2)
    assert abs(lam / 0.03 - 1) < 0.10, lam


@pytest.mark.slow
def test_two_base_resolutions_give_the_same_folds(tmp_path):
    from foldgen.pipeline import run_variant
    from foldgen.recipe import expand_variants

    figures = []
    for edge in (0.0125, 0.0085):
        recipe = load_recipe(ROOT / "recipes" / "tarp.toml",
                             [f"surface.edge_length={edge}", "remesh.enabled=false",
                              "bake.enabled=false", "render.enabled=false"])
        res = run_variant(expand_variants(recipe)[0], tmp_path, progress=False)
        figures.append((res.metrics["wavelength"], res.metrics["area_gain"]))
    (l1, a1), (l2, a2) = figures
    assert abs(l1 / l2 - 1) < 0.05, figures
    assert abs(a1 / a2 - 1) < 0.02, figures


def _surface_distance(points, vertices, faces, k=12):
    """Distance from each point to the triangle mesh (exact on the k nearest vertices' faces)."""
    from scipy.spatial import cKDTree

    from foldgen.solver.mesh_collider import _closest_on_triangles

    faces = np.asarray(faces, np.int64)
    vf = [[] for _ in range(len(vertices))]
    for f, tri in enumerate(faces):
        for v in tri:
            vf[v].append(f)
    _, near = cKDTree(vertices).query(points, k=k)
    best = np.full(len(points), np.inf)
    width = max(len(x) for x in vf)
    table = np.array([x + [x[0]] * (width - len(x)) for x in vf])
    for j in range(k):
        for c in range(width):
            tri = faces[table[near[:, j], c]]
            q, _ = _closest_on_triangles(points, vertices[tri[:, 0]], vertices[tri[:, 1]],
                                         vertices[tri[:, 2]])
            best = np.minimum(best, np.linalg.norm(points - q, axis=1))
    return best


@pytest.mark.slow
def test_subdividing_an_equilibrium_and_solving_again_keeps_its_shape(monkeypatch):
    """Paper §4.3: forces are unbiased, so a subdivided equilibrium is (nearly) one too."""
    from foldgen.solver import schedule as module   # runs the relaxations of every level
    from foldgen.solver.solve import SolverParams

    starts = {}
    original = module.relax_stage

    def recording(problem, x, **kw):
        starts.setdefault(len(x), x.copy())
        return original(problem, x, **kw)

    monkeypatch.setattr(module, "relax_stage", recording)
    # The claim is about an equilibrium: the coarse level must reach the full tolerance, not
    # the looser ones it uses when it only prepares a start.
    monkeypatch.setattr(module, "COARSE_TOLERANCE_FACTOR", 1.0)
    monkeypatch.setattr(module, "COARSE_INTERMEDIATE_FACTOR", 1.0)
    recipe = load_recipe(ROOT / "recipes" / "tarp.toml", ["surface.edge_length=0.00625"])
    surface, _ = build_surface(recipe.model.surface)
    result = _solve_on(surface, recipe, SolverParams(multilevel=1))
    levels = sorted({h["vertices"] for h in result.history})
    assert levels == [6561, surface.n_vertices], "the solve should go coarse, then fine"
    subdivided = starts[surface.n_vertices]          # the coarse equilibrium, subdivided
    folded = result.vertex_position
    size = float(np.ptp(surface.vertices, axis=0).max())
    there = _surface_distance(subdivided, folded, surface.faces)
    back = _surface_distance(folded, subdivided, surface.faces)
    hausdorff = max(there.max(), back.max())
    assert np.ptp(folded[:, 2]) > 0.02                  # there are folds to keep
    assert hausdorff < 0.01 * size, hausdorff
    print(f"Hausdorff distance {hausdorff:.5f} m of size {size:.2f} m")
