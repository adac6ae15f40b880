"""drjit solver backend (solver.backend = "drjit", issue #15) against the numba path, on drjit's
LLVM backend (CPU): forces, settle bending and foundation, constraints, a whole tarp solve, and
the refusals. Everything runs in float64 with drjit's fast-math flag off."""
import numpy as np
import pytest

from foldgen.errors import FoldgenError, SolverError
from foldgen.solver import SolverParams, Solver, solve
from foldgen.solver.colliders import build_colliders
from foldgen.solver.constraints import Constraints, ConstraintSpec
from foldgen.solver.forces import ForceModel
from foldgen.solver.problem import StageProblem, stage_force_model
from foldgen.solver.rest import RestModel
from foldgen.surface.topology import mesh_edges

from reference_forces import grid_mesh, icosphere, tarp_problem


def _llvm_or_skip():
    """Skip (with drjit's reason) only where its LLVM backend cannot start."""
    try:
        import drjit as dr
        from foldgen.solver.backend_drjit import Types

        if not dr.has_backend(dr.JitBackend.LLVM):
            pytest.skip("drjit's LLVM backend is not available (libLLVM >= 16 not found; "
                        "see foldgen/mitsuba/llvm.py)")
        t = Types.of("llvm")
        assert float(dr.sum(t.Float([1.0, 2.0])).numpy()[0]) == 3.0
    except (ImportError, RuntimeError) as exc:
        pytest.skip(f"drjit's LLVM backend cannot initialise: {exc}")


@pytest.fixture(autouse=True)
def _llvm():
    _llvm_or_skip()


LOADS = {"gravity": (0.0, 0.0, -9.81), "density": 0.2, "load": (0.1, 0.0, 0.3)}


def _models(v, f, rest_len, **kw):
    from foldgen.solver.backend_drjit import DrjitForceModel

    rest = RestModel(v, f, rest_len)
    args = dict(stretch_stiffness=1.3, incompressibility=0.5, curvature_stiffness=0.7,
                pressure=1.1, vertex_wavelength=np.linspace(0.04, 0.06, len(v)),
                vertex_bias=np.linspace(-0.3, 0.3, len(v)), loads=LOADS)
    args.update(kw)
    return (ForceModel(rest, backend="numba", **args),
            DrjitForceModel(rest, device="llvm", **args))


def _grid_case(seed, noise):
    rng = np.random.default_rng(seed)
    v, f = grid_mesh(13, 11, size=(0.5, 0.4))
    edges, _ = mesh_edges(f)
    base = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    # noise of a third of an edge: obtuse and sliver triangles, boundary and interior vertices
    return v, f, base * rng.uniform(0.9, 1.3, len(edges)), v + rng.normal(scale=noise,
                                                                           size=v.shape)


def _compare(numba, drjit, x, seed):
    rng = np.random.default_rng(seed)
    ga, gb = numba.geometry(x), drjit.geometry(x)
    for name in ("membrane", "normal", "area", "kappa", "compression", "weight_sum"):
        a, b = getattr(ga, name), getattr(gb, name)
        assert np.abs(a).max() > 1e-6, name          # not a comparison of zeros
        np.testing.assert_allclose(b, a, rtol=1e-9, atol=1e-12 * np.abs(a).max(), err_msg=name)
    assert gb.energy == pytest.approx(ga.energy, rel=1e-12)
    kstar = rng.normal(scale=5.0, size=len(x))
    drive = numba.fold_drive(kstar, ga.compression)
    fa = numba.total(ga, kstar, drive).copy()
    fb = drjit.total(gb, kstar, drive)
    assert np.abs(fa).max() > 1e-3 and np.abs(fb).max() > 1e-3
    np.testing.assert_allclose(fb, fa, rtol=1e-9, atol=1e-12 * np.abs(fa).max())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_forces_equal_numba_on_random_states(seed):
    v, f, rest_len, x = _grid_case(seed, noise=0.012)
    numba, drjit = _models(v, f, rest_len)
    _compare(numba, drjit, x, seed)


def test_forces_equal_numba_on_a_closed_mesh_and_with_tangent_projection():
    v, f = icosphere(2, radius=0.3)
    rng = np.random.default_rng(5)
    edges, _ = mesh_edges(f)
    rest_len = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1) * 1.2
    numba, drjit = _models(v, f, rest_len, tangent_projection=True)
    _compare(numba, drjit, v + rng.normal(scale=0.01, size=v.shape), 5)


def test_a_wrong_force_is_caught():
    # The comparison can fail: a drjit model with another μ differs from the numba one.
    v, f, rest_len, x = _grid_case(0, noise=0.012)
    numba, _ = _models(v, f, rest_len)
    _, other = _models(v, f, rest_len, stretch_stiffness=1.3 * (1 + 1e-6))
    with pytest.raises(AssertionError):
        _compare(numba, other, x, 0)


def _stage(backend, foundation=0.2):
    v, f, rest, d, pins = tarp_problem(wavelength=0.1, size=0.3)
    cons = Constraints(v, [ConstraintSpec("pin", pins),
                           ConstraintSpec("plane", np.isclose(v[:, 1], v[:, 1].max()),
                                          normal=(0.0, 1.0, 0.0))])
    p = SolverParams(backend=backend, self_contact=False, foundation=foundation)
    solver = Solver(v, f, rest, vertex_direction=d, vertex_wavelength=0.1,
                    vertex_regularity=0.1, vertex_side=0.0, params=p, constraints=cons, seed=2)
    level = solver.levels[-1]
    rest_model = level.rest.with_rest_lengths(level.target_length)
    from foldgen.solver.forces import Loads

    return StageProblem(level, stage_force_model(p, level, rest_model, Loads.from_any(LOADS))), v


def test_stage_force_with_settle_bending_foundation_and_constraints_equals_numba():
    from foldgen.solver.backend_drjit import to_numpy
    from foldgen.solver.backend_drjit_relax import DeviceStage

    host, v = _stage("numba")
    dev, _ = _stage("drjit")
    rng = np.random.default_rng(3)
    x = v + rng.normal(scale=0.004, size=v.shape)
    for problem in (host, dev):
        problem.force(x, True)               # κ* at x, as schedule.settle_stage does
        problem.bending = problem.make_bending(x, problem.model.geometry(x), 0.1)
    y = x + rng.normal(scale=0.002, size=v.shape)
    fa = host.force(y, True).copy()
    stage = DeviceStage(dev)
    fb = to_numpy(stage.force(stage.t.vec(y), True))
    assert np.abs(fa).max() > 1e-3
    np.testing.assert_array_equal(fb[~host.free], 0.0)            # pins project to zero
    np.testing.assert_allclose(fb, fa, rtol=1e-8, atol=1e-11 * np.abs(fa).max())
    np.testing.assert_allclose(to_numpy(stage.inv_mass), host.inv_mass, rtol=1e-12)
    # positions: the constraints' apply on the device equals Constraints.apply
    cons = host.level.constraints
    np.testing.assert_allclose(to_numpy(stage.apply(stage.t.vec(y))), cons.apply(y),
                               rtol=0, atol=1e-15)


def test_whole_tarp_solve_matches_numba():
    from unittest import mock

    import foldgen.solver.schedule as schedule
    from foldgen import metrics
    from foldgen.solver.backend_drjit_relax import relax_stage_on_host

    v, f, rest, d, pins = tarp_problem(wavelength=0.1, size=0.5)     # 1,681 vertices
    cons = Constraints(v, [ConstraintSpec("pin", pins)])

    def run(backend):
        return solve(v, f, rest, vertex_direction=d, vertex_wavelength=0.1,
                     vertex_regularity=0.1, vertex_side=0.0, constraints=cons, seed=0,
                     params=SolverParams(backend=backend, self_contact=False))

    ref = run("numba")
    device = run("drjit")                     # the whole relaxation on the device
    assert {h["backend"] for h in device.history} <= {"drjit-llvm", "drjit-cuda"}
    assert {h["backend"] for h in ref.history} == {"numba"}
    # drjit forces under relax.py's FIRE on the host
    with mock.patch.object(schedule, "relax_stage", relax_stage_on_host):
        host_fire = run("drjit")
    lam = metrics.dominant_wavelength(v, f, ref.vertex_position, direction=(1.0, 0.0, 0.0))
    assert lam == pytest.approx(0.1, rel=0.05)
    for res in (host_fire, device):
        assert res.converged and res.residual < 1e-3
        got = metrics.dominant_wavelength(v, f, res.vertex_position, direction=(1.0, 0.0, 0.0))
        assert got == pytest.approx(lam, rel=0.01)
        assert metrics.area_gain(v, res.vertex_position, f) == pytest.approx(
            metrics.area_gain(v, ref.vertex_position, f), rel=0.01)
        np.testing.assert_array_equal(res.vertex_position[pins], v[pins])
        assert abs(res.iterations - ref.iterations) <= 0.2 * ref.iterations
        # round-off apart, the same path: positions agree far below an edge length (6 mm)
        assert np.abs(res.vertex_position - ref.vertex_position).max() < 1e-3
    assert device.iterations > 0


def test_device_relaxation_records_its_backend():
    from foldgen.solver.backend_drjit import device_backend
    from foldgen.solver.backend_drjit_relax import relax_device

    runs = []
    for _ in range(2):
        problem, v = _stage("drjit", foundation=0.0)
        runs.append(relax_device(problem, v, tolerance=1e-2, max_iterations=300,
                                 allow_unconverged=True))
    out = runs[0]
    assert out.backend == problem.model.device == f"drjit-{device_backend()}"
    assert out.method == "fire" and out.iterations > 0
    assert np.isfinite(out.positions).all() and np.abs(out.positions - v).max() > 1e-4
    # no atomics: the same start gives the same positions, bit for bit
    np.testing.assert_array_equal(runs[1].positions, out.positions)
    assert runs[1].iterations == out.iterations


def _tiny(**params):
    v, f = grid_mesh(9, 9, size=(0.4, 0.4))
    edges, _ = mesh_edges(f)
    rest = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1) * 1.1
    return v, f, rest, SolverParams(backend="drjit", **params)


@pytest.mark.parametrize("params, colliders, match", [
    (dict(method="lbfgs", self_contact=False), None, "solver.method.*lbfgs"),
    (dict(self_contact=True), None, "solver.self_contact = false"),
    (dict(self_contact=False), [{"type": "plane", "point": [0, 0, -1], "normal": [0, 0, 1]}],
     "collider"),
])
def test_unsupported_features_are_refused(params, colliders, match):
    v, f, rest, p = _tiny(**params)
    cols = build_colliders(colliders) if colliders else None
    with pytest.raises(SolverError, match=match) as info:
        solve(v, f, rest, vertex_direction=np.zeros((len(v), 3)), vertex_wavelength=0.1,
              vertex_regularity=0.1, vertex_side=0.0, params=p, colliders=cols)
    assert isinstance(info.value, FoldgenError) and info.value.exit_status == 2
    assert "solver.backend = 'numba'" in str(info.value)


def test_rigid_constraints_are_refused():
    v, f, rest, p = _tiny(self_contact=False)
    cons = Constraints(v, [ConstraintSpec("rigid", v[:, 0] < -0.15)], faces=f)
    with pytest.raises(SolverError, match="rigid"):
        solve(v, f, rest, vertex_direction=np.zeros((len(v), 3)), vertex_wavelength=0.1,
              vertex_regularity=0.1, vertex_side=0.0, params=p, constraints=cons)


def test_recipe_key_accepts_drjit_only_among_backends():
    from pydantic import ValidationError

    assert SolverParams(backend="drjit").backend == "drjit"
    with pytest.raises(ValidationError, match="backend"):
        SolverParams(backend="cuda")


def test_cli_refuses_lbfgs_on_drjit_with_exit_2(tmp_path, capsys):
    from foldgen.cli import main

    from tiny_recipe import tiny_recipe

    recipe = tmp_path / "tiny.toml"
    recipe.write_text(tiny_recipe())
    out = tmp_path / "out"
    status = main(["run", str(recipe), "-o", str(out), "--set", 'solver.backend="drjit"',
                   "--set", 'solver.method="lbfgs"'])
    assert status == 2
    err = capsys.readouterr().err
    assert "solver.method" in err and "lbfgs" in err and "'numba'" in err
    assert not out.exists()


@pytest.mark.parametrize("method", ["fire", "explicit"])
def test_device_relaxation_follows_relax_py(method):
    # relax_device against relax.relax with numba forces, from one start, with the
    # foundation, pins and a plane slider: the same iterations and, round-off apart, the
    # same positions after 80 steps (FIRE restarts included).
    from foldgen.solver.backend_drjit_relax import relax_device
    from foldgen.solver.relax import relax

    host, v = _stage("numba")
    dev, _ = _stage("drjit")
    rng = np.random.default_rng(7)
    x0 = v + rng.normal(scale=0.002, size=v.shape) * host.free[:, None]
    kw = dict(tolerance=1e-12, max_iterations=80, allow_unconverged=True, method=method)
    a = relax(host, x0, **kw)
    b = relax_device(dev, x0, **kw)
    assert a.iterations == b.iterations == 80
    moved = np.abs(a.positions - x0).max()
    assert moved > 1e-4
    np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=1e-9 * moved)
    assert b.residual == pytest.approx(a.residual, rel=1e-6)
    if method == "fire":
        assert getattr(b, "restarts", 0) == getattr(a, "restarts", 0)
