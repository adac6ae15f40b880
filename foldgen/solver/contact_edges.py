"""Edge–edge pairs of the self-contact layer (self_contact.py), and the uniform grid both
pair searches use.

Two edges sharing no vertex are kept apart by ½ k (h − d)², d their exact segment distance;
the force is spread on each edge's ends by the closest-point parameters. Kept apart from
self_contact.py, which holds the vertex–triangle pairs and the :class:`SelfContact` state.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from foldgen.solver.contact_grid import _frame, _frame_key

# Edge–edge pairs (two edges sharing no vertex). Crossings of triangles one edge apart are not
# seen by vertex–triangle pairs: two edges can pass through each other while every vertex
# stays a thickness away from the other's triangles. Rest distance / pair thickness of the
# edge pairs sharing no vertex, by kind (1681-vertex grid; disk; annulus; sphere; torus;
# capped cylinder; the scrunchie, annulus, brain, bending-square and sleeve recipes' meshes;
# and artist meshes: woody, nut, nut-core):
#   - spanning one triangle (a corner of one edge is the far corner of a triangle on the
#     other, so d ≤ that triangle's height): 1.19–1.25 on the primitives (capped cylinder
#     1.02), 0.62–0.83 on the artist meshes (858 pairs under 1 on woody, 396 on nut);
#   - joined by an edge otherwise: ≥ 1.69 on the primitives, 0.92 on woody (9 pairs);
#   - further: ≥ 2.2 (woody 1.54).
# Measured on the scrunchie of tests/test_solver_robust.py (reduced: 2,458 vertices / coarse:
# 1,002), self-intersecting triangle pairs and convergence after the solve:
#   no edge pairs                                   63, converged   / 56, converged
#   excluding the pairs spanning one triangle        8, converged   /  4, converged
#   all pairs at the full thickness                  0, residual 0.016 after 9,636 iterations
#                                                                   /  0, converged (7,370)
#   pairs spanning one triangle at half thickness    0, converged   /  0, converged
# (with the edge pairs' k w² diagonal of SelfContact._rebuild; the full-thickness pairs that
# span a triangle resist the shear of the fold itself, and the reduced scrunchie did not
# settle). So: such
# pairs get SAME_TRIANGLE_THICKNESS × the pair thickness, and every pair's thickness is capped
# at its rest distance, so the rest state has no edge contact on any mesh (on the primitives
# the cap never binds: 2.4 × the halved thickness at least).
SAME_TRIANGLE_THICKNESS = 0.5
# Loosening of the scan's box tests, relative to the largest reach plus the coordinates' size:
# far above the rounding of the closest points, so a box test never drops a pair the distance
# test would keep.
BOX_SLACK = 1e-9
# The force kernels skip a pair whose boxes are farther apart than this multiple of its
# thickness: beyond it, as the exact distance is, by far more than the rounding (the same sums).
IDLE_MARGIN = 1.0 + 1e-6
# The force kernels' ``diag`` when the masses are not weighed there (no pair adds to it).
_NO_DIAG = np.zeros(0)


@njit(cache=True, fastmath=False)
def _grid(p, pad):
    """Uniform grid of the points ``p`` (n,3) for scans ``pad`` wide: returns (lo, cell, dims,
    start, order): cell (i, j, k) holds ``order[start[key] : start[key + 1]]``, key =
    i + dims[0] (j + dims[1] k), cell = ``pad`` (coarser if the dense table of cell starts
    would be larger than a few entries per point: a sparse, spread-out mesh), the grid
    padded by ``pad`` around the points (contact_grid._frame)."""
    n = p.shape[0]
    pmin = np.empty(3)
    pmax = np.empty(3)
    for k in range(3):
        pmin[k] = p[:, k].min()
        pmax[k] = p[:, k].max()
    lo, cell, dims = _frame(pmin, pmax, n, pad)
    ncell = dims[0] * dims[1] * dims[2]
    key = np.empty(n, np.int64)
    start = np.zeros(ncell + 1, np.int64)
    for v in range(n):
        key[v] = _frame_key(lo, cell, dims, p[v, 0], p[v, 1], p[v, 2])
        start[key[v] + 1] += 1
    for q in range(ncell):
        start[q + 1] += start[q]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for v in range(n):
        order[fill[key[v]]] = v
        fill[key[v]] += 1
    return lo, cell, dims, start, order


@njit(cache=True, fastmath=False)   # not inlined: 15 % faster candidate scans (10k tarp)
def _segments(x, a, b, c, d):
    """Closest-point parameters (s, t) of the segments x[a]→x[b] and x[c]→x[d]: the points
    (1 − s) x_a + s x_b and (1 − t) x_c + t x_d (scalars only: no allocation).

    The nearer of the interior solution (when inside both) and the four boundary ones (an
    end of one segment, the other's parameter clamped). Ericson's order (solve for s, clamp,
    then t) depends on the sign of an ill-conditioned s for near-parallel segments: tested
    against a dense (s, t) grid it missed the minimum by ~θ × the length at angles θ of 1e-6;
    this is exact to rounding at every angle. Parallel segments (sin² θ < 1e-14), where every
    point of the overlap is closest, take its middle, so two parallel edges share the force
    evenly. A (near) zero-length edge is a point.
    """
    d1x, d1y, d1z = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
    d2x, d2y, d2z = x[d, 0] - x[c, 0], x[d, 1] - x[c, 1], x[d, 2] - x[c, 2]
    rx, ry, rz = x[a, 0] - x[c, 0], x[a, 1] - x[c, 1], x[a, 2] - x[c, 2]
    aa = d1x * d1x + d1y * d1y + d1z * d1z
    ee = d2x * d2x + d2y * d2y + d2z * d2z
    ff = d2x * rx + d2y * ry + d2z * rz
    tiny = 1e-30
    if aa <= tiny and ee <= tiny:
        return 0.0, 0.0
    if aa <= tiny:
        return 0.0, min(max(ff / ee, 0.0), 1.0)
    cc = d1x * rx + d1y * ry + d1z * rz
    if ee <= tiny:
        return min(max(-cc / aa, 0.0), 1.0), 0.0
    bb = d1x * d2x + d1y * d2y + d1z * d2z
    rr = rx * rx + ry * ry + rz * rz
    denom = aa * ee - bb * bb
    # |p(s) − q(t)|² = aa s² + ee t² − 2 bb s t + 2 cc s − 2 ff t + rr
    best_s = 0.0
    best_t = min(max(ff / ee, 0.0), 1.0)
    best = ee * best_t * best_t - 2.0 * ff * best_t + rr
    for k in range(3):
        if k == 0:                          # s = 1
            s = 1.0
            t = min(max((ff + bb) / ee, 0.0), 1.0)
        elif k == 1:                        # t = 0
            t = 0.0
            s = min(max(-cc / aa, 0.0), 1.0)
        else:                               # t = 1
            t = 1.0
            s = min(max((bb - cc) / aa, 0.0), 1.0)
        g = aa * s * s + ee * t * t - 2.0 * bb * s * t + 2.0 * cc * s - 2.0 * ff * t + rr
        if g < best:
            best, best_s, best_t = g, s, t
    if denom > 1e-14 * aa * ee:
        s = (bb * ff - cc * ee) / denom
        if 0.0 < s < 1.0:
            t = (bb * s + ff) / ee          # optimal for this s (on the valley floor)
            if 0.0 < t < 1.0:
                g = aa * s * s + ee * t * t - 2.0 * bb * s * t + 2.0 * cc * s - 2.0 * ff * t + rr
                if g <= best:
                    best, best_s, best_t = g, s, t
    else:                                   # parallel: the middle of the projections' overlap
        lo = max(min(-cc / aa, (bb - cc) / aa), 0.0)
        hi = min(max(-cc / aa, (bb - cc) / aa), 1.0)
        if lo < hi:
            s = 0.5 * (lo + hi)
            t = min(max((bb * s + ff) / ee, 0.0), 1.0)
            g = aa * s * s + ee * t * t - 2.0 * bb * s * t + 2.0 * cc * s - 2.0 * ff * t + rr
            if g <= best * (1.0 + 1e-9) + 1e-14 * (aa + ee):
                best_s, best_t = s, t
    return best_s, best_t


@njit(cache=True, fastmath=False, inline="always")
def _segment_gap(x, a, b, c, d, s, t):
    """x_p − x_q of the points at (s, t) of the segments a→b and c→d."""
    r0 = (1.0 - s) * x[a, 0] + s * x[b, 0] - (1.0 - t) * x[c, 0] - t * x[d, 0]
    r1 = (1.0 - s) * x[a, 1] + s * x[b, 1] - (1.0 - t) * x[c, 1] - t * x[d, 1]
    r2 = (1.0 - s) * x[a, 2] + s * x[b, 2] - (1.0 - t) * x[c, 2] - t * x[d, 2]
    return r0, r1, r2


@njit(cache=True, fastmath=False, inline="always")
def _edge_box_gap2(x, a, b, c, d):
    """Squared gap between the boxes of the segments a→b and c→d (a lower bound of their
    squared distance)."""
    g2 = 0.0
    for j in range(3):
        gap = max(min(x[c, j], x[d, j]) - max(x[a, j], x[b, j]),
                  min(x[a, j], x[b, j]) - max(x[c, j], x[d, j]), 0.0)
        g2 += gap * gap
    return g2


@njit(cache=True, fastmath=False, inline="always")
def _edge_spread(out, a, b, c, d, s, t, f, r0, r1, r2):
    """Add f (r0, r1, r2) to ``out`` on the ends of a→b by (1 − s, s) and its reaction on
    those of c→d by (1 − t, t)."""
    for c3, rc in ((0, r0), (1, r1), (2, r2)):
        fc = f * rc
        out[a, c3] += (1.0 - s) * fc
        out[b, c3] += s * fc
        out[c, c3] -= (1.0 - t) * fc
        out[d, c3] -= t * fc


@njit(cache=True, fastmath=False, inline="always")
def _spans_triangle(a, b, c, d, e1, e2, apex):
    """Whether a corner of edge e2 = (c, d) is the far corner of a triangle on e1 = (a, b)
    or the other way round (``apex``: the far corners of each edge's triangles, -1: none)."""
    for q in range(2):
        if apex[e1, q] == c or apex[e1, q] == d or apex[e2, q] == a or apex[e2, q] == b:
            return True
    return False


@njit(cache=True, fastmath=False)
def _edge_candidates(x, x_rest, edges, edge_apex, hv, vs, same_scale, rest_cap,
                     mass_reach):
    """Pairs (e1 < e2) of edges sharing no vertex closer than their reach; returns
    (e1, e2, thickness, weights (P,4)).

    A pair's thickness is the mean of its four vertex thicknesses ``hv``, × ``same_scale``
    where it spans one triangle (:func:`_spans_triangle`), capped at ``rest_cap`` × the
    pair's distance in ``x_rest``; its reach is that plus the larger skin ``vs`` (n,) of each
    edge's ends, so a pair cannot come within its thickness before one of its vertices has
    moved its own skin (SelfContact.vertex_skin; before #12's contact-cost change: margin ×
    the largest thickness of the four, which listed more idle pairs on uneven meshes).
    The weights are (1 − s)², s², (1 − t)², t² of the closest points at ``x``: the pair's
    stiffness on each of its vertices, where the pair is within ``mass_reach`` × its
    thickness at ``x``, else 0 (a pair listed farther away adds nothing to the masses).

    Edges are binned by their midpoint in a uniform grid of cells one (reach + half the
    longest edge) wide; every edge visits the cells its box, grown by as much, touches, and
    tests the segment distance of those whose box comes within the reach of its own.
    """
    ne = edges.shape[0]
    return _edge_candidates_of(x, x_rest, edges, edge_apex, hv, vs, same_scale, rest_cap,
                               mass_reach, np.empty(0, np.int64), np.ones(ne, np.bool_), True)


@njit(cache=True, fastmath=False)
def _edge_grid(x, edges, hv, vs):
    """The edges of ``x`` binned by midpoint for the scans: (lo, cell, dims, start, order,
    pm, rank, grow, rmax, slack); ``pm`` (ne,7) holds in grid order each edge's box centre,
    box half widths and its part of a pair's reach (½ its larger thickness + its larger skin),
    ``rank`` each edge's place in that order, ``grow`` the cells' width (the largest reach
    plus half the longest edge), ``rmax`` the largest pair reach."""
    ne = edges.shape[0]
    mid = np.empty((ne, 3))
    half = np.empty(ne)
    for e in range(ne):
        a = edges[e, 0]
        b = edges[e, 1]
        l2 = 0.0
        for k in range(3):
            mid[e, k] = 0.5 * (x[a, k] + x[b, k])
            l2 += (x[b, k] - x[a, k]) ** 2
        half[e] = 0.5 * np.sqrt(l2)
    lmax = 2.0 * half.max()
    part = np.empty(ne)                     # each edge's part of a pair's reach
    for e in range(ne):
        a = edges[e, 0]
        b = edges[e, 1]
        part[e] = 0.5 * max(hv[a], hv[b]) + max(vs[a], vs[b])
    rmax = 2.0 * part.max()
    grow = rmax + 0.5 * lmax
    lo, cell, dims, start, order = _grid(mid, grow)
    # the edges' data packed in cell order: the scans read consecutive memory
    pm = np.empty((ne, 7))                  # box centre (the midpoint), box half widths, reach
    for q in range(ne):
        e = order[q]
        for k in range(3):
            pm[q, k] = mid[e, k]
            pm[q, 3 + k] = 0.5 * abs(x[edges[e, 1], k] - x[edges[e, 0], k])
        pm[q, 6] = part[e]
    # a pair's reach is at most the sum of its edges' pm[:, 6], so two edges whose boxes are
    # that far apart are out; the bound is loosened by BOX_SLACK
    slack = BOX_SLACK * (rmax + np.abs(x).max())
    rank = np.empty(ne, np.int64)
    for q in range(ne):
        rank[order[q]] = q
    return lo, cell, dims, start, order, pm, rank, grow, rmax, slack


@njit(cache=True, fastmath=False, inline="always")
def _boxes_near(pm, q1, q2, slack):
    """Whether the boxes of the edges in grid places ``q1`` and ``q2`` come within the bound
    of their pair's reach (the sum of their parts, loosened by ``slack``)."""
    gx = max(abs(pm[q1, 0] - pm[q2, 0]) - pm[q1, 3] - pm[q2, 3], 0.0)
    gy = max(abs(pm[q1, 1] - pm[q2, 1]) - pm[q1, 4] - pm[q2, 4], 0.0)
    gz = max(abs(pm[q1, 2] - pm[q2, 2]) - pm[q1, 5] - pm[q2, 5], 0.0)
    rr = pm[q1, 6] + pm[q2, 6] + slack
    return gx * gx + gy * gy + gz * gz < rr * rr


@njit(cache=True, fastmath=False, inline="always")
def _edge_pair(x, x_rest, edges, edge_apex, e1, e2, hv, vs, same_scale, rest_cap):
    """The exact test of the edge pair (e1, e2) at ``x``: (listed, thickness, s, t, d²), s and
    t the closest points' parameters on e1 and e2 (see :func:`_edge_candidates`)."""
    a = edges[e1, 0]
    b = edges[e1, 1]
    c = edges[e2, 0]
    d = edges[e2, 1]
    if a == c or a == d or b == c or b == d:
        return False, 0.0, 0.0, 0.0, 0.0
    h = 0.25 * (hv[a] + hv[b] + hv[c] + hv[d])
    # each end moves at most its skin ``vs`` before the pair is listed again: the distance
    # changes by at most the larger move of each edge's ends
    skin = max(vs[a], vs[b]) + max(vs[c], vs[d])
    s, t = _segments(x, a, b, c, d)
    r0, r1, r2 = _segment_gap(x, a, b, c, d, s, t)
    dd = r0 * r0 + r1 * r1 + r2 * r2
    if dd >= (h + skin) * (h + skin):
        return False, 0.0, 0.0, 0.0, 0.0
    if _spans_triangle(a, b, c, d, e1, e2, edge_apex):
        h *= same_scale
        # the rest cap below can only lower h: out already (most such pairs on a flat
        # sheet, 0.7 edges apart against 0.57)
        if dd >= (h + skin) * (h + skin):
            return False, 0.0, 0.0, 0.0, 0.0
    sr, tr = _segments(x_rest, a, b, c, d)
    r0, r1, r2 = _segment_gap(x_rest, a, b, c, d, sr, tr)
    h = min(h, rest_cap * np.sqrt(r0 * r0 + r1 * r1 + r2 * r2))
    return dd < (h + skin) * (h + skin), h, s, t, dd


@njit(cache=True, fastmath=False)
def _edge_pairs_out(out1, out2, out_h, out_s, out_t, out_m):
    """The scans' lists as arrays: (e1, e2, thickness, weights (P,4)), the weights
    (1 − s)², s², (1 − t)², t² where the pair adds to the masses (``out_m``), else 0."""
    np_ = len(out1)
    p1 = np.empty(np_, np.int64)
    p2 = np.empty(np_, np.int64)
    ph = np.empty(np_)
    w = np.empty((np_, 4))
    for q in range(np_):
        p1[q] = out1[q]
        p2[q] = out2[q]
        ph[q] = out_h[q]
        s = out_s[q]
        t = out_t[q]
        m = 1.0 if out_m[q] else 0.0
        w[q, 0] = m * (1.0 - s) ** 2
        w[q, 1] = m * s * s
        w[q, 2] = m * (1.0 - t) ** 2
        w[q, 3] = m * t * t
    return p1, p2, ph, w


@njit(cache=True, fastmath=False)
def _edge_candidates_of(x, x_rest, edges, edge_apex, hv, vs, same_scale, rest_cap,
                        mass_reach, queries, is_query, every):
    """:func:`_edge_candidates` with ``every`` (the whole scan, in grid order); else the pairs
    of the edges ``queries`` with every edge (a pair of two edges marked in ``is_query`` once)."""
    ne = edges.shape[0]
    lo, cell, dims, start, order, pm, rank, grow, rmax, slack = _edge_grid(x, edges, hv, vs)
    out1 = []
    out2 = []
    out_h = []
    out_s = []
    out_t = []
    out_m = []
    bl = np.empty(3, np.int64)
    bh = np.empty(3, np.int64)
    for i in range(ne if every else queries.shape[0]):
        q1 = i if every else rank[queries[i]]
        e1 = order[q1]
        a = edges[e1, 0]
        b = edges[e1, 1]
        for k in range(3):
            bl[k] = max(int((min(x[a, k], x[b, k]) - grow - lo[k]) / cell), 0)
            bh[k] = min(int((max(x[a, k], x[b, k]) + grow - lo[k]) / cell), dims[k] - 1)
        mx, my, mz = pm[q1, 0], pm[q1, 1], pm[q1, 2]
        wx, wy, wz = pm[q1, 3] + rmax, pm[q1, 4] + rmax, pm[q1, 5] + rmax
        for kk in range(bl[2], bh[2] + 1):
            for jj in range(bl[1], bh[1] + 1):
                row = dims[0] * (jj + dims[1] * kk)
                # the whole scan: each pair from the earlier in grid order
                first = max(start[row + bl[0]], q1 + 1) if every else start[row + bl[0]]
                for q2 in range(first, start[row + bh[0] + 1]):
                    # the boxes, one grown by the largest reach, do not overlap: too far
                    if (abs(mx - pm[q2, 0]) >= wx + pm[q2, 3]
                            or abs(my - pm[q2, 1]) >= wy + pm[q2, 4]
                            or abs(mz - pm[q2, 2]) >= wz + pm[q2, 5]):
                        continue
                    # nor can they be listed if the boxes are farther apart than the pair's
                    # reach bound (the test above with the largest reach of the mesh drops
                    # a third as many on the sheets of the robustness matrix)
                    if not _boxes_near(pm, q1, q2, slack):
                        continue
                    e2 = order[q2]
                    if not every and (e2 == e1 or (is_query[e2] and e2 < e1)):
                        continue
                    ok, h, s, t, dd = _edge_pair(x, x_rest, edges, edge_apex, e1, e2, hv,
                                                 vs, same_scale, rest_cap)
                    if ok:
                        out1.append(min(e1, e2))
                        out2.append(max(e1, e2))
                        out_h.append(h)
                        out_s.append(s if e1 < e2 else t)
                        out_t.append(t if e1 < e2 else s)
                        out_m.append(dd < (mass_reach * h) ** 2)
    return _edge_pairs_out(out1, out2, out_h, out_s, out_t, out_m)


@njit(cache=True, fastmath=False)
def _edge_contact(x, edges, p1, p2, pair_h, k, out, add, mass_reach=1.0, diag=_NO_DIAG):
    """:func:`_contact` for edge pairs: d the distance between the segments, the force
    k (h − d) n spread on each edge's ends by the closest point's weights (the closest points
    are stationary, so this is −∂E/∂x exactly); returns (energy, active count). Where ``diag``
    (n,) is given, k (1 − s)², k s², k (1 − t)², k t² are added to it at the four ends of
    every pair within ``mass_reach`` × its thickness (contact_vertices._contact)."""
    weigh = diag.shape[0] > 0
    active = 0
    energy = 0.0
    for q in range(p1.shape[0]):
        a = edges[p1[q], 0]
        b = edges[p1[q], 1]
        c = edges[p2[q], 0]
        d = edges[p2[q], 1]
        h = pair_h[q]
        reach = mass_reach * h if weigh else h
        # most listed pairs are idle (beyond h, within its skin): their boxes already are
        # farther apart than h (with a margin far above the rounding), and the exact test
        # below would drop them too
        g2 = _edge_box_gap2(x, a, b, c, d)
        if g2 > (IDLE_MARGIN * reach) ** 2:
            continue
        s, t = _segments(x, a, b, c, d)
        r0, r1, r2 = _segment_gap(x, a, b, c, d, s, t)
        dd = r0 * r0 + r1 * r1 + r2 * r2
        if weigh:
            if dd >= reach * reach:
                continue
            diag[a] += k * (1.0 - s) ** 2
            diag[b] += k * s * s
            diag[c] += k * (1.0 - t) ** 2
            diag[d] += k * t * t
        dist = np.sqrt(dd)
        if dist >= h:
            continue
        energy += 0.5 * k * (h - dist) * (h - dist)
        if dist <= 1e-9 * h:
            continue
        active += 1
        if not add:
            continue
        _edge_spread(out, a, b, c, d, s, t, k * (h - dist) / dist, r0, r1, r2)
    return energy, active
