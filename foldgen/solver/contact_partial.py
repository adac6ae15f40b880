"""The partial updates' pair scans over the grids kept between them (contact_grid.py, #12).

A partial update (self_contact.SelfContact._rebuild_near) lists again, at the references, the
pairs of the vertices that moved past half their skin: the edges with a moved end against every
edge, the triangles with a moved corner against every vertex, and the moved vertices against
the other triangles. :class:`BroadPhase` holds the edges, the vertices and the triangles in
three hashed grids at the references, moves only the moved vertices' items in them at each
update, and scans the same pairs as the per-update grids of contact_edges._edge_candidates_of
and contact_vertices._candidates_among did: every box test those scans made is made here too,
before the same exact tests, on candidates that include all of theirs, and each scan's pairs
are put in the order those scans listed them (by query, then by the cell key and index in the
per-update grid, contact_grid._frame). So the lists, and the forces summed over them, are the
same to the bit (tests/test_contact_broad.py replays them against the old scans).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from foldgen.solver.contact_edges import BOX_SLACK, _edge_pair, _edge_pairs_out
from foldgen.solver.contact_grid import (_bucket, _cell, _frame, _frame_key, _grid_build,
                                         _grid_move, table_mask)
from foldgen.solver.contact_vertices import _vt_pair, _vertex_pairs_out

# Cell width of each grid, in medians of its items' grown box extents at build time. Measured
# on a replay of the quick Suzanne-gradient's partial updates (docs/benchmarks.md).
CELL_SCALE = 2.0
# The items' boxes are grown by this fraction of the mesh's extent beyond their reach, far above
# the box tests' BOX_SLACK (1e-9 of the coordinates), so every pair those tests keep shares a
# cell; a scan whose slack exceeds it (coordinates 1000× the extent) falls back to the old ones.
GRID_PAD = 1e-6


@njit(cache=True, fastmath=False)
def _edge_boxes(y, edges, hv, vs, pad, items):
    """Grown boxes (lo, hi (M,3)) and data (M,7) of the edges ``items`` at ``y``: the data as
    contact_edges._edge_grid packs them (midpoint, half widths, ½ the larger thickness + the
    larger skin ``vs``), the box the edge's grown by that reach plus ``pad``."""
    m = items.shape[0]
    lo = np.empty((m, 3))
    hi = np.empty((m, 3))
    data = np.zeros((m, 7))
    for q in range(m):
        a = edges[items[q], 0]
        b = edges[items[q], 1]
        r = 0.5 * max(hv[a], hv[b]) + max(vs[a], vs[b])
        data[q, 6] = r
        for k in range(3):
            data[q, k] = 0.5 * (y[a, k] + y[b, k])
            data[q, 3 + k] = 0.5 * abs(y[b, k] - y[a, k])
            lo[q, k] = data[q, k] - data[q, 3 + k] - r - pad
            hi[q, k] = data[q, k] + data[q, 3 + k] + r + pad
    return lo, hi, data


@njit(cache=True, fastmath=False)
def _vertex_boxes(y, reach, pad, items):
    """Grown boxes and data (position, reach) of the vertices ``items`` at ``y``."""
    m = items.shape[0]
    lo = np.empty((m, 3))
    hi = np.empty((m, 3))
    data = np.zeros((m, 7))
    for q in range(m):
        v = items[q]
        data[q, 3] = reach[v]
        for k in range(3):
            data[q, k] = y[v, k]
            lo[q, k] = y[v, k] - reach[v] - pad
            hi[q, k] = y[v, k] + reach[v] + pad
    return lo, hi, data


@njit(cache=True, fastmath=False)
def _triangle_boxes(y, faces, tri_h, tri_skin, pad, items):
    """Grown boxes and data of the triangles ``items`` at ``y``: the data (x0, x1, y0, y1, z0,
    z1, rt) as contact_vertices._candidates_among computes them, the box grown by its part of
    the reach rt = ½ its thickness + its skin, then by ``pad``."""
    m = items.shape[0]
    lo = np.empty((m, 3))
    hi = np.empty((m, 3))
    data = np.zeros((m, 7))
    for q in range(m):
        t = items[q]
        a = faces[t, 0]
        b = faces[t, 1]
        c = faces[t, 2]
        rt = 0.5 * tri_h[t] + tri_skin[t]
        data[q, 6] = rt
        for k in range(3):
            data[q, 2 * k] = min(y[a, k], y[b, k], y[c, k]) - rt
            data[q, 2 * k + 1] = max(y[a, k], y[b, k], y[c, k]) + rt
            lo[q, k] = data[q, 2 * k] - pad
            hi[q, k] = data[q, 2 * k + 1] + pad
    return lo, hi, data


@njit(cache=True, fastmath=False)
def _edge_scan(y, x_rest, edges, edge_apex, hv, vs, same_scale, rest_cap, mass_reach,
               queries, is_query, table, sid, sdat, inv_c, mask, pad):
    """The pairs of contact_edges._edge_candidates_of(…, queries, is_query, False) at ``y``,
    from the edge grid, unordered: (p1, p2, thickness, weights (P,4), query place, cell key,
    other edge); None where the box tests' slack exceeds ``pad``."""
    ne = edges.shape[0]
    # the frame of the per-update grid, whose order the lists keep
    pmin = np.full(3, np.inf)
    pmax = np.full(3, -np.inf)
    half_max = 0.0
    part_max = 0.0
    for e in range(ne):
        a = edges[e, 0]
        b = edges[e, 1]
        part_max = max(part_max, 0.5 * max(hv[a], hv[b]) + max(vs[a], vs[b]))
        l2 = 0.0
        for k in range(3):
            mk = 0.5 * (y[a, k] + y[b, k])
            pmin[k] = min(pmin[k], mk)
            pmax[k] = max(pmax[k], mk)
            l2 += (y[b, k] - y[a, k]) ** 2
        half_max = max(half_max, 0.5 * np.sqrt(l2))
    rmax = 2.0 * part_max
    slack = BOX_SLACK * (rmax + np.abs(y).max())
    grow = rmax + 0.5 * (2.0 * half_max)
    lo, cell, dims = _frame(pmin, pmax, ne, grow)
    stamp = np.full(ne, -1, np.int64)
    out1 = []
    out2 = []
    out_h = []
    out_s = []
    out_t = []
    out_m = []
    out_q = []
    out_k = []
    ok_slack = slack <= pad
    for i in range(queries.shape[0] if ok_slack else 0):
        e1 = queries[i]
        a = edges[e1, 0]
        b = edges[e1, 1]
        r1 = 0.5 * max(hv[a], hv[b]) + max(vs[a], vs[b])
        m0, m1, m2 = 0.5 * (y[a, 0] + y[b, 0]), 0.5 * (y[a, 1] + y[b, 1]), 0.5 * (y[a, 2] + y[b, 2])
        w0 = 0.5 * abs(y[b, 0] - y[a, 0])
        w1 = 0.5 * abs(y[b, 1] - y[a, 1])
        w2 = 0.5 * abs(y[b, 2] - y[a, 2])
        wx, wy, wz = w0 + rmax, w1 + rmax, w2 + rmax
        for ci in range(_cell(m0 - w0 - r1 - pad, inv_c), _cell(m0 + w0 + r1 + pad, inv_c) + 1):
            for cj in range(_cell(m1 - w1 - r1 - pad, inv_c),
                            _cell(m1 + w1 + r1 + pad, inv_c) + 1):
                for ck in range(_cell(m2 - w2 - r1 - pad, inv_c),
                                _cell(m2 + w2 + r1 + pad, inv_c) + 1):
                    bk = _bucket(ci, cj, ck, mask)
                    for s in range(table[bk, 0], table[bk, 0] + table[bk, 2]):
                        # contact_edges._edge_candidates_of's two box tests, as written there
                        if (abs(m0 - sdat[s, 0]) >= wx + sdat[s, 3]
                                or abs(m1 - sdat[s, 1]) >= wy + sdat[s, 4]
                                or abs(m2 - sdat[s, 2]) >= wz + sdat[s, 5]):
                            continue
                        gx = max(abs(m0 - sdat[s, 0]) - w0 - sdat[s, 3], 0.0)
                        gy = max(abs(m1 - sdat[s, 1]) - w1 - sdat[s, 4], 0.0)
                        gz = max(abs(m2 - sdat[s, 2]) - w2 - sdat[s, 5], 0.0)
                        rr = r1 + sdat[s, 6] + slack
                        if not gx * gx + gy * gy + gz * gz < rr * rr:
                            continue
                        e2 = sid[s]
                        if e2 == e1 or (is_query[e2] and e2 < e1) or stamp[e2] == i:
                            continue
                        stamp[e2] = i       # an edge in several of the query's cells
                        ok, h, st, tt, dd = _edge_pair(y, x_rest, edges, edge_apex, e1, e2,
                                                       hv, vs, same_scale, rest_cap)
                        if ok:
                            out1.append(min(e1, e2))
                            out2.append(max(e1, e2))
                            out_h.append(h)
                            out_s.append(st if e1 < e2 else tt)
                            out_t.append(tt if e1 < e2 else st)
                            out_m.append(dd < (mass_reach * h) ** 2)
                            out_q.append(i)
                            out_k.append(_frame_key(lo, cell, dims, sdat[s, 0], sdat[s, 1],
                                                    sdat[s, 2]))
    p1, p2, ph, w = _edge_pairs_out(out1, out2, out_h, out_s, out_t, out_m)
    oq = np.empty(len(out_q), np.int64)
    okey = np.empty(len(out_q), np.int64)
    other = np.empty(len(out_q), np.int64)
    for q in range(len(out_q)):
        oq[q] = out_q[q]
        okey[q] = out_k[q]
        other[q] = p2[q] if p1[q] == queries[out_q[q]] else p1[q]
    return ok_slack, p1, p2, ph, w, oq, okey, other


@njit(cache=True, fastmath=False)
def _corner_scan(y, x_rest, faces, hv, tri_h, tri_skin, corner_tris, reach, nbr_ptr, nbr_idx,
                 ring, vs, ring_margin, rest_cap, mass_reach, table, sid, sdat,
                 inv_c, mask, pad):
    """The pairs of contact_vertices._candidates_among(…, ``corner_tris``, every vertex) at
    ``y``, from the vertex grid, unordered: (ok, vertex, triangle, thickness, weight, query
    place, cell key)."""
    n = y.shape[0]
    rmax = reach.max()
    tmax = 0.0
    for t in corner_tris:
        tmax = max(tmax, 0.5 * tri_h[t] + tri_skin[t])
    slack = BOX_SLACK * (rmax + tmax + np.abs(y).max())
    pmin = np.empty(3)
    pmax = np.empty(3)
    for k in range(3):
        pmin[k] = y[:, k].min()
        pmax[k] = y[:, k].max()
    lo, cell, dims = _frame(pmin, pmax, n, rmax + tmax)
    stamp = np.full(n, -1, np.int64)
    out_v = []
    out_t = []
    out_h = []
    out_w = []
    out_q = []
    out_k = []
    ok_slack = slack <= pad
    for i in range(corner_tris.shape[0] if ok_slack else 0):
        t = corner_tris[i]
        a = faces[t, 0]
        b = faces[t, 1]
        c = faces[t, 2]
        rt = 0.5 * tri_h[t] + tri_skin[t]
        x0, x1 = min(y[a, 0], y[b, 0], y[c, 0]) - rt, max(y[a, 0], y[b, 0], y[c, 0]) + rt
        y0, y1 = min(y[a, 1], y[b, 1], y[c, 1]) - rt, max(y[a, 1], y[b, 1], y[c, 1]) + rt
        z0, z1 = min(y[a, 2], y[b, 2], y[c, 2]) - rt, max(y[a, 2], y[b, 2], y[c, 2]) + rt
        for ci in range(_cell(x0 - pad, inv_c), _cell(x1 + pad, inv_c) + 1):
            for cj in range(_cell(y0 - pad, inv_c), _cell(y1 + pad, inv_c) + 1):
                for ck in range(_cell(z0 - pad, inv_c), _cell(z1 + pad, inv_c) + 1):
                    bk = _bucket(ci, cj, ck, mask)
                    for s in range(table[bk, 0], table[bk, 0] + table[bk, 2]):
                        rv = sdat[s, 3] + slack     # the box test of _candidates_among
                        if (sdat[s, 0] < x0 - rv or sdat[s, 0] > x1 + rv
                                or sdat[s, 1] < y0 - rv or sdat[s, 1] > y1 + rv
                                or sdat[s, 2] < z0 - rv or sdat[s, 2] > z1 + rv):
                            continue
                        v = sid[s]
                        if stamp[v] == i:
                            continue
                        stamp[v] = i
                        ok, h, dd = _vt_pair(y, x_rest, faces, v, t, hv, tri_h, tri_skin,
                                             nbr_ptr, nbr_idx, ring, vs, ring_margin,
                                             rest_cap)
                        if ok:
                            out_v.append(v)
                            out_t.append(t)
                            out_h.append(h)
                            out_w.append(1.0 if dd < (mass_reach * h) ** 2 else 0.0)
                            out_q.append(i)
                            out_k.append(_frame_key(lo, cell, dims, sdat[s, 0], sdat[s, 1],
                                                    sdat[s, 2]))
    pv, pt, ph, pw = _vertex_pairs_out(out_v, out_t, out_h, out_w)
    return ok_slack, pv, pt, ph, pw, np.array(out_q, np.int64), np.array(out_k, np.int64)


@njit(cache=True, fastmath=False)
def _moved_scan(y, x_rest, faces, hv, tri_h, tri_skin, corner, moved, reach, nbr_ptr, nbr_idx,
                ring, vs, ring_margin, rest_cap, mass_reach, table, sid, sdat, inv_c, mask,
                pad):
    """The pairs of contact_vertices._candidates_among(…, the triangles not ``corner``, the
    vertices ``moved``) at ``y``, from the triangle grid, unordered: (ok, vertex, triangle,
    thickness, weight, cell key of the vertex)."""
    m = faces.shape[0]
    rmax = 0.0
    for v in moved:
        rmax = max(rmax, reach[v])
    tmax = 0.0
    for t in range(m):
        if not corner[t]:
            tmax = max(tmax, 0.5 * tri_h[t] + tri_skin[t])
    slack = BOX_SLACK * (rmax + tmax + np.abs(y).max())
    pmin = np.full(3, np.inf)
    pmax = np.full(3, -np.inf)
    for v in moved:
        for k in range(3):
            pmin[k] = min(pmin[k], y[v, k])
            pmax[k] = max(pmax[k], y[v, k])
    lo, cell, dims = _frame(pmin, pmax, moved.shape[0], rmax + tmax)
    stamp = np.full(m, -1, np.int64)
    out_v = []
    out_t = []
    out_h = []
    out_w = []
    out_k = []
    ok_slack = slack <= pad
    for i in range(moved.shape[0] if ok_slack and tmax > 0.0 else 0):
        v = moved[i]
        p0, p1, p2 = y[v, 0], y[v, 1], y[v, 2]
        rv = reach[v] + slack
        key = _frame_key(lo, cell, dims, p0, p1, p2)
        for ci in range(_cell(p0 - reach[v] - pad, inv_c), _cell(p0 + reach[v] + pad, inv_c) + 1):
            for cj in range(_cell(p1 - reach[v] - pad, inv_c),
                            _cell(p1 + reach[v] + pad, inv_c) + 1):
                for ck in range(_cell(p2 - reach[v] - pad, inv_c),
                                _cell(p2 + reach[v] + pad, inv_c) + 1):
                    bk = _bucket(ci, cj, ck, mask)
                    for s in range(table[bk, 0], table[bk, 0] + table[bk, 2]):
                        if (p0 < sdat[s, 0] - rv or p0 > sdat[s, 1] + rv
                                or p1 < sdat[s, 2] - rv or p1 > sdat[s, 3] + rv
                                or p2 < sdat[s, 4] - rv or p2 > sdat[s, 5] + rv):
                            continue
                        t = sid[s]
                        if corner[t] or stamp[t] == i:
                            continue
                        stamp[t] = i
                        ok, h, dd = _vt_pair(y, x_rest, faces, v, t, hv, tri_h, tri_skin,
                                             nbr_ptr, nbr_idx, ring, vs, ring_margin,
                                             rest_cap)
                        if ok:
                            out_v.append(v)
                            out_t.append(t)
                            out_h.append(h)
                            out_w.append(1.0 if dd < (mass_reach * h) ** 2 else 0.0)
                            out_k.append(key)
    pv, pt, ph, pw = _vertex_pairs_out(out_v, out_t, out_h, out_w)
    return ok_slack, pv, pt, ph, pw, np.array(out_k, np.int64)


class _Grid:
    """One hashed grid (contact_grid.py) of ``count`` items whose boxes ``boxes(y, items)``
    gives (lo, hi (M,3), data (M,7))."""

    def __init__(self, boxes, count, queries=None):
        self.boxes = boxes
        self.queries = queries or boxes     # the boxes the scans look for items with
        self.items = np.arange(count, dtype=np.int64)
        self.state = None
        self.builds = 0

    def build(self, y):
        lo, hi, data = self.boxes(y, self.items)
        # cells CELL_SCALE × the larger median box of the items and of the queries wide: an
        # item enters a few cells, a query visits a few, and those hold few items each
        width = float(np.median((hi - lo).max(axis=1)))
        if self.queries is not self.boxes:
            qlo, qhi, _ = self.queries(y, None)
            width = max(width, float(np.median((qhi - qlo).max(axis=1))))
        width *= CELL_SCALE
        self.inv_c = 1.0 / max(width, 1e-300)
        per_item = float(np.prod(np.median(hi - lo, axis=0) * self.inv_c + 1.0))
        self.mask = table_mask(int(per_item * len(self.items)))
        self.state = _grid_build(lo, hi, data, self.inv_c, self.mask)
        self.builds += 1

    def move(self, y, items):
        lo, hi, data = self.boxes(y, items)
        cells, table, sid, sdat, top = self.state
        if not _grid_move(items, lo, hi, data, cells, table, sid, sdat, top, self.inv_c,
                          self.mask):
            self.build(y)                   # a bucket ran out of spare slots

    def arrays(self):
        """(table, sid, sdat, inv_c, mask) for the scans."""
        cells, table, sid, sdat, top = self.state
        return table, sid, sdat, self.inv_c, self.mask


class BroadPhase:
    """The edges, vertices and triangles of a :class:`~foldgen.solver.self_contact.SelfContact`
    layer in hashed grids at its references, kept between partial updates (see the module
    docstring). ``layer`` gives the mesh and the thickness data; :meth:`invalidate` after a
    full rebuild (every reference moved), :meth:`move` after the references of some vertices
    moved; the scans return None where they cannot stand for the old ones (the caller then
    runs those)."""

    def __init__(self, layer: Any) -> None:
        self.layer = layer
        self.pad = GRID_PAD * float(np.ptp(layer.rest_vertices, axis=0).max() or 1.0)
        self.edges = _Grid(self._edge_boxes, len(layer.mesh_edges))
        self.vertices = _Grid(self._vertex_boxes, layer.n, self._triangle_boxes)
        self.triangles = _Grid(self._triangle_boxes, len(layer.faces), self._vertex_boxes)
        self.valid = False

    def _edge_boxes(self, y, items):
        lay = self.layer
        return _edge_boxes(y, lay.mesh_edges, lay.vertex_thickness, lay.vertex_skin, self.pad,
                           items)

    def _vertex_boxes(self, y, items):
        if items is None:
            items = self.vertices.items
        return _vertex_boxes(y, self.layer.reach, self.pad, items)

    def _triangle_boxes(self, y, items):
        lay = self.layer
        if items is None:
            items = self.triangles.items
        return _triangle_boxes(y, lay.faces, lay._tri_h, lay._tri_skin, self.pad, items)

    def invalidate(self) -> None:
        self.valid = False

    def move(self, y: np.ndarray, dirty: np.ndarray, corner: np.ndarray,
             near: np.ndarray) -> None:
        """The references ``y`` (n,3) after the vertices ``dirty`` (n,) bool moved (their
        triangles ``corner`` (m,) and edges ``near`` (ne,) bool)."""
        grids = (self.edges, self.vertices, self.triangles)
        if not self.valid:
            for g in grids:
                g.build(y)
            self.valid = True
            return
        for g, which in zip(grids, (near, dirty, corner)):
            g.move(y, np.flatnonzero(which))

    def edge_pairs(self, y: np.ndarray, rest_cap: float, mass_reach: float,
                   same_scale: float, queries: np.ndarray, is_query: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """(p1, p2, thickness, weights) of the edges ``queries`` as
        contact_edges._edge_candidates_of lists them at ``y``, or None."""
        lay = self.layer
        # numba's Dispatcher stub takes fewer arguments than these kernels (call-arg ignores)
        ok, p1, p2, ph, w, oq, okey, other = _edge_scan(  # type: ignore[call-arg]
            y, lay.rest_vertices, lay.mesh_edges, lay.edge_apex, lay.vertex_thickness,
            lay.vertex_skin, same_scale, rest_cap, mass_reach, queries, is_query,
            *self.edges.arrays(), self.pad)
        if not ok:
            return None
        order = np.lexsort((other, okey, oq))
        return p1[order], p2[order], ph[order], w[order]

    def vertex_pairs(self, y: np.ndarray, corner: np.ndarray, dirty: np.ndarray,
                     nbr: tuple, ring: int, vs: np.ndarray, ring_margin: float,
                     rest_cap: float, mass_reach: float) -> tuple | None:
        """The two lists (vertex, triangle, thickness, weight) of a partial update as
        contact_vertices._candidates_among lists them at ``y`` (the triangles ``corner``
        against every vertex, the others against the vertices ``dirty``), or None."""
        lay = self.layer
        hv, tri_h, tri_skin = lay._scan
        tris = np.flatnonzero(corner)
        ok, pv, pt, ph, pw, oq, okey = _corner_scan(  # type: ignore[call-arg]
            y, lay.rest_vertices, lay.faces, hv, tri_h, tri_skin, tris, lay.reach, *nbr, ring,
            vs, ring_margin, rest_cap, mass_reach, *self.vertices.arrays(), self.pad)
        if not ok:
            return None
        order = np.lexsort((pv, okey, oq))
        first = pv[order], pt[order], ph[order], pw[order]
        ok, pv, pt, ph, pw, okey = _moved_scan(  # type: ignore[call-arg]
            y, lay.rest_vertices, lay.faces, hv, tri_h, tri_skin, corner, np.flatnonzero(dirty),
            lay.reach, *nbr, ring, vs, ring_margin, rest_cap, mass_reach,
            *self.triangles.arrays(), self.pad)
        if not ok:
            return None
        order = np.lexsort((pv, okey, pt))
        return first, (pv[order], pt[order], ph[order], pw[order])
