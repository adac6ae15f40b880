"""Steps that cannot create an intersection (#12 item 2, contact_barrier.py, fast).

The self-contact layer adds a log barrier inside its thickness, which diverges as a pair's
distance goes to 0, and reports each vertex's smallest gap so that the solver caps a step at a
fraction of it (GAP_FRACTION, problem.StageProblem.step_cap). Here: the barrier's forces are
the exact negative gradient of its energy, it outgrows the penalty's bounded push, steps
within the cap leave every listed pair 1 − 2 GAP_FRACTION of its gap (so none reaches 0), the
input's own crossings are exempt, and a mesh with no pair within the barrier gets the
penalty's forces bit for bit.
"""
import numpy as np
import pytest

from foldgen.solver import contact_barrier as CB
from foldgen.solver import self_contact as SC
from foldgen.solver.contact_edges import _segment_gap, _segments
from foldgen.solver.contact_vertices import _closest
from foldgen.solver.self_contact import SelfContact

from reference_forces import grid_mesh


def assert_minus_gradient(sc, x, force, vertices, eps):
    """``force`` (n,3) of ``sc`` at ``x`` is −∇ of its energy at ``vertices``, by central
    differences of ``eps`` over the same pair list."""
    sc.update = lambda y: None                  # the same pairs for the differences
    for v in vertices:
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[v, c] += eps
            xm[v, c] -= eps
            fd = -(sc.energy(xp) - sc.energy(xm)) / (2 * eps)
            assert fd == pytest.approx(force[v, c], rel=1e-5, abs=1e-6 * np.abs(force).max())


def _sheets(gap, n=7):
    """Two parallel 0.3 m grids ``gap`` apart at rest, the top one shifted off the grid
    lines (one mesh of two components): (vertices, faces, vertices per sheet)."""
    v, f = grid_mesh(n, n, size=(0.3, 0.3))
    top = v + [0.011, 0.006, gap]
    return np.vstack([v, top]), np.vstack([f, f + len(v)]).astype(np.int64), len(v)


def _crumpled(sc, x_rest, n, depth, seed=0):
    """The top sheet brought down to ``depth`` × the median thickness above the bottom one,
    jittered (so vertex–triangle and edge pairs of every kind are near)."""
    rng = np.random.default_rng(seed)
    h = sc.vertex_thickness
    x = x_rest.copy()
    x[n:, 2] = depth * np.median(h) + 0.1 * rng.normal(size=len(x) - n) * np.median(h)
    x[:, :2] += 0.05 * rng.normal(size=(len(x), 2)) * h[:, None]
    return x


def _distances(sc, x):
    """Exact distances of the listed vertex–triangle (P,) and edge (Q,) pairs at ``x``."""
    dv = np.array([np.linalg.norm(x[v] - np.array(_closest(x, v, *sc.faces[t])[:3])
                                  @ x[sc.faces[t]])
                   for v, t in zip(sc.pair_vertex, sc.pair_triangle)])
    e = sc.mesh_edges
    de = []
    for p1, p2 in sc.pair_edge:
        a, b = e[p1]
        c, d = e[p2]
        s, t = _segments(x, a, b, c, d)
        de.append(np.linalg.norm(_segment_gap(x, a, b, c, d, s, t)))
    return dv, np.array(de)


def test_barrier_forces_are_minus_the_energy_gradient():
    x_rest, f, n = _sheets(gap=1.0)
    sc = SelfContact(x_rest, f, stiffness=5.0)
    x = _crumpled(sc, x_rest, n, depth=0.2)
    e, force = sc.energy_and_force(x)
    # engaged: pairs inside the barrier, forces far from zero
    assert sc.barrier_vertices > 20 and np.abs(force).max() > 0.0 and np.isfinite(e)
    assert (sc.barrier_diag > 0).sum() == sc.barrier_vertices
    rng = np.random.default_rng(1)
    assert_minus_gradient(sc, x, force, rng.choice(np.flatnonzero(sc.barrier_diag > 0), 10,
                                                   replace=False), eps=1e-8)


def test_barrier_outgrows_the_penalty_as_the_gap_closes():
    # one vertex over the middle of one triangle, far apart at rest (no rest cap)
    rest = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.25, 0.25, 5.0], [9, 0, 5], [0, 9, 5]],
                    float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    sc = SelfContact(rest, f, stiffness=2.0, thickness=0.2, edges=False)
    x = rest.copy()
    pushes = []
    for d in (0.5, 0.1, 0.01, 1e-4):
        x[3:, 2] = d * sc.vertex_thickness[3]
        pushes.append(sc.force(x)[3, 2])
    h = sc.pair_thickness[0]
    penalty_most = 2.0 * h                      # the penalty alone: at most k h
    assert pushes[0] < penalty_most             # beyond ĥ: the penalty alone
    assert pushes == sorted(pushes)             # grows as the gap closes ...
    assert pushes[-1] > 100 * penalty_most      # ... without bound
    assert sc.energy(x) > 10 * 0.5 * 2.0 * h * h


def _capped_sheets(seed, depth):
    """The two sheets' layer with the level's static cap and gap reach, crumpled to ``depth``:
    (layer, static cap (n,), generator, positions, vertices per sheet)."""
    x_rest, f, n = _sheets(gap=1.0)
    sc = SelfContact(x_rest, f, stiffness=5.0)
    static = 0.5 * sc.vertex_thickness
    sc.gap_reach = static / CB.GAP_FRACTION
    return sc, static, np.random.default_rng(seed), _crumpled(sc, x_rest, n, depth=depth), n


@pytest.mark.parametrize("directional", [False, True])
def test_steps_within_the_cap_never_close_a_gap(monkeypatch, directional):
    monkeypatch.setattr(CB, "DIRECTIONAL", directional)
    sc, static, rng, x, n = _capped_sheets(2, 0.6)
    for _ in range(6):
        sc.energy(x)
        dv, de = _distances(sc, x)
        assert len(dv) > 20 and len(de) > 20
        cap = np.minimum(static, sc.step_limit())
        # the norm cap binds where every gap is in it; with the directional gaps, only the
        # boxes' bounds are (none here)
        assert ((cap < static).sum() > 20) != directional
        # every vertex its full cap, the two sheets towards each other (the worst case)
        step = rng.normal(size=x.shape) * 0.2
        step[:, 2] = np.where(np.arange(len(x)) < n, 1.0, -1.0)
        step *= (cap / np.linalg.norm(step, axis=1))[:, None]
        y = x + step
        if directional:
            assert CB.limit_steps(sc, x, y) > 20        # the directional gaps bind
        dv2, de2 = _distances(sc, y)
        keep = 1.0 - 2.0 * CB.GAP_FRACTION
        assert (dv2 >= keep * dv - 1e-15).all() and (de2 >= keep * de - 1e-15).all()
        assert (dv2 < 0.8 * dv).any()           # and they did close
        x = y


def test_the_directional_cap_keeps_every_point_of_a_step_apart(monkeypatch):
    monkeypatch.setattr(CB, "DIRECTIONAL", True)
    # random steps of the crumpled sheets, each vertex up to its static cap in any direction:
    # after limit_steps, every listed pair keeps 1 − 2 GAP_FRACTION of its distance at the
    # step's end and at every point along the way (the separating plane of its closest points)
    sc, static, rng, x, _ = _capped_sheets(5, 0.5)
    keep = 1.0 - 2.0 * CB.GAP_FRACTION
    shrunk = 0
    for _ in range(4):
        sc.energy(x)
        dv, de = _distances(sc, x)
        step = rng.normal(size=x.shape)
        step *= (static * rng.uniform(0.5, 1.0, len(x)) / np.linalg.norm(step, axis=1))[:, None]
        y = x + step
        shrunk += CB.limit_steps(sc, x, y)
        for t in (0.25, 0.5, 0.75, 1.0):
            dv2, de2 = _distances(sc, x + t * (y - x))
            assert (dv2 >= keep * dv - 1e-15).all() and (de2 >= keep * de - 1e-15).all()
        x = y
    assert shrunk > 20


def test_the_directional_cap_lets_a_vertex_slide_along_a_contact(monkeypatch):
    monkeypatch.setattr(CB, "DIRECTIONAL", True)
    # one vertex 0.2 thicknesses over the middle of a triangle: a step along the triangle
    # (as far as its static cap) is not shrunk; one towards it is, to GAP_FRACTION of the gap
    rest = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.25, 0.25, 5.0], [9, 0, 5], [0, 9, 5]],
                    float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    sc = SelfContact(rest, f, stiffness=2.0, thickness=0.2, edges=False)
    sc.gap_reach = np.full(6, np.inf)
    x = rest.copy()
    gap = 0.2 * sc.vertex_thickness[3]
    x[3:, 2] = gap
    sc.energy(x)
    assert sc.gap_count >= 1 and np.isinf(sc.gap).all()
    y = x.copy()
    y[3, 0] += 10 * gap                         # along the triangle: 22× the norm cap
    assert CB.limit_steps(sc, x, y) == 0 and y[3, 0] == x[3, 0] + 10 * gap
    y = x.copy()
    y[3] += [3 * gap, 0.0, -gap]                # towards it: shrunk to 0.45 gap along z
    assert CB.limit_steps(sc, x, y) == 1
    assert y[3, 2] == pytest.approx(gap - CB.GAP_FRACTION * gap)
    assert y[3, 0] == pytest.approx(x[3, 0] + 3 * CB.GAP_FRACTION * gap)


def test_the_barrier_weighs_its_pairs_by_the_hessians_row_sums():
    # one vertex over the middle of one triangle, inside the barrier: the masses b'' |c_j| Σ|c|
    # bound λ(M⁻¹H) of the pair's Hessian b'' u uᵀ by 1 (the diagonal, b'' c_j², gave up to 4)
    rest = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [2.5, 2.0, 5.0], [9, 1, 5], [1, 9, 5]],
                    float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    sc = SelfContact(rest, f, stiffness=2.0, thickness=0.2, edges=False)
    x = rest.copy()
    x[3, 2] = 0.05 * sc.vertex_thickness[3]
    sc.energy(x)
    assert sc.barrier_vertices == 4
    w = np.array(_closest(x, 3, 0, 1, 2)[:3])
    u = np.r_[1.0, -w]                         # the pair's gradient coefficients
    diag = sc.barrier_diag[[3, 0, 1, 2]]
    stiff = diag[0] / 2.0
    assert diag == pytest.approx(2.0 * np.abs(u) * stiff)
    # the tensors carry the same stiffness along the normal (z)
    t = sc.barrier_tensor[[3, 0, 1, 2]]
    assert t[:, 2] == pytest.approx(diag) and np.abs(t[:, [0, 1, 3, 4, 5]]).max() < 1e-9 * stiff
    hess = stiff * np.outer(u, u)
    assert np.linalg.eigvalsh(hess / np.sqrt(np.outer(diag, diag))).max() <= 1.0 + 1e-12


def test_the_inputs_own_crossings_are_exempt():
    # the top sheet tilted through the bottom one at rest: its pairs there are the input's
    x_rest, f, n = _sheets(gap=0.0)
    x_rest[n:, 2] = 0.3 * (x_rest[n:, 0] - 0.02)
    sc = SelfContact(x_rest, f, stiffness=5.0)
    assert sc.exempt.any() and not sc.exempt.all()
    sc.energy(x_rest)
    assert np.isinf(sc.gap[sc.exempt]).all()    # no cap where the input crosses itself
    far = _sheets(gap=1.0)
    assert not SelfContact(far[0], far[1], stiffness=5.0).exempt.any()


def test_without_a_pair_inside_the_barrier_the_forces_are_the_penalties(monkeypatch):
    x_rest, f, n = _sheets(gap=1.0)
    sc = SelfContact(x_rest, f, stiffness=5.0)
    x = x_rest.copy()
    x[n:, 2] = 0.8 * np.median(sc.vertex_thickness)   # in the layer, outside ĥ = h/2
    e, force = sc.energy_and_force(x)
    assert sc.active > 20 and sc.barrier_vertices == 0
    monkeypatch.setattr(SC, "BARRIER", False)
    plain = SelfContact(x_rest, f, stiffness=5.0)
    e0, force0 = plain.energy_and_force(x)
    assert e == e0 and np.array_equal(force, force0)
