"""The median-cell edge scans (contact_scan.py), the masses weighed now (the force kernels'
``diag``) and the skin floor of the self-contact layer (session s24), on an uneven mesh.

The scans must list exactly the pairs the exact tests accept among all pairs of the mesh (brute
force), full and partial, with the same thicknesses and mass weights as the scans over frame
grids (contact_edges / contact_vertices); the weighed kernels must give the old kernels' forces
and energy to rounding and, as the masses, k at every pair within MASS_REACH thicknesses now;
the skin floor must raise the thin vertices' skin only.
"""
import numpy as np
import pytest

from foldgen.solver import contact_scan as CS
from foldgen.solver import self_contact as SC
from foldgen.solver.contact_edges import _edge_contact, _segment_gap, _segments
from foldgen.solver.contact_vertices import _contact
from foldgen.solver.self_contact import (MASS_REACH, REST_CAP, SAME_TRIANGLE_THICKNESS,
                                         SelfContact, _closest)

from reference_forces import grid_mesh
from test_self_contact_scan import _brute_edge_edge, uneven_crumpled_sheet


def _layer(seed=0):
    rest, x, f = uneven_crumpled_sheet(seed)
    sc = SelfContact(rest, f, stiffness=2.0)
    assert sc.vertex_thickness.max() > 3.0 * sc.vertex_thickness.min()   # uneven
    return sc, np.ascontiguousarray(x)


def _edge_args(sc):
    return (sc.rest_vertices, sc.mesh_edges, sc.edge_apex, sc.vertex_thickness, sc.vertex_skin,
            SAME_TRIANGLE_THICKNESS, REST_CAP, MASS_REACH)


def _as_dict(first, second, *values):
    out = dict(zip(zip(first.tolist(), second.tolist()), zip(*[np.asarray(v).tolist()
                                                               for v in values])))
    assert len(out) == len(first)                                   # no pair twice
    return out


def test_full_edge_scan_lists_exactly_what_brute_force_and_the_frame_scan_list():
    sc, x = _layer()
    p1, p2, ph, w = CS._edge_scan(x, *_edge_args(sc))
    brute, brute_h = _brute_edge_edge(x, sc.rest_vertices, sc.mesh_edges, sc.edge_apex,
                                      sc.vertex_thickness, sc.vertex_skin,
                                      SAME_TRIANGLE_THICKNESS, REST_CAP)
    cells = _as_dict(p1, p2, ph, *w.T)
    assert set(cells) == set(brute) and len(brute) > 500
    np.testing.assert_allclose([cells[p][0] for p in brute], brute_h, rtol=1e-12)
    frame = _as_dict(*SC._edge_candidates(x, *_edge_args(sc))[:3],
                     *SC._edge_candidates(x, *_edge_args(sc))[3].T)
    assert frame.keys() == cells.keys()
    np.testing.assert_allclose([frame[p] for p in cells], list(cells.values()), atol=1e-12)


@pytest.mark.parametrize("seed", [1, 2])
def test_partial_edge_scans_list_what_the_frame_scans_list(seed):
    sc, x = _layer(seed)
    rng = np.random.default_rng(seed)
    for count in (1, 7, 60, 200):
        dirty = np.zeros(sc.n, bool)
        dirty[rng.choice(sc.n, count, replace=False)] = True
        _, near = SC._moved_parts(dirty, sc.faces, sc.mesh_edges)
        queries = np.flatnonzero(near)
        new = CS._edge_scan_of(x, *_edge_args(sc), queries, near, False)
        old = SC._edge_candidates_of(x, *_edge_args(sc), queries, near, False)
        a = _as_dict(*new[:3], *new[3].T)
        b = _as_dict(*old[:3], *old[3].T)
        assert a.keys() == b.keys() and (count == 1 or len(a) > 20)
        np.testing.assert_allclose([a[p] for p in b], list(b.values()), atol=1e-12)


def test_weighed_kernels_give_the_old_forces_and_the_masses_of_the_pairs_near_now(monkeypatch):
    monkeypatch.setattr(SC, "WEIGH_NOW", True)
    sc, x = _layer(3)
    sc.force(x)
    y = x + np.random.default_rng(0).normal(scale=0.3, size=x.shape) * sc.vertex_skin[:, None]
    sc.rebuilt = False
    sc.energy_and_force(y)                  # lists again where a vertex moved past its skin
    assert sc.rebuilt                       # the masses changed: the solver takes them up
    k = sc.stiffness
    pe0 = np.ascontiguousarray(sc.pair_edge[:, 0])
    pe1 = np.ascontiguousarray(sc.pair_edge[:, 1])
    f_old = np.zeros_like(y)
    e_old = (_contact(y, sc.faces, sc.pair_vertex, sc.pair_triangle, sc.pair_thickness, k,
                      f_old, True)[0]
             + _edge_contact(y, sc.mesh_edges, pe0, pe1, sc.pair_edge_thickness, k, f_old,
                             True)[0])
    f_new = np.zeros_like(y)
    diag = np.zeros(sc.n)
    e_new = (_contact(y, sc.faces, sc.pair_vertex, sc.pair_triangle, sc.pair_thickness, k,
                      f_new, True, MASS_REACH, diag)[0]
             + _edge_contact(y, sc.mesh_edges, pe0, pe1, sc.pair_edge_thickness, k, f_new,
                             True, MASS_REACH, diag)[0])
    assert e_old > 0
    np.testing.assert_allclose(e_new, e_old, rtol=1e-12)
    np.testing.assert_allclose(f_new, f_old, rtol=1e-12, atol=1e-15)
    # the masses, pair by pair at y
    want = np.zeros(sc.n)
    weighing = 0
    for v, t, h in zip(sc.pair_vertex, sc.pair_triangle, sc.pair_thickness):
        w = np.array(_closest(y, v, *sc.faces[t])[:3])
        if np.linalg.norm(y[v] - w @ y[sc.faces[t]]) < MASS_REACH * h:
            want[[v, *sc.faces[t]]] += k
            weighing += 1
    for (e1, e2), h in zip(sc.pair_edge, sc.pair_edge_thickness):
        a, b = sc.mesh_edges[e1]
        c, d = sc.mesh_edges[e2]
        s, t = _segments(y, a, b, c, d)
        if np.linalg.norm(_segment_gap(y, a, b, c, d, s, t)) < MASS_REACH * h:
            want[[a, b, c, d]] += k * np.array([(1 - s) ** 2, s * s, (1 - t) ** 2, t * t])
            weighing += 1
    assert weighing > 50
    np.testing.assert_allclose(diag, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sc.diag, want, rtol=1e-12, atol=1e-12)


def test_skin_floor_raises_the_thin_vertices_skin_only(monkeypatch):
    monkeypatch.setattr(SC, "SKIN_SPACING", "floor")
    monkeypatch.setattr(SC, "SKIN_FLOOR", 1.5)
    rest, x, f = uneven_crumpled_sheet(seed=5)
    sc = SelfContact(rest, f, stiffness=3.0)
    base = 0.5 * SC.MARGIN_FACTOR * sc.vertex_thickness
    np.testing.assert_allclose(sc.vertex_skin, np.maximum(base, 1.5 * np.median(base)))
    assert 0.3 * sc.n < np.count_nonzero(sc.vertex_skin > base) < sc.n   # the floor binds
    np.testing.assert_allclose(sc.reach, 0.5 * sc.vertex_thickness + sc.vertex_skin)
    # (the guarantee with it: test_self_contact_scan, partial updates against full scans)


def test_auto_scan_picks_the_median_cells_on_uneven_meshes_only(monkeypatch):
    monkeypatch.setattr(SC, "SCAN", "auto")
    sc, _ = _layer()                            # spacing 5× from one corner to the other
    rest, _, f = uneven_crumpled_sheet()
    assert sc.scan == "cells"
    even = SelfContact(grid_mesh(9, 9, size=(0.6, 0.6))[0], grid_mesh(9, 9)[1], stiffness=1.0)
    assert even.scan == "frame"
    monkeypatch.setattr(SC, "SCAN", "frame")
    assert SelfContact(rest, f, stiffness=1.0).scan == "frame"
