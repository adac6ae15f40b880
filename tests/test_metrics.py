"""Fold measurements on synthetic height fields over triangulated grids with known answers."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from foldgen import metrics as M
from foldgen.errors import MeshError
from foldgen.surface.topology import mesh_edges


def grid(nx, ny, lx=1.0, ly=1.0):
    """Flat (nx × ny)-quad grid in z = 0, diagonals alternating in a checkerboard, faces CCW."""
    x, y = np.meshgrid(np.linspace(0.0, lx, nx + 1), np.linspace(0.0, ly, ny + 1))
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(nx), np.arange(ny)))
    a = j * (nx + 1) + i
    b, c = a + 1, a + nx + 1
    d = c + 1
    alt = ((i + j) % 2 == 0)[:, None]
    first = np.where(alt, np.stack([a, b, d], 1), np.stack([a, b, c], 1))
    second = np.where(alt, np.stack([a, d, c], 1), np.stack([b, d, c], 1))
    return vertices, np.concatenate([first, second]).astype(np.int32)


def lifted(vertices, z):
    out = vertices.copy()
    out[:, 2] = z
    return out


def wave(vertices, wavelength, angle_deg, phase=0.7):
    """Heights cos(2π k·x / λ) with the wave vector at ``angle_deg`` (ridges at angle + 90)."""
    t = math.radians(angle_deg)
    along = vertices[:, 0] * math.cos(t) + vertices[:, 1] * math.sin(t)
    return np.cos(2.0 * math.pi * along / wavelength + phase)


@pytest.fixture(scope="module")
def grid128():
    return grid(128, 128)


# --------------------------------------------------------------------------- height field
def test_height_field_reproduces_linear_heights_exactly(grid128):
    v, f = grid128
    z = 0.3 * v[:, 0] - 0.2 * v[:, 1] + 0.1
    hf = M.height_field(v, f, lifted(v, z), resolution=101)
    assert hf.parameterisation == "plane"
    np.testing.assert_allclose(hf.axes, [[1, 0, 0], [0, 1, 0]], atol=1e-15)
    assert hf.shape == (101, 101) and hf.valid.all()
    np.testing.assert_allclose(hf.spacing, 0.01)
    np.testing.assert_allclose(hf.vertex_height, z, atol=1e-15)
    x0, x1, y0, y1 = hf.extent
    x, y = np.meshgrid(np.linspace(x0, x1, 101), np.linspace(y0, y1, 101))
    np.testing.assert_allclose(hf.height, 0.3 * x - 0.2 * y + 0.1, atol=1e-12)


def test_height_field_default_resolution_is_four_samples_per_edge():
    v, f = grid(32, 16, 2.0, 1.0)
    hf = M.height_field(v, f, v)
    edge = np.linalg.norm(np.diff(v[mesh_edges(f)[0]], axis=1)[:, 0], axis=1)
    # Mean edge over face corners counts interior edges twice, like the implementation.
    assert 0.6 * edge.mean() / 4 < hf.spacing < 1.2 * edge.mean() / 4
    assert hf.valid.all() and np.all(hf.height == 0.0)


def test_height_field_is_re_exported_from_its_own_module():
    from foldgen import _heightfield
    from foldgen.analysis import heightfield
    from foldgen.metrics import HeightField, height_field

    assert height_field is heightfield.height_field and HeightField is heightfield.HeightField
    assert _heightfield.height_field is height_field                 # the old private home
    assert M.MAX_GRID_PIXELS == heightfield.MAX_GRID_PIXELS == _heightfield.MAX_GRID_PIXELS
    assert {"HeightField", "height_field"} <= set(M.__all__)


def test_height_field_grid_is_capped(monkeypatch):
    from foldgen.analysis import heightfield

    v, f = grid(64, 64)
    # The cap is read where the grid is built (foldgen.metrics only re-exports it).
    monkeypatch.setattr(heightfield, "MAX_GRID_PIXELS", 100 * 100)
    hf = M.height_field(v, f, v)
    assert hf.height.size <= 100 * 100 and hf.height.size > 0.95 * 100 * 100


def test_height_field_tilted_plane_measures_in_plane_lengths():
    v, f = grid(96, 96)
    lam = 1.0 / 9.0
    h = 0.02 * wave(v, lam, 0.0)
    c, s = math.cos(0.6), math.sin(0.6)
    rot = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    base = v @ rot.T
    normal = rot @ np.array([0.0, 0.0, 1.0])
    folded = base + h[:, None] * normal
    hf = M.height_field(base, f, folded, resolution=256)
    np.testing.assert_allclose(hf.vertex_height, h, atol=1e-12)
    np.testing.assert_allclose(hf.axes[0], [1, 0, 0], atol=1e-12)   # world x kept in the plane
    assert M.FoldSpectrum(hf).dominant_wavelength() == pytest.approx(lam, rel=0.01)


def test_height_field_uv_on_a_cylinder_gives_world_lengths():
    nu, nv, radius, length, periods = 160, 40, 0.3, 1.0, 12
    v, f = grid(nu, nv, 1.0, 1.0)
    u, w = v[:, 0], v[:, 1]
    base = np.stack([radius * np.cos(2 * np.pi * u), radius * np.sin(2 * np.pi * u), length * w], 1)
    radial = np.stack([np.cos(2 * np.pi * u), np.sin(2 * np.pi * u), np.zeros_like(u)], 1)
    h = 0.01 * np.cos(2 * np.pi * periods * u)
    folded = base + h[:, None] * radial
    with pytest.raises(MeshError, match="pass uv="):
        M.height_field(base, f, folded)
    hf = M.height_field(base, f, folded, uv=v[:, :2], base_normals=radial, resolution=400)
    assert hf.parameterisation == "uv" and hf.axes is None
    # The u axis is scaled to the circumference, v to the length (up to the chordal polygon).
    # Extents are those of pixel centres: within one pixel of the scaled UV rectangle.
    assert hf.extent[1] - hf.extent[0] == pytest.approx(2 * np.pi * radius, rel=1e-3)
    assert hf.extent[3] - hf.extent[2] == pytest.approx(length, abs=hf.spacing)
    lam = 2 * np.pi * radius / periods
    spectrum = M.FoldSpectrum(hf)
    assert spectrum.dominant_wavelength() == pytest.approx(lam, rel=0.01)
    assert spectrum.dominant_wavelength([1.0, 0.0]) == pytest.approx(lam, rel=0.01)
    assert M.angle_difference(spectrum.ridge_direction()[0], 90.0) < 0.5
    # Per-corner UVs (what a seam needs) give the same grid as per-vertex ones.
    corner = M.height_field(base, f, folded, uv=v[:, :2][f], base_normals=radial, resolution=400)
    np.testing.assert_allclose(corner.height, hf.height, atol=1e-12)
    assert corner.vertex_coord is None


def test_world_frame_follows_in_plane_stretch():
    # A free sheet that also grew 1.3x along x: its folds have world wavelength λ but span
    # λ / 1.3 of the base.
    v, f = grid(96, 96)
    lam = 0.13
    folded = v * [1.3, 1.0, 1.0]
    folded[:, 2] = 0.02 * wave(folded, lam, 0.0)
    in_base = M.dominant_wavelength(v, f, folded, 0.0, resolution=256)
    in_world = M.dominant_wavelength(v, f, folded, 0.0, resolution=256, frame="world")
    assert in_base == pytest.approx(lam / 1.3, rel=0.01)
    assert in_world == pytest.approx(lam, rel=0.01)
    with pytest.raises(ValueError, match="needs a flat base"):
        M.height_field(v, f, folded, uv=v[:, :2], frame="world")


def test_height_field_refuses_bad_input(grid128):
    v, f = grid128
    with pytest.raises(MeshError, match=r"folded_vertices: expected 16641 rows"):
        M.height_field(v, f, v[:-1])
    bad = v.copy()
    bad[5, 1] = np.nan
    with pytest.raises(MeshError, match="NaN or inf at row 5"):
        M.height_field(bad, f, v)
    with pytest.raises(MeshError, match=r"indices in \[0, 16641\)"):
        M.height_field(v, f + 1, v)
    v2 = v.copy()
    v2[:, 0] = np.where(v[:, 0] > 0.5, 1.0 - v[:, 0], v[:, 0])   # the base folds onto itself
    with pytest.raises(MeshError, match="folds over itself"):
        M.height_field(v2, f, v2)


# --------------------------------------------------------------------------- wavelength
CASES = [(5.0, 0.0), (7.3, 30.0), (8.0, 45.0), (12.5, 117.0), (20.0, 90.0)]


@pytest.mark.parametrize("periods, angle", CASES)
def test_wavelength_of_clean_sinusoids(grid128, periods, angle):
    v, f = grid128
    lam = 1.0 / periods
    hf = M.height_field(v, f, lifted(v, wave(v, lam, angle)), resolution=256)
    spectrum = M.FoldSpectrum(hf)
    assert spectrum.dominant_wavelength() == pytest.approx(lam, rel=0.01)
    assert spectrum.dominant_wavelength(angle) == pytest.approx(lam, rel=0.005)
    assert M.angle_difference(spectrum.ridge_direction()[0], angle + 90.0) < 0.1


@pytest.mark.parametrize("periods, angle", CASES)
def test_wavelength_with_noise_and_sag(grid128, periods, angle):
    v, f = grid128
    rng = np.random.default_rng(int(periods * 10 + angle))
    lam = 1.0 / periods
    x, y = v[:, 0], v[:, 1]
    # Sag 5x (parabola) and 3x (Gaussian bump) the fold amplitude, noise 30 % of it.
    z = (wave(v, lam, angle) + 5.0 * ((x - 0.5) ** 2 + (y - 0.4) ** 2) * 4
         + 3.0 * np.exp(-((x - 0.3) ** 2 + (y - 0.6) ** 2) / 0.08)
         + 0.3 * rng.normal(size=len(v)))
    spectrum = M.FoldSpectrum(M.height_field(v, f, lifted(v, z), resolution=256))
    assert spectrum.dominant_wavelength() == pytest.approx(lam, rel=0.015)
    assert spectrum.dominant_wavelength(angle) == pytest.approx(lam, rel=0.01)
    assert M.angle_difference(spectrum.ridge_direction()[0], angle + 90.0) < 0.5


def test_wavelength_forty_periods_on_a_fine_grid():
    v, f = grid(160, 160)                          # 4 vertices a period along x
    lam = 1.0 / 40.0
    z = wave(v, lam, 45.0) + 10.0 * (v[:, 0] - 0.5) ** 2
    folded = lifted(v, z)
    assert M.dominant_wavelength(v, f, folded, resolution=400) == pytest.approx(lam, rel=0.005)
    assert M.dominant_wavelength(v, f, folded, [1.0, 1.0, 0.0], resolution=400) == pytest.approx(
        lam, rel=0.005)


def test_wavelength_on_a_rectangle_and_off_axis_profiles():
    v, f = grid(150, 45, 2.0, 0.6)
    lam = 0.075
    folded = lifted(v, wave(v, lam, 0.0))
    spectrum = M.FoldSpectrum(M.height_field(v, f, folded))
    assert spectrum.dominant_wavelength() == pytest.approx(lam, rel=0.01)
    assert spectrum.dominant_wavelength(0.0) == pytest.approx(lam, rel=0.005)
    # Profiles turned 30 degrees from the wave vector cross the ridges at λ / cos 30°.
    assert spectrum.dominant_wavelength(30.0) == pytest.approx(lam / math.cos(math.radians(30)),
                                                               rel=0.02)


def test_flat_and_pure_sag_have_no_wavelength(grid128):
    v, f = grid128
    flat, sag = v, lifted(v, 0.3 * (v[:, 0] - 0.5) ** 2 + 0.1 * v[:, 1])
    assert math.isnan(M.dominant_wavelength(v, f, flat, resolution=128))
    assert math.isnan(M.ridge_direction(v, f, sag, resolution=128))
    assert math.isnan(M.regularity(v, f, sag, resolution=128))


def test_ridge_direction_turns_with_the_mesh(grid128):
    v, f = grid128
    folded = lifted(v, 0.05 * wave(v, 0.1, 20.0))
    base_angle = M.ridge_direction(v, f, folded, resolution=256)
    assert M.angle_difference(base_angle, 110.0) < 0.1
    beta = math.radians(35.0)
    rot = np.array([[math.cos(beta), -math.sin(beta), 0], [math.sin(beta), math.cos(beta), 0],
                    [0, 0, 1]])
    turned = M.ridge_direction(v @ rot.T, f, folded @ rot.T, resolution=256)
    assert M.angle_difference(turned, base_angle + 35.0) < 0.3


def test_angle_difference_is_modulo_180():
    assert M.angle_difference(179.0, 1.0) == pytest.approx(2.0)
    assert M.angle_difference(10.0, 100.0) == pytest.approx(90.0)
    assert M.angle_difference(-30.0, 330.0) == pytest.approx(0.0)
    np.testing.assert_allclose(M.angle_difference(np.array([0.0, 45.0, 170.0]), 0.0),
                               [0.0, 45.0, 10.0])


# --------------------------------------------------------------------------- regularity
def random_waves(vertices, wavelength, spread, rng, count=200, angle_deg=20.0):
    """Sum of random-phase waves of wavelength ~λ; directions uniform (spread None) or Gaussian."""
    if spread is None:
        angle = rng.uniform(0.0, np.pi, count)
    else:
        angle = math.radians(angle_deg) + spread * rng.normal(size=count)
    k = (1.0 + 0.05 * rng.normal(size=count)) / wavelength
    phase = rng.uniform(0.0, 2 * np.pi, count)
    along = (vertices[:, :1] * np.cos(angle) + vertices[:, 1:2] * np.sin(angle)) * k
    return np.cos(2 * np.pi * along + phase).sum(axis=1) / math.sqrt(count)


def test_regularity_grows_from_blobs_to_straight_ridges(grid128):
    v, f = grid128
    lam = 1.0 / 16.0
    rng = np.random.default_rng(7)
    values, saturated = [], []
    for spread in (None, 0.5, 0.2, 0.08):
        spectrum = M.FoldSpectrum(M.height_field(v, f, lifted(v, random_waves(v, lam, spread, rng)),
                                                 resolution=300))
        values.append(spectrum.regularity())
        saturated.append(spectrum.coherence_length()[1])
    straight = M.FoldSpectrum(M.height_field(v, f, lifted(v, wave(v, lam, 20.0)), resolution=300))
    values.append(straight.regularity())
    saturated.append(straight.coherence_length()[1])
    assert np.all(np.diff(values) > 0), values
    assert values[0] < 0.45                       # blobs: ~0.26 for an isotropic ring
    assert 0.6 < values[2] < 1.8                  # Gaussian spread σ: ~0.225 / σ = 1.1
    assert saturated == [False, False, False, False, True]
    assert values[-1] > 4.0                       # ~0.4 of the domain over λ (16 periods)


def test_regularity_ignores_isotropic_noise(grid128):
    v, f = grid128
    rng = np.random.default_rng(3)
    lam = 1.0 / 16.0
    clean = M.regularity(v, f, lifted(v, random_waves(v, lam, 0.2, rng)), resolution=300)
    rng = np.random.default_rng(3)
    noisy_z = random_waves(v, lam, 0.2, rng) + 0.3 * rng.normal(size=len(v))
    noisy = M.regularity(v, f, lifted(v, noisy_z), resolution=300)
    assert noisy == pytest.approx(clean, rel=0.25)


# --------------------------------------------------------------------------- area, residual
def test_area_gain_and_expected_area_gain_are_exact_for_affine_stretch():
    v, f = grid(10, 7, 1.0, 0.7)
    stretched = v * [1.5, 1.0, 1.0]
    assert M.area_gain(v, stretched, f) == pytest.approx(1.5, rel=1e-12)
    edges, _ = mesh_edges(f)
    rest = np.linalg.norm(stretched[edges[:, 0]] - stretched[edges[:, 1]], axis=1)
    assert M.expected_area_gain(v, f, rest) == pytest.approx(1.5, rel=1e-12)
    base_len = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    assert M.expected_area_gain(v, f, 1.2 * base_len) == pytest.approx(1.44, rel=1e-12)
    broken = base_len.copy()
    broken[0] = 10.0                              # violates the triangle inequality: 0 area
    assert M.expected_area_gain(v, f, broken) < 1.0
    with pytest.raises(MeshError, match=r"expected shape \(%d,\)" % len(edges)):
        M.expected_area_gain(v, f, base_len[:-1])


def test_attainable_area_gain_holds_pinned_and_rigid_edges():
    from foldgen.analysis import metrics as AM

    # one right triangle (legs 1): rest lengths x1.5; the leg (0, 1) pinned at both ends
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    f = np.array([[0, 1, 2]])
    edges, _ = mesh_edges(f)
    base_len = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    rest = 1.5 * base_len
    fixed = np.array([True, True, False])
    held = AM.held_edge_length(f, v, fixed)
    leg = [i for i, e in enumerate(edges) if set(e) == {0, 1}]
    assert np.isfinite(held).sum() == 1 and held[leg[0]] == pytest.approx(1.0)
    # Heron by hand: sides 1 (held), 1.5, 1.5*sqrt(2); area = 1/2 * base * height
    a, b, c = 1.0, 1.5, 1.5 * math.sqrt(2.0)
    s_ = (a + b + c) / 2
    want = math.sqrt(s_ * (s_ - a) * (s_ - b) * (s_ - c)) / 0.5
    assert AM.attainable_area_gain(v, f, rest, held) == pytest.approx(want, rel=1e-12)
    assert M.expected_area_gain(v, f, rest) == pytest.approx(2.25, rel=1e-12)
    assert want < 2.25
    # every vertex pinned: nothing can grow
    all_held = AM.held_edge_length(f, v, np.ones(3, bool))
    assert AM.attainable_area_gain(v, f, rest, all_held) == pytest.approx(1.0, rel=1e-12)
    # a rigid body holds its inner edges at their folded (= base) lengths, not others
    g, gf = grid(4, 4, 1.0, 1.0)
    moved = g + [0.2, -0.1, 0.3]
    body = [np.flatnonzero((g[:, 0] < 0.3) & (g[:, 1] < 0.3))]
    held = AM.held_edge_length(gf, moved, rigid_groups=body)
    ge, _ = mesh_edges(gf)
    inside = np.isin(ge, body[0]).all(axis=1)
    assert inside.sum() > 0 and np.array_equal(np.isfinite(held), inside)
    glen = np.linalg.norm(g[ge[:, 0]] - g[ge[:, 1]], axis=1)
    np.testing.assert_allclose(held[inside], glen[inside], rtol=1e-12)
    # nothing held: the attainable gain is the expected one
    free = AM.held_edge_length(gf, moved, np.zeros(len(g), bool))
    assert AM.attainable_area_gain(g, gf, 1.3 * glen, free) == pytest.approx(
        M.expected_area_gain(g, gf, 1.3 * glen), rel=1e-12)
    with pytest.raises(MeshError, match="edge_held_length"):
        AM.attainable_area_gain(g, gf, glen, free[:-1])


def test_residual_is_the_largest_free_force_over_the_scale():
    force = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 10.0], [1.0, 0.0, 0.0]])
    free = np.array([True, False, True])
    assert M.residual(force, free, stiffness=2.0, edge_length=0.5) == pytest.approx(5.0)
    assert M.residual(force, np.zeros(3, bool), 2.0, 0.5) == 0.0
    with pytest.raises(ValueError, match="stiffness and edge_length > 0"):
        M.residual(force, free, 0.0, 0.5)
    with pytest.raises(ValueError, match="free_mask"):
        M.residual(force, free[:2], 1.0, 1.0)


# --------------------------------------------------------------------------- self-intersections
TRI = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def two(t1, t2, share=False):
    vertices = np.concatenate([t1, t2])
    faces = np.array([[0, 1, 2], [0, 4, 5]] if share else [[0, 1, 2], [3, 4, 5]])
    return vertices, faces


def test_self_intersections_of_triangle_pairs():
    crossing = np.array([[0.2, 0.2, -0.5], [0.3, 0.2, 0.5], [0.25, 0.9, 0.5]])
    assert M.self_intersections(*two(TRI, crossing)) == 1
    assert M.self_intersections(*two(TRI, crossing + [5.0, 0.0, 0.0])) == 0
    assert M.self_intersections(*two(TRI, TRI + [0.0, 0.0, 1e-6])) == 0          # parallel, apart
    # Shared vertex, even though the second triangle dips through the first: adjacent, ignored.
    fan = np.array([[0.0, 0.0, 0.0], [0.5, 0.3, -0.5], [0.3, 0.5, 0.5]])
    assert M.self_intersections(*two(TRI, fan, share=True)) == 0
    # Coplanar: overlapping counts, meeting along an edge does not.
    assert M.self_intersections(*two(TRI, TRI * 0.5 + [0.1, 0.1, 0.0])) == 1
    beside = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.5, 0.5, 0.0]])
    assert M.self_intersections(*two(TRI, beside)) == 0
    # A vertex resting on the other's face is contact, not intersection.
    resting = np.array([[0.2, 0.2, 0.0], [0.3, 0.2, 0.5], [0.25, 0.9, 0.5]])
    assert M.self_intersections(*two(TRI, resting)) == 0


def test_created_pairs_leave_out_crossings_of_the_rest_mesh():
    from foldgen.analysis.intersect import created_intersecting_pairs
    from foldgen.analysis.variant import measure_material

    crossing = np.array([[0.2, 0.2, -0.5], [0.3, 0.2, 0.5], [0.25, 0.9, 0.5]])
    # Two crossing pairs at rest (A–B, C–D), far apart; the "fold" pulls C–D apart and pushes
    # E through F: one pair kept, one gone, one created.
    parts = [TRI, crossing, TRI + [5, 0, 0], crossing + [5, 0, 0], TRI + [10, 0, 0],
             crossing + [10, 0, 2.0]]
    rest = np.concatenate(parts)
    faces = np.arange(18, dtype=np.int64).reshape(6, 3)
    moved = rest.copy()
    moved[9:12] += [0.0, 0.0, 2.0]            # D leaves C
    moved[15:18] -= [0.0, 0.0, 2.0]           # F comes through E
    assert M.self_intersections(rest, faces) == 2 and M.self_intersections(moved, faces) == 2
    pairs, base = created_intersecting_pairs(rest, moved, faces)
    assert base == 2 and pairs.tolist() == [[4, 5]]
    # nothing crossing after the move (every second part lifted): nothing created, and the
    # rest is not searched
    apart = rest + np.tile(np.repeat([[0, 0, 0], [0, 0, 3.0]], 3, axis=0), (3, 1))
    assert M.self_intersections(apart, faces) == 0
    assert created_intersecting_pairs(rest, apart, faces)[0].shape == (0, 2)
    # the manifest's entries beside the total
    from foldgen.surface.topology import mesh_edges

    edges = mesh_edges(faces)[0]
    rest_length = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)
    m = measure_material(rest, faces, moved, None, 0.1, rest_length)
    assert (m["self_intersections"], m["self_intersections_base"],
            m["self_intersections_created"]) == (2, 2, 1)


def test_self_intersections_match_a_brute_force_segment_test():
    rng = np.random.default_rng(11)
    m = 250
    centre = rng.uniform(0.0, 1.0, (m, 3))
    vertices = (centre[:, None, :] + rng.normal(0.0, 0.08, (m, 3, 3))).reshape(-1, 3)
    faces = np.arange(3 * m).reshape(m, 3)
    tri = vertices[faces]
    i, j = np.triu_indices(m, 1)

    def segment_hits(p, q, a, b, c):
        n = np.cross(b - a, c - a)
        dp, dq = ((p - a) * n).sum(1), ((q - a) * n).sum(1)
        x = p + (dp / (dp - dq))[:, None] * (q - p)
        inside = [(np.cross(e1 - e0, x - e0) * n).sum(1) > 0
                  for e0, e1 in ((a, b), (b, c), (c, a))]
        return (dp * dq < 0) & inside[0] & inside[1] & inside[2]

    hit = np.zeros(len(i), dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        for k in range(3):
            hit |= segment_hits(tri[i, k], tri[i, (k + 1) % 3], tri[j, 0], tri[j, 1], tri[j, 2])
            hit |= segment_hits(tri[j, k], tri[j, (k + 1) % 3], tri[i, 0], tri[i, 1], tri[i, 2])
    expected = np.stack([i[hit], j[hit]], 1)
    assert len(expected) > 50
    np.testing.assert_array_equal(M.intersecting_pairs(vertices, faces), expected)
    # Invariant under translation and scale.
    assert M.self_intersections(vertices * 3.0 + 100.0, faces) == len(expected)


def test_self_intersections_of_sheets(grid128):
    v, f = grid128
    assert M.self_intersections(v, f) == 0
    assert M.self_intersections(lifted(v, 0.05 * wave(v, 0.1, 30.0) * wave(v, 0.2, 100.0)), f) == 0
    # A strip folded back over itself and pushed through its first half.
    sv, sf = grid(80, 20, 2.0, 1.0)
    s = sv[:, 0]
    u = np.clip(s - 1.0, 0.0, None)
    strip = np.stack([np.where(s <= 1.0, s, 1.0 - 0.7 * u), sv[:, 1],
                      0.3 * np.sin(np.pi * u) - 0.25 * u], axis=1)
    pairs = M.intersecting_pairs(strip, sf)
    assert len(pairs) > 20
    # Every hit joins the flat half (z = 0) and the returning half where it crosses z = 0.
    flat = np.abs(strip[sf][:, :, 2]).max(axis=1) < 1e-12
    assert np.all(flat[pairs].sum(axis=1) == 1)
    returning = np.where(flat[pairs[:, 0]], pairs[:, 1], pairs[:, 0])
    crossing_u = 0.77612   # root of 0.3 sin(πu) = 0.25 u
    x_cross = strip[sf[returning]][:, :, 0].mean(axis=1)
    assert np.all(np.abs(x_cross - (1 - 0.7 * crossing_u)) < 0.02)


@pytest.mark.slow
def test_self_intersections_on_200k_triangles_is_fast():
    import time
    v, f = grid(316, 316)
    folded = lifted(v, 0.02 * wave(v, 0.05, 30.0) * wave(v, 0.13, 100.0))
    start = time.perf_counter()
    assert M.self_intersections(folded, f) == 0
    assert time.perf_counter() - start < 10.0


# --------------------------------------------------------------------------- summary
def test_fold_metrics_is_json_ready_and_consistent(grid128):
    v, f = grid128
    lam = 0.08
    folded = lifted(v, 0.02 * wave(v, lam, 30.0) - 0.1 * (v[:, 0] - 0.5) ** 2)
    edges, _ = mesh_edges(f)
    rest = 1.1 * np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    out = M.fold_metrics(v, f, folded, expected_direction=[math.cos(math.radians(30)),
                                                            math.sin(math.radians(30)), 0.0],
                         requested_wavelength=0.085, edge_rest_length=rest, resolution=300)
    json.dumps(out, allow_nan=False)
    assert out["wavelength_method"] == "profile"
    assert out["wavelength"] == pytest.approx(lam, rel=0.005)
    assert out["wavelength_error"] == pytest.approx(lam / 0.085 - 1.0, abs=0.005)
    assert out["expected_ridge_direction_deg"] == pytest.approx(120.0)
    assert out["ridge_direction_error_deg"] < 0.2
    assert out["ridge_anisotropy"] > 0.95
    assert out["expected_area_gain"] == pytest.approx(1.21, rel=1e-9)
    assert out["area_gain"] > 1.0
    assert out["self_intersections"] == 0
    assert out["regularity_saturated"] is True
    flat = M.fold_metrics(v, f, v, expected_direction=0.0, requested_wavelength=0.05,
                          resolution=128)
    json.dumps(flat, allow_nan=False)
    assert flat["wavelength"] is None and flat["wavelength_error"] is None
    assert flat["ridge_direction_error_deg"] is None and flat["area_gain"] == pytest.approx(1.0)


def test_uv_growth_direction_maps_turning_growth_to_one_chart_axis():
    from foldgen.surface.primitives import cylinder, torus

    t = torus(edge_length=0.05, major_radius=0.3, minor_radius=0.08)
    v = t.vertices
    around = np.c_[-v[:, 1], v[:, 0], 0 * v[:, 0]]
    around /= np.linalg.norm(around, axis=1, keepdims=True)
    assert abs(np.mean(around, axis=0)).max() < 1e-6          # no 3D mean axis at all
    d = M.uv_growth_direction(v, t.faces, t.corner_uv, around)

    def chart_axis_of(points, faces, corner_uv, coordinate):
        # the chart axis along which ``coordinate`` (per vertex) changes most, per face
        val = coordinate[faces]
        du = [np.abs(np.corrcoef(corner_uv[:, :, k].ravel(), val.ravel())[0, 1]) for k in (0, 1)]
        return int(np.argmax(du))

    angle = np.arctan2(v[:, 1], v[:, 0])
    k_t = chart_axis_of(v, t.faces, t.corner_uv, angle)
    assert abs(d[k_t]) > 0.999, d              # along the chart axis that goes round the ring
    c = cylinder(edge_length=0.05, radius=0.12, height=0.4)
    axial = np.tile([0.0, 0.0, 1.0], (len(c.vertices), 1))
    dc = M.uv_growth_direction(c.vertices, c.faces, c.corner_uv, axial)
    k_c = chart_axis_of(c.vertices, c.faces, c.corner_uv, c.vertices[:, 2])
    assert abs(dc[k_c]) > 0.999, dc            # along the chart axis that goes up the cylinder
    # isotropic growth (zero directions) has no axis
    assert M.uv_growth_direction(v, t.faces, t.corner_uv, np.zeros_like(v)) is None


def _sheets(offsets):
    """The grid of :func:`grid` in z = 0 (1 m, 6 × 6 quads) and one vertical sheet (x from 0.1 to
    0.9, z from −0.3 to 0.3, 4 × 3 quads: no vertex on the floor) at each y of ``offsets``: (vertices, faces, first face
    of each vertical sheet)."""
    v, f = grid(6, 6)
    parts, faces, starts = [v], [f], []
    n = len(v)
    for y in offsets:
        w, g = grid(4, 3, 0.8, 0.6)
        w = np.stack([w[:, 0] + 0.1, np.full(len(w), y), w[:, 1] - 0.3], axis=1)
        starts.append(sum(len(x) for x in faces))
        parts.append(w)
        faces.append(g + n)
        n += len(w)
    return np.concatenate(parts), np.concatenate(faces), starts


def test_intersection_curves_follow_each_crossing_line():
    from foldgen.analysis.intersect import intersecting_pairs, intersection_curves

    v, f, starts = _sheets([0.43, 0.79])
    pairs = intersecting_pairs(v, f)
    assert len(pairs) >= 8                  # each vertical sheet cuts several floor faces
    labels = intersection_curves(pairs, f)
    # two crossing lines, one per vertical sheet, numbered in the order of their first pair
    sheet = (pairs.max(axis=1) >= starts[1]).astype(int)
    assert labels.max() == 1 and labels[0] == 0
    assert (labels == sheet[0] ^ sheet).all() or (labels == sheet).all()
    # a single line is one curve whatever its length; nothing gives nothing
    one = intersecting_pairs(*_sheets([0.43])[:2])
    assert (intersection_curves(one, _sheets([0.43])[1]) == 0).all()
    assert intersection_curves(np.zeros((0, 2), int), f).shape == (0,)


def test_new_curve_pairs_leave_a_moved_input_crossing_out():
    from foldgen.analysis.intersect import (created_intersecting_pairs, intersecting_pairs,
                                            new_curve_pairs)

    # at rest one vertical sheet crosses the floor at y = 0.43; the "solve" slides it to 0.53
    # (onto the next row of floor faces) and pushes a second sheet, clear of the floor at
    # rest, through it
    rest, f, starts = _sheets([0.43, 0.79])
    rest[f[starts[1]:].ravel()] += [0.0, 0.0, 0.5]          # the second sheet above the floor
    moved = rest.copy()
    first = np.unique(f[starts[0]:starts[1]])
    second = np.unique(f[starts[1]:])
    moved[first] += [0.0, 0.1, 0.0]
    moved[second] -= [0.0, 0.0, 0.5]
    r_pairs, m_pairs = intersecting_pairs(rest, f), intersecting_pairs(moved, f)
    created, base = created_intersecting_pairs(rest, moved, f)
    new, curves = new_curve_pairs(m_pairs, r_pairs, f)
    on_second = m_pairs.max(axis=1) >= starts[1]
    # pairs not crossing at rest include the slid line's new pairs ...
    assert base == len(r_pairs) > 0 and len(created) > on_second.sum() > 0
    # ... but the curves of the solve's own are only the second sheet's
    assert curves == 1 and sorted(map(tuple, new)) == sorted(map(tuple, m_pairs[on_second]))
    # with nothing crossing at rest every pair is new; the guard against a vacuous pass
    assert new_curve_pairs(m_pairs, np.zeros((0, 2), int), f)[0].shape == m_pairs.shape
