"""The self-contact pair lists against brute force and full scans, on an uneven crumpled mesh.

The scans (self_contact._candidates, contact_edges._edge_candidates) drop candidates by box
tests with each pair's own reach before the exact tests: the pairs they list must be exactly
the pairs the exact tests accept among all pairs of the mesh. The partial updates
(SelfContact._rebuild_near) list again only the pairs of the vertices that moved past half the
skin, at the vertices' reference positions: the lists must be what a full scan at those
positions lists, and the forces what a full scan at the current positions gives (fast).
"""
import numpy as np
import pytest
from numba import njit

from foldgen.solver import self_contact as SC

from foldgen.solver.contact_edges import _segment_gap, _segments, _spans_triangle
from foldgen.solver.self_contact import (EXCLUDE_RING, REST_CAP,
                                         RING_MARGIN_FACTOR, SAME_TRIANGLE_THICKNESS,
                                         SelfContact, _closest)

from reference_forces import grid_mesh


def uneven_crumpled_sheet(seed=0):
    """A 0.6 m grid whose edges grow 5× from one corner to the other, then crumpled (folds a
    few edges deep, so that parts of it come within reach of each other): (rest, deformed,
    faces)."""
    v, f = grid_mesh(17, 17, size=(0.6, 0.6))
    u = (v[:, :2] + 0.3) / 0.6                       # 0 … 1 across
    rest = v.copy()
    rest[:, :2] = -0.3 + 0.6 * (u + 2.0 * u * u) / 3.0
    rng = np.random.default_rng(seed)
    x = rest.copy()
    for _ in range(6):
        k = rng.normal(size=2) * 18.0
        x[:, 2] += 0.02 * np.sin(rest[:, :2] @ k + rng.uniform(0, 2 * np.pi))
    # squeezed: the folds lean into each other (0.35: parts beyond each other's two-ring come
    # within the layer, whose thickness is ½ a vertex's shortest edge)
    x[:, 0] *= 0.35
    x += rng.normal(scale=0.002, size=x.shape)
    return rest, x, f.astype(np.int64)


@njit(cache=False)
def _brute_vertex_triangle(x, x_rest, faces, hv, nbr_ptr, nbr_idx, ring, vs, ring_margin,
                           rest_cap):
    """Every (vertex, triangle) pair by its definition: thickness ½ (the vertex's + the
    triangle's mean), capped at rest_cap × the rest distance; listed within the thickness
    plus the skins ``vs`` of the vertex and of the triangle's corner with the largest, or
    (two-ring) plus ring_margin × the thickness."""
    out = []
    thickness = []
    for t in range(faces.shape[0]):
        a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
        tri_h = (hv[a] + hv[b] + hv[c]) / 3.0
        tri_max = max(vs[a], vs[b], vs[c])
        for v in range(x.shape[0]):
            if v == a or v == b or v == c:
                continue
            near = False
            for q in range(nbr_ptr[v], nbr_ptr[v + 1]):
                if nbr_idx[q] == a or nbr_idx[q] == b or nbr_idx[q] == c:
                    near = True
            if near and ring == 2:
                continue
            wa, wb, wc, _ = _closest(x_rest, v, a, b, c)
            g2 = 0.0
            for k in range(3):
                g2 += (x_rest[v, k] - (wa * x_rest[a, k] + wb * x_rest[b, k]
                                       + wc * x_rest[c, k])) ** 2
            h = min(0.5 * (hv[v] + tri_h), rest_cap * np.sqrt(g2))
            skin = ring_margin * h if near else vs[v] + tri_max
            wa, wb, wc, _ = _closest(x, v, a, b, c)
            d2 = 0.0
            for k in range(3):
                d2 += (x[v, k] - (wa * x[a, k] + wb * x[b, k] + wc * x[c, k])) ** 2
            if d2 < (h + skin) ** 2:
                out.append((v, t))
                thickness.append(h)
    return out, thickness


@njit(cache=False)
def _brute_edge_edge(x, x_rest, edges, edge_apex, hv, vs, same_scale, rest_cap):
    """Every edge pair by its definition: thickness the mean of the four vertices' (× same_scale
    spanning a triangle), capped at rest_cap × the rest distance; listed within the thickness
    plus the larger skin ``vs`` of each edge's ends."""
    out = []
    thickness = []
    for e1 in range(edges.shape[0]):
        a, b = edges[e1, 0], edges[e1, 1]
        for e2 in range(e1 + 1, edges.shape[0]):
            c, d = edges[e2, 0], edges[e2, 1]
            if a == c or a == d or b == c or b == d:
                continue
            h = 0.25 * (hv[a] + hv[b] + hv[c] + hv[d])
            if _spans_triangle(a, b, c, d, e1, e2, edge_apex):
                h *= same_scale
            s, t = _segments(x_rest, a, b, c, d)
            r0, r1, r2 = _segment_gap(x_rest, a, b, c, d, s, t)
            h = min(h, rest_cap * np.sqrt(r0 * r0 + r1 * r1 + r2 * r2))
            skin = max(vs[a], vs[b]) + max(vs[c], vs[d])
            s, t = _segments(x, a, b, c, d)
            r0, r1, r2 = _segment_gap(x, a, b, c, d, s, t)
            if r0 * r0 + r1 * r1 + r2 * r2 < (h + skin) * (h + skin):
                out.append((e1, e2))
                thickness.append(h)
    return out, thickness


def test_scans_list_exactly_the_pairs_brute_force_accepts():
    rest, x, f = uneven_crumpled_sheet()
    sc = SelfContact(rest, f, stiffness=1.0)
    assert sc.vertex_thickness.max() > 3.0 * sc.vertex_thickness.min()   # uneven
    sc._rebuild(np.ascontiguousarray(x))
    pairs = set(zip(sc.pair_vertex.tolist(), sc.pair_triangle.tolist()))
    brute_pairs, brute_h = _brute_vertex_triangle(x, sc.rest_vertices, sc.faces,
                                                  sc.vertex_thickness, sc.nbr_ptr, sc.nbr_idx,
                                                  EXCLUDE_RING, sc.vertex_skin,
                                                  RING_MARGIN_FACTOR, REST_CAP)
    brute = set(brute_pairs)
    # guard: pairs beyond the two-ring (parts of the sheet over one another) are there
    far = [p for p in brute if not np.isin(sc.faces[p[1]], sc.nbr_idx[
        sc.nbr_ptr[p[0]]:sc.nbr_ptr[p[0] + 1]]).any()]
    assert len(far) > 50
    assert pairs == brute and len(pairs) == len(sc.pair_vertex)
    assert np.all(np.diff(sc.pair_triangle) >= 0)       # by triangle, as the forces sum them
    listed_vt = dict(zip(zip(sc.pair_vertex.tolist(), sc.pair_triangle.tolist()),
                         sc.pair_thickness))
    np.testing.assert_allclose([listed_vt[p] for p in brute_pairs], brute_h, rtol=1e-12)

    edge_pairs, thickness = _brute_edge_edge(x, sc.rest_vertices, sc.mesh_edges, sc.edge_apex,
                                             sc.vertex_thickness, sc.vertex_skin,
                                             SAME_TRIANGLE_THICKNESS, REST_CAP)
    assert len(edge_pairs) > 100
    listed = dict(zip(map(tuple, sc.pair_edge.tolist()), sc.pair_edge_thickness))
    assert set(listed) == set(edge_pairs) and len(listed) == len(sc.pair_edge)
    np.testing.assert_allclose([listed[p] for p in edge_pairs], thickness, rtol=1e-12)


def _lists(sc):
    """{(vertex, triangle): thickness}, {(e1, e2): (thickness, weights)} of ``sc``."""
    vt = dict(zip(zip(sc.pair_vertex.tolist(), sc.pair_triangle.tolist()),
                  zip(sc.pair_thickness, sc.pair_weight)))
    ee = dict(zip(map(tuple, sc.pair_edge.tolist()),
                  zip(sc.pair_edge_thickness, map(tuple, sc.pair_edge_weight))))
    assert len(vt) == len(sc.pair_vertex) and len(ee) == len(sc.pair_edge)   # no duplicates
    return vt, ee


@pytest.mark.parametrize("spacing, scan", [("thickness", "frame"), ("floor", "frame"),
                                           ("thickness", "cells")])
def test_partial_updates_list_what_a_full_scan_at_the_references_lists(monkeypatch, spacing,
                                                                        scan):
    # whatever the skin (SKIN_SPACING "floor": the thin vertices' skin raised to 1.5 × the
    # median) and the edge scan (SCAN), the guarantee holds
    monkeypatch.setattr(SC, "SKIN_SPACING", spacing)
    monkeypatch.setattr(SC, "SCAN", scan)
    monkeypatch.setattr(SC, "SKIN_FLOOR", 1.5)
    rest, x, f = uneven_crumpled_sheet(seed=1)
    sc = SelfContact(rest, f, stiffness=3.0)
    sc.force(x)
    rng = np.random.default_rng(5)
    skin = sc.vertex_skin[:, None]
    seen = 0
    for _ in range(30):
        # a few vertices past their skin, all of them a little
        x = x + rng.normal(scale=0.08, size=x.shape) * skin
        few = rng.choice(len(x), 8, replace=False)
        x[few] += rng.normal(scale=1.2, size=(8, 3)) * skin[few]
        before = sc.partial_builds
        sc.force(x)
        assert sc.partial_builds == before + 1
        full = SelfContact(rest, f, stiffness=3.0)
        full._rebuild(np.ascontiguousarray(sc._x_built))      # a full scan at the references
        vt, ee = _lists(sc)
        vt_full, ee_full = _lists(full)
        assert set(vt) == set(vt_full) and set(ee) == set(ee_full)
        np.testing.assert_allclose([vt[p] for p in vt_full], list(vt_full.values()), rtol=1e-12)
        assert {p for p, (h, w) in vt.items() if w} != set()   # some pairs weigh
        np.testing.assert_allclose([ee[p][0] for p in ee_full],
                                   [v[0] for v in ee_full.values()], rtol=1e-12)
        np.testing.assert_allclose([ee[p][1] for p in ee_full],
                                   [v[1] for v in ee_full.values()], atol=1e-9)
        # the masses: those of the pairs within MASS_REACH thicknesses at x (WEIGH_NOW), or
        # at their listing
        full.force(x)
        assert full.builds == 1                             # x needs no new list
        np.testing.assert_allclose(sc.diag, full.diag, rtol=1e-12)
        # every pair within its thickness at x is listed: all edge pairs (the larger skin of
        # each edge's ends, each end moved less than its own), and every vertex-triangle one
        # beyond the two-ring (the vertex's skin + the corners' largest; the two-ring's thin
        # skin leaves some out for a while, by design),
        # however thin the vertex is against the triangle
        now = SelfContact(rest, f, stiffness=3.0)
        now.force(x)
        active = _active_pairs(now, x)
        assert active[1] <= set(ee)
        covered = {(v, tri) for v, tri in active[0]
                   if not np.isin(sc.faces[tri], sc.nbr_idx[sc.nbr_ptr[v]:sc.nbr_ptr[v + 1]]).any()}
        assert covered <= set(vt)
        seen += len(covered) + len(active[1])
    assert sc.builds == sc.partial_builds + 1 and len(vt) > 200 and len(ee) > 500
    assert seen > 100                                       # the layer is engaged


def _active_pairs(sc, x):
    """The listed pairs of ``sc`` within their thickness at ``x``."""
    vt = set()
    for v, t, h in zip(sc.pair_vertex, sc.pair_triangle, sc.pair_thickness):
        wa, wb, wc, _ = _closest(x, v, *sc.faces[t])
        if np.linalg.norm(x[v] - np.array([wa, wb, wc]) @ x[sc.faces[t]]) < h:
            vt.add((int(v), int(t)))
    ee = set()
    for (e1, e2), h in zip(sc.pair_edge, sc.pair_edge_thickness):
        a, b = sc.mesh_edges[e1]
        c, d = sc.mesh_edges[e2]
        s, t = _segments(x, a, b, c, d)
        if np.linalg.norm(_segment_gap(x, a, b, c, d, s, t)) < h:
            ee.add((int(e1), int(e2)))
    return vt, ee
