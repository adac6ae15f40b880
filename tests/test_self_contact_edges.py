"""Self-contact energy (the potential of its forces) and edge–edge proximity (fast)."""
import numpy as np
import pytest

from foldgen.solver import self_contact as SC
from foldgen.solver.self_contact import (REST_CAP, SAME_TRIANGLE_THICKNESS, SelfContact,
                                         _edge_contact)

from reference_forces import grid_mesh


def _two_sheets(gap, n=5, shift=(0.013, 0.007)):
    """Two parallel (n-1)²-cell grids of edge 0.05, ``gap`` apart (one mesh, two components)."""
    v, f = grid_mesh(n, n, size=(0.2, 0.2))
    top = v + [shift[0], shift[1], gap]
    return np.vstack([v, top]), np.vstack([f, f + len(v)]).astype(np.int32)


def _fd_check(sc, x, rng, picks=10, eps=1e-7):
    """Central differences of ``sc.energy`` against ``sc.force`` at ``picks`` random vertices
    and at every vertex the force is largest on."""
    force = sc.force(x)
    assert sc.active > 0 and np.abs(force).max() > 1e-3        # the layer is engaged
    e0 = sc.energy(x)
    assert e0 > 0
    e1, f1 = sc.energy_and_force(x)
    assert e1 == e0
    np.testing.assert_array_equal(f1, force)
    builds = sc.builds
    strong = np.argsort(-np.abs(force).sum(axis=1))[:4]
    for i in np.unique(np.concatenate([strong, rng.choice(len(x), picks, replace=False)])):
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, c] += eps
            xm[i, c] -= eps
            fd = -(sc.energy(xp) - sc.energy(xm)) / (2 * eps)
            assert force[i, c] == pytest.approx(fd, rel=1e-5, abs=1e-6 * np.abs(force).max())
    assert sc.builds == builds                                  # one pair list throughout


@pytest.mark.parametrize("edges", [False, True])
def test_energy_is_the_potential_of_the_force(edges):
    rest, f = _two_sheets(gap=0.2)                # edge pairs are capped at their rest gap
    rng = np.random.default_rng(3)
    x = _two_sheets(gap=0.018)[0] + rng.normal(scale=0.003, size=rest.shape)
    sc = SelfContact(rest, f, stiffness=5.0, thickness=0.5, edges=edges)
    _fd_check(sc, x, rng)
    assert (sc.active_edges > 0) == edges


@pytest.mark.parametrize("edges", [False, True])
def test_energy_is_zero_when_nothing_is_within_the_thickness(edges):
    v, f = _two_sheets(gap=0.2)
    sc = SelfContact(v, f, stiffness=5.0, thickness=0.5, edges=edges)
    assert sc.energy(v) == 0.0 and sc.active == 0
    e, force = sc.energy_and_force(v)
    assert e == 0.0 and np.all(force == 0.0)
    flat, ff = grid_mesh(15, 15, size=(0.7, 0.7))
    rest = SelfContact(flat, ff, stiffness=5.0, thickness=0.5, edges=edges)
    assert rest.energy(flat) == 0.0 and rest.active == 0


def test_energy_and_force_adds_to_out():
    rest, f = _two_sheets(gap=0.2)
    v = _two_sheets(gap=0.018)[0]
    sc = SelfContact(rest, f, stiffness=5.0, thickness=0.5)
    out = np.ones((len(v), 3))
    e, same = sc.energy_and_force(v, out)
    assert same is out and e == sc.energy(v) > 0
    np.testing.assert_allclose(out - 1.0, sc.force(v), rtol=0, atol=1e-12)


def _crossed_edges(gap=0.1, tilt=0.0):
    """Two triangles standing on edges that cross ``gap`` apart: (0, 1) along x in the plane
    y = 0 hanging down, (3, 4) along y (turned by ``tilt`` about z) standing up; every vertex
    is ≥ 1 away from the other triangle, so only the edge pair can touch."""
    c, s = np.cos(np.pi / 2 - tilt), np.sin(np.pi / 2 - tilt)
    v = np.array([[-1, 0, 0], [1, 0, 0], [0, 0, -2],
                  [-c, -s, gap], [c, s, gap], [0, 0, 2 + gap]], float)
    return v, np.array([[0, 1, 2], [3, 4, 5]])


def test_crossed_edges_repel_exactly_where_vertex_triangle_pairs_see_nothing(monkeypatch):
    # the penalty's formula (d = 0.1 is inside the barrier of h = 0.4: tested in
    # test_contact_barrier.py)
    monkeypatch.setattr(SC, "BARRIER", False)
    v, f = _crossed_edges()
    rest = _crossed_edges(gap=5.0)[0]
    off = SelfContact(rest, f, stiffness=2.0, thickness=0.2, edges=False)
    assert np.all(off.force(v) == 0.0) and off.active == 0 and off.energy(v) == 0.0
    sc = SelfContact(rest, f, stiffness=2.0, thickness=0.2)
    force = sc.force(v)
    assert sc.active == sc.active_edges == 1
    pairs = {tuple(sorted(sc.mesh_edges[e].tolist())) for e in sc.pair_edge.ravel()}
    assert {(0, 1), (3, 4)} <= pairs
    q = [tuple(sc.mesh_edges[p].ravel()) for p in sc.pair_edge].index((0, 1, 3, 4))
    h = sc.pair_edge_thickness[q]
    np.testing.assert_allclose(h, sc.vertex_thickness[[0, 1, 3, 4]].mean())
    # both closest points mid-edge: k (h − 0.1) split in halves, down on 0, 1 and up on 3, 4
    push = 2.0 * (h - 0.1)
    np.testing.assert_allclose(force[[0, 1], 2], -push / 2, rtol=1e-12)
    np.testing.assert_allclose(force[[3, 4], 2], push / 2, rtol=1e-12)
    np.testing.assert_allclose(force[:, :2], 0.0, atol=1e-12)
    assert sc.energy(v) == pytest.approx(0.5 * 2.0 * (h - 0.1) ** 2, rel=1e-12)
    # the pair's stiffness on its four vertices, k w² with w = 1/2 (other listed pairs add
    # theirs; none reaches 2 and 5)
    assert sc.diag[[0, 1, 3, 4]].min() >= 2.0 * 0.25
    assert sc.diag[2] == sc.diag[5] == 0.0
    lone = SelfContact(rest, f, stiffness=2.0, thickness=0.2)
    lone._rebuild(v)
    keep = [q]
    lone.pair_edge, lone.pair_edge_thickness = lone.pair_edge[keep], lone.pair_edge_thickness[keep]
    assert lone.energy(v) == pytest.approx(0.5 * 2.0 * (h - 0.1) ** 2, rel=1e-12)


@pytest.mark.parametrize("tilt", [0.0, 1e-5, 1e-3, 0.3])
def test_parallel_and_near_parallel_edges(tilt):
    # (3, 4) turned to lie along (0, 1): parallel at tilt 0, then ever less so
    v, f = _crossed_edges(gap=0.1, tilt=np.pi / 2 - tilt)
    v[3:, 0] += 0.5                                     # overlap x ∈ [−0.5, 1]
    v[5] = [0.5, -1.5, 2.1]
    rest = v + np.where(np.arange(6) >= 3, 5.0, 0.0)[:, None]
    sc = SelfContact(rest, f, stiffness=2.0, thickness=0.2)
    force = sc.force(v)
    assert sc.active_edges >= 1
    assert force.sum(axis=0) == pytest.approx(np.zeros(3), abs=1e-12)
    if tilt == 0.0:
        # any point of the overlap is closest: the middle one, so the force is shared
        # 1/4, 3/4 on edge (0, 1) (overlap middle at x = 0.25) and 3/4, 1/4 on (3, 4)
        pair = [tuple(sc.mesh_edges[p].ravel()) for p in sc.pair_edge].index((0, 1, 3, 4))
        h = sc.pair_edge_thickness[pair]
        lone = np.zeros_like(v)                         # that pair alone
        e, _ = _edge_contact(v, sc.mesh_edges, sc.pair_edge[[pair], 0],
                             sc.pair_edge[[pair], 1], np.array([h]), 2.0, lone, True)
        assert e == pytest.approx(0.5 * 2.0 * (h - 0.1) ** 2, rel=1e-12)
        push = 2.0 * (h - 0.1)
        np.testing.assert_allclose(lone[[0, 1, 3, 4], 2],
                                   push * np.array([-3 / 8, -5 / 8, 5 / 8, 3 / 8]), rtol=1e-9)
    else:
        _fd_check(sc, v + np.random.default_rng(1).normal(scale=1e-3, size=v.shape),
                  np.random.default_rng(2), picks=6)


@pytest.mark.parametrize("case", ["end-to-middle", "end-to-end", "beyond-the-end"])
def test_closest_points_at_segment_ends(case):
    # (3, 4) ends near (0, 1): at its middle (t = 0), at its end (s = 1, t = 0), or past the
    # end of (0, 1) along its line (s clamped to 1, t inside)
    v = {"end-to-middle": [[0, -0.1, 0.05], [0, -2, 0.3], [0, -1, 2]],
         "end-to-end": [[1.05, 0.04, 0.03], [2.5, 0.5, 0.2], [2, 0, 2]],
         "beyond-the-end": [[1.08, -1, 0.07], [1.12, 1, 0.04], [1.1, 0, 2]]}[case]
    x = np.vstack([[[-1, 0, 0], [1, 0, 0], [0, 0, -2]], v]).astype(float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    sc = SelfContact(x + np.where(np.arange(6) >= 3, 5.0, 0.0)[:, None], f, stiffness=2.0,
                     thickness=0.2)
    _fd_check(sc, x, np.random.default_rng(4), picks=6)
    assert sc.active_edges >= 1


def test_edge_pairs_rest_configurations_touch_nothing():
    from foldgen.surface import primitives as P

    for surface in (P.grid(edge_length=0.05, size=(1.0, 1.0)), P.disk(edge_length=0.05),
                    P.torus(edge_length=0.02, major_radius=0.3, minor_radius=0.08),
                    P.cylinder(edge_length=0.05, radius=0.3, height=1.0, capped=True)):
        v, f = np.asarray(surface.vertices), np.asarray(surface.faces)
        sc = SelfContact(v, f, stiffness=1.0, thickness=0.5)
        assert sc.energy(v) == 0.0 and sc.active == 0
        # nor compressed by 5 %: on these meshes the rest-distance cap does not bind, the
        # nearest pairs (spanning a triangle, at half thickness) are 2.4 thicknesses away
        assert sc.energy(0.95 * v) == 0.0 and sc.active == 0


def test_a_pair_spanning_one_triangle_gets_half_the_thickness():
    # triangles (0, 1, 2) and (2, 3, 4) meet at 2; at rest (2, 4, 3) continues the sheet,
    # folded, edge (2, 3) lies back over edge (0, 1) of the first, 0.038 above it
    rest = np.array([[-1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 2, 0], [1, 2, 0]], float)
    f = np.array([[0, 1, 2], [2, 4, 3]])
    x = rest.copy()
    x[3] = [0.0, -0.3, 0.05]
    sc = SelfContact(rest, f, stiffness=2.0, thickness=0.4)
    sc.force(x)
    pairs = [tuple(sc.mesh_edges[p].ravel()) for p in sc.pair_edge]
    q = pairs.index((0, 1, 2, 3))
    h = sc.vertex_thickness[[0, 1, 2, 3]].mean()
    assert sc.pair_edge_thickness[q] == pytest.approx(SAME_TRIANGLE_THICKNESS * h)
    assert sc.active_edges >= 1
    _fd_check(sc, x, np.random.default_rng(5), picks=4)


def test_edge_pairs_are_capped_at_their_rest_distance(monkeypatch):
    monkeypatch.setattr(SC, "BARRIER", False)     # the penalty's value (the barrier acts too)
    # the crossed edges 0.1 apart at rest: no contact there, the layer starts below it
    v, f = _crossed_edges(gap=0.1)
    sc = SelfContact(v, f, stiffness=2.0, thickness=0.2)
    assert sc.energy(v) == 0.0 and sc.active == 0 and np.all(sc.force(v) == 0.0)
    q = [tuple(sc.mesh_edges[p].ravel()) for p in sc.pair_edge].index((0, 1, 3, 4))
    # REST_CAP (0.6) × the rest distance: no contact at the cap's distance either
    assert sc.pair_edge_thickness[q] == pytest.approx(REST_CAP * 0.1)
    assert sc.energy(_crossed_edges(gap=REST_CAP * 0.1)[0]) == 0.0
    x = _crossed_edges(gap=0.02)[0]
    assert sc.energy(x) == pytest.approx(0.5 * 2.0 * (REST_CAP * 0.1 - 0.02) ** 2, rel=1e-9)
    assert sc.active_edges == 1


def test_edge_pairs_off():
    v, f = _crossed_edges()
    sc = SelfContact(_crossed_edges(gap=5.0)[0], f, stiffness=2.0, thickness=0.2, edges=False)
    sc.force(v)
    assert len(sc.pair_edge) == 0 and sc.active_edges == 0 and np.all(sc.diag == 0.0)
