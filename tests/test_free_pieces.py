"""Pieces of a mesh that nothing holds keep their place (solver.problem.free_component_weights)."""
from __future__ import annotations

import numpy as np

from foldgen.solver import SolverParams, solve
from foldgen.solver.constraints import Constraints, ConstraintSpec
from foldgen.solver.problem import remove_net_force
from foldgen.surface.topology import mesh_edges

from reference_forces import grid_mesh


def _two_sheets(n=15, gap=0.3):
    v1, f1 = grid_mesh(n, n, size=(0.5, 0.5))
    v = np.vstack([v1, v1 + [0.0, 0.0, gap]])
    f = np.vstack([f1, f1 + len(v1)])
    e = mesh_edges(f)[0]
    rest = 1.3 * np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    pins = np.zeros(len(v), bool)
    pins[:len(v1)][np.abs(v1[:, 0]) > 0.249] = True
    return v, f, rest, Constraints(v, [ConstraintSpec("pin", pins)]), len(v1)


def _moved(v, f, rest, cons, n1):
    r = solve(v, f, rest, vertex_direction=np.zeros((len(v), 3)), vertex_wavelength=0.1,
              vertex_regularity=0.1, vertex_side=0.0, params=SolverParams(), constraints=cons,
              seed=0)
    assert r.converged
    return r, r.vertex_position[n1:].mean(axis=0) - v[n1:].mean(axis=0)


def test_a_free_piece_beside_a_pinned_one_keeps_its_place(monkeypatch):
    # Isotropic ×1.3 growth: the fold drive pushes along the normals and, unlike the membrane,
    # does not sum to zero over a piece; without the fix the free sheet drifts away
    from foldgen.solver import problem

    # 15×15 grids, measured: 0.5 mm with the fix, 79 mm without (21×21: 25 mm, 1.13 m)
    v, f, rest, cons, n1 = _two_sheets()
    r, moved = _moved(v, f, rest, cons, n1)
    assert np.linalg.norm(moved) < 0.01, moved
    with monkeypatch.context() as m:
        m.setattr(problem, "free_component_weights", lambda level, model: None)
        assert np.linalg.norm(_moved(v, f, rest, cons, n1)[1]) > 0.04
    # and it still grew: its area is larger than the flat base's
    free = r.vertex_position[n1:]
    tri = free[f[len(f) // 2:] - n1]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    assert area.sum() > 1.2 * 0.25


def test_remove_net_force_leaves_each_free_piece_without_a_net_force():
    rng = np.random.default_rng(1)
    force = rng.normal(size=(7, 3))
    label = np.array([0, 0, 0, 1, 1, 2, 2])       # pieces 0 and 1 free, 2 = held
    weight = np.array([0.2, 0.3, 0.5, 0.5, 0.5, 0.0, 0.0])
    held_before = force[5:].copy()
    remove_net_force(force, label, weight, 2)
    np.testing.assert_allclose(force[:3].sum(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(force[3:5].sum(axis=0), 0.0, atol=1e-12)
    np.testing.assert_array_equal(force[5:], held_before)
