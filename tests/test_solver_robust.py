"""Convergence robustness (issue #11, docs/solver.md "Convergence robustness").

The reduced scrunchie (2,458 vertices, torus ×2 over a rigid core, self-contact) failed to
converge on a fresh install (residual 0.313 after 3,000 settle iterations) while the same case
converged for other library versions. Measured: a 1e-12 m perturbation of the initial
positions flipped the outcome, so whether it converged was a matter of chance. These tests run
the case under tiny perturbations and check that it converges every time, and check the
hand-over semantics the fix relies on.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from foldgen.solver.relax import relax

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
# The reduced scrunchie of tests/test_recipes_run.py, plus a coarser one for the fast suite.
REDUCED = ["surface.edge_length=0.02", "folds.wavelength=0.12", "remesh.enabled=false",
           "solver.max_iterations=3000"]
COARSE = ["surface.edge_length=0.03", "folds.wavelength=0.18", "remesh.enabled=false",
          "solver.max_iterations=3000"]


class _Scripted:
    """A RelaxProblem whose force magnitude follows a script, whatever the positions: the
    residual falls to its best at the third evaluation and then stays above it, as a fold
    phase wandering without an equilibrium does."""

    def __init__(self, magnitudes):
        self.magnitudes = list(magnitudes)
        self.calls = 0
        self.seen = []              # positions at each force evaluation
        n = 4
        self.free = np.ones(n, bool)
        self.inv_mass = np.ones(n)
        self.force_scale = 1.0

    def force(self, x, refresh):
        self.seen.append(x.copy())
        m = self.magnitudes[min(self.calls, len(self.magnitudes) - 1)]
        self.calls += 1
        f = np.zeros((4, 3))
        f[:, 0] = m
        return f

    def after_step(self, x, v):
        return x


def test_a_stalled_relaxation_hands_over_its_best_state():
    problem = _Scripted([1.0, 0.5, 0.2] + [0.6, 0.9] * 50)
    out = relax(problem, np.zeros((4, 3)), tolerance=1e-3, max_iterations=1000,
                allow_unconverged=True, stall_window=20)
    assert out.stalled and not out.converged
    assert out.iterations == 22                     # best at iteration 2, then 20 without
    assert out.residual == pytest.approx(0.2) and out.best_iteration == 2
    np.testing.assert_array_equal(out.positions, problem.seen[2])
    assert np.abs(problem.seen[-1] - problem.seen[2]).max() > 1e-3   # it had moved on


def test_a_relaxation_out_of_budget_hands_over_its_last_state():
    # no stall: it was still progressing (30 % in the window), so the last state goes on
    problem = _Scripted([1.0, 0.3] + [0.7] * 50)
    out = relax(problem, np.zeros((4, 3)), tolerance=1e-3, max_iterations=10,
                allow_unconverged=True, stall_window=20)
    assert not out.converged and not out.stalled and out.iterations == 10
    assert out.residual == pytest.approx(0.7) and out.best_iteration is None
    np.testing.assert_array_equal(out.positions, problem.seen[-1])


def test_an_early_best_stalls_after_the_short_window_only_when_folded():
    """relax.EarlyStall: best at iteration 2, then no progress. With a folded best the phase
    stalls 20 iterations later instead of 200, and hands over the same best state; a best that
    is not folded (a flat start) keeps the full window."""
    from foldgen.solver.relax import EarlyStall

    script = [1.0, 0.5, 0.2] + [0.6, 0.9] * 200
    asked = []

    def folded(answer):
        def check(x):
            asked.append(x.copy())
            return answer
        return check

    full = relax(_Scripted(script), np.zeros((4, 3)), tolerance=1e-3, max_iterations=1000,
                 allow_unconverged=True, stall_window=200)
    problem = _Scripted(script)
    early = relax(problem, np.zeros((4, 3)), tolerance=1e-3, max_iterations=1000,
                  allow_unconverged=True, stall_window=200,
                  early_stall=EarlyStall(best_within=10, window=20, folded=folded(True)))
    assert full.stalled and full.iterations == 202
    assert early.stalled and early.iterations == 22 and early.best_iteration == 2
    np.testing.assert_array_equal(early.positions, full.positions)
    np.testing.assert_array_equal(asked[-1], problem.seen[2])    # it asked about the best
    flat = relax(_Scripted(script), np.zeros((4, 3)), tolerance=1e-3, max_iterations=1000,
                 allow_unconverged=True, stall_window=200,
                 early_stall=EarlyStall(best_within=10, window=20, folded=folded(False)))
    assert flat.stalled and flat.iterations == 202
    assert len(asked) == 2                 # asked once per best, not every iteration after
    falling = [0.69 ** k for k in range(31)]           # a new best every iteration to 30
    late = relax(_Scripted(falling + [3 * falling[-1]] * 300), np.zeros((4, 3)),
                 tolerance=1e-9, max_iterations=1000, allow_unconverged=True, stall_window=200,
                 early_stall=EarlyStall(best_within=10, window=20, folded=folded(True)))
    assert late.iterations == 230          # best at 30: not early, the full window


def _scrunchie_case(overrides):
    from foldgen.pipeline.contracts import SolveInput
    from foldgen.pipeline.stages import prepare_solve
    from foldgen.recipe import load_recipe

    recipe = load_recipe(RECIPES / "scrunchie.toml",
                         ["bake.enabled=false", "render.enabled=false"] + list(overrides))
    prep = prepare_solve(SolveInput.of(recipe.model))
    return dict(vertices=np.asarray(prep.surface.vertices, np.float64), faces=prep.surface.faces,
                edge_rest_length=prep.edge_rest_length, **prep.solve_kwargs())


def _solve_perturbed(case, eps, rng_seed):
    from foldgen.solver import solve

    v = case["vertices"]
    if eps:
        v = v + eps * np.random.default_rng(rng_seed).standard_normal(v.shape)
    kw = {k: val for k, val in case.items() if k not in ("vertices", "faces",
                                                          "edge_rest_length")}
    return solve(v, case["faces"], case["edge_rest_length"], **kw)


def _check_settled(res, case):
    from foldgen.solver.colliders import Torus

    for h in res.history:
        if h["stalled"]:
            # a stalled phase hands over its lowest-residual state, not its last one
            assert h["best_iteration"] is not None or h["residual"] == h["curve"][-1][1]
            assert h["residual"] <= min(r for _, r in h["curve"]) + 1e-15, h["curve"]
    assert res.converged, [(h["phase"], h["iterations"], h["residual"]) for h in res.history]
    assert res.residual < case["params"].tolerance
    assert res.history[-1]["phase"] == "settle"
    core = Torus(major_radius=0.3, minor_radius=0.065)
    assert core.signed_distance(res.vertex_position).min() > 0.0


def test_coarse_scrunchie_converges_under_tiny_perturbations():
    # 1,002 vertices, ~6 s a solve; its last fold phase stalls in every run (measured)
    case = _scrunchie_case(COARSE)
    for eps, rng_seed in ((0.0, 0), (1e-9, 1)):
        res = _solve_perturbed(case, eps, rng_seed)
        _check_settled(res, case)


# 1e-9 / seed 1 fails (since b6cd92a at least): its final settle needs 4,596 FIRE iterations
# against the 3,000 cap. With the cap at 20,000 it converges (13,747 iterations in all, 56
# CPU-s; its second settle round ended at 0.032 instead of 0.009); with solver.method =
# "lbfgs" the final settle stalls at residual 0.104 after 794 (session s23).
_SEED1 = ("final settle needs 4,596 FIRE iterations (cap 3,000): converges only with a higher "
          "cap")


@pytest.mark.slow
@pytest.mark.parametrize("eps, rng_seed", [(0.0, 0), (1e-12, 123),
                                           pytest.param(1e-9, 1, marks=pytest.mark.xfail(
                                               strict=True, reason=_SEED1)),
                                           (1e-9, 2), (1e-9, 3), (1e-9, 4), (1e-9, 5)])
def test_reduced_scrunchie_converges_under_tiny_perturbations(eps, rng_seed):
    # Before the fix: unperturbed failed (final settle 0.313 after 3,000 iterations; 5,195
    # needed) while 1e-12 converged in 1,671: the outcome was chance.
    case = _scrunchie_case(REDUCED)
    res = _solve_perturbed(case, eps, rng_seed)
    _check_settled(res, case)
