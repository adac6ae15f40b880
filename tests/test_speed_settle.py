"""Issue #15, "Solve": the settle phase's bending kernel and its filter-free last round."""
import numpy as np
import pytest

from foldgen.solver import SolverParams, solve
from foldgen.solver import diffusion, schedule
from foldgen.solver.constraints import Constraints, ConstraintSpec
from foldgen.solver.forces import ForceModel
from foldgen.solver.settle import SettleBending

from reference_forces import grid_mesh, tarp_problem


def _bending(seed=0, n=25):
    v, f = grid_mesh(n, n)
    rng = np.random.default_rng(seed)
    v = v + rng.normal(scale=0.2 / n, size=v.shape)      # a bumpy, irregular start
    nrm = rng.normal(size=v.shape)
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    area = rng.uniform(0.5, 1.5, len(v)) / n**2
    bend = SettleBending(v, f, area, nrm, rng.normal(size=len(v)),
                         rng.uniform(1.0, 2.0, len(v)))
    return bend, v + rng.normal(scale=0.5 / n, size=v.shape)


@pytest.mark.parametrize("seed", [0, 1])
def test_bending_kernel_equals_the_scipy_expression(seed):
    bend, x = _bending(seed)
    fast, ref = bend.force(x), bend.force_scipy(x)
    assert np.abs(ref).max() > 1.0                  # not a trivially zero force
    assert np.count_nonzero(np.abs(fast).sum(axis=1)) > 0.9 * len(x)
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert np.array_equal(fast, ref)                # same sums in the same order
    # a second call reuses the scratch and still answers for its own positions
    x2 = x[::-1].copy()
    assert np.array_equal(bend.force(x2), bend.force_scipy(x2))


def test_bending_kernel_is_the_energy_gradient():
    bend, x = _bending(2, n=12)
    f = bend.force(x)
    rng = np.random.default_rng(3)
    d = rng.normal(size=x.shape)
    h = 1e-6
    slope = (bend.energy(x + h * d) - bend.energy(x - h * d)) / (2 * h)
    assert slope == pytest.approx(-np.sum(f * d), rel=1e-6)


def test_bending_kernel_refuses_wrong_shapes():
    bend, x = _bending(0, n=6)
    with pytest.raises(ValueError, match="positions must be"):
        bend.force(x[:-1])


def test_membrane_only_kernel_equals_the_geometry_kernels_membrane():
    from foldgen.solver import kernels
    from foldgen.solver.rest import RestModel

    v, f, rest, d, pins = tarp_problem(wavelength=0.5, size=1.0)
    r = RestModel(v, f, rest * 1.1)
    rng = np.random.default_rng(5)
    x = v + rng.normal(scale=0.01, size=v.shape)
    model = ForceModel(r, stretch_stiffness=2.0, incompressibility=1.5,
                       curvature_stiffness=1.0, pressure=1.0, vertex_wavelength=0.5,
                       vertex_bias=0.1)
    geom = model.geometry(x)
    fm = np.full_like(x, np.nan)
    energy = kernels.membrane_only(x, r.faces, r.tri_shape_gradient, r.tri_rest_area,
                                   model.lam, model.mu, fm)
    assert np.abs(geom.membrane).max() > 0.1          # stretched and bumpy: a real force
    assert np.array_equal(fm, geom.membrane) and energy == geom.energy
    out = np.empty_like(x)
    assert not model.membrane_total(x, out)            # the drive is on
    model.set_drive_scale(0.0, 0.0)
    assert model.membrane_total(x, out)
    assert np.array_equal(out, model.total(model.geometry(x), np.zeros(len(x))))


def test_drive_free_model_only_after_both_scales_are_zero():
    v, f, rest, d, pins = tarp_problem(wavelength=0.5, size=1.0)
    from foldgen.solver.rest import RestModel

    model = ForceModel(RestModel(v, f, rest), stretch_stiffness=1.0, incompressibility=1.0,
                       curvature_stiffness=1.0, pressure=1.0, vertex_wavelength=0.5,
                       vertex_bias=0.1)
    assert not model.drive_free
    model.set_drive_scale(0.0, 1.0)
    assert not model.drive_free
    model.set_drive_scale(0.3, 0.3)
    assert not model.drive_free
    model.set_drive_scale(0.0, 0.0)
    assert model.drive_free


def _solve(v, f, rest, d, pins):
    return solve(v, f, rest, vertex_direction=d, vertex_wavelength=0.1, vertex_regularity=0.1,
                 vertex_side=0.0, params=SolverParams(self_contact=False),
                 constraints=Constraints(v, [ConstraintSpec("pin", pins)]), seed=0)


def _count_geometry(monkeypatch):
    """A list that gets one entry per ForceModel.geometry call (a geometry pass)."""
    calls = []
    geometry = ForceModel.geometry

    def counted_geometry(self, x):
        calls.append(1)
        return geometry(self, x)

    monkeypatch.setattr(ForceModel, "geometry", counted_geometry)
    return calls


def test_last_settle_round_skips_the_filter_with_the_same_positions(monkeypatch):
    v, f, rest, d, pins = tarp_problem(wavelength=0.1, size=0.6)
    calls = []
    original = diffusion.BandPassFilter.apply

    def counted(self, u):
        calls.append(1)
        return original(self, u)

    monkeypatch.setattr(diffusion.BandPassFilter, "apply", counted)
    geometry_calls = _count_geometry(monkeypatch)
    fast = _solve(v, f, rest, d, pins)
    n_fast, g_fast = len(calls), len(geometry_calls)
    # the reference: the filter solved at every refresh, as before
    set_scale = ForceModel.set_drive_scale

    def never_free(self, scale, curvature_scale=1.0):
        set_scale(self, scale, curvature_scale)
        self.drive_free = False

    monkeypatch.setattr(ForceModel, "set_drive_scale", never_free)
    calls.clear()
    geometry_calls.clear()
    ref = _solve(v, f, rest, d, pins)
    last = ref.history[-1]
    assert last["phase"] == "settle" and last["pressure_scale"] == 0.0
    assert last["iterations"] >= 20, ref.history     # the last round did run a while
    # about one solve per refresh of the last round fewer, nothing else changed
    every = schedule.SETTLE_FINAL_REFRESH_EVERY or 5
    assert len(calls) - n_fast >= last["iterations"] // every - 1, (len(calls), n_fast)
    # ... and between refreshes the membrane force alone, no geometry (4 in 5 evaluations)
    assert len(geometry_calls) - g_fast >= 0.7 * last["iterations"], (len(geometry_calls),
                                                                       g_fast)
    assert fast.converged and ref.converged
    assert fast.iterations == ref.iterations
    assert np.array_equal(fast.vertex_position, ref.vertex_position)


def _record_warm_starts(monkeypatch):
    """The ``warm`` argument of every FIRE relaxation of the solves that follow, in order."""
    from foldgen.solver import relax as relax_module

    starts = []
    original = relax_module.relax

    def spy(problem, x0, **kw):
        starts.append(kw.get("warm"))
        return original(problem, x0, **kw)

    monkeypatch.setattr("foldgen.solver.lbfgs.relax", spy)
    return starts


def test_settle_rounds_go_on_with_the_fire_state(monkeypatch):
    from foldgen.solver import relax as relax_module
    from foldgen.solver import schedule

    v, f, rest, d, pins = tarp_problem(wavelength=0.1, size=0.6)
    starts = _record_warm_starts(monkeypatch)
    warm = _solve(v, f, rest, d, pins)
    warm_starts = list(starts)
    monkeypatch.setattr(schedule, "SETTLE_WARM_START", False)
    starts.clear()
    cold = _solve(v, f, rest, d, pins)
    assert warm.converged and cold.converged
    settle = [i for i, h in enumerate(warm.history) if h["phase"] == "settle"]
    assert len(settle) == 4                          # three rounds and the final settle
    # each settle round started from the state of the relaxation before it: its step and
    # velocities, not FIRE_DT_START at rest; the final settle afresh (SETTLE_WARM_FINAL)
    for i in settle[:-1]:
        state = warm_starts[i]
        assert isinstance(state, relax_module.FireState), warm.history[i]
        assert state.dt > relax_module.FIRE_DT_START and np.abs(state.velocity).max() > 0
    assert warm_starts[settle[-1]] is None
    assert all(s is None for s in starts)            # off: every relaxation starts afresh
    rounds = lambda res: sum(h["iterations"] for h in res.history[:-1]
                             if h["phase"] == "settle")
    assert rounds(warm) < 0.8 * rounds(cold), (rounds(warm), rounds(cold))
    assert metrics_area(v, f, warm) == pytest.approx(metrics_area(v, f, cold), abs=0.01)


def metrics_area(v, f, res):
    from foldgen import metrics

    return metrics.area_gain(v, res.vertex_position, f)


def test_hold_pins_equals_apply_and_project():
    from foldgen.solver.constraints import Constraints, ConstraintSpec

    rng = np.random.default_rng(6)
    rest = rng.normal(size=(50, 3))
    pins = np.zeros(50, bool)
    pins[[3, 7, 20]] = True
    c = Constraints(rest, [ConstraintSpec("pin", pins)])
    assert c.pins_only
    x, vel = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    x1, v1 = x.copy(), vel.copy()
    c.hold_pins(x1, v1)
    assert np.array_equal(x1, c.apply(x)) and np.array_equal(v1, c.project_velocity(vel))
    assert np.array_equal(x1[pins], rest[pins]) and not v1[pins].any()
    plane = Constraints(rest, [ConstraintSpec("plane", ~pins, normal=(0.0, 0.0, 1.0))])
    assert not plane.pins_only
    with pytest.raises(ValueError, match="pins only"):
        plane.hold_pins(x1, v1)


def test_final_settle_starts_warm_when_asked(monkeypatch):
    from foldgen.solver import relax as relax_module
    from foldgen.solver import schedule

    v, f, rest, d, pins = tarp_problem(wavelength=0.1, size=0.6)
    starts = _record_warm_starts(monkeypatch)
    monkeypatch.setattr(schedule, "SETTLE_WARM_FINAL", True)
    res = _solve(v, f, rest, d, pins)
    assert res.converged and res.history[-1]["pressure_scale"] == 0.0
    assert isinstance(starts[-1], relax_module.FireState)


def test_final_settle_refreshes_its_masses_less_often_for_the_same_state(monkeypatch):
    """SETTLE_FINAL_REFRESH_EVERY: fewer geometry passes in the final settle, the same
    relaxations before it, and its state within its tolerance's spread of a refresh every 5
    iterations (0.5 mm on this 0.6 m tarp, λ 0.1 m; 0.18 µm on the 50k tarp)."""
    v, f, rest, d, pins = tarp_problem(wavelength=0.1, size=0.6)
    geometry_calls = _count_geometry(monkeypatch)
    assert schedule.SETTLE_FINAL_REFRESH_EVERY == 20
    fast = _solve(v, f, rest, d, pins)
    g_fast = len(geometry_calls)
    monkeypatch.setattr(schedule, "SETTLE_FINAL_REFRESH_EVERY", None)
    geometry_calls.clear()
    ref = _solve(v, f, rest, d, pins)
    last = ref.history[-1]
    assert last["phase"] == "settle" and last["pressure_scale"] == 0.0
    assert last["iterations"] >= 40, ref.history
    # a geometry pass every 20 instead of every 5 iterations of the final settle
    assert len(geometry_calls) - g_fast >= last["iterations"] // 5 - last["iterations"] // 20 - 2
    assert fast.converged and ref.converged
    # the same relaxations before it; the final settle within its tolerance's spread
    assert ([h["iterations"] for h in fast.history][:-1]
            == [h["iterations"] for h in ref.history][:-1])
    assert abs(fast.history[-1]["iterations"] - last["iterations"]) <= 0.2 * last["iterations"]
    dx = np.abs(fast.vertex_position - ref.vertex_position).max()
    print("final settle", fast.history[-1]["iterations"], last["iterations"], "dx", dx)
    assert 0 < dx < 1e-3
