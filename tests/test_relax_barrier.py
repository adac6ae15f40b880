"""FIRE at the self-contact barrier's vertices (relax.BARRIER_TENSOR, fast).

The barrier stiffens a vertex along its pairs' normals only; FIRE's per-vertex mass is one
number, so with the barrier in it a vertex pressed into a contact moved as slowly along the
contact, where only the membrane resists. relax.barrier_drive gives FIRE M_i⁻¹ F_i there,
M_i = (m_i − b_i) I + B_i: the barrier's stiffness along its normals, the mass without it
across them. Checked: that acceleration, the isotropic limit (a pair at a corner or an end,
whose tensor is b I), and the identity where no pair is within the barrier.
"""
from types import SimpleNamespace

import numpy as np
import pytest

from foldgen.solver import relax


def _layer(n, diag, tensor):
    return SimpleNamespace(barrier=True, barrier_vertices=int(np.count_nonzero(diag)),
                           barrier_diag=np.asarray(diag, float),
                           barrier_tensor=np.asarray(tensor, float))


def test_along_the_contact_a_vertex_moves_at_its_membrane_rate():
    n = 3
    b = 1e4                                   # the barrier's stiffness on vertex 1, along z
    diag = np.array([0.0, b, 0.0])
    tensor = np.zeros((n, 6))
    tensor[1, 2] = b
    m = np.array([2.0, 2.0 + b, 3.0])         # the FIRE masses with the barrier in them
    force = np.array([[1.0, 2.0, 3.0], [5.0, -4.0, 7.0], [0.5, 0.5, 0.5]])
    drive = relax.barrier_drive(_layer(n, diag, tensor), force, 1.0 / m)
    accel = drive / m[:, None]
    assert np.array_equal(drive[[0, 2]], force[[0, 2]])          # no barrier: as before
    # across the normal at the membrane's rate (m − b = 2), along it at the full mass
    assert accel[1] == pytest.approx([5.0 / 2.0, -4.0 / 2.0, 7.0 / (2.0 + b)])
    # before (BARRIER_TENSOR False): the full mass in every direction, 5,000× slower across
    assert (accel[1, :2] / (force[1, :2] / m[1])) == pytest.approx([(2.0 + b) / 2.0] * 2)


def test_an_isotropic_tensor_is_the_scalar_mass():
    # a pair whose closest point is a corner or an end: the barrier weighs b I (its distance
    # curves by 1/d across the normal), and the drive is the force itself
    b = 3e3
    diag = np.array([b, 0.0])
    tensor = np.array([[b, b, b, 0.0, 0.0, 0.0], [0, 0, 0, 0, 0, 0]])
    m = np.array([1.5 + b, 1.0])
    force = np.array([[1.0, -2.0, 0.5], [3.0, 1.0, 2.0]])
    drive = relax.barrier_drive(_layer(2, diag, tensor), force, 1.0 / m)
    assert drive == pytest.approx(force, rel=1e-12)


def test_a_tilted_normal():
    b = 500.0
    nrm = np.array([1.0, 2.0, 2.0]) / 3.0
    t = b * np.outer(nrm, nrm)
    tensor = np.array([[t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2]]])
    m = np.array([4.0 + b])
    force = np.array([[0.3, -1.0, 2.0]])
    accel = relax.barrier_drive(_layer(1, [b], tensor), force, 1.0 / m) / m[:, None]
    want = np.linalg.solve(4.0 * np.eye(3) + t, force[0])
    assert accel[0] == pytest.approx(want, rel=1e-12)
    fn = force[0] @ nrm
    assert accel[0] @ nrm == pytest.approx(fn / (4.0 + b))      # along n: the full mass
    tang = force[0] - fn * nrm
    assert accel[0] - (accel[0] @ nrm) * nrm == pytest.approx(tang / 4.0)


def test_no_pair_in_the_barrier_leaves_the_force_alone():
    force = np.ones((4, 3))
    sc = _layer(4, np.zeros(4), np.zeros((4, 6)))
    assert relax.barrier_drive(sc, force, np.ones(4)) is force
