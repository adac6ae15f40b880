"""The paper's tarp (Fig. 6 left) folds as asked: wavelength, ridge direction, area, regularity,
no self-intersections, seeds. Long (a few seconds to ~15 s a case): ``-m slow``."""
import numpy as np
import pytest

from foldgen import metrics
from foldgen.solver import SolverParams, solve
from foldgen.solver.constraints import Constraints, ConstraintSpec

from reference_forces import tarp_problem

pytestmark = pytest.mark.slow

_CACHE = {}


def _tarp(wavelength=0.1, angle=0.0, regularity=None, seed=0):
    key = (wavelength, angle, regularity, seed)
    if key not in _CACHE:
        v, f, rest, d, pins = tarp_problem(wavelength=wavelength, angle_deg=angle)
        res = solve(v, f, rest, vertex_direction=d, vertex_wavelength=wavelength,
                    vertex_regularity=wavelength if regularity is None else regularity,
                    vertex_side=0.0, params=SolverParams(),
                    constraints=Constraints(v, [ConstraintSpec("pin", pins)]), seed=seed)
        _CACHE[key] = (v, f, d[0], res)
    return _CACHE[key]


@pytest.mark.parametrize("wavelength", [0.05, 0.1])
def test_tarp_wavelength_ridges_area_and_no_intersections(wavelength):
    v, f, d, res = _tarp(wavelength)
    x = res.vertex_position
    assert res.converged and res.residual < 1e-3
    measured = metrics.dominant_wavelength(v, f, x, direction=d)
    assert abs(measured / wavelength - 1) < 0.10, measured
    ridge = metrics.ridge_direction(v, f, x)
    assert metrics.angle_difference(ridge, 90.0) < 10.0, ridge
    assert abs(metrics.area_gain(v, x, f) / 1.5 - 1) < 0.05
    assert metrics.self_intersections(x, f) == 0


def test_growth_at_45_degrees_turns_the_ridges():
    v, f, d, res = _tarp(0.1, angle=45.0)
    x = res.vertex_position
    ridge = metrics.ridge_direction(v, f, x)
    assert metrics.angle_difference(ridge, 135.0) < 10.0, ridge
    straight = metrics.ridge_direction(*_tarp(0.1)[:2], _tarp(0.1)[3].vertex_position)
    assert abs(metrics.angle_difference(ridge, straight) - 45.0) < 10.0
    assert metrics.self_intersections(x, f) == 0


def _ridge_coherence(v, x, separation=0.5):
    """Mean correlation of height profiles along x taken ``separation`` apart along the
    ridges (y): 1 for straight ridges, lower where they bend, break or branch."""
    n = int(round(np.sqrt(len(v))))
    z = x[:, 2].reshape(n, n)                      # rows: y, columns: x
    cols = np.abs(v[:n, 0]) < 0.4
    step = int(round(separation / (v[n, 1] - v[0, 1])))
    rows = np.flatnonzero(np.abs(v[::n, 1]) < 0.45)
    pairs = [(i, i + step) for i in rows if i + step in rows]
    return float(np.mean([np.corrcoef(z[i, cols], z[j, cols])[0, 1] for i, j in pairs]))


def test_large_regularity_gives_longer_coherent_ridges():
    # metrics.regularity saturates for ridges this straight (it reads ~3.9 for both), so the
    # test measures ridge coherence over half the tarp directly.
    v, f, _, loose = _tarp(0.1, regularity=0.03)
    _, _, _, tight = _tarp(0.1, regularity=0.5)
    c_loose = _ridge_coherence(v, loose.vertex_position)
    c_tight = _ridge_coherence(v, tight.vertex_position)
    assert c_tight > 0.95, c_tight
    assert c_tight > c_loose + 0.1, (c_loose, c_tight)
    assert metrics.regularity(v, f, tight.vertex_position) >= 0.95 * metrics.regularity(
        v, f, loose.vertex_position)


def test_seeds_repeat_exactly_and_differ_with_same_statistics():
    v, f, d, a = _tarp(0.1, seed=0)
    b = solve(v, f, tarp_problem(wavelength=0.1)[2], vertex_direction=np.tile(d, (len(v), 1)),
              vertex_wavelength=0.1, vertex_regularity=0.1, vertex_side=0.0,
              constraints=Constraints(v, [ConstraintSpec("pin", tarp_problem(0.1)[4])]), seed=0)
    np.testing.assert_array_equal(a.vertex_position, b.vertex_position)
    _, _, _, c = _tarp(0.1, seed=1)
    xa, xc = a.vertex_position, c.vertex_position
    # another pattern: heights decorrelated, not a copy ...
    corr = np.corrcoef(xa[:, 2], xc[:, 2])[0, 1]
    assert abs(corr) < 0.9
    # ... with the same statistics
    wa = metrics.dominant_wavelength(v, f, xa, direction=d)
    wc = metrics.dominant_wavelength(v, f, xc, direction=d)
    assert abs(wa / wc - 1) < 0.05
    assert abs(metrics.area_gain(v, xa, f) / metrics.area_gain(v, xc, f) - 1) < 0.01
    assert abs(np.std(xa[:, 2]) / np.std(xc[:, 2]) - 1) < 0.15
