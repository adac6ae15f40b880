"""Stretch operators: the expansion tensor of the paper's §4.1 as a 3x3 tangent operator.

A stretch operator ``F`` acts on tangent vectors of the base surface at one point::

    F = I + (s1 - 1) d1 d1ᵀ + (s2 - 1) d2 d2ᵀ

with ``d1, d2`` orthonormal tangents; the normal is left unchanged. An edge with unit direction
``e`` grows by ``|F e| = sqrt(eᵀ τ e)`` with ``τ = FᵀF`` (the paper's τ, written in 3D so that no
per-point 2D frame has to be carried around). Layers compose by ``F = F_k ··· F_1``; the product
of operators that fix the normal and the tangent plane also does, so τ keeps the normal as an
eigenvector with eigenvalue 1 and its tangent part holds the principal stretches.

All functions are vectorised over a leading axis of k points.
"""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import numpy.typing as npt


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / norm


def _outer(a, b):
    return a[..., :, None] * b[..., None, :]


def _broadcast_scalar(s: float | np.ndarray, k: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(s, dtype=np.float64), (k,))


def principal_operator(s1: float | np.ndarray, d1: np.ndarray, s2: float | np.ndarray,
                       d2: np.ndarray) -> np.ndarray:
    """``I + (s1 - 1) d1 d1ᵀ + (s2 - 1) d2 d2ᵀ``.

    Parameters
    ----------
    s1, s2 : float or (k,) float
        Stretch factors along ``d1`` and ``d2`` (< 1 contracts).
    d1, d2 : (k, 3) float
        Orthonormal tangent directions (normalised here, orthogonality is the caller's).

    Returns
    -------
    (k, 3, 3) float64
    """
    d1, d2 = _unit(d1), _unit(d2)
    k = len(d1)
    s1, s2 = _broadcast_scalar(s1, k), _broadcast_scalar(s2, k)
    out = np.broadcast_to(np.eye(3), (k, 3, 3)).copy()
    out += (s1 - 1.0)[:, None, None] * _outer(d1, d1)
    out += (s2 - 1.0)[:, None, None] * _outer(d2, d2)
    return out


def unidirectional_operator(s: float | np.ndarray, d: np.ndarray) -> np.ndarray:
    """Stretch by ``s`` along the unit tangent ``d``, 1 across: ``I + (s - 1) d dᵀ`` (k, 3, 3)."""
    d = _unit(d)
    out = (_broadcast_scalar(s, len(d)) - 1.0)[:, None, None] * _outer(d, d)
    out += np.eye(3)
    return out


def isotropic_operator(s: float | np.ndarray, n: np.ndarray) -> np.ndarray:
    """Stretch every tangent vector by ``s``: ``I + (s - 1)(I - n nᵀ)``, n the unit normal."""
    n = _unit(n)
    k = len(n)
    tangent_projector = np.eye(3) - _outer(n, n)
    return np.eye(3) + (_broadcast_scalar(s, k) - 1.0)[:, None, None] * tangent_projector


def rotate_about(d: np.ndarray, n: np.ndarray, angle_deg: float | np.ndarray) -> np.ndarray:
    """Rotate tangent vectors ``d`` (k, 3) about unit normals ``n`` by ``angle_deg`` (right hand)."""
    d, n = _unit(d), _unit(n)
    a = np.deg2rad(np.broadcast_to(np.asarray(angle_deg, dtype=np.float64), (len(d),)))[:, None]
    return d * np.cos(a) + np.cross(n, d) * np.sin(a)


def ellipse_operator(s1: float | np.ndarray, s2: float | np.ndarray, d: np.ndarray,
                     angle_deg: float | np.ndarray, n: np.ndarray) -> np.ndarray:
    """Stretch by ``s1`` along ``d`` rotated by ``angle_deg`` about ``n``, by ``s2`` across it."""
    d1 = rotate_about(d, n, angle_deg)
    d2 = np.cross(_unit(n), d1)
    return principal_operator(s1, d1, s2, d2)


def compose(operators: Iterable[np.ndarray]) -> np.ndarray:
    """``F_k ··· F_1`` of operators given in the order they apply (first layer first)."""
    operators = list(operators)
    if not operators:
        raise ValueError("compose needs at least one operator")
    out = np.asarray(operators[0], dtype=np.float64)
    for op in operators[1:]:
        out = np.matmul(op, out)
    return out


def stretch_tensor(F: npt.ArrayLike) -> np.ndarray:
    """``τ = FᵀF`` (k, 3, 3): ``eᵀ τ e`` is the squared growth of unit direction e."""
    F = np.asarray(F, dtype=np.float64)
    return np.matmul(np.swapaxes(F, -1, -2), F)


def edge_factor(F: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Growth ``|F ê|`` of directions ``e`` (k, 3) (normalised here) under operators (k, 3, 3)."""
    return np.linalg.norm(np.einsum("kij,kj->ki", F, _unit(e)), axis=-1)


def tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (k, 3) each, orthonormal to the unit normals ``n`` (any rotation)."""
    n = _unit(n)
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = _unit(helper - n * np.sum(helper * n, axis=1, keepdims=True))
    return t1, np.cross(n, t1)


def principal_stretches(F: np.ndarray, n: np.ndarray, fallback: np.ndarray | None = None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Principal stretches of ``τ = FᵀF`` in the tangent plane.

    Parameters
    ----------
    F : (k, 3, 3) float
    n : (k, 3) float
        Unit normals.
    fallback : (k, 3) float, optional
        Direction returned where the stretch is isotropic (no preferred direction); default is
        an arbitrary tangent.

    Returns
    -------
    s_max, s_min : (k,) float64
        Largest and smallest tangent stretch factors.
    d_max : (k, 3) float64
        Unit tangent (in the base surface) whose edges grow by ``s_max``.
    isotropic : (k,) bool
        Where ``s_max`` and ``s_min`` agree to 1e-9 relative, and ``d_max`` is the fallback.
    """
    tau = stretch_tensor(F)
    t1, t2 = tangent_basis(n)
    a = np.einsum("ki,kij,kj->k", t1, tau, t1)
    b = np.einsum("ki,kij,kj->k", t1, tau, t2)
    c = np.einsum("ki,kij,kj->k", t2, tau, t2)
    mean = 0.5 * (a + c)
    radius = np.hypot(0.5 * (a - c), b)
    lam_max, lam_min = mean + radius, np.maximum(mean - radius, 0.0)
    phi = 0.5 * np.arctan2(2.0 * b, a - c)
    d_max = np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2
    isotropic = radius <= 1e-9 * np.maximum(mean, 1e-300)
    if fallback is not None:
        fb = np.asarray(fallback, dtype=np.float64)
        fb = _unit(fb - n * np.sum(fb * n, axis=1, keepdims=True))
        use = isotropic & np.all(np.isfinite(fb), axis=1)
        d_max[use] = fb[use]
    return np.sqrt(lam_max), np.sqrt(lam_min), d_max, isotropic
