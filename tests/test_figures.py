"""The paper figures look like the paper: reduced runs of two recipes, judged by their layout.

- recipes/floor-drape.toml (paper Fig. 1 right): positive folds growing from the top of the
  sheet to the bottom, with folds in the middle, the area of the rest lengths and no crossing.
- recipes/annulus.toml (paper Fig. 7), organised variant: radial crests (structure tensor of
  the heights), λ round circles in the material and the world frame, area, no crossing.
- recipes/bending-square.toml (paper Fig. 11), as it is: the square bends as a whole (the angle
  between its flanks' normals), area, no crossing.

Each runs the recipe through the pipeline at a coarser mesh (bake and render off) in a few
seconds. The measures are foldgen.analysis.figures'; the full-size figures are in
docs/gallery.md (benchmarks/figures.py prints them).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from foldgen.analysis.figures import (band_profile, crest_orientation, flank_bend,
                                      ring_wavelength)

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
OFF = ["bake.enabled=false", "render.enabled=false", "remesh.enabled=false"]


def _run_first(tmp_path, name, overrides):
    """Run the first variant of recipe ``name``; returns (manifest, rest, folded)."""
    from foldgen.pipeline import run_variant
    from foldgen.recipe import expand_variants, load_recipe
    from foldgen.surface.io import load_mesh

    recipe = load_recipe(RECIPES / f"{name}.toml", OFF + list(overrides))
    result = run_variant(expand_variants(recipe)[0], tmp_path, progress=False)
    manifest = json.loads((result.folder / "manifest.json").read_text())
    rest, _ = load_mesh(result.folder / "rest.ply", repair=False)
    folded, _ = load_mesh(result.folder / "folded.ply", repair=False)
    assert manifest["solver"]["converged"], manifest["solver"]
    return manifest, rest, folded


def _area_error(manifest):
    m = manifest["metrics"]
    return m["area_gain"] / m["expected_area_gain"] - 1.0


def test_band_profile_reads_a_known_sheet():
    from foldgen.surface.primitives import grid

    # ridges of height 0.01·(k + 1) in band k (top band first), period 0.2 m along x
    sheet = grid(0.01)
    base = sheet.vertices
    band = np.clip(((0.5 - base[:, 1]) * 5).astype(int), 0, 4)
    z = 0.01 * (band + 1) * np.maximum(np.sin(2 * np.pi * (base[:, 0] + 0.05) / 0.2), 0.0)
    folded = base + np.column_stack([np.zeros((len(z), 2)), z])
    b = band_profile(base, sheet.faces, folded, ridge_height=0.003)
    assert np.all(np.diff(b.spread) > 0.005), b.spread
    np.testing.assert_allclose(b.ridges, 5.0, atol=0.5)     # 5 humps meet |x| < 0.4
    assert np.all(b.area_gain > 1.0)


def test_crest_orientation_tells_radial_from_parallel():
    from foldgen.surface.primitives import annulus

    ring = annulus(0.005, radius=0.5, inner_radius=0.2)
    p = ring.vertices[:, :2]
    t = np.arctan2(p[:, 1], p[:, 0])
    radial = np.sin(24 * t)                        # crests along the radii, λ = 2πr/24
    parallel = np.sin(2 * np.pi * p[:, 0] / 0.08)  # straight crests along y
    c = crest_orientation(p, ring.faces, radial, 0.2, 0.5, 0.09)
    assert c.median_deg < 5 and c.within_30 > 0.95, c
    c = crest_orientation(p, ring.faces, parallel, 0.2, 0.5, 0.08)
    assert 30 < c.median_deg < 60 and c.within_30 < 0.45, c
    lam, per_ring = ring_wavelength(p, ring.faces, radial, 0.2, 0.5)
    radii = np.linspace(0.245, 0.47, 9)
    np.testing.assert_allclose(per_ring, 2 * np.pi * radii / 24, rtol=0.01)


def test_flank_bend_reads_a_hinged_sheet():
    from foldgen.surface.primitives import grid

    sheet = grid(0.02)
    base = sheet.vertices
    for angle in (0.0, 40.0, 120.0):
        # each flank turned by angle/2 about the y axis, hinged at x = 0, plus folds along x
        # that average out over a flank
        t = np.radians(angle / 2) * np.sign(base[:, 0])
        r = np.abs(base[:, 0])
        z0 = 0.01 * np.sin(2 * np.pi * base[:, 1] / 0.1)
        folded = np.column_stack([np.sign(base[:, 0]) * r * np.cos(t) - z0 * np.sin(t),
                                  base[:, 1], -r * np.sin(np.abs(t)) + z0 * np.cos(t)])
        assert flank_bend(base, sheet.faces, folded) == pytest.approx(angle, abs=0.5)
    with pytest.raises(ValueError, match="split"):
        flank_bend(base, sheet.faces, base, split=0.6)


def test_bending_square_bends_as_a_whole(tmp_path):
    # The recipe as it is (3,249 vertices, folds at λ 0.15 in the band). Measured at 4bc7f18:
    # 61° between the flanks, 2,789 iterations, area 1.202 of 1.203, 0 self-intersections;
    # the recipe before (λ = Λ = 1 m, left edge pinned) bent 30°.
    manifest, rest, folded = _run_first(tmp_path, "bending-square", [])
    bend = flank_bend(rest.vertices, rest.faces, folded.vertices)
    assert 45.0 < bend < 178.0, bend
    assert abs(_area_error(manifest)) < 0.01, manifest["metrics"]
    assert manifest["metrics"]["self_intersections"] == 0


def test_floor_drape_folds_grow_downwards(tmp_path):
    # 2,601 vertices, λ 0.16 (8 edges per λ). Measured (06:45 UTC, working tree of 4cacc19):
    # fold amplitude 0.019, 0.038, 0.049, 0.059, 0.065 m top to bottom, 5 ridges a row
    # mid-sheet, area −2.7 %, 0 self-intersections. The first version (isotropic ×1.35 at
    # density 0.2) fails here: 0.0003, 0.0088, 0.014, 0.037, 0.033 m, 1.3 ridges a row
    # mid-sheet, area −9.4 %; isotropic at density 0.05 grows downwards (0.014 ... 0.072 m)
    # but misses the area by 6.5 % (at ad02c30).
    manifest, rest, folded = _run_first(tmp_path, "floor-drape", [
        "surface.edge_length=0.02", "folds.wavelength=0.16", "solver.max_iterations=4000"])
    b = band_profile(rest.vertices, folded.faces, folded.vertices, floor=-0.04)
    assert np.all(np.diff(b.spread) > 0), b.spread            # taller towards the bottom
    assert b.spread[-1] > 1.5 * b.spread[0], b.spread
    assert b.spread[2] > 0.03 and b.ridges[2] >= 3, (b.spread, b.ridges)   # folds mid-sheet
    assert abs(_area_error(manifest)) < 0.04, manifest["metrics"]
    assert manifest["metrics"]["self_intersections"] == 0
    assert folded.vertices[:, 2].min() > -0.04 - 1e-6        # nothing under the floor


def test_annulus_folds_are_radial_at_lambda(tmp_path):
    # The organised variant (λ 0.1, Λ 0.3) at 1,760 vertices (5 edges per λ). Measured (06:50
    # UTC, working tree of 4cacc19): crests 7.5° / 8.5° from radial (median; material /
    # world), 99.5 % / 97.9 % within 30°, ring λ −1.1 % / −0.8 %, area −2.5 %, 0
    # self-intersections. The first version's first variant (λ 0.06, Λ 0.01) reads ring λ
    # 0.045 here (−26 %).
    manifest, rest, folded = _run_first(tmp_path, "annulus", ["surface.edge_length=0.02"])
    v0, v = rest.vertices, folded.vertices
    r0 = np.hypot(v0[:, 0], v0[:, 1])
    r_in, r_out = r0.min(), r0.max()
    lam = manifest["metrics"]["requested_wavelength"]
    h = v[:, 2] - v0[:, 2]
    for frame, points in (("material", v0[:, :2]), ("world", v[:, :2])):
        crests = crest_orientation(points, folded.faces, h, r_in, r_out, lam)
        assert crests.median_deg < 20 and crests.within_30 > 0.85, (frame, crests)
        measured, _ = ring_wavelength(points, folded.faces, h, r_in, r_out)
        assert abs(measured / lam - 1) < 0.10, (frame, measured, lam)
    assert abs(_area_error(manifest)) < 0.04, manifest["metrics"]
    assert manifest["metrics"]["self_intersections"] == 0
    inner = rest.vertex_groups["inner"]
    np.testing.assert_allclose(v[inner], v0[inner], atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("variant", [0, 1])
def test_annulus_full_size(tmp_path, variant):
    # Full size (4,398 vertices), both variants: radial crests at λ, area within 3 %.
    from foldgen.pipeline import run_variant
    from foldgen.recipe import expand_variants, load_recipe
    from foldgen.surface.io import load_mesh

    recipe = load_recipe(RECIPES / "annulus.toml", OFF)
    result = run_variant(expand_variants(recipe)[variant], tmp_path, progress=False)
    manifest = json.loads((result.folder / "manifest.json").read_text())
    rest, _ = load_mesh(result.folder / "rest.ply", repair=False)
    folded, _ = load_mesh(result.folder / "folded.ply", repair=False)
    v0, v = rest.vertices, folded.vertices
    r0 = np.hypot(v0[:, 0], v0[:, 1])
    lam = manifest["metrics"]["requested_wavelength"]
    h = v[:, 2] - v0[:, 2]
    for points in (v0[:, :2], v[:, :2]):
        crests = crest_orientation(points, folded.faces, h, r0.min(), r0.max(), lam)
        assert crests.within_30 > 0.8, crests
        measured, _ = ring_wavelength(points, folded.faces, h, r0.min(), r0.max())
        assert abs(measured / lam - 1) < 0.10, (measured, lam)
    assert abs(_area_error(manifest)) < 0.03, manifest["metrics"]
    assert manifest["metrics"]["self_intersections"] == 0
