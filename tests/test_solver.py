"""Fold solver: parameters, staging, budgets, failures, constraints and colliders (fast)."""
import numpy as np
import pytest
from pydantic import ValidationError

from foldgen.errors import MeshError, SolverError
from foldgen.solver import SolverParams, Solver, solve
from foldgen.solver.colliders import build_colliders
from foldgen.solver.constraints import Constraints, ConstraintSpec
from foldgen.solver.staging import apply_plasticity, stage_count, stage_ratio
from foldgen.surface.topology import mesh_edges

from reference_forces import grid_mesh, tarp_problem


def _small_tarp(**kw):
    v, f, rest, d, pins = tarp_problem(wavelength=0.1, size=0.5, **kw)
    return v, f, rest, d, Constraints(v, [ConstraintSpec("pin", pins)]), pins


def _solve(v, f, rest, d, cons, seed=0, **params):
    return solve(v, f, rest, vertex_direction=d, vertex_wavelength=0.1, vertex_regularity=0.1,
                 vertex_side=0.0, params=SolverParams(**params), constraints=cons, seed=seed)


def test_params_are_validated():
    # The rules are the [solver] table's own (foldgen/settings/solver.py), declared once.
    with pytest.raises(ValidationError, match="stretch_stiffness"):
        SolverParams(stretch_stiffness=0.0)
    with pytest.raises(ValidationError, match="plasticity"):
        SolverParams(plasticity=1.5)
    with pytest.raises(ValidationError, match="method"):
        SolverParams(method="newton")
    with pytest.raises(ValidationError, match="stages"):
        SolverParams(stages=0)
    with pytest.raises(ValidationError, match="foundation"):
        SolverParams(foundation=-0.1)
    with pytest.raises(ValidationError, match="contact_thickness"):
        SolverParams(contact_thickness=0.0)
    with pytest.raises(ValidationError, match="self_contact"):
        SolverParams(self_contact="yes")


def test_stage_count_and_plasticity():
    base = np.ones(4)
    assert stage_count(base, base * 1.5) == 2          # ceil(log 1.5 / log 1.25)
    assert stage_count(base, base * 3.0) == 5
    assert stage_count(base, base / 1.5) == 2          # contraction counts too
    assert stage_count(base, base * 1.01) == 1
    assert stage_count(base, base * 3.0, 7) == 7
    np.testing.assert_allclose(stage_ratio(base, base * 4.0, 2), 2.0)
    np.testing.assert_allclose(apply_plasticity(np.array([1.0, 2.0]), np.array([3.0, 2.0]), 0.25),
                               [1.5, 2.0])


def test_rest_state_is_already_in_equilibrium():
    v, f = grid_mesh(9, 9)
    edges, _ = mesh_edges(f)
    rest = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    res = solve(v, f, rest, vertex_direction=np.zeros((len(v), 3)), vertex_wavelength=0.1,
                vertex_regularity=0.1, vertex_side=0.0)
    assert res.iterations == 0 and res.stages == 1 and res.converged
    np.testing.assert_array_equal(res.vertex_position, v)


def test_small_tarp_folds_to_tolerance_pins_exact_and_deterministic():
    v, f, rest, d, cons, pins = _small_tarp()
    a = _solve(v, f, rest, d, cons, seed=3)
    assert a.converged and a.residual < 1e-3 and a.stages == 2
    np.testing.assert_array_equal(a.vertex_position[pins], v[pins])
    assert np.ptp(a.vertex_position[:, 2]) > 0.02       # it folded (λ = 0.1: amplitude ~1 cm)
    b = _solve(v, f, rest, d, cons, seed=3)
    np.testing.assert_array_equal(a.vertex_position, b.vertex_position)
    c = _solve(v, f, rest, d, cons, seed=4)
    assert np.abs(c.vertex_position - a.vertex_position).max() > 1e-3
    assert set(a.timings) >= {"setup", "relax", "filter", "total"}
    assert [(h["stage"], h["phase"]) for h in a.history] == [(1, "fold"), (2, "fold")] + [
        (2, "settle")] * 4
    # the settle phase anneals the fold pressure to zero and its iterations are counted
    assert [h["pressure_scale"] for h in a.history[2:]] == pytest.approx([0.3, 0.09, 0.027, 0])
    assert a.iterations == sum(h["iterations"] for h in a.history)
    assert a.history[-1]["converged"] and a.history[-1]["residual"] == a.residual


def test_settle_off_gives_the_papers_solve():
    v, f, rest, d, cons, _ = _small_tarp()
    a = _solve(v, f, rest, d, cons, seed=3, settle=False)
    assert a.converged and a.residual < 1e-3
    assert [(h["stage"], h["phase"]) for h in a.history] == [(1, "fold"), (2, "fold")]


def test_budget_exhausted_raises_unless_allowed():
    v, f, rest, d, cons, _ = _small_tarp()
    with pytest.raises(SolverError, match=r"did not converge at stage 1.*after 5 iterations"):
        _solve(v, f, rest, d, cons, max_iterations=5, settle=False)
    res = _solve(v, f, rest, d, cons, max_iterations=5, allow_unconverged=True, settle=False)
    assert not res.converged and res.iterations == 10 and res.residual > 1e-3
    # with the settle phase only the settled state must converge (the last relaxation)
    with pytest.raises(SolverError, match=r"did not converge at stage 2.*after 5 iterations"):
        _solve(v, f, rest, d, cons, max_iterations=5)


class _NaNCollider:
    """Stand-in collider that corrupts one vertex after a few calls."""

    def __init__(self, after):
        self.calls, self.after = 0, after

    def resolve(self, x):
        self.calls += 1
        x = np.array(x)
        if self.calls > self.after:
            x[len(x) // 2, 2] = np.nan     # a free vertex: the pins would reset it
        return x, np.zeros(len(x), bool), np.zeros_like(x)


def test_nan_is_reported_with_stage_and_iteration():
    v, f, rest, d, cons, _ = _small_tarp()
    with pytest.raises(SolverError, match=r"diverged at stage 1, iteration 8"):
        solve(v, f, rest, vertex_direction=d, vertex_wavelength=0.1, vertex_regularity=0.1,
              vertex_side=0.0, constraints=cons, colliders=_NaNCollider(7))


def test_bad_inputs_are_refused():
    v, f, rest, d, cons, _ = _small_tarp()
    with pytest.raises(MeshError, match="edge_rest_length"):
        _solve(v, f, rest[:-1], d, cons)
    bad = rest.copy()
    bad[3] = np.nan
    with pytest.raises(MeshError, match="finite"):
        _solve(v, f, bad, d, cons)
    with pytest.raises(SolverError, match="wavelength"):
        solve(v, f, rest, vertex_direction=d, vertex_wavelength=-1.0, vertex_regularity=0.1,
              vertex_side=0.0)


def test_gravity_and_ground_collider():
    # A sheet pinned along x = ±0.25 at z = 0.05 sags under gravity onto a ground plane at z=0
    # (μ = 1 N/m: it would sag 4 cm without the ground): every vertex stays at least the margin
    # above it, many rest on it (in the cushion), and the solve converges.
    v, f = grid_mesh(21, 21, size=(0.5, 0.5))
    v[:, 2] = 0.05
    edges, _ = mesh_edges(f)
    rest = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    pins = np.isclose(np.abs(v[:, 0]), 0.25)
    cons = Constraints(v, [ConstraintSpec("pin", pins)])
    ground = build_colliders([{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1],
                               "margin": 0.002}])
    res = solve(v, f, rest, vertex_direction=np.zeros((len(v), 3)), vertex_wavelength=0.1,
                vertex_regularity=0.1, vertex_side=0.0, constraints=cons, colliders=ground,
                forces={"gravity": (0.0, 0.0, -9.81), "density": 0.2},
                params=SolverParams(tolerance=1e-3))
    z = res.vertex_position[:, 2]
    assert z.min() >= 0.002 - 1e-12
    # pressed vertices rest in the collider cushion, within 0.2 edge lengths of the margin
    assert np.sum(z < 0.002 + 0.2 * 0.025) > 20
    assert res.converged and res.residual < 1e-3
    np.testing.assert_array_equal(res.vertex_position[pins], v[pins])


def test_solver_class_reuses_state_and_plasticity_moves_rest_lengths():
    v, f, rest, d, cons, _ = _small_tarp()
    solver = Solver(v, f, rest, vertex_direction=d, vertex_wavelength=0.1,
                    vertex_regularity=0.1, vertex_side=0.0, constraints=cons,
                    params=SolverParams(plasticity=0.5))
    res = solver.run()
    x = res.vertex_position
    edges, _ = mesh_edges(f)
    current = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
    # after the last stage l0 = ½ (l0_target_of_stage + l)
    assert np.abs(res.edge_rest_length - rest).max() > 1e-4
    assert np.abs(res.edge_rest_length - current).max() < np.abs(rest - current).max()


def test_filter_wavelength_of_a_coarse_level_matches_the_fine_pass_band():
    from foldgen.solver.hierarchy import filter_wavelength as _filter_wavelength

    lam = 0.08
    np.testing.assert_allclose(_filter_wavelength(lam, 0.01, 0.01), lam, rtol=1e-12)
    # 8 → 4 edges per λ: the coarse discrete Laplacian reads k² 19 % low at kh = π/2, so the
    # coarse filter is tuned 8.7 % longer to pass the fine level's wavenumber
    ratio = _filter_wavelength(lam, 0.01, 0.02) / lam
    assert ratio > 1.08 and ratio < 1.095, ratio


def test_multilevel_solve_starts_the_fine_mesh_from_the_coarse_equilibrium(monkeypatch):
    import importlib

    level_module = importlib.import_module("foldgen.solver.level")

    v, f, rest, d, cons, pins = _small_tarp()
    single = _solve(v, f, rest, d, cons, seed=3, multilevel=0)
    monkeypatch.setattr(level_module, "MIN_COARSE_VERTICES", 100)
    solver = Solver(v, f, rest, vertex_direction=d, vertex_wavelength=0.1,
                    vertex_regularity=0.1, vertex_side=0.0, constraints=cons, seed=3)
    coarse, fine = solver.levels
    assert len(fine.vertices) == len(v) and len(coarse.vertices) == 21 * 21
    # the coarse problem: restricted pins, halves of the fine rest lengths added up
    np.testing.assert_array_equal(~coarse.free, fine.coarsening.restrict(pins))
    np.testing.assert_allclose(coarse.target_length,
                               fine.coarsening.restrict_length(rest), rtol=1e-12)
    res = solver.run()
    assert res.converged and res.residual < 1e-3
    # the coarse level folds both stages and settles the last (schedule.COARSE_SETTLE); the
    # fine one runs the final settle alone
    assert [(h["level"], h["stage"]) for h in res.history] == [(1, 1)] + [(1, 2)] * 5 + [(0, 2)]
    assert [h["phase"] for h in res.history] == ["fold"] * 2 + ["settle"] * 5
    np.testing.assert_array_equal(res.vertex_position[pins], v[pins])
    # started near equilibrium, the fine mesh needs fewer iterations than alone
    assert res.history[-1]["iterations"] < single.iterations
    again = Solver(v, f, rest, vertex_direction=d, vertex_wavelength=0.1,
                   vertex_regularity=0.1, vertex_side=0.0, constraints=cons, seed=3).run()
    np.testing.assert_array_equal(res.vertex_position, again.vertex_position)
    with pytest.raises(ValidationError, match="multilevel"):
        SolverParams(multilevel=-1)
