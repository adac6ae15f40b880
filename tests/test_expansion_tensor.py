"""Stretch operators: exact edge factors, composition, principal stretches."""
from __future__ import annotations

import numpy as np
import pytest

from foldgen.expansion.tensor import (compose, edge_factor, ellipse_operator, isotropic_operator,
                                      principal_operator, principal_stretches, rotate_about,
                                      stretch_tensor, unidirectional_operator)

RNG = np.random.default_rng(3)
Z = np.array([[0.0, 0.0, 1.0]])


def _frame(k):
    """Random unit normals and a unit tangent for each."""
    n = RNG.normal(size=(k, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d = RNG.normal(size=(k, 3))
    d -= n * np.sum(d * n, axis=1, keepdims=True)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return n, d


@pytest.mark.parametrize("s", [0.6, 1.0, 1.5, 3.0])
def test_unidirectional_along_across_and_at_angle(s):
    n, d = _frame(20)
    F = unidirectional_operator(s, d)
    across = np.cross(n, d)
    np.testing.assert_allclose(edge_factor(F, d), s, rtol=1e-14)
    np.testing.assert_allclose(edge_factor(F, across), 1.0, rtol=1e-14)
    np.testing.assert_allclose(edge_factor(F, n), 1.0, rtol=1e-14)
    for theta in np.deg2rad([10.0, 30.0, 45.0, 77.0]):
        e = np.cos(theta) * d + np.sin(theta) * across
        np.testing.assert_allclose(edge_factor(F, e),
                                   np.sqrt(s**2 * np.cos(theta)**2 + np.sin(theta)**2),
                                   rtol=1e-13)


def test_edge_factor_is_sqrt_of_tau_quadratic_form():
    n, d = _frame(30)
    F = compose([unidirectional_operator(1.4, d), ellipse_operator(1.3, 0.8, d, 25.0, n)])
    e = RNG.normal(size=(30, 3))
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    tau = stretch_tensor(F)
    np.testing.assert_allclose(edge_factor(F, e), np.sqrt(np.einsum("ki,kij,kj->k", e, tau, e)),
                               rtol=1e-13)
    np.testing.assert_allclose(tau, np.swapaxes(tau, 1, 2), atol=1e-15)


def test_isotropic_scales_every_tangent_edge():
    n, _ = _frame(25)
    s = RNG.uniform(0.5, 2.5, size=25)
    F = isotropic_operator(s, n)
    for _ in range(5):
        e = RNG.normal(size=(25, 3))
        e -= n * np.sum(e * n, axis=1, keepdims=True)
        np.testing.assert_allclose(edge_factor(F, e), s, rtol=1e-13)
    np.testing.assert_allclose(edge_factor(F, n), 1.0, rtol=1e-14)


def test_ellipse_axes_and_angle():
    d = np.array([[1.0, 0.0, 0.0]])
    F = ellipse_operator(2.0, 0.5, d, 30.0, Z)
    a = np.deg2rad(30.0)
    axis = np.array([[np.cos(a), np.sin(a), 0.0]])
    across = np.array([[-np.sin(a), np.cos(a), 0.0]])
    np.testing.assert_allclose(edge_factor(F, axis), 2.0, rtol=1e-14)
    np.testing.assert_allclose(edge_factor(F, across), 0.5, rtol=1e-14)
    # Along the (unrotated) d: at 30 degrees from the ellipse axis.
    np.testing.assert_allclose(edge_factor(F, d),
                               np.sqrt(4 * np.cos(a)**2 + 0.25 * np.sin(a)**2), rtol=1e-14)
    s_max, s_min, d_max, iso = principal_stretches(F, Z)
    np.testing.assert_allclose([s_max[0], s_min[0]], [2.0, 0.5], rtol=1e-13)
    assert abs(abs(d_max[0] @ axis[0]) - 1) < 1e-13 and not iso[0]


def test_rotate_about_is_right_handed():
    out = rotate_about(np.array([[1.0, 0, 0]]), Z, 90.0)
    np.testing.assert_allclose(out, [[0.0, 1.0, 0.0]], atol=1e-15)


def test_composition_order_and_product():
    x = np.array([[1.0, 0.0, 0.0]])
    y = np.array([[0.0, 1.0, 0.0]])
    F = compose([unidirectional_operator(1.2, x), unidirectional_operator(1.25, x)])
    np.testing.assert_allclose(edge_factor(F, x), 1.5, rtol=1e-14)
    np.testing.assert_allclose(edge_factor(F, y), 1.0, rtol=1e-14)
    # Non-commuting layers: F2 F1 differs from F1 F2 and compose applies the first one first.
    d45 = np.array([[1.0, 1.0, 0.0]]) / np.sqrt(2)
    F1, F2 = unidirectional_operator(2.0, x), unidirectional_operator(3.0, d45)
    np.testing.assert_allclose(compose([F1, F2]), F2 @ F1, atol=1e-15)
    assert not np.allclose(F2 @ F1, F1 @ F2)
    # Orthogonal uni layers make an ellipse.
    G = compose([unidirectional_operator(1.5, x), unidirectional_operator(0.8, y)])
    np.testing.assert_allclose(G, principal_operator(1.5, x, 0.8, y), atol=1e-15)


def test_principal_stretches_of_random_compositions():
    n, d = _frame(40)
    F = compose([unidirectional_operator(RNG.uniform(0.7, 2, 40), d),
                 ellipse_operator(RNG.uniform(0.7, 2, 40), RNG.uniform(0.7, 2, 40), d,
                                  RNG.uniform(0, 180, 40), n)])
    s_max, s_min, d_max, _ = principal_stretches(F, n)
    np.testing.assert_allclose(edge_factor(F, d_max), s_max, rtol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(d_max * n, axis=1)), 0.0, atol=1e-13)
    # No tangent direction grows more than s_max or less than s_min.
    for _ in range(20):
        e = RNG.normal(size=(40, 3))
        e -= n * np.sum(e * n, axis=1, keepdims=True)
        f = edge_factor(F, e)
        assert np.all(f <= s_max * (1 + 1e-12)) and np.all(f >= s_min * (1 - 1e-12))


def test_isotropic_principal_direction_uses_fallback():
    F = isotropic_operator(1.7, Z)
    s_max, s_min, d_max, iso = principal_stretches(F, Z, fallback=np.array([[0.0, 2.0, 0.5]]))
    assert iso[0]
    np.testing.assert_allclose([s_max[0], s_min[0]], 1.7, rtol=1e-14)
    np.testing.assert_allclose(d_max, [[0.0, 1.0, 0.0]], atol=1e-15)
