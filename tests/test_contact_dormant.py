"""The self-contact layer sleeping on flat sheets (contact_dormant.py, fast).

A sheet whose base is a plane cannot cross itself while it stays a graph over that plane
(every face on the plane normal's side, the projected boundary simple); the layer then lists
nothing and wakes, at a state that passed, the first time a step would leave that set. Here:
the plane is found (and refused where the base is curved or its faces point both ways), the
test accepts graphs and refuses a fold-over, a face past the tilt, a crease past the bend and
a boundary whose projection crosses itself (a ramp wound past one turn, no face flipped), the
FIRE step that would leave the set is taken back and the layer woken, and on solves the
sleeping layer gives the waking one's figures while it lists nothing, and wakes where folds
lie over one another without a crossing made.
"""
import numpy as np
import pytest

from foldgen.solver import contact_dormant as CD
from foldgen.solver.self_contact import SelfContact

from reference_forces import grid_mesh


def _rotation(seed=3):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_base_plane_found_turned_and_refused():
    v, f = grid_mesh(9, 7, size=(0.4, 0.3))
    assert CD.base_plane(v, f) == pytest.approx([0.0, 0.0, 1.0], abs=1e-12)
    # the side the faces face: reversed faces, reversed normal
    assert CD.base_plane(v, f[:, ::-1]) == pytest.approx([0.0, 0.0, -1.0], abs=1e-12)
    # a rigid motion turns it with the sheet
    rot = _rotation()
    turned = v @ rot.T + [0.3, -1.0, 2.0]
    assert CD.base_plane(turned, f) == pytest.approx(rot @ [0.0, 0.0, 1.0], abs=1e-9)
    # a bump of a micrometre over 0.4 m is not a plane
    bumped = v.copy()
    bumped[30, 2] = 1e-6
    assert CD.base_plane(bumped, f) is None
    # faces of both sides
    mixed = f.copy()
    mixed[5] = mixed[5, ::-1]
    assert CD.base_plane(v, mixed) is None


def _guard(v, f):
    return CD.SheetGuard(f, CD.base_plane(v, f))


def test_graphs_pass_and_fold_overs_do_not():
    v, f = grid_mesh(21, 21, size=(1.0, 1.0))
    g = _guard(v, f)
    assert g.allows(v)
    wavy = v.copy()
    wavy[:, 2] = 0.03 * np.sin(2 * np.pi * v[:, 0] / 0.2)       # slopes up to 43°
    assert g.allows(wavy)
    over = wavy.copy()
    k = 10 * 21 + 10                                            # an interior vertex
    over[k, 0] += 0.09                                          # past two neighbours
    assert not g.allows(over)
    # the same verdicts for the sheet and its base moved rigidly together
    rot, shift = _rotation(), np.array([0.3, -1.0, 2.0])
    moved = _guard(v @ rot.T + shift, f)
    assert moved.allows(wavy @ rot.T + shift) and not moved.allows(over @ rot.T + shift)


def test_tilt_and_bend_limits():
    v, f = grid_mesh(11, 11, size=(1.0, 1.0))
    g = _guard(v, f)
    # a V crease along x = 0 with walls at 50°: each face leans 50°, the normals across the
    # crease 100° apart
    vee = v.copy()
    vee[:, 2] = np.abs(v[:, 0]) * np.tan(np.radians(50.0))
    assert not g.allows(vee)
    g.cos_bend = np.cos(np.radians(120.0))
    assert g.allows(vee)
    # walls at 89.5° lean past the default tilt limit, 89°
    g.cos_bend = -1.0
    steep = v.copy()
    steep[:, 2] = np.abs(v[:, 0]) * np.tan(np.radians(89.5))
    assert not g.allows(steep)
    g.cos_tilt = np.cos(np.radians(89.9))
    assert g.allows(steep)


def _ramp(turns, n_along=120, n_across=4, radius=0.3, width=0.08, rise=0.1):
    """A strip wound ``turns`` times around the z axis while it climbs ``rise`` per turn:
    every face leans a few degrees from z, so only its projection's boundary can overlap."""
    v, f = grid_mesh(n_along, n_across, size=(1.0, width))
    s = (v[:, 0] + 0.5) * turns * 2 * np.pi
    r = radius - v[:, 1]                   # (keeps the faces counter-clockwise from +z)
    bent = np.stack([r * np.cos(s), r * np.sin(s), rise * s / (2 * np.pi)], axis=1)
    return v, f, bent


@pytest.mark.parametrize("turns, simple", [(0.9, True), (1.1, False)])
def test_a_ramp_past_one_turn_is_refused(turns, simple):
    v, f, bent = _ramp(turns)
    g = _guard(v, f)
    g.cos_tilt = np.cos(np.radians(89.0))
    # every face keeps its orientation over the plane ...
    assert CD._faces_ok(bent, g.faces, g.normal, np.cos(np.radians(89.0)))
    # ... and only the boundary tells the wound ramp from the open one
    assert CD._boundary_simple(bent, g.boundary_edges, g.e1, g.e2) is simple
    assert g.allows(bent) is simple


def test_boundary_sweep_against_all_pairs():
    """The sweep finds what testing every pair of boundary edges finds."""
    rng = np.random.default_rng(0)
    v, f = grid_mesh(8, 8, size=(1.0, 1.0))
    g = _guard(v, f)
    b = g.boundary_edges
    for trial in range(40):
        x = v + rng.normal(scale=0.02 + 0.01 * trial, size=v.shape)
        brute = True
        for i in range(len(b)):
            for j in range(i + 1, len(b)):
                if len({*b[i], *b[j]}) < 4:
                    continue
                p = x[:, :2]
                if _crossing(p[b[i, 0]], p[b[i, 1]], p[b[j, 0]], p[b[j, 1]]):
                    brute = False
        assert CD._boundary_simple(x, b, g.e1, g.e2) == brute, trial


def _crossing(a, b, c, d):
    """Whether segments a–b and c–d meet (parametric solve; generic positions)."""
    m = np.array([b - a, c - d]).T
    det = np.linalg.det(m)
    if abs(det) < 1e-15:
        return False
    s, t = np.linalg.solve(m, c - a)
    return 0.0 <= s <= 1.0 and 0.0 <= t <= 1.0


def test_layer_sleeps_lists_nothing_and_wakes_for_good():
    v, f = grid_mesh(15, 15, size=(0.5, 0.5))
    sc = SelfContact(v, f, stiffness=100.0, may_sleep=True)
    assert sc.dormant and sc.guard is not None
    wavy = v.copy()
    wavy[:, 2] = 0.02 * np.sin(2 * np.pi * v[:, 0] / 0.15)
    out = np.zeros_like(v)
    assert sc.energy_and_force(wavy, out)[0] == 0.0 and not out.any()
    assert sc.slept == 1 and np.isinf(sc.step_limit()).all()
    assert len(sc.pair_vertex) == 0 and len(sc.pair_edge) == 0
    assert sc.builds == 1 and sc.rebuilt          # references kept, as if it had listed
    # a vertex pushed through the sheet below it: not a graph, so the layer wakes and lists
    folded = wavy.copy()
    folded[7 * 15 + 7] += [0.1, 0.0, -0.05]
    sc.energy(folded)
    assert not sc.dormant and sc.woke == 1 and sc.builds == 2 and len(sc.pair_vertex) > 0
    sc.energy(wavy)                                 # a graph again: it stays awake
    assert not sc.dormant and sc.slept == 1
    # without may_sleep, as before: awake from the first evaluation
    awake = SelfContact(v, f, stiffness=100.0)
    assert not awake.dormant and awake.guard is None
    awake.energy(wavy)
    assert awake.builds == 1


def test_two_pieces_never_sleep():
    """Two flat pieces could lie one over the other with their boundaries apart in
    projection: the boundary test would not see it, so such a mesh keeps the layer awake."""
    v, f = grid_mesh(5, 5, size=(0.2, 0.2))
    v2 = np.concatenate([v, v + [0.5, 0.0, 0.0]])
    f2 = np.concatenate([f, f + len(v)])
    assert CD.base_plane(v2, f2) is not None and not CD.one_piece(f2)
    assert CD.one_piece(f)
    assert CD.sheet_guard(v2, f2) is None and CD.sheet_guard(v, f) is not None
    assert not SelfContact(v2, f2, stiffness=100.0, may_sleep=True).dormant


def test_curved_base_never_sleeps():
    v, f = grid_mesh(9, 9, size=(0.4, 0.4))
    v = v.copy()
    v[:, 2] = 0.2 * (v[:, 0] ** 2 + v[:, 1] ** 2)
    assert not SelfContact(v, f, stiffness=100.0, may_sleep=True).dormant


def test_step_leaving_the_graphs_is_taken_back():
    """StageProblem.after_step: a trial step that flips a face returns the last evaluation's
    positions, zero velocities and a woken layer; one that keeps the graph passes as it is."""
    from types import SimpleNamespace

    from foldgen.solver.problem import StageProblem

    v, f = grid_mesh(9, 9, size=(0.4, 0.4))
    sc = SelfContact(v, f, stiffness=100.0, may_sleep=True)
    level = SimpleNamespace(self_contact=sc, colliders=None, constraints=None,
                            step_cap=np.full(len(v), 1.0))
    problem = StageProblem.__new__(StageProblem)
    problem.level = level
    problem._x_prev = v.copy()
    vel = np.ones_like(v)
    gentle = v.copy()
    gentle[:, 2] += 0.001 * v[:, 0]
    x = StageProblem.after_step(problem, gentle.copy(), vel)
    assert np.array_equal(x, gentle) and sc.dormant and (vel == 1.0).all()
    flipped = v.copy()
    flipped[4 * 9 + 4, 0] += 0.12                  # past its neighbour: faces flip
    x = StageProblem.after_step(problem, flipped, vel)
    assert np.array_equal(x, v) and not sc.dormant and not vel.any()


def _solve_case(case_id, monkeypatch, dormant):
    """A quick robustness case solved with the layer allowed to sleep or not; returns (the
    case's figures, [the solve's SelfContact layers])."""
    from foldgen import robustness as R
    from foldgen.solver import self_contact as SC

    monkeypatch.setattr(CD, "DORMANT", dormant)
    layers = []
    init = SC.SelfContact.__init__

    def record(self, *a, **k):
        init(self, *a, **k)
        layers.append(self)

    monkeypatch.setattr(SC.SelfContact, "__init__", record)
    case = next(c for c in R.matrix() if c.id == case_id)
    return R.run_case(case, quick=True, wall_s=120.0), layers


def test_sleeping_solve_is_the_awake_one(monkeypatch):
    """The quick ×1.5 tarp (1,681 vertices; "auto" turns contact on): asleep until its free
    edge stands up near a pin, where it wakes in place; the awake layer's solve bit for bit,
    since that one lists no pair while the sleeping one sleeps (it keeps the references, so
    the solver refreshes its masses at the same evaluations) and the woken one lists the
    awake one's pairs."""
    import foldgen.solver.lbfgs as lb

    runs = {}
    orig = lb.relax                     # the FIRE relaxation each stage's phases call
    for dormant in (False, True):
        seen = []

        def spy(problem, x, _seen=seen, **kw):
            out = orig(problem, x, **kw)
            _seen.append((out.iterations, out.residual))
            return out

        monkeypatch.setattr(lb, "relax", spy)
        runs[dormant] = _solve_case("factor1.5", monkeypatch, dormant) + (seen,)
    (awake, _, seen_awake), (asleep, layers, seen_asleep) = runs[False], runs[True]
    assert layers and all(sc.guard is not None for sc in layers)
    assert sum(sc.slept for sc in layers) > 50 and all(sc.woke for sc in layers)
    assert len(seen_awake) > 2 and seen_asleep == seen_awake
    assert (asleep.iterations, asleep.residual, asleep.wavelength) == \
        (awake.iterations, awake.residual, awake.wavelength)
    assert asleep.status == "converged" and asleep.self_intersections_new_curves == 0


def test_folds_lying_over_one_another_wake_it_without_a_crossing(monkeypatch):
    """The quick ×3 tarp: its folds lie over one another, so the layer wakes (before any
    crossing: none is made)."""
    r, layers = _solve_case("factor3", monkeypatch, True)
    assert any(sc.woke is not None for sc in layers)
    assert r.status == "converged" and r.self_intersections_new_curves == 0
