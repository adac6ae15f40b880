"""Self-contact energy: the potential of its forces (fast)."""
import numpy as np
import pytest

from foldgen.solver.self_contact import SelfContact

from reference_forces import grid_mesh


def _two_sheets(gap, n=5, shift=(0.013, 0.007)):
    """Two parallel (n-1)²-cell grids of edge 0.05, ``gap`` apart (one mesh, two components)."""
    v, f = grid_mesh(n, n, size=(0.2, 0.2))
    top = v + [shift[0], shift[1], gap]
    return np.vstack([v, top]), np.vstack([f, f + len(v)]).astype(np.int32)


def _fd_check(sc, x, rng, picks=10, eps=1e-7):
    """Central differences of ``sc.energy`` against ``sc.force`` at ``picks`` random vertices
    and at every vertex the force is largest on."""
    force = sc.force(x)
    assert sc.active > 0 and np.abs(force).max() > 1e-3        # the layer is engaged
    e0 = sc.energy(x)
    assert e0 > 0
    e1, f1 = sc.energy_and_force(x)
    assert e1 == e0
    np.testing.assert_array_equal(f1, force)
    builds = sc.builds
    strong = np.argsort(-np.abs(force).sum(axis=1))[:4]
    for i in np.unique(np.concatenate([strong, rng.choice(len(x), picks, replace=False)])):
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, c] += eps
            xm[i, c] -= eps
            fd = -(sc.energy(xp) - sc.energy(xm)) / (2 * eps)
            assert force[i, c] == pytest.approx(fd, rel=1e-5, abs=1e-6 * np.abs(force).max())
    assert sc.builds == builds                                  # one pair list throughout


def test_energy_is_the_potential_of_the_force():
    v, f = _two_sheets(gap=0.018)
    rng = np.random.default_rng(3)
    x = v + rng.normal(scale=0.003, size=v.shape)
    sc = SelfContact(v, f, stiffness=5.0, thickness=0.5)
    _fd_check(sc, x, rng)


def test_energy_is_zero_when_nothing_is_within_the_thickness():
    v, f = _two_sheets(gap=0.2)
    sc = SelfContact(v, f, stiffness=5.0, thickness=0.5)
    assert sc.energy(v) == 0.0 and sc.active == 0
    e, force = sc.energy_and_force(v)
    assert e == 0.0 and np.all(force == 0.0)
    flat, ff = grid_mesh(15, 15, size=(0.7, 0.7))
    rest = SelfContact(flat, ff, stiffness=5.0, thickness=0.5)
    assert rest.energy(flat) == 0.0 and rest.active == 0


def test_energy_and_force_adds_to_out():
    v, f = _two_sheets(gap=0.018)
    sc = SelfContact(v, f, stiffness=5.0, thickness=0.5)
    out = np.ones((len(v), 3))
    e, same = sc.energy_and_force(v, out)
    assert same is out and e == sc.energy(v) > 0
    np.testing.assert_allclose(out - 1.0, sc.force(v), rtol=0, atol=1e-15)
