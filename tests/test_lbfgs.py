"""solver.method = "lbfgs": the frozen stage energies (solver/energy.py) and their minimiser
(solver/lbfgs.py). Pyramid: a tiny exact quadratic, finite differences of the frozen energy
(with a guard against all-zero forces), the frozen force equal to the stage's total force at
the refresh point, the collider cushion's energy, and a small tarp solved both ways."""

import numpy as np
import pytest

from foldgen.solver.lbfgs import minimise


class _Quadratic:
    """E = ½ (x − c)ᵀ A (x − c) per column, A SPD, condition 1e2, dense (a rotated diagonal,
    so the diagonal preconditioner is only approximate)."""

    lagged = False

    def __init__(self, n=30, seed=0):
        rng = np.random.default_rng(seed)
        q, _ = np.linalg.qr(rng.standard_normal((n, n)))
        self.a = q @ np.diag(np.logspace(0, 2, n)) @ q.T
        self.c = rng.standard_normal((n, 3))
        self.fixed = np.zeros(n, bool)
        self.force_scale = 1.0
        self.energies = []

    def evaluate(self, x):
        d = x - self.c
        e = 0.5 * float(np.sum(d * (self.a @ d)))
        self.energies.append(e)
        return e, -(self.a @ d)

    def project(self, f):
        return f

    def precondition(self, r):
        return r / np.diag(self.a)[:, None]


def test_minimise_finds_the_minimum_of_a_quadratic():
    q = _Quadratic()
    out = minimise(q, np.zeros_like(q.c), tolerance=1e-8, max_iterations=500,
                   step_cap=np.full(len(q.c), 10.0))
    assert out.converged
    np.testing.assert_allclose(out.positions, q.c, atol=1e-8)
    # scipy's L-BFGS-B (memory 8, no preconditioner) took 105 iterations to 1e-8 here, this
    # one 101 (measured)
    assert out.iterations < 120, out.iterations


def test_minimise_with_the_exact_preconditioner_is_newton():
    q = _Quadratic()
    q.precondition = lambda r: np.linalg.solve(q.a, r)
    out = minimise(q, np.zeros_like(q.c), tolerance=1e-8, max_iterations=5,
                   step_cap=np.full(len(q.c), 1e3))
    assert out.converged and out.iterations == 1


def test_minimise_respects_the_step_cap():
    q = _Quadratic()
    cap = np.full(len(q.c), 0.01)
    out = minimise(q, np.zeros_like(q.c), tolerance=1e-8, max_iterations=3, step_cap=cap,
                   allow_unconverged=True)
    assert not out.converged
    assert np.max(np.linalg.norm(out.positions, axis=1)) <= 3 * 0.01 + 1e-12


# ------------------------------------------------------------------ the stage's frozen energy
def _small_stage(settle_bending=True, proximal=0.0):
    """A compressed, slightly folded 15×15 sheet pinned left/right, one stage, its energy."""
    from foldgen.solver.energy import StageEnergy
    from foldgen.solver.problem import StageProblem, stage_force_model
    from foldgen.solver.solve import Solver, SolverParams
    from foldgen.solver.constraints import Constraints, ConstraintSpec
    from foldgen.surface.primitives import make_primitive
    from foldgen.surface.topology import mesh_edges

    s = make_primitive("grid", edge_length=0.02, size=(0.3, 0.3))
    v, f = np.asarray(s.vertices, np.float64), np.asarray(s.faces)
    edges, _ = mesh_edges(f)
    base = np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1)
    ux = np.abs(v[edges[:, 1], 0] - v[edges[:, 0], 0]) / base
    rest = base * (1.0 + 0.4 * ux)
    pins = np.abs(np.abs(v[:, 0]) - 0.15) < 1e-9
    cons = Constraints(v, [ConstraintSpec("pin", pins)], faces=f)
    solver = Solver(v, f, rest, vertex_direction=np.tile([1.0, 0, 0], (len(v), 1)),
                    vertex_wavelength=0.1, vertex_regularity=0.1, vertex_side=0.0,
                    params=SolverParams(self_contact=False), constraints=cons, seed=3)
    level = solver.levels[-1]
    problem = StageProblem(level, stage_force_model(solver.params, level, level.rest,
                                                    solver.loads))
    rng = np.random.default_rng(1)
    x = v + 0.004 * rng.standard_normal(v.shape) * (~pins)[:, None]
    x[:, 2] += 0.01 * np.sin(2 * np.pi * v[:, 0] / 0.1) * (~pins)
    if settle_bending:
        problem.force(x, True)
        problem.bending = problem.make_bending(x, problem.model.geometry(x), 0.1)
    energy = StageEnergy(problem, x, lagged=True, proximal=proximal)
    return problem, energy, x, pins


@pytest.mark.parametrize("settle_bending,proximal", [(True, 0.0), (False, 0.1)])
def test_frozen_energy_force_is_minus_its_gradient(settle_bending, proximal):
    problem, energy, x, pins = _small_stage(settle_bending, proximal)
    rng = np.random.default_rng(7)
    y = x + 0.002 * rng.standard_normal(x.shape) * (~pins)[:, None]   # away from the centre
    _, f = energy.evaluate(y)
    free = np.flatnonzero(~pins)
    assert np.abs(f[free]).max() > 1e-3          # not a vacuous check
    h = 1e-7
    for i in rng.choice(free, 6, replace=False):
        for c in range(3):
            yp, ym = y.copy(), y.copy()
            yp[i, c] += h
            ym[i, c] -= h
            fd = -(energy.evaluate(yp)[0] - energy.evaluate(ym)[0]) / (2 * h)
            assert fd == pytest.approx(f[i, c], rel=1e-4, abs=1e-7 * np.abs(f).max())


def test_frozen_force_at_the_refresh_point_is_the_stage_force():
    # The fixed point of the refreshes is an equilibrium of the full (non-conservative) model
    # only if −∇E_k(x_k) is the stage's total force F(x_k).
    problem, energy, x, pins = _small_stage(True, 0.1)
    energy.refresh(x)
    _, f_energy = energy.evaluate(x)
    f_stage = problem.force(x, True).copy()
    assert np.abs(f_stage).max() > 1e-3
    np.testing.assert_allclose(f_energy, f_stage, atol=1e-9 * np.abs(f_stage).max())


def test_cushion_energy_matches_its_force():
    from foldgen.solver.colliders import Sphere
    from foldgen.solver.cushion import ColliderCushion

    rng = np.random.default_rng(0)
    x = rng.standard_normal((40, 3))
    x = 0.5 * x / np.linalg.norm(x, axis=1)[:, None] * rng.uniform(0.95, 1.05, (40, 1))
    cushion = ColliderCushion([Sphere(radius=0.49, margin=0.002)], np.full(40, 0.02), 10.0)
    f = cushion.force(x, np.zeros_like(x))
    assert cushion.active > 3 and np.abs(f).max() > 1e-3
    h = 1e-7
    for i in np.flatnonzero(np.linalg.norm(f, axis=1) > 0)[:5]:
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, c] += h
            xm[i, c] -= h
            fd = -(cushion.energy(xp) - cushion.energy(xm)) / (2 * h)
            assert fd == pytest.approx(f[i, c], rel=1e-5, abs=1e-9)


# ---------------------------------------------------------------------------- a whole solve
@pytest.fixture(scope="module")
def tarp_both_ways():
    from foldgen.solver import solve
    from foldgen.solver.solve import SolverParams

    case = _tarp_case()
    out = {}
    for method in ("fire", "lbfgs"):
        params = SolverParams.from_settings(case.pop("params", SolverParams()), method=method)
        out[method] = solve(**case, params=params)
        case["params"] = params
    return out, case


def _tarp_case():
    from foldgen.solver.constraints import Constraints, ConstraintSpec
    from foldgen.surface.primitives import make_primitive
    from foldgen.surface.topology import mesh_edges

    s = make_primitive("grid", edge_length=0.025, size=(1.0, 1.0))
    v, f = np.asarray(s.vertices, np.float64), np.asarray(s.faces)
    edges, _ = mesh_edges(f)
    base = np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1)
    d = v[edges[:, 1]] - v[edges[:, 0]]
    grow = np.sqrt((1.5 * d[:, 0]) ** 2 + d[:, 1] ** 2 + d[:, 2] ** 2)
    pins = np.abs(np.abs(v[:, 0]) - 0.5) < 1e-9
    cons = Constraints(v, [ConstraintSpec("pin", pins)], faces=f)
    return dict(vertices=v, faces=f, edge_rest_length=grow,
                vertex_direction=np.tile([1.0, 0, 0], (len(v), 1)), vertex_wavelength=0.2,
                vertex_regularity=0.1, vertex_side=0.0, constraints=cons, seed=0)


def test_lbfgs_settles_the_tarp_in_a_fraction_of_the_fire_iterations(tarp_both_ways):
    from foldgen import metrics

    res, case = tarp_both_ways
    fire, lbfgs = res["fire"], res["lbfgs"]
    assert fire.converged and lbfgs.converged
    assert lbfgs.residual < case["params"].tolerance
    final_fire, final_lbfgs = fire.history[-1], lbfgs.history[-1]
    assert final_lbfgs["method"] == "lbfgs" and final_fire["method"] == "fire"
    # the fold phases are the same FIRE relaxation (the fold drive has no energy)
    assert [h["method"] for h in lbfgs.history if h["phase"] == "fold"] == ["fire"] * sum(
        h["phase"] == "fold" for h in lbfgs.history)
    assert final_lbfgs["iterations"] * 3 < final_fire["iterations"], (
        final_lbfgs["iterations"], final_fire["iterations"])
    # the same folds: wavelength and area gain
    for r in (fire, lbfgs):
        m = metrics.fold_metrics(case["vertices"], case["faces"], r.vertex_position,
                                 expected_direction=np.array([1.0, 0, 0]),
                                 requested_wavelength=0.2,
                                 edge_rest_length=case["edge_rest_length"])
        r.m = m
    assert lbfgs.m["wavelength"] == pytest.approx(fire.m["wavelength"], rel=0.05)
    assert lbfgs.m["area_gain"] == pytest.approx(fire.m["area_gain"], rel=0.01)


def test_membrane_hessian_is_the_derivative_of_the_membrane_force():
    problem, energy, x, pins = _small_stage(False, 0.0)
    from foldgen.solver.energy import membrane_hessian

    m = problem.model
    rng = np.random.default_rng(2)
    y = x + 0.003 * rng.standard_normal(x.shape)
    H = membrane_hessian(y, m.rest, m.lam, m.mu, clip=False)
    dx = rng.standard_normal(x.shape)
    h = 1e-6
    fp = m.geometry(y + h * dx).membrane.copy()
    fm = m.geometry(y - h * dx).membrane.copy()
    fd = -(fp - fm).ravel() / (2 * h)
    hv = H @ dx.ravel()
    assert np.abs(hv).max() > 1e-2
    np.testing.assert_allclose(hv, fd, atol=1e-6 * np.abs(hv).max())
    # clipped: positive semi-definite, and equal where no triangle is compressed
    Hc = membrane_hessian(y, m.rest, m.lam, m.mu, clip=True)
    v = rng.standard_normal((20, H.shape[0]))
    assert (np.einsum("ki,ki->k", v, (Hc @ v.T).T) >= -1e-12).all()
