"""Issue #15, "Solve": the fold filter's factorisation and the coarse level's tolerances."""
import numpy as np
import scipy.sparse.linalg as spla

from foldgen.solver import SolverParams, solve, schedule
from foldgen.solver import level as level_module
from foldgen.solver.constraints import Constraints, ConstraintSpec
from foldgen.solver.diffusion import BandPassFilter, factorise_spd

from reference_forces import grid_mesh, tarp_problem


def _filter(n=60):
    v, f = grid_mesh(n, n)
    d = np.tile([1.0, 0.0, 0.0], (len(v), 1))
    return BandPassFilter(v, f, d, 8.0 / n, 8.0 / n)


def test_symmetric_factorisation_solves_the_filter_with_less_fill():
    flt = _filter()
    rhs = flt.mass * np.random.default_rng(0).standard_normal(flt.matrix.shape[0])
    exact = spla.spsolve(flt.matrix.tocsc(), rhs)
    lu = factorise_spd(flt.matrix)
    out = lu.solve(rhs)
    assert np.abs(out - exact).max() <= 1e-10 * np.abs(exact).max()
    # the point of the symmetric mode: less fill than the ordering of AᵀA used before
    # (measured 0.64 of it on the 50k tarp, 0.68 on the 10k one)
    before = spla.splu(flt.matrix.tocsc(), permc_spec="MMD_ATA")
    fill, fill_before = lu.L.nnz + lu.U.nnz, before.L.nnz + before.U.nnz
    assert fill < 0.85 * fill_before, (fill, fill_before)
    assert np.array_equal(lu.perm_r, lu.perm_c)         # symmetric: one ordering, no pivoting
    np.testing.assert_allclose(flt.apply(rhs / flt.mass), exact, rtol=0, atol=1e-10 * np.abs(
        exact).max())


def test_coarse_budget_caps_a_quarter_of_the_fine_one(monkeypatch):
    assert schedule.coarse_budget(20000) == 5000
    assert schedule.coarse_budget(3) == 1
    monkeypatch.setattr(schedule, "COARSE_MAX_ITERATIONS", 300)
    assert schedule.coarse_budget(20000) == 300
    assert schedule.coarse_budget(400) == 100


def test_coarse_stages_stop_at_their_own_tolerances(monkeypatch):
    # a coarse level on a small tarp: 6,561 vertices over 1,681
    monkeypatch.setattr(level_module, "MIN_COARSE_VERTICES", 1000)
    v, f, rest, d, pins = tarp_problem(wavelength=0.1, size=1.0)
    tol = 1e-3
    res = solve(v, f, rest, vertex_direction=d, vertex_wavelength=0.1, vertex_regularity=0.1,
                vertex_side=0.0, params=SolverParams(tolerance=tol, stages=2),
                constraints=Constraints(v, [ConstraintSpec("pin", pins)]), seed=0)
    # (the coarse level's settle after them: tests/test_speed_coarse_settle.py)
    coarse = [h for h in res.history if h["level"] > 0 and h["phase"] == "fold"]
    assert [h["stage"] for h in coarse] == [1, 2], res.history
    first, last = coarse
    # each stopped as soon as it met its own tolerance, not the fine level's
    assert first["converged"] and first["residual"] <= schedule.COARSE_INTERMEDIATE_FACTOR * tol
    assert first["residual"] > schedule.INTERMEDIATE_TOLERANCE_FACTOR * tol
    assert last["converged"] and last["residual"] <= schedule.COARSE_TOLERANCE_FACTOR * tol
    assert res.converged and res.residual <= tol


def test_step_cap_kernel_equals_the_numpy_form():
    from foldgen.solver import kernels
    from foldgen.solver.problem import cap_steps_numpy

    rng = np.random.default_rng(4)
    n = 5000
    prev = rng.normal(size=(n, 3))
    x = prev + rng.normal(size=(n, 3)) * rng.uniform(0.0, 2.0, (n, 1))
    v = rng.normal(size=(n, 3))
    cap = rng.uniform(0.2, 2.0, n)
    x1, v1, x2, v2 = x.copy(), v.copy(), x.copy(), v.copy()
    count = kernels.cap_steps(x1, prev, v1, cap)
    cap_steps_numpy(x2, prev, v2, cap)
    over = np.linalg.norm(x - prev, axis=1) > cap
    assert 0.2 * n < count == over.sum() < 0.8 * n        # some capped, some not
    # bit for bit here (the kernel sums as numpy's einsum does on this machine); to rounding
    # wherever einsum's order differs
    np.testing.assert_allclose(x1, x2, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(v1, v2, rtol=1e-14, atol=1e-14)
    step = np.linalg.norm(x1 - prev, axis=1)
    assert np.all(step <= cap * (1 + 1e-12))
    assert np.array_equal(x1[~over], x[~over]) and np.array_equal(v1[~over], v[~over])


def test_face_stiffness_kernel_equals_the_einsum():
    from foldgen.solver import kernels

    rng = np.random.default_rng(7)
    m = 3000
    grads, tensor = rng.normal(size=(m, 3, 3)), rng.normal(size=(m, 3, 3))
    area = rng.uniform(0.1, 1.0, m)
    ref = area[:, None, None] * np.einsum("mac,mcd,mbd->mab", grads, tensor, grads)
    out = kernels.face_stiffness(grads, tensor, area)
    assert np.abs(ref).min() > 0 or np.count_nonzero(ref) > 0.99 * ref.size
    # the same sums in the same order as einsum here; to rounding wherever it orders them
    # otherwise
    np.testing.assert_allclose(out, ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())


def test_filter_matrix_is_a_symmetric_fem_band_pass():
    flt = _filter(30)
    A = flt.matrix
    assert abs(A - A.T).max() <= 1e-14 * abs(A).max()
    # constants pass with gain 1/(1+T) (docs/solver.md, "Fold filter")
    u = np.ones(A.shape[0])
    out = flt.apply(u)
    interior = np.abs(out - 1.0 / (1.0 + flt.strength)) < 1e-6
    assert interior.mean() > 0.5, out
