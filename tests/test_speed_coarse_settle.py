"""Issue #15, "Solve" (session s26): the coarse level settles, the fine one runs the final
settle alone (schedule.COARSE_SETTLE), and its filter is solved once by CG from a seed
(diffusion.BandPassFilter.seed) instead of being factorised."""
import numpy as np
import pytest

from foldgen import metrics
from foldgen.solver import Solver, diffusion, schedule
from foldgen.solver import level as level_module
from foldgen.solver.constraints import Constraints, ConstraintSpec
from foldgen.solver.diffusion import BandPassFilter, conjugate_gradients, factorise_spd

from reference_forces import grid_mesh, tarp_problem


def _filter(n=60):
    v, f = grid_mesh(n, n)
    d = np.tile([1.0, 0.0, 0.0], (len(v), 1))
    return BandPassFilter(v, f, d, 8.0 / n, 8.0 / n)


def _signal(flt, seed=0):
    n = flt.matrix.shape[0]
    return np.random.default_rng(seed).standard_normal(n)


def test_the_filter_is_factorised_at_its_first_lu_solve_only():
    flt = _filter()
    assert flt._lu is None                            # nothing factorised at construction
    u = _signal(flt)
    out = flt.apply(u)
    assert flt._lu is not None
    # the same factorisation and solve as before the lazy one, bit for bit
    np.testing.assert_array_equal(out, factorise_spd(flt.matrix).solve(flt.mass * u))


def test_a_seeded_solve_is_cg_to_the_lu_solution_without_a_factorisation():
    flt = _filter()
    u = _signal(flt)
    exact = factorise_spd(flt.matrix).solve(flt.mass * u)
    # a start 30 % off, as the coarse κ* prolonged is (50k and 200k tarps: 0.35, 0.31)
    guess = exact * (1.0 + 0.3 * np.random.default_rng(1).standard_normal(len(exact)))
    flt.seed(guess)
    out = flt.apply(u)
    assert flt._lu is None                            # solved without a factorisation
    assert not np.array_equal(out, exact)             # by CG, not the LU
    assert np.abs(out - exact).max() <= 1e-6 * np.abs(exact).max()
    # the seed is used once: the next solve is the LU's
    np.testing.assert_array_equal(flt.apply(u), exact)


def test_a_seeded_solve_falls_back_to_the_lu(monkeypatch):
    flt = _filter()
    u = _signal(flt)
    exact = factorise_spd(flt.matrix).solve(flt.mass * u)
    monkeypatch.setattr(diffusion, "SEED_MAX_ITERATIONS", 3)     # CG cannot get there
    flt.seed(np.zeros_like(u))
    np.testing.assert_array_equal(flt.apply(u), exact)
    assert flt._lu is not None
    # ... and a filter already factorised ignores a seed (CG could meet it now)
    monkeypatch.setattr(diffusion, "SEED_MAX_ITERATIONS", 5000)
    flt.seed(np.zeros_like(u))
    np.testing.assert_array_equal(flt.apply(u), exact)


def test_conjugate_gradients_meets_its_residual_or_says_so():
    flt = _filter(30)
    b = flt.mass * _signal(flt, 2)
    x = conjugate_gradients(flt.matrix, b, np.zeros_like(b), 1e-10, 5000)
    assert x is not None
    assert np.linalg.norm(b - flt.matrix @ x) <= 1e-10 * np.linalg.norm(b)
    assert conjugate_gradients(flt.matrix, b, np.zeros_like(b), 1e-10, 2) is None
    # a start that already meets it is returned as it is
    np.testing.assert_array_equal(conjugate_gradients(flt.matrix, b, x, 1e-10, 0), x)


def _two_level_tarp(monkeypatch):
    """The 6,561-vertex tarp (λ 0.1 m) over a 1,681-vertex coarse level."""
    monkeypatch.setattr(level_module, "MIN_COARSE_VERTICES", 1000)
    v, f, rest, d, pins = tarp_problem(wavelength=0.1, size=1.0)

    def run():
        solver = Solver(v, f, rest, vertex_direction=d, vertex_wavelength=0.1,
                        vertex_regularity=0.1, vertex_side=0.0,
                        constraints=Constraints(v, [ConstraintSpec("pin", pins)]), seed=0)
        return solver, solver.run()
    return v, f, run


@pytest.mark.parametrize("on", [True, False])
def test_the_coarse_level_settles_and_the_fine_one_runs_the_final_settle(monkeypatch, on):
    v, f, run = _two_level_tarp(monkeypatch)
    monkeypatch.setattr(schedule, "COARSE_SETTLE", on)
    solver, res = run()
    assert len(solver.levels) == 2
    assert res.converged and res.residual <= 1e-3
    phases = [(h["level"], h["phase"], h["pressure_scale"]) for h in res.history]
    rounds = [(1 if on else 0, "settle", pytest.approx(0.3 ** k)) for k in (1, 2, 3)]
    if on:
        assert phases == ([(1, "fold", 1.0)] * 2 + rounds + [(1, "settle", 0.0)]
                          + [(0, "settle", 0.0)])
        # the coarse final settle stops at its own tolerance; the fine filter is never
        # factorised (one CG solve from the coarse κ*)
        assert res.history[5]["residual"] <= schedule.COARSE_SETTLE_FACTOR * 1e-3
        assert solver.levels[-1].filter._lu is None
        assert solver.levels[0].filter._lu is not None
    else:
        assert phases == ([(1, "fold", 1.0)] * 2 + [(0, "fold", 1.0)] + rounds
                          + [(0, "settle", 0.0)])
        assert solver.levels[-1].filter._lu is not None
    # the tarp's figures either way: λ within 4 %, the area within 1 % of the growth's ×1.5
    x = res.vertex_position
    lam = metrics.dominant_wavelength(v, f, x, direction=(1.0, 0.0, 0.0))
    assert abs(lam / 0.1 - 1.0) < 0.04, lam
    assert abs(metrics.area_gain(v, x, f) / 1.5 - 1.0) < 0.01
    assert metrics.self_intersections(x, f) == 0


def test_the_coarse_settle_saves_fine_iterations(monkeypatch):
    v, f, run = _two_level_tarp(monkeypatch)
    _, on = run()
    monkeypatch.setattr(schedule, "COARSE_SETTLE", False)
    _, off = run()
    fine = {k: sum(h["iterations"] for h in r.history if h["level"] == 0)
            for k, r in (("on", on), ("off", off))}
    assert fine["on"] < fine["off"], fine
    # the same fold pattern: the heights correlate (the folds are where they were)
    z_on, z_off = on.vertex_position[:, 2], off.vertex_position[:, 2]
    assert np.corrcoef(z_on, z_off)[0, 1] > 0.9


def test_a_single_precision_filter_is_within_1e_4_of_the_double_one():
    flt = _filter()
    u = _signal(flt)
    exact = flt.apply(u)
    single = _filter()
    single.single = True
    out = single.apply(u)
    assert single.lu.L.dtype == np.float32 and flt.lu.L.dtype == np.float64
    assert out.dtype == np.float64
    err = np.abs(out - exact).max() / np.abs(exact).max()
    assert 0.0 < err < 1e-4, err


def test_coarse_levels_filter_in_single_precision(monkeypatch):
    _, _, run = _two_level_tarp(monkeypatch)
    solver, res = run()
    coarse, fine = solver.levels
    assert coarse.filter.single and not fine.filter.single
    assert coarse.filter.lu.L.dtype == np.float32
    monkeypatch.setattr(level_module, "COARSE_FILTER_SINGLE", False)
    solver, _ = run()
    assert not solver.levels[0].filter.single
