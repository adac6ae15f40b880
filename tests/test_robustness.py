"""Robustness matrix of issue #12 (item 4): foldgen.robustness cases run to the matrix's rule.

A case passes when its solve converges (residual below the tolerance) with |λ error| ≤ 10 %
(material frame), |area error| ≤ 3 % (against the attainable area: rest lengths, pinned edges
held) and no self-intersecting
triangle pair. Time is not asserted here (the budget, 30 s per 20k vertices, is the benchmark's:
benchmarks/robustness.py); a case is capped at a time, process CPU time since run_case's
``clock="cpu"`` (so other jobs on the machine do not make a case fail), and counts as failed
("stalled") beyond it.

The default suite runs a few reduced cases (quick sizes, ~1,700 vertices); cases that fail today
are ``xfail(strict=True)`` with the failure measured (docs/benchmarks.md, "Robustness matrix
(before the new equilibrium method)"), so a fix shows up as an unexpected pass. The whole
matrix at full size is ``-m slow``. The world-frame wavelength (foldgen.analysis_world) is
tested on synthetic folds here.
"""
from __future__ import annotations

import numpy as np
import pytest

from foldgen import analysis_world as aw
from foldgen import robustness as R

CASES = {c.id: c for c in R.matrix()}


def _assert_case(r):
    assert r.status == "converged", (r.status, r.message, r.residual, r.iterations)
    assert r.residual < 1e-3, r.residual
    err = r.gated_lambda_error
    assert err is not None, r.message
    assert abs(err) <= R.LAMBDA_TOL, (r.band_base, r.wavelength, r.requested_wavelength)
    assert abs(r.area_error) <= R.AREA_TOL, (r.area_gain, r.attainable_area_gain,
                                             r.expected_area_gain)
    # the rule's count: crossing pairs on curves that did not cross at rest
    assert r.self_intersections_new_curves == 0, (
        r.self_intersections_new_curves, r.self_intersections_created, r.self_intersections,
        r.self_intersections_base)


# Reduced cases that pass today (quick table of docs/benchmarks.md at c9f04a1: self_contact
# "auto", the per-vertex step cap; factor2 and ellipse crossed themselves before).
QUICK_PASS = ["angle00-bnd-refoff", "angle45-lr-refoff", "angle60-lr-refon", "angle90-bnd-refon",
              "factor1.2", "factor2", "ellipse", "gradient",
              # rooted at its feet since s25 (robustness.GRADIENT_PINS): 3,144 it., 5.7 CPU-s
              "woody-gradient",
              # the self-contact barrier and gap cap (s25, 1fc1352): 0 crossings on new curves
              # (13 and 29 before); 6,894 / 6,193 it., 29.2 / 26.9 CPU-s, λ +2.8 / +2.2 %
              "teapot-gradient", "teapot-fixed-gradient",
              # the barrier's masses by row sums (s26, 75c3bba): 5,933 it., 21.6-24.3 CPU-s,
              # λ +5.0 %, area -2.0 %, 0 crossings on new curves (8,508 it., over budget before)
              "suzanne-spots"]

# Reduced cases that fail today, with what was measured (quick table at c9f04a1).
QUICK_FAIL = {
    # three spots of 1.5 λ on a foundation (robustness.SPOT_FOUNDATION); self_contact "auto"
    # on since the gain is read where the surface grows (×1.49). With contact off (s22, no
    # foundation) it converged (6,511 it., 9.7 CPU-s) with λ −38 % and 298 crossings created.
    "teapot-spots": "stalled at the 60 CPU-s cap (6,150 iterations with the self-contact "
                    "barrier, 2026-12-18 17:20 UTC; 4,550 without): the contact layer is most "
                    "of its cost on the uneven mesh; given 92 CPU-s (s24) it converged with "
                    "λ +11.9 %, area -4.5 %",
}


# The original meshes are not in the repository: they live in shared/ beside the checkout (the
# development tree and CI have it; a bare clone elsewhere does not).
needs_shared = pytest.mark.skipif(not R.MESH_DIR.is_dir(),
                                  reason=f"{R.MESH_DIR} is absent (shared/ is not beside this checkout)")


def _uses_shared(case_id):
    return any(case_id.startswith(m + "-") and "-fixed-" not in case_id
               for m in ("teapot", "suzanne", "woody"))


@pytest.mark.parametrize("case_id", [
    pytest.param(k, marks=[needs_shared] if _uses_shared(k) else []) for k in QUICK_PASS])
def test_reduced_case_meets_the_rule(case_id):
    _assert_case(R.run_case(CASES[case_id], quick=True, wall_s=60))


@pytest.mark.parametrize("case_id", [
    pytest.param(k, marks=[pytest.mark.xfail(strict=True, reason=v)]
                 + ([needs_shared] if _uses_shared(k) else [])) for k, v in QUICK_FAIL.items()])
def test_reduced_case_known_failure(case_id):
    _assert_case(R.run_case(CASES[case_id], quick=True, wall_s=60))


# Full-size cases that fail today: benchmarks/robustness.py --clock cpu --wall 120 at 683bcfc
# (λ by the band spectrum, self-intersections counted when the solve created them, spots of
# 1.5 λ on the teapot and Suzanne), 2026-12-18, docs/benchmarks.md ("Mesh cases measured
# again"). Deterministic failures of the rule (not of time, which the tests do not assert)
# are strict. angle75-lr-refoff and woody-spots left this list: the band spectrum reads
# +0.9 % and +2.2 % where the FFT peak read the sheet's one diagonal defect (+222 %) and the
# free outline's bend (+191 %).
FULL_FAIL = {
    # with the self-contact barrier (s25, 1fc1352): no crossing on a new curve, λ still off
    "teapot-gradient": "converged, 0 crossing pairs on new curves (99 created before the "
                       "barrier), λ +13.4 %, over budget",
    # diverged at stage 2 with the barrier's diagonal masses (s25, 1fc1352: a vertex flattening
    # its own sliver triangle); with their row sums (s26, 75c3bba) it converges
    "teapot-fixed-gradient": "converged, 9,432 it., 0 crossing pairs on new curves (134 "
                             "created before the barrier), λ +12.6 %, area -2.9 %, over "
                             "budget (55 CPU-s)",
}
# Stopped by the 90 s wall cap on the shared machine (load 2–4): whether they converge at the
# iteration cap was not measured, so not strict. The seven sheet cases that were here
# (angle45-lr-refon, angle60-lr-refoff, angle75-lr-refon, angle90-lr-refoff, angle90-lr-refon,
# factor4, ellipse: self-contact rebuilds 68–87 % of the solve) converged within the rule
# after the partial pair-list updates: 25–52 s at load 2–3 (docs/benchmarks.md, "Self-contact
# cost"). Self-contact is off ("auto") on the spots cases below, on for the gradient ones.
# The teapot spots cases left for FULL_FAIL after the restart-storm fix (2ace88a). Suzanne's
# spots cases still stop at 90 s of CPU (5,800–7,000 iterations, 11–15 ms each at 27k
# vertices: the schedule's fold phases, settle rounds and final settle need more); the
# gradient cases spend it in the contact layer of the uneven mesh (docs/benchmarks.md, "Why
# the mesh cases stall").
FULL_STALLED = {k: "stalled at the 90 s cap (docs/benchmarks.md, 'Why the mesh cases stall')"
                for k in ("suzanne-spots", "suzanne-fixed-spots", "suzanne-gradient",
                          "suzanne-fixed-gradient",
                          # with contact off (whole-mesh gain) they converged in 16–17 CPU-s
                          # with 387–389 crossings created; "auto" now reads the gain where
                          # the spots grow and turns contact on: teapot-spots stalled at the
                          # 120 s cap (7,600 it., 09:30 UTC); the fixed copy was not re-run
                          "teapot-spots", "teapot-fixed-spots")}


def _full_marks(case_id):
    if _uses_shared(case_id) and not R.MESH_DIR.is_dir():
        return [needs_shared]
    if case_id in FULL_FAIL:
        return [pytest.mark.xfail(strict=True, reason=FULL_FAIL[case_id])]
    if case_id in FULL_STALLED:
        return [pytest.mark.xfail(strict=False, reason=FULL_STALLED[case_id])]
    return []


@pytest.mark.slow
@pytest.mark.parametrize("case_id", [pytest.param(k, marks=_full_marks(k)) for k in CASES])
def test_full_case_meets_the_rule(case_id):
    _assert_case(R.run_case(CASES[case_id], quick=False, wall_s=R.DEFAULT_WALL_S))


def test_known_failures_name_real_cases():
    assert set(QUICK_PASS) | set(QUICK_FAIL) <= set(CASES)
    assert set(FULL_FAIL) | set(FULL_STALLED) <= set(CASES)
    assert not set(FULL_FAIL) & set(FULL_STALLED)


# --------------------------------------------------------------------------- the matrix itself
def test_matrix_covers_the_issue():
    ids = list(CASES)
    assert len(ids) == len(set(ids))
    angle = [i for i in ids if i.startswith("angle")]
    assert len(angle) == 7 * 2 * 2                 # 0–90° by 15° × pins × refinement
    assert {int(i[5:7]) for i in angle} == {0, 15, 30, 45, 60, 75, 90}
    assert {i for i in ids if i.startswith("factor")} == {
        "factor1.2", "factor1.5", "factor2", "factor3", "factor4"}
    assert {"ellipse", "gradient"} <= set(ids)
    for mesh in ("teapot", "suzanne", "woody"):
        for paint in ("spots", "gradient"):
            assert f"{mesh}-{paint}" in ids
    assert R.select(R.matrix(), "^factor") == [CASES[i] for i in ids if i.startswith("factor")]
    # the low-poly Suzanne is solved on its smooth (Loop) surface, the others on their own
    for i in ids:
        if i.startswith(("suzanne", "teapot", "woody")):
            assert ("surface.subdivision=loop" in CASES[i].overrides) == i.startswith("suzanne")
            # the curved meshes' spots grow on a foundation (a skin on its body)
            assert (f"solver.foundation={R.SPOT_FOUNDATION}" in CASES[i].overrides) == (
                i.endswith("-spots") and not i.startswith("woody"))
            # the gradient cases pin the whole boundary, woody only its feet (rooted)
            if i.endswith("-gradient"):
                pins = [o for o in CASES[i].overrides if o.startswith("constraint=")]
                assert len(pins) == 1 and ("box" in pins[0]) == i.startswith("woody")


def test_budget_rule():
    assert R.budget_s(1_000) == 30.0
    assert R.budget_s(20_000) == 30.0
    assert R.budget_s(40_000) == 60.0


def test_a_case_past_its_wall_cap_is_stalled():
    r = R.run_case(CASES["factor4"], quick=True, wall_s=0.0)
    assert r.status == "stalled" and not r.passed
    assert r.iterations >= 50 and r.residual is not None


@needs_shared
def test_a_mesh_that_does_not_load_is_an_error_not_a_crash():
    import dataclasses

    case = CASES["suzanne-spots"]
    case = dataclasses.replace(case, overrides=case.overrides
                               + ("surface.repair_nonmanifold=false",))
    r = R.run_case(case, quick=True)
    assert r.status == "error" and "non-manifold edge" in r.message


# --------------------------------------------------------------------------- world-frame λ
def _sheet(edge=0.0125):
    from foldgen.surface.primitives import grid

    s = grid(edge_length=edge, size=(1.0, 1.0))
    return np.asarray(s.vertices, float), np.asarray(s.faces)


@pytest.mark.parametrize("angle", [0.0, 45.0])
def test_world_wavelength_follows_the_sheet_when_it_stretches(angle):
    from foldgen import metrics

    v, f = _sheet()
    lam, stretch = 0.1, 1.2
    t = np.radians(angle)
    d = np.array([np.cos(t), np.sin(t), 0.0])
    xi = v @ d
    folded = v + ((stretch - 1) * xi)[:, None] * d           # the sheet slides along d
    folded[:, 2] = 0.02 * np.sin(2 * np.pi * xi / lam)       # folds of λ in the material
    assert metrics.dominant_wavelength(v, f, folded, d) == pytest.approx(lam, rel=0.01)
    w = aw.world_wavelength(v, f, folded, d)
    assert w["wavelength"] == pytest.approx(stretch * lam, rel=0.01)
    assert w["crest_median"] == pytest.approx(stretch * lam, rel=0.01)
    assert w["crest_p10"] > 0.97 * stretch * lam and w["crest_p90"] < 1.03 * stretch * lam


def test_world_wavelength_ignores_sliding_within_each_fold():
    # material points move back and forth along d within each period (as on a buckle's
    # flanks): the world period is the material one
    v, f = _sheet(0.025)
    lam = 0.2
    d = np.array([1.0, 0.0, 0.0])
    xi = v[:, 0]
    folded = v - (0.9 * lam / (2 * np.pi) * np.sin(2 * np.pi * xi / lam))[:, None] * d
    folded[:, 2] = 0.05 * np.cos(2 * np.pi * xi / lam)
    w = aw.world_wavelength(v, f, folded, d)
    assert w["wavelength"] == pytest.approx(lam, rel=0.01)


def test_crest_spacing_sees_two_wavelengths():
    v, f = _sheet()
    folded = v.copy()
    x = v[:, 0]
    # λ 0.08 on the left half, 0.16 on the right (continuous phase)
    phase = np.where(x < 0, 2 * np.pi * x / 0.08, 2 * np.pi * x / 0.16)
    folded[:, 2] = 0.01 * np.sin(phase)
    w = aw.world_wavelength(v, f, folded, np.array([1.0, 0.0, 0.0]))
    assert w["crest_p10"] == pytest.approx(0.08, rel=0.05)
    assert w["crest_p90"] == pytest.approx(0.16, rel=0.05)


def test_wavenumber_wavelength_on_a_sinusoid():
    v, f = _sheet()
    lam = 0.1
    folded = v.copy()
    folded[:, 2] = 0.02 * np.sin(2 * np.pi * v[:, 0] / lam)
    got = aw.wavenumber_wavelength(v, f, folded, frame="base")
    # measured 0.0947 at 8 edges per λ (the discrete operators read k ~5 % high)
    assert got == pytest.approx(lam, rel=0.07)
    stretched = folded.copy()
    stretched[:, 0] *= 1.2
    world = aw.wavenumber_wavelength(v, f, stretched, frame="world", wavelength=lam)
    assert world / got == pytest.approx(1.2, rel=0.05)
    assert aw.wavenumber_wavelength(v, f, v.copy()) is None


def test_project_onto_base_sphere():
    from foldgen.surface.primitives import make_primitive

    s = make_primitive("sphere", 0.05, radius=0.5)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    rng = np.random.default_rng(0)
    p = v[rng.choice(len(v), 200)] * 1.1                     # 10 % outside
    q, face, signed = aw.project_onto_base(v, f, p)
    dist = np.linalg.norm(p - q, axis=1)
    # straight out from a vertex of the polyhedron: that vertex is the closest point
    np.testing.assert_allclose(dist, 0.05, rtol=1e-9)
    np.testing.assert_allclose(q, v[np.argmin(np.linalg.norm(v[:, None] - q[None], axis=2),
                                              axis=0)], atol=1e-12)
    assert np.all(signed > 0.98 * dist) and np.all(signed <= dist + 1e-15)
    # a point just above a face's centre projects onto that face, at its distance
    c = v[f[7]].mean(axis=0)
    n = np.cross(v[f[7, 1]] - v[f[7, 0]], v[f[7, 2]] - v[f[7, 0]])
    n /= np.linalg.norm(n)
    q, face, signed = aw.project_onto_base(v, f, (c + 0.001 * n)[None])
    assert face[0] == 7 and signed[0] == pytest.approx(0.001, rel=1e-6)
    np.testing.assert_allclose(q[0], c, atol=1e-12)


# --------------------------------------------------------------------------- FIRE restart storms
class _ChainWithAStiffVertex:
    """relax.RelaxProblem: a soft chain of springs pulled to x = 1 (its slow modes need FIRE's
    momentum) and one vertex whose stiffness over its mass is ``stiff``: near 4, FIRE's
    stability limit at dt = 1, it oscillates every 2–3 steps and, carrying the largest force,
    turns the power F·v negative — the storm the remeshed Suzanne's tiny vertices raised
    (relax.RESTART_LIMIT)."""

    def __init__(self, n=60, stiff=3.6):
        self.n, self.stiff = n, stiff
        self.free = np.ones(n + 1, bool)
        self.inv_mass = np.r_[np.full(n, 0.5), 1.0]     # the chain's diagonal 2k; the vertex 1
        self.force_scale = 1.0

    def force(self, x, refresh):
        n = self.n
        f = np.zeros_like(x)
        c = x[:n] - np.array([1.0, 0.0, 0.0])
        d = np.diff(c, axis=0)
        f[:n - 1] += d
        f[1:n] -= d
        f[0] -= c[0]
        f[n] = -self.stiff * (x[n] - np.array([0.0, 0.0, 1.0]))
        return f

    def after_step(self, x, v):
        return x


def _relax_chain(monkeypatch, limit, stiff):
    from foldgen.solver import relax

    monkeypatch.setattr(relax, "RESTART_LIMIT", limit)
    p = _ChainWithAStiffVertex(stiff=stiff)
    x0 = np.zeros((p.n + 1, 3))
    x0[-1] = (0.3, 0.0, 1.0)
    return relax.relax(p, x0, tolerance=1e-6, max_iterations=20000, allow_unconverged=True)


def test_a_restart_storm_lowers_the_step_limit(monkeypatch):
    # measured: 7,658 iterations and 665 restarts at dt <= 1; 445 and 17 once dt_max is 0.7
    old = _relax_chain(monkeypatch, None, 3.6)
    new = _relax_chain(monkeypatch, 10, 3.6)
    assert old.converged and new.converged
    assert old.dt_max == 1.0 and old.restarts > 300
    assert new.dt_max < 1.0 and new.restarts < 50
    assert new.iterations * 5 < old.iterations


def test_without_a_storm_the_relaxation_is_unchanged_bit_for_bit(monkeypatch):
    old = _relax_chain(monkeypatch, None, 1.0)
    new = _relax_chain(monkeypatch, 10, 1.0)
    assert new.dt_max == 1.0 and new.restarts == old.restarts
    assert new.iterations == old.iterations
    assert np.array_equal(new.positions, old.positions)


# --------------------------------------------------------------------------- divergence roll-back
class _BlowsUpOnce(_ChainWithAStiffVertex):
    """The chain, whose force at one evaluation is ``blow`` (NaN, or huge): the step that
    out-stepped a stiff element between mass refreshes (the teapot's 0.5 mm rim triangles)."""

    def __init__(self, at, blow, **kw):
        super().__init__(**kw)
        self.calls, self.at, self.blow = 0, at, blow

    def force(self, x, refresh):
        self.calls += 1
        f = super().force(x, refresh)
        return f * self.blow if self.calls == self.at else f


@pytest.mark.parametrize("blow", [np.nan, np.inf, 1e7])
def test_a_diverging_step_is_rolled_back(monkeypatch, blow):
    from foldgen.errors import SolverError
    from foldgen.solver import relax

    x0 = np.zeros((61, 3))
    x0[-1] = (0.3, 0.0, 1.0)
    clean = relax.relax(_ChainWithAStiffVertex(stiff=1.0), x0, tolerance=1e-6,
                        max_iterations=20000)
    assert clean.converged and clean.rollbacks == 0
    out = relax.relax(_BlowsUpOnce(120, blow, stiff=1.0), x0, tolerance=1e-6,
                      max_iterations=20000)
    assert out.converged and out.rollbacks == 1
    assert out.dt_max == pytest.approx(clean.dt_max * relax.ROLLBACK_DT_SHRINK)
    # the same equilibrium (the chain at x = 1, the stiff vertex at z = 1), to the accuracy a
    # residual of 1e-6 gives a 60-spring chain
    exact = np.zeros((61, 3))
    exact[:60, 0] = 1.0
    exact[60, 2] = 1.0
    for got in (clean, out):
        np.testing.assert_allclose(got.positions, exact, atol=2e-3)
    monkeypatch.setattr(relax, "ROLLBACKS", 0)
    with pytest.raises(SolverError, match="diverged"):
        relax.relax(_BlowsUpOnce(120, blow, stiff=1.0), x0, tolerance=1e-6,
                    max_iterations=20000)


def test_a_stalled_phase_hands_over_its_best_folded_state():
    # relax.StallTracker with ``folded``: the lowest residual came at iteration 10, before the
    # folds had taken up the growth (the quick angle45-lr-refon seed 0: iteration 68, whose
    # settle made one ridge); the state handed over is the best one from the first folded on
    from foldgen.solver import relax

    x = np.zeros((4, 3))
    folded_from = 100
    tracker = relax.StallTracker(x, 1.0, window=200,
                                 folded=lambda s: bool(s[0, 0] >= folded_from))
    residuals = {10: 0.1, 120: 0.3, 150: 0.25, 200: 0.4}
    stalled = False
    for it in range(1, 400):
        x[0, 0] = it
        stalled = tracker.update(x, residuals.get(it, 0.5), it)
        if stalled:
            break
    assert stalled
    got, residual, best = tracker.hand_over(x, 0.5, True)
    assert (best, residual, got[0, 0]) == (150, 0.25, 150)
    # without ``folded``: the lowest overall, as before
    plain = relax.StallTracker(np.zeros((4, 3)), 1.0, window=200)
    for it in range(1, 400):
        if plain.update(np.full((4, 3), float(it)), residuals.get(it, 0.5), it):
            break
    assert plain.hand_over(np.zeros((4, 3)), 0.5, True)[2] == 10


def test_world_summary_counts_the_passing_cases_read_in_the_world_frame():
    ok = R.CaseResult("a", status="converged", band_world=0.19, requested_wavelength=0.2)
    slid = R.CaseResult("b", status="converged", band_world=0.15, requested_wavelength=0.2)
    curved = R.CaseResult("c", status="converged")            # no world-frame λ read
    failed = R.CaseResult("d", status="stalled", band_world=0.2, requested_wavelength=0.2,
                          failures=["stalled"])
    assert slid.world_lambda_error == pytest.approx(-0.25) and curved.world_lambda_error is None
    assert R.world_summary([ok, slid, curved, failed]).startswith(
        "1 of the 2 passing cases with a world-frame λ")
