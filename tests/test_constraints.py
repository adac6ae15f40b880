"""Pins, axis/plane sliders and rigid regions of foldgen.solver.constraints."""
import numpy as np
import pytest
from scipy.spatial.distance import pdist
from scipy.spatial.transform import Rotation

from foldgen.errors import FoldgenError, RecipeError
from foldgen.solver.constraints import (Constraints, ConstraintSpec, apply_constraints,
                                        kabsch)


def _mask(n, idx):
    m = np.zeros(n, dtype=bool)
    m[idx] = True
    return m


@pytest.fixture
def rest():
    return np.random.default_rng(0).normal(size=(200, 3))


def test_pins_hold_bit_for_bit_and_inputs_are_not_mutated(rest):
    rng = np.random.default_rng(1)
    specs = [ConstraintSpec("pin", _mask(200, np.arange(0, 200, 7)))]
    c = Constraints(rest, specs)
    pos = rest + rng.normal(size=rest.shape)
    pos_copy = pos.copy()
    rest_copy = rest.copy()
    out = c.apply(pos)
    pinned = specs[0].vertex_mask
    assert out is not pos
    assert np.array_equal(out[pinned], rest[pinned])          # bit-equal
    assert np.array_equal(out[~pinned], pos[~pinned])         # others untouched
    assert np.array_equal(pos, pos_copy) and np.array_equal(rest, rest_copy)
    assert np.array_equal(c.fixed_mask, pinned)
    dx = rng.normal(size=rest.shape)
    pdx = c.project_displacement(dx)
    assert np.all(pdx[pinned] == 0.0) and np.array_equal(pdx[~pinned], dx[~pinned])
    # rest positions were copied: changing the caller's array later changes nothing
    rest[:] = 0.0
    assert np.array_equal(c.apply(pos)[pinned], rest_copy[pinned])


def test_axis_and_plane_projections_are_exact(rest):
    rng = np.random.default_rng(2)
    axis = np.array([1.0, 2.0, -2.0])            # length 3
    normal = np.array([0.0, 3.0, 4.0])           # length 5
    a_idx, p_idx = np.arange(0, 50), np.arange(50, 100)
    c = Constraints(rest, [ConstraintSpec("axis", _mask(200, a_idx), axis=axis),
                           ConstraintSpec("plane", _mask(200, p_idx), normal=normal)])
    a = axis / 3.0
    m = normal / 5.0
    dx = rng.normal(size=rest.shape)
    pdx = c.project_displacement(dx)
    np.testing.assert_allclose(pdx[a_idx], (dx[a_idx] @ a)[:, None] * a, rtol=0, atol=1e-15)
    np.testing.assert_allclose(pdx[p_idx], dx[p_idx] - (dx[p_idx] @ m)[:, None] * m,
                               rtol=0, atol=1e-15)
    assert np.abs(pdx[p_idx] @ m).max() < 1e-15
    assert np.abs(np.cross(pdx[a_idx], a)).max() < 1e-15
    # idempotent, and project_velocity is the same map
    np.testing.assert_allclose(c.project_displacement(pdx), pdx, rtol=0, atol=1e-15)
    assert np.array_equal(c.project_velocity(dx), pdx)

    pos = rest + rng.normal(size=rest.shape)
    out = c.apply(pos)
    rel_a = out[a_idx] - rest[a_idx]
    assert np.abs(np.cross(rel_a, a)).max() < 1e-14            # on the line through rest
    np.testing.assert_allclose(rel_a @ a, (pos[a_idx] - rest[a_idx]) @ a, atol=1e-14)
    assert np.abs((out[p_idx] - rest[p_idx]) @ m).max() < 1e-14  # on the plane through rest
    # the plane projection moves only along the normal
    shift = out[p_idx] - pos[p_idx]
    assert np.abs(np.cross(shift, m)).max() < 1e-14
    np.testing.assert_allclose(c.apply(out), out, rtol=0, atol=1e-14)


def test_composition_is_projection_onto_intersection(rest):
    rng = np.random.default_rng(3)
    n = 200
    both = _mask(n, [0, 1, 2])
    z_axis = np.array([0.0, 0.0, 2.0])
    specs = [
        ConstraintSpec("axis", both, axis=z_axis, name="z slider"),          # axis in plane
        ConstraintSpec("plane", both, normal=[1.0, 0.0, 0.0]),
        ConstraintSpec("plane", _mask(n, [10]), normal=[1.0, 0.0, 0.0]),     # two planes
        ConstraintSpec("plane", _mask(n, [10]), normal=[0.0, 1.0, 1.0]),
        ConstraintSpec("axis", _mask(n, [20]), axis=[1.0, 1.0, 0.0]),       # oblique: fixed
        ConstraintSpec("plane", _mask(n, [20]), normal=[1.0, 0.0, 0.0]),
    ]
    c = Constraints(rest, specs)
    dx = rng.normal(size=rest.shape)
    pdx = c.project_displacement(dx)
    np.testing.assert_allclose(pdx[:3], np.c_[np.zeros(3), np.zeros(3), dx[:3, 2]], atol=1e-15)
    line = np.cross([1.0, 0.0, 0.0], [0.0, 1.0, 1.0]) / np.sqrt(2.0)
    np.testing.assert_allclose(pdx[10], (dx[10] @ line) * line, atol=1e-14)
    assert c.fixed_mask[20] and not c.fixed_mask[10] and not c.fixed_mask[0]
    assert np.all(pdx[20] == 0.0)
    np.testing.assert_allclose(c.project_displacement(pdx), pdx, atol=1e-15)
    out = c.apply(rest + rng.normal(size=rest.shape))
    assert np.array_equal(out[20], rest[20])
    np.testing.assert_allclose(out[:3, :2], rest[:3, :2], atol=1e-15)
    rel = out[10] - rest[10]
    np.testing.assert_allclose(rel, (rel @ line) * line, atol=1e-14)


def test_kabsch_recovers_a_known_rotation_and_never_reflects():
    rng = np.random.default_rng(4)
    src = rng.normal(size=(30, 3))
    rot = Rotation.from_rotvec([0.3, -1.2, 0.7]).as_matrix()
    shift = np.array([1.0, -2.0, 0.5])
    r, cs, ct = kabsch(src, src @ rot.T + shift)
    np.testing.assert_allclose(r, rot, atol=1e-12)
    np.testing.assert_allclose(ct - r @ cs, shift, atol=1e-12)
    mirrored = src * np.array([1.0, 1.0, -1.0])
    r2, _, _ = kabsch(src, mirrored)
    assert np.linalg.det(r2) == pytest.approx(1.0, abs=1e-12)


def test_rigid_region_snaps_to_a_rigid_copy_of_its_rest_shape(rest):
    rng = np.random.default_rng(5)
    region = np.arange(30, 90)
    c = Constraints(rest, [ConstraintSpec("rigid", _mask(200, region), name="handle")])
    assert len(c.rigid_groups) == 1 and np.array_equal(c.rigid_groups[0], region)
    rot = Rotation.from_rotvec([0.9, 0.2, -0.4]).as_matrix()
    moved = rest @ rot.T + np.array([0.2, 0.3, -1.0])
    noisy = moved + 1e-3 * rng.normal(size=rest.shape)
    out = c.apply(noisy)
    np.testing.assert_allclose(pdist(out[region]), pdist(rest[region]), rtol=0, atol=1e-12)
    assert np.abs(out[region] - moved[region]).max() < 3e-3     # the fitted motion
    others = np.setdiff1d(np.arange(200), region)
    assert np.array_equal(out[others], noisy[others])
    np.testing.assert_allclose(apply_constraints(noisy, rest, c.specs), out, atol=0)


def test_rigid_selection_splits_into_connected_components():
    # two separate strips of triangles, one rigid selection covering both
    xy = np.array([[x, y, 0.0] for x in range(4) for y in range(2)], dtype=float)
    rest = np.vstack([xy, xy + [10.0, 0.0, 0.0]])
    quads = [(2 * i, 2 * i + 2, 2 * i + 3, 2 * i + 1) for i in range(3)]
    tri = [(a, b, c) for a, b, c, d in quads] + [(a, c, d) for a, b, c, d in quads]
    faces = np.array(tri + [tuple(np.array(t) + 8) for t in tri])
    spec = ConstraintSpec("rigid", np.ones(16, dtype=bool))
    c = Constraints(rest, [spec], faces=faces)
    assert sorted(len(g) for g in c.rigid_groups) == [8, 8]
    r1 = Rotation.from_rotvec([0.0, 0.0, 0.5]).as_matrix()
    r2 = Rotation.from_rotvec([0.4, 0.0, 0.0]).as_matrix()
    target = np.vstack([rest[:8] @ r1.T, rest[8:] @ r2.T + 1.0])
    np.testing.assert_allclose(c.apply(target), target, atol=1e-12)
    # without faces it is one body, and the same motion is not rigid as a whole
    one = Constraints(rest, [spec])
    assert len(one.rigid_groups) == 1
    out = one.apply(target)
    np.testing.assert_allclose(pdist(out), pdist(rest), atol=1e-12)


def test_rigid_displacement_projection_keeps_only_rigid_motion(rest):
    rng = np.random.default_rng(6)
    region = np.arange(100, 160)
    c = Constraints(rest, [ConstraintSpec("rigid", _mask(200, region))])
    v, w = np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.1, -0.3])
    centroid = rest[region].mean(axis=0)
    rigid_dx = np.zeros_like(rest)
    rigid_dx[region] = v + np.cross(w, rest[region] - centroid)
    np.testing.assert_allclose(c.project_displacement(rigid_dx, positions=rest), rigid_dx,
                               atol=1e-13)
    dx = rng.normal(size=rest.shape)
    out = c.project_displacement(dx, positions=rest)
    # the projection is orthogonal: the residual is orthogonal to every rigid motion
    resid = (dx - out)[region]
    r = rest[region] - centroid
    assert np.abs(resid.sum(axis=0)).max() < 1e-12
    assert np.abs(np.cross(r, resid).sum(axis=0)).max() < 1e-12
    assert np.array_equal(c.project_displacement(dx)[region], dx[region])   # no positions


@pytest.mark.parametrize("spec, words", [
    (ConstraintSpec("axis", _mask(5, [1]), axis=[0.0, 0.0, 0.0], name="rail"),
     ["constraint[1]", "'rail'", "axis", "non-zero length"]),
    (ConstraintSpec("pin", np.zeros(5, dtype=bool), name="top"),
     ["constraint[1]", "'top'", "empty", "5 vertices"]),
    (ConstraintSpec("plane", _mask(5, [1])), ["constraint[1]", "normal", "none"]),
    (ConstraintSpec("glue", _mask(5, [1])), ["constraint[1]", "'glue'", "pin"]),
    (ConstraintSpec("pin", np.ones(4, dtype=bool)), ["constraint[1]", "(5,) bool", "(4,)"]),
])
def test_errors_name_the_constraint_and_what_was_expected(spec, words):
    rest = np.zeros((5, 3))
    ok = ConstraintSpec("pin", _mask(5, [0]))
    with pytest.raises(RecipeError) as info:
        Constraints(rest, [ok, spec])
    assert isinstance(info.value, FoldgenError)
    for word in words:
        assert word in str(info.value)
