"""The self-contact layer's edge–edge scans over grids of median-sized cells (#12, session s24).

The edge scans before this (contact_edges._edge_candidates_of) bin each edge by its midpoint in
cells one largest pair reach + half the longest edge wide, and each query visits the cells of
its box grown by that much: on the remeshed artist meshes of the robustness matrix (the quick
teapot's edges 2.4–30.6 mm, median 13.6 mm) the few longest edges and thickest vertices set
the cells, and every partial update binned all edges again. Here every edge enters every cell
its box touches, the box grown by the edge's *own* part of a pair's reach, ¼ the sum of its
ends' thicknesses + their larger skin (the two parts add up to the pair's reach before its
halving and rest cap, contact_edges._edge_pair: the old parts, ½ the larger thickness, were
looser on uneven meshes); the cells are CELL_SCALE × the median grown box wide. A pair is
tested once, in the cell that holds the lower corner of the overlap of the two grown boxes
(not empty for any pair the box test keeps, and both boxes touch that cell), so no marks are
needed; the box test is the Euclidean gap of the two raw boxes against the two parts (+
BOX_SLACK); a pair spanning one triangle is tested against its halved reach before the exact
test, which is the old one: the scans list the old pairs (tests/test_contact_scan.py checks
them against brute force on an uneven mesh), in another order.

A full scan grids every edge and each edge sweeps it for the edges above it. A partial update
grids only its query edges (those with a moved end) and sweeps every edge through that small
grid: its cost is the sweep's few ns per edge, not a grid of every edge. The grid is a dense
table of cell starts (CSR) over the grid edges' grown boxes, each slot holding its edge and the
box data the test reads (contiguous memory).

Measured on 200 captured evaluations of the quick teapot-spots (docs text of session s24): a
partial update's edge scan 1.4× faster than over the frame grids; the vertex–triangle scans
over median cells were 5–25 % slower than over frame grids (a vertex's reach varies less than
an edge's), so they stay on the frame grids (contact_vertices.py).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from foldgen.solver.contact_edges import (BOX_SLACK, _edge_pair, _edge_pairs_out,
                                           _spans_triangle)

# Cell width in medians of the grown boxes' largest extent (of every edge or of the queries,
# whichever is larger). Replayed quick teapot-spots, the partial updates' edge scans: 1.0 /
# 1.5 / 2.5 → 8.0 / 7.6 / 7.4 ms per evaluation (load ~3, so within the noise).
CELL_SCALE = 2.5
# At most this many cells per grid edge (+ CELL_FLOOR): a few edges spread over the mesh (a
# partial update's queries) get coarser cells rather than a table mostly empty.
CELLS_PER_ITEM = 8
CELL_FLOOR = 4096


@njit(cache=True, fastmath=False, inline="always")
def _ci(v, o, inv_c, dim):
    """The cell coordinate of ``v`` on an axis from ``o``, clamped to 0 … dim − 1 (monotone:
    truncation toward zero only differs from floor below 0, which is clamped)."""
    c = (v - o) * inv_c
    if c <= 0.0:
        return 0
    if c >= dim - 1:
        return dim - 1
    return int(c)


@njit(cache=True, fastmath=False)
def _median_extent(lo, hi, rows):
    """Median over ``rows`` of the boxes' largest extent."""
    m = rows.shape[0]
    ext = np.empty(m)
    for q in range(m):
        r = rows[q]
        ext[q] = max(hi[r, 0] - lo[r, 0], hi[r, 1] - lo[r, 1], hi[r, 2] - lo[r, 2])
    return np.median(ext) if m else 0.0


@njit(cache=True, fastmath=False)
def _build(lo, hi, data, rows, width):
    """The grown boxes ``lo``, ``hi`` (N,3) of the items ``rows`` (M,) in a dense grid of
    cells about ``width`` wide: returns (origin (3,), inv_c, dims (3,), start (C+1,), sid (S,):
    each slot's item, sdat (S,7): its ``data`` row)."""
    m = rows.shape[0]
    origin = np.full(3, np.inf)
    top = np.full(3, -np.inf)
    for q in range(m):
        r = rows[q]
        for k in range(3):
            origin[k] = min(origin[k], lo[r, k])
            top[k] = max(top[k], hi[r, k])
    cell = max(width, 1e-300)
    dims = np.ones(3, np.int64)
    while True:
        for k in range(3):
            dims[k] = int((top[k] - origin[k]) / cell) + 1
        if dims[0] * dims[1] * dims[2] <= CELLS_PER_ITEM * m + CELL_FLOOR:
            break
        cell *= 1.25
    inv_c = 1.0 / cell
    ncell = dims[0] * dims[1] * dims[2]
    start = np.zeros(ncell + 1, np.int64)
    rng = np.empty((m, 6), np.int64)
    for q in range(m):
        r = rows[q]
        for k in range(3):
            rng[q, k] = _ci(lo[r, k], origin[k], inv_c, dims[k])
            rng[q, 3 + k] = _ci(hi[r, k], origin[k], inv_c, dims[k])
        for kk in range(rng[q, 2], rng[q, 5] + 1):
            for jj in range(rng[q, 1], rng[q, 4] + 1):
                row = dims[0] * (jj + dims[1] * kk)
                for ii in range(rng[q, 0], rng[q, 3] + 1):
                    start[row + ii + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    sid = np.empty(start[ncell], np.int64)
    sdat = np.empty((start[ncell], 7))
    for q in range(m):
        r = rows[q]
        for kk in range(rng[q, 2], rng[q, 5] + 1):
            for jj in range(rng[q, 1], rng[q, 4] + 1):
                row = dims[0] * (jj + dims[1] * kk)
                for ii in range(rng[q, 0], rng[q, 3] + 1):
                    s = fill[row + ii]
                    sid[s] = r
                    for c in range(7):
                        sdat[s, c] = data[r, c]
                    fill[row + ii] += 1
    return origin, inv_c, dims, start, sid, sdat


@njit(cache=True, fastmath=False)
def _grown_rows(data, rows, slack):
    """:func:`_grown` for the rows ``rows`` only (the others left undefined)."""
    n = data.shape[0]
    lo = np.empty((n, 3))
    hi = np.empty((n, 3))
    for r in rows:
        g = data[r, 6] + slack
        for k in range(3):
            lo[r, k] = data[r, k] - g
            hi[r, k] = data[r, 3 + k] + g
    return lo, hi


@njit(cache=True, fastmath=False)
def _grown(data, slack):
    """The boxes of ``data`` (N,7: lo, hi, reach part) grown by their part + ``slack``."""
    n = data.shape[0]
    lo = np.empty((n, 3))
    hi = np.empty((n, 3))
    for r in range(n):
        g = data[r, 6] + slack
        for k in range(3):
            lo[r, k] = data[r, k] - g
            hi[r, k] = data[r, 3 + k] + g
    return lo, hi


@njit(cache=True, fastmath=False, inline="always")
def _cells_of(lo, hi, r, origin, inv_c, dims):
    """The cell range (i0, i1, j0, j1, k0, k1) of the grown box of row ``r``."""
    return (_ci(lo[r, 0], origin[0], inv_c, dims[0]), _ci(hi[r, 0], origin[0], inv_c, dims[0]),
            _ci(lo[r, 1], origin[1], inv_c, dims[1]), _ci(hi[r, 1], origin[1], inv_c, dims[1]),
            _ci(lo[r, 2], origin[2], inv_c, dims[2]), _ci(hi[r, 2], origin[2], inv_c, dims[2]))


@njit(cache=True, fastmath=False, inline="always")
def _in_grid(lo, hi, r, origin, inv_c, dims):
    """Whether the grown box of row ``r`` reaches into the grid at all."""
    for k in range(3):
        if hi[r, k] < origin[k] or lo[r, k] > origin[k] + dims[k] / inv_c:
            return False
    return True


@njit(cache=True, fastmath=False, inline="always")
def _gap2(qdata, q, sdat, s):
    """Squared Euclidean gap between the raw boxes of row q of ``qdata`` and slot s."""
    gx = max(sdat[s, 0] - qdata[q, 3], qdata[q, 0] - sdat[s, 3], 0.0)
    gy = max(sdat[s, 1] - qdata[q, 4], qdata[q, 1] - sdat[s, 4], 0.0)
    gz = max(sdat[s, 2] - qdata[q, 5], qdata[q, 2] - sdat[s, 5], 0.0)
    return gx * gx + gy * gy + gz * gz


@njit(cache=True, fastmath=False, inline="always")
def _owner(qlo, q, sdat, s, g2, origin, inv_c, dims, ii, jj, kk):
    """Whether cell (ii, jj, kk) holds the lower corner of the overlap of the grown box of
    query row q and that of slot s (grown by ``g2``): the one cell a pair is tested in."""
    return (_ci(max(qlo[q, 0], sdat[s, 0] - g2), origin[0], inv_c, dims[0]) == ii
            and _ci(max(qlo[q, 1], sdat[s, 1] - g2), origin[1], inv_c, dims[1]) == jj
            and _ci(max(qlo[q, 2], sdat[s, 2] - g2), origin[2], inv_c, dims[2]) == kk)


@njit(cache=True, fastmath=False)
def _found_out(found):
    """The pairs ``found`` (e1, e2, thickness, s, t, weighs) as contact_edges._edge_pairs_out
    gives them: (e1, e2, thickness, weights (P,4))."""
    return _edge_pairs_out([p[0] for p in found], [p[1] for p in found],
                           [p[2] for p in found], [p[3] for p in found],
                           [p[4] for p in found], [p[5] for p in found])


@njit(cache=True, fastmath=False)
def _scan_edges(x, x_rest, edges, edge_apex, hv, vs, same_scale, rest_cap, mass_reach, queries,
                is_query, every):
    """The pairs of contact_edges._edge_candidates_of (same arguments, same pairs), listed by
    edge in index order (``every``: each pair from its lower edge; else each pair of an edge
    with a query, from the edge), then cell.

    An edge's part of a pair's reach is ¼ the sum of its ends' thicknesses + their larger
    skin: the two parts add up to the pair's reach before its halving and rest cap
    (contact_edges._edge_pair), so the box test is as tight as it can be without the pair; a
    pair spanning one triangle is tested against its halved reach before the exact test."""
    ne = edges.shape[0]
    found = [(0, 0, 0.0, 0.0, 0.0, False) for _ in range(0)]
    rows = np.arange(ne)
    qrows = rows if every else queries
    nq = qrows.shape[0]
    if ne == 0 or nq == 0:
        return _found_out(found)
    data = np.empty((ne, 7))
    pmax = 0.0
    for e in range(ne):
        a = edges[e, 0]
        b = edges[e, 1]
        for k in range(3):
            data[e, k] = min(x[a, k], x[b, k])
            data[e, 3 + k] = max(x[a, k], x[b, k])
        data[e, 6] = 0.25 * (hv[a] + hv[b]) + max(vs[a], vs[b])
        pmax = max(pmax, data[e, 6])
    slack = BOX_SLACK * (2.0 * pmax + np.abs(x).max())
    lo, hi = _grown(data, slack)
    # the whole scan: every edge in the grid, each sweeping it for the edges above it; a
    # partial one: the few query edges in the grid, every edge sweeping it (a grid of the
    # queries costs a fraction of one of every edge, the sweep's misses a few ns each)
    grows = qrows
    width = CELL_SCALE * max(_median_extent(lo, hi, rows), _median_extent(lo, hi, qrows))
    origin, inv_c, dims, start, sid, sdat = _build(lo, hi, data, grows, width)
    for e1 in range(ne):
        a = edges[e1, 0]
        b = edges[e1, 1]
        r1 = data[e1, 6] + slack
        if not every and not _in_grid(lo, hi, e1, origin, inv_c, dims):
            continue
        i0, i1, j0, j1, k0, k1 = _cells_of(lo, hi, e1, origin, inv_c, dims)
        for kk in range(k0, k1 + 1):
            for jj in range(j0, j1 + 1):
                row = dims[0] * (jj + dims[1] * kk)
                for ii in range(i0, i1 + 1):
                    first = start[row + ii]
                    for s in range(start[row + ii + 1] - 1, first - 1, -1):
                        e2 = sid[s]
                        # a cell's slots are in edge order: in the whole scan the lower edges
                        # (whose pairs with e1 were listed from them) all come first; a pair
                        # of two queries once, from the lower
                        if every:
                            if e2 <= e1:
                                break
                        elif e2 == e1 or (is_query[e1] and e1 > e2):
                            continue
                        rr = r1 + sdat[s, 6]
                        g2 = _gap2(data, e1, sdat, s)
                        if g2 >= rr * rr:
                            continue
                        if not _owner(lo, e1, sdat, s, sdat[s, 6] + slack, origin, inv_c, dims,
                                      ii, jj, kk):
                            continue
                        c = edges[e2, 0]
                        d = edges[e2, 1]
                        if a == c or a == d or b == c or b == d:
                            continue
                        if _spans_triangle(a, b, c, d, e1, e2, edge_apex):
                            half = (same_scale * 0.25 * (hv[a] + hv[b] + hv[c] + hv[d])
                                    + max(vs[a], vs[b]) + max(vs[c], vs[d]) + slack)
                            if g2 >= half * half:
                                continue
                        ok, h, st, tt, dd = _edge_pair(x, x_rest, edges, edge_apex, e1, e2, hv,
                                                       vs, same_scale, rest_cap)
                        if ok:              # (e1, e2, h, s, t) with e1 < e2, and weighs
                            found.append((min(e1, e2), max(e1, e2), h, st if e1 < e2 else tt,
                                          tt if e1 < e2 else st, dd < (mass_reach * h) ** 2))
    return _found_out(found)


@njit(cache=True, fastmath=False)
def _edge_scan_of(x, x_rest, edges, edge_apex, hv, vs, same_scale, rest_cap, mass_reach,
                  queries, is_query, every):
    """:func:`_scan_edges` (a name of its own, so that a timer may wrap this one)."""
    return _scan_edges(x, x_rest, edges, edge_apex, hv, vs, same_scale, rest_cap, mass_reach,
                       queries, is_query, every)


@njit(cache=True, fastmath=False)
def _edge_scan(x, x_rest, edges, edge_apex, hv, vs, same_scale, rest_cap, mass_reach):
    """contact_edges._edge_candidates over median cells (see :func:`_scan_edges`)."""
    return _scan_edges(x, x_rest, edges, edge_apex, hv, vs, same_scale, rest_cap, mass_reach,
                       np.empty(0, np.int64), np.ones(edges.shape[0], np.bool_), True)
