"""Issue #15, "Solve": the settle phase's bending kernel and its filter-free last round."""
import numpy as np
import pytest

from foldgen.solver import SolverParams, solve
from foldgen.solver import diffusion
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


def test_last_settle_round_skips_the_filter_with_the_same_positions(monkeypatch):
    v, f, rest, d, pins = tarp_problem(wavelength=0.1, size=0.6)
    calls = []
    original = diffusion.BandPassFilter.apply

    def counted(self, u):
        calls.append(1)
        return original(self, u)

    monkeypatch.setattr(diffusion.BandPassFilter, "apply", counted)
    fast = _solve(v, f, rest, d, pins)
    n_fast = len(calls)
    # the reference: the filter solved at every refresh, as before
    set_scale = ForceModel.set_drive_scale

    def never_free(self, scale, curvature_scale=1.0):
        set_scale(self, scale, curvature_scale)
        self.drive_free = False

    monkeypatch.setattr(ForceModel, "set_drive_scale", never_free)
    calls.clear()
    ref = _solve(v, f, rest, d, pins)
    last = ref.history[-1]
    assert last["phase"] == "settle" and last["pressure_scale"] == 0.0
    assert last["iterations"] >= 20, ref.history     # the last round did run a while
    # about one solve per 5 iterations of the last round fewer, nothing else changed
    assert len(calls) - n_fast >= last["iterations"] // 5 - 1, (len(calls), n_fast)
    assert fast.converged and ref.converged
    assert fast.iterations == ref.iterations
    assert np.array_equal(fast.vertex_position, ref.vertex_position)
