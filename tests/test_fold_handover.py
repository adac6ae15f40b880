"""The guarded loose hand-over of the last fold phase (``solver.fold_handover``, issue #15;
staging.FoldHandover, docs/solver.md "The flat-start trap").

A sheet pinned all round is force-free while flat, so a fold phase allowed to stop at 10 ×
the tolerance stopped at iteration 0 and the sheet stayed flat (area −33 %). The guard arms
the loose tolerance only once the folds have taken up the growth's compression.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from foldgen import robustness as R
from foldgen.solver import staging
from foldgen.solver.lbfgs import _device_handover
from foldgen.solver.relax import RelaxOutcome
from foldgen.solver.rest import RestModel
from foldgen.surface.primitives import make_primitive
from foldgen.surface.topology import mesh_edges


def _sheet_rest(factor):
    """A flat 1 m grid whose rest lengths are the base's × ``factor`` along x (RestModel)."""
    sheet = make_primitive("grid", 0.1, size=(1.0, 1.0))
    v = np.asarray(sheet.vertices, np.float64)
    edges, _ = mesh_edges(np.asarray(sheet.faces))
    d = v[edges[:, 1]] - v[edges[:, 0]]
    rest = np.linalg.norm(d * [factor, 1.0, 1.0], axis=1)
    return v, RestModel(v, sheet.faces, rest)


def test_area_compression_reads_the_missing_rest_area():
    v, rest = _sheet_rest(1.5)
    assert staging.area_compression(v, rest.faces, rest.tri_rest_area) == pytest.approx(
        1.0 / 3.0, rel=1e-9)
    stretched = v * [1.5, 1.0, 1.0]            # the rest shape itself: nothing is missing
    assert staging.area_compression(stretched, rest.faces, rest.tri_rest_area) == pytest.approx(
        0.0, abs=1e-12)
    # stretched triangles count nothing, they do not offset compressed ones
    assert staging.area_compression(v * [2.0, 1.0, 1.0], rest.faces, rest.tri_rest_area) == 0.0


def test_the_guard_arms_only_once_the_compression_is_taken_up():
    v, rest = _sheet_rest(1.5)
    guard = staging.FoldHandover(rest, 1e-2)
    assert guard.base_compression == pytest.approx(1.0 / 3.0)
    assert not guard.ready(v, 0) and guard.compression_left == pytest.approx(1.0)
    half = v * [1.0 + 0.5 * 0.8, 1.0, 1.0]    # 80 % of the growth in the plane: 1/6 left
    assert not guard.ready(half, 3)            # tested at most every HANDOVER_CHECK_EVERY
    assert guard.ready(half, staging.HANDOVER_CHECK_EVERY)
    assert guard.armed_at == staging.HANDOVER_CHECK_EVERY
    assert guard.compression_left == pytest.approx((1 - 1.4 / 1.5) * 3.0)
    assert guard.ready(v, 99)                  # armed stays armed
    # no growth to fold (the rest shape is the base): armed from the start
    _, same = _sheet_rest(1.0)
    assert staging.FoldHandover(same, 1e-2).ready(v, 0)


def _quick(case_id, *overrides):
    case = R.select(R.matrix(), f"^{case_id}$")[0]
    return R.run_case(dataclasses.replace(case, overrides=case.overrides + overrides),
                      quick=True, measure_world=False)


def test_a_sheet_pinned_all_round_folds_with_the_loose_handover(monkeypatch):
    """angle00-bnd-refoff (1,681 vertices, pinned all round, ×1.5 along x, λ 0.2): flat, its
    fold phase starts at a residual of 3.7e-3, under 10 × the tolerance."""
    r = _quick("angle00-bnd-refoff", "solver.fold_handover=10")
    assert r.status == "converged" and r.iterations > 100
    assert abs(r.area_error) < 0.03 and abs(r.lambda_error) < 0.1
    # the same solve with the guard disarmed falls into the trap: flat, no folds to measure
    monkeypatch.setattr(staging, "HANDOVER_COMPRESSION_LEFT", np.inf)
    trapped = _quick("angle00-bnd-refoff", "solver.fold_handover=10")
    assert trapped.iterations == 0 and trapped.area_error < -0.3


def _solve_quick(case_id, *overrides):
    """The quick case's solve itself (SolveResult, with its history)."""
    from foldgen.pipeline.contracts import SolveInput
    from foldgen.pipeline.stages import prepare_solve
    from foldgen.recipe import load_recipe
    from foldgen.solver.solve import solve

    case = R.select(R.matrix(), f"^{case_id}$")[0]
    recipe = load_recipe(R.BASE_DIR / f"{case.recipe}.toml",
                         case.all_overrides(True) + list(overrides))
    prep = prepare_solve(SolveInput.of(recipe.model))
    return solve(prep.surface.vertices, prep.surface.faces, prep.edge_rest_length,
                 **prep.solve_kwargs())


def test_the_loose_handover_still_shortens_a_solve():
    """Once armed the loose tolerance still cuts the last fold phase (angle00-bnd-refoff,
    measured 495 → 270 fold iterations, 762 → 562 in all). The final settle's length depends
    on its start (docs/solver.md, "Convergence robustness"), so on other quick sheets the
    total moved less than the fold phase (angle00-lr-refoff: fold 584 → 166, total 1,415 →
    1,514): the fold phase is the figure the hand-over controls."""
    tight = _solve_quick("angle00-bnd-refoff", "solver.fold_handover=1")
    loose = _solve_quick("angle00-bnd-refoff", "solver.fold_handover=10")
    assert tight.converged and loose.converged

    def last_fold(res):
        return [h for h in res.history if h["phase"] == "fold"][-1]

    a, b = last_fold(tight), last_fold(loose)
    assert "handover" not in a and b["handover"]["armed_at"] is not None
    assert 0 < b["handover"]["armed_at"] <= b["iterations"]
    assert 1e-3 <= b["residual"] < 1e-2 and a["residual"] < 1e-3
    assert 0 < b["iterations"] < 0.8 * a["iterations"]
    assert 0 < loose.iterations < tight.iterations


class _Guard:
    """A FoldHandover stand-in: armed from iteration ``armed`` on (None: never)."""

    def __init__(self, armed):
        self.tolerance, self.armed = 1e-2, armed

    def ready(self, x, iteration):
        return self.armed is not None and iteration >= self.armed


def _device(calls, script):
    """A relax_device stand-in returning the scripted (iterations, residual) per call."""

    def relax_device(problem, x, *, tolerance, max_iterations, **kw):
        it, res = script[len(calls)]
        calls.append((tolerance, max_iterations))
        return RelaxOutcome(np.asarray(x) + 1.0, it, res, res < tolerance, [(0, 1.0), (it, res)],
                            1.0, restarts=2)
    return relax_device


def test_a_device_relaxation_goes_on_to_the_tolerance_from_a_flat_start():
    x = np.zeros((2, 3))
    calls = []
    out = _device_handover(_device(calls, [(0, 4e-3), (300, 8e-4)]), _Guard(None), None, x,
                           tolerance=1e-3, max_iterations=1000, method="fire")
    assert calls == [(1e-2, 1000), (1e-3, 1000)]
    assert out.iterations == 300 and out.converged and out.restarts == 4
    assert out.history[-1] == (300, 8e-4)
    np.testing.assert_array_equal(out.positions, x + 2.0)
    # armed when the loose tolerance is met: one relaxation
    calls = []
    out = _device_handover(_device(calls, [(120, 4e-3)]), _Guard(0), None, x,
                           tolerance=1e-3, max_iterations=1000, method="fire")
    assert calls == [(1e-2, 1000)] and out.iterations == 120 and out.residual == 4e-3
