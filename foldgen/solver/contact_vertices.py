"""Vertex–triangle kernels of the self-contact layer (self_contact.py): the closest point, the
pair scan, the penalty, and the bookkeeping of a partial update of the pair list.

Kept apart from self_contact.py, which holds the :class:`SelfContact` state, as the edge–edge
kernels are in contact_edges.py. numba, as in the solver's other kernels: these loops run on
every pair-list update and every force evaluation.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from foldgen.solver.contact_edges import _NO_DIAG, BOX_SLACK, IDLE_MARGIN, _grid


@njit(cache=True, fastmath=False, inline="always")
def _closest(x, v, a, b, c):
    """Closest-point weights (wa, wb, wc) and region (0: interior) of triangle (a, b, c) of
    positions ``x`` to vertex ``v`` (Ericson's region tests, scalars only: no allocation)."""
    abx, aby, abz = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
    acx, acy, acz = x[c, 0] - x[a, 0], x[c, 1] - x[a, 1], x[c, 2] - x[a, 2]
    apx, apy, apz = x[v, 0] - x[a, 0], x[v, 1] - x[a, 1], x[v, 2] - x[a, 2]
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return 1.0, 0.0, 0.0, 1
    bpx, bpy, bpz = x[v, 0] - x[b, 0], x[v, 1] - x[b, 1], x[v, 2] - x[b, 2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return 0.0, 1.0, 0.0, 2
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        t = d1 / (d1 - d3)
        return 1.0 - t, t, 0.0, 4
    cpx, cpy, cpz = x[v, 0] - x[c, 0], x[v, 1] - x[c, 1], x[v, 2] - x[c, 2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return 0.0, 0.0, 1.0, 3
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        t = d2 / (d2 - d6)
        return 1.0 - t, 0.0, t, 6
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return 0.0, 1.0 - t, t, 5
    denom = va + vb + vc
    if denom <= 0.0:                      # degenerate triangle: its first corner
        return 1.0, 0.0, 0.0, 1
    w1 = vb / denom
    w2 = vc / denom
    return 1.0 - w1 - w2, w1, w2, 0


@njit(cache=True, fastmath=False, inline="always")
def _box_gap2(x, v, a, b, c):
    """Squared gap between the point ``v`` and the box of triangle (a, b, c) (a lower
    bound of their squared distance)."""
    g2 = 0.0
    for j in range(3):
        gap = max(x[v, j] - max(x[a, j], x[b, j], x[c, j]),
                  min(x[a, j], x[b, j], x[c, j]) - x[v, j], 0.0)
        g2 += gap * gap
    return g2


@njit(cache=True, fastmath=False, inline="always")
def _offset(x, v, a, b, c, wa, wb, wc):
    """x_v − (wa x_a + wb x_b + wc x_c), as three scalars."""
    r0 = x[v, 0] - (wa * x[a, 0] + wb * x[b, 0] + wc * x[c, 0])
    r1 = x[v, 1] - (wa * x[a, 1] + wb * x[b, 1] + wc * x[c, 1])
    r2 = x[v, 2] - (wa * x[a, 2] + wb * x[b, 2] + wc * x[c, 2])
    return r0, r1, r2


@njit(cache=True, fastmath=False, inline="always")
def _spread(out, v, a, b, c, wa, wb, wc, f, r0, r1, r2):
    """Add f (r0, r1, r2) to ``out`` at ``v`` and its reaction, by the weights, at the
    triangle's corners."""
    for c3, rc in ((0, r0), (1, r1), (2, r2)):
        fc = f * rc
        out[v, c3] += fc
        out[a, c3] -= wa * fc
        out[b, c3] -= wb * fc
        out[c, c3] -= wc * fc


@njit(cache=True, fastmath=False)
def _candidates(x, x_rest, faces, hv, tri_h, tri_skin, reach, nbr_ptr, nbr_idx, ring, vs,
                ring_margin, rest_cap, mass_reach):
    """(vertex, triangle, thickness, mass weight) of the pairs within their reach, outside the vertex's
    ``ring``; triangles of its two-ring (ring 1) within (1 + ``ring_margin``) × the thickness
    (a thin skin: at rest they are 0.7 edge lengths away, and by design a forming crease may
    meet them unlisted for part of an update interval).

    A pair's thickness is ½ (the vertex's thickness ``hv`` + the triangle's mean ``tri_h``),
    capped at ``rest_cap`` × their distance in ``x_rest``; its reach is that plus the vertex's
    skin ``vs`` (n,) plus the triangle's, ``tri_skin`` (m,) (the largest of its corners'): each
    of the four vertices moves at most its own skin before the pair is listed again, so the
    pair cannot come within its thickness unlisted. ``reach`` (n,) bounds the vertex's part of
    it (½ hv + vs) for the box tests. The mass weight is 1 where the
    pair is within ``mass_reach`` × its thickness at ``x``, else 0: only those add to the
    FIRE masses (SelfContact._set_diag). (Before #12's contact-cost
    change: the vertex's (1 + margin) hv whatever the triangle's, which listed idle pairs on
    uneven meshes and could miss a thin vertex facing a thick triangle.)

    Vertices are binned in a uniform grid; every triangle visits the cells its box, grown by
    the largest vertex reach and its own part, touches.
    """
    return _candidates_among(x, x_rest, faces, hv, tri_h, tri_skin, np.arange(faces.shape[0]),
                             np.arange(x.shape[0]), reach, nbr_ptr, nbr_idx, ring, vs,
                             ring_margin, rest_cap, mass_reach)


@njit(cache=True, fastmath=False)
def _candidates_among(x, x_rest, faces, hv, tri_h, tri_skin, tris, verts, reach, nbr_ptr,
                      nbr_idx, ring, vs, ring_margin, rest_cap, mass_reach):
    """:func:`_candidates` between the triangles ``tris`` and the vertices ``verts`` only
    (the grid holds those vertices)."""
    n = verts.shape[0]
    if n == 0 or tris.shape[0] == 0:
        return np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0), np.empty(0)
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, reach[verts[i]])
    tmax = 0.0
    for t in tris:
        tmax = max(tmax, 0.5 * tri_h[t] + tri_skin[t])
    p = np.empty((n, 3))
    for i in range(n):
        p[i, 0], p[i, 1], p[i, 2] = x[verts[i], 0], x[verts[i], 1], x[verts[i], 2]
    lo, cell, dims, start, order = _grid(p, rmax + tmax)
    # positions and reaches in grid order, for a box test that drops most candidates before
    # the ring and distance tests, reading consecutive memory (the pairs found are the same:
    # the box only drops vertices farther than their reach, loosened by BOX_SLACK)
    slack = BOX_SLACK * (rmax + tmax + np.abs(x).max())
    pk = np.empty((n, 4))
    vid = np.empty(n, np.int64)             # the vertex in grid order
    for s in range(n):
        v = verts[order[s]]
        vid[s] = v
        pk[s, 0], pk[s, 1], pk[s, 2], pk[s, 3] = x[v, 0], x[v, 1], x[v, 2], reach[v] + slack
    out_v = []
    out_t = []
    out_h = []
    out_w = []
    for t in tris:
        a = faces[t, 0]
        b = faces[t, 1]
        c = faces[t, 2]
        rt = 0.5 * tri_h[t] + tri_skin[t]
        pad = rmax + rt
        x0, x1 = min(x[a, 0], x[b, 0], x[c, 0]) - rt, max(x[a, 0], x[b, 0], x[c, 0]) + rt
        y0, y1 = min(x[a, 1], x[b, 1], x[c, 1]) - rt, max(x[a, 1], x[b, 1], x[c, 1]) + rt
        z0, z1 = min(x[a, 2], x[b, 2], x[c, 2]) - rt, max(x[a, 2], x[b, 2], x[c, 2]) + rt
        lo0 = max(int((x0 - rmax - lo[0]) / cell), 0)
        hi0 = min(int((x1 + rmax - lo[0]) / cell), dims[0] - 1)
        lo1 = max(int((y0 - rmax - lo[1]) / cell), 0)
        hi1 = min(int((y1 + rmax - lo[1]) / cell), dims[1] - 1)
        lo2 = max(int((z0 - rmax - lo[2]) / cell), 0)
        hi2 = min(int((z1 + rmax - lo[2]) / cell), dims[2] - 1)
        if lo0 > hi0 or lo1 > hi1 or lo2 > hi2 or pad <= 0.0:
            continue                        # beyond the grid of a few vertices
        for kk in range(lo2, hi2 + 1):
            for jj in range(lo1, hi1 + 1):
                # cells (lo0..hi0, jj, kk) are consecutive keys: one range of ``order``
                row = dims[0] * (jj + dims[1] * kk)
                for s in range(start[row + lo0], start[row + hi0 + 1]):
                    rv = pk[s, 3]
                    if (pk[s, 0] < x0 - rv or pk[s, 0] > x1 + rv or pk[s, 1] < y0 - rv
                            or pk[s, 1] > y1 + rv or pk[s, 2] < z0 - rv or pk[s, 2] > z1 + rv):
                        continue
                    v = vid[s]
                    ok, h, dd = _vt_pair(x, x_rest, faces, v, t, hv, tri_h, tri_skin, nbr_ptr,
                                         nbr_idx, ring, vs, ring_margin, rest_cap)
                    if not ok:
                        continue
                    out_v.append(v)
                    out_t.append(t)
                    out_h.append(h)
                    out_w.append(1.0 if dd < (mass_reach * h) ** 2 else 0.0)
    return _vertex_pairs_out(out_v, out_t, out_h, out_w)


@njit(cache=True, fastmath=False)
def _vertex_pairs_out(out_v, out_t, out_h, out_w):
    """The scans' lists as arrays (vertex, triangle, thickness, mass weight)."""
    nv = len(out_v)
    pv = np.empty(nv, np.int64)
    pt = np.empty(nv, np.int64)
    ph = np.empty(nv)
    pw = np.empty(nv)
    for q in range(nv):
        pv[q] = out_v[q]
        pt[q] = out_t[q]
        ph[q] = out_h[q]
        pw[q] = out_w[q]
    return pv, pt, ph, pw


@njit(cache=True, fastmath=False, inline="always")
def _vt_pair(x, x_rest, faces, v, t, hv, tri_h, tri_skin, nbr_ptr, nbr_idx, ring, vs,
             ring_margin, rest_cap):
    """The exact test of the pair (vertex ``v``, triangle ``t``) at ``x``: (listed,
    thickness, d²) (see :func:`_candidates`)."""
    a = faces[t, 0]
    b = faces[t, 1]
    c = faces[t, 2]
    if v == a or v == b or v == c:
        return False, 0.0, 0.0
    near = False        # the triangle holds a neighbour of v: two-ring
    for q in range(nbr_ptr[v], nbr_ptr[v + 1]):
        u = nbr_idx[q]
        if u == a or u == b or u == c:
            near = True
            break
    if near and ring == 2:
        return False, 0.0, 0.0
    h = 0.5 * (hv[v] + tri_h[t])
    skin = ring_margin * h if near else vs[v] + tri_skin[t]
    lim = h + skin
    wa, wb, wc, region = _closest(x, v, a, b, c)
    r0 = x[v, 0] - (wa * x[a, 0] + wb * x[b, 0] + wc * x[c, 0])
    r1 = x[v, 1] - (wa * x[a, 1] + wb * x[b, 1] + wc * x[c, 1])
    r2 = x[v, 2] - (wa * x[a, 2] + wb * x[b, 2] + wc * x[c, 2])
    dd = r0 * r0 + r1 * r1 + r2 * r2
    if dd >= lim * lim:
        return False, 0.0, 0.0
    # capped at ``rest_cap`` × the rest distance (parts near at rest); a pair the cap leaves
    # a skin's width away is not listed (idle at rest)
    wa, wb, wc, region = _closest(x_rest, v, a, b, c)
    g2 = 0.0
    for k in range(3):
        r = x_rest[v, k] - (wa * x_rest[a, k] + wb * x_rest[b, k] + wc * x_rest[c, k])
        g2 += r * r
    h = min(h, rest_cap * np.sqrt(g2))
    if near:
        skin = ring_margin * h
    return dd < (h + skin) * (h + skin), h, dd


@njit(cache=True, fastmath=False)
def _contact(x, faces, pv, pt, pair_h, k, out, add, mass_reach=1.0, diag=_NO_DIAG):
    """Energy Σ ½ k (h − d)² of the listed pairs within their thickness, and (``add``) their
    forces added to ``out`` (n,3); returns (energy, active count).

    A pair at d ≤ 1e-9 h (the vertex in the triangle) counts its energy ½ k h² but gets no
    force: the direction is undefined there (the energy's kink); it is not counted active.
    Where ``diag`` (n,) is given, k is added to it at the vertex and the triangle's corners of
    every pair within ``mass_reach`` × its thickness (the FIRE masses of the pairs near now:
    self_contact.WEIGH_NOW); without it the sums are those before (bit for bit).
    """
    weigh = diag.shape[0] > 0
    active = 0
    energy = 0.0
    for q in range(pv.shape[0]):
        v = pv[q]
        t = pt[q]
        a = faces[t, 0]
        b = faces[t, 1]
        c = faces[t, 2]
        h = pair_h[q]
        reach = mass_reach * h if weigh else h
        g2 = _box_gap2(x, v, a, b, c)       # idle pairs first, as in _edge_contact
        if g2 > (IDLE_MARGIN * reach) ** 2:
            continue
        wa, wb, wc, region = _closest(x, v, a, b, c)
        r0, r1, r2 = _offset(x, v, a, b, c, wa, wb, wc)
        dd = r0 * r0 + r1 * r1 + r2 * r2
        if weigh:
            if dd >= reach * reach:
                continue
            diag[v] += k
            diag[a] += k
            diag[b] += k
            diag[c] += k
        d = np.sqrt(dd)
        if d >= h:
            continue
        energy += 0.5 * k * (h - d) * (h - d)
        if d <= 1e-9 * h:
            continue
        active += 1
        if not add:
            continue
        _spread(out, v, a, b, c, wa, wb, wc, k * (h - d) / d, r0, r1, r2)
    return energy, active


@njit(cache=True, fastmath=False)
def _rest_gap(x_rest, faces, pv, pt):
    """Point–triangle distance (P,) of each listed pair in the rest positions ``x_rest``."""
    out = np.empty(pv.shape[0])
    for q in range(pv.shape[0]):
        v = pv[q]
        a = faces[pt[q], 0]
        b = faces[pt[q], 1]
        c = faces[pt[q], 2]
        wa, wb, wc, region = _closest(x_rest, v, a, b, c)
        d2 = 0.0
        for k in range(3):
            r = x_rest[v, k] - (wa * x_rest[a, k] + wb * x_rest[b, k] + wc * x_rest[c, k])
            d2 += r * r
        out[q] = np.sqrt(d2)
    return out


@njit(cache=True, fastmath=False)
def _moved_parts(dirty, faces, edges):
    """The triangles (m,) and edges (ne,) bool with a vertex of ``dirty`` (n,) bool."""
    corner = np.zeros(faces.shape[0], np.bool_)
    for t in range(faces.shape[0]):
        corner[t] = dirty[faces[t, 0]] or dirty[faces[t, 1]] or dirty[faces[t, 2]]
    near = np.zeros(edges.shape[0], np.bool_)
    for e in range(edges.shape[0]):
        near[e] = dirty[edges[e, 0]] or dirty[edges[e, 1]]
    return corner, near


@njit(cache=True, fastmath=False)
def _kept(first, second, gone_first, gone_second):
    """Indices (P,) of the pairs (``first``, ``second``) (P,) neither of which is gone."""
    keep = np.empty(first.shape[0], np.int64)
    k = 0
    for q in range(first.shape[0]):
        if not (gone_first[first[q]] or gone_second[second[q]]):
            keep[k] = q
            k += 1
    return keep[:k]


@njit(cache=True, fastmath=False)
def _stiffness_diag(n, faces, pv, pt, pw, edges, p1, p2, w, k):
    """k × (the mass weights ``pw`` (P,) of the pairs each vertex is in + the edge pairs' w²
    on their four vertices) (n,), summed as np.bincount sums them (the edge weights apart,
    pair by pair)."""
    count = np.zeros(n)
    for q in range(pv.shape[0]):
        count[pv[q]] += pw[q]
    for c in range(3):
        for q in range(pt.shape[0]):
            count[faces[pt[q], c]] += pw[q]
    weight = np.zeros(n)
    for q in range(p1.shape[0]):
        weight[edges[p1[q], 0]] += w[q, 0]
        weight[edges[p1[q], 1]] += w[q, 1]
        weight[edges[p2[q], 0]] += w[q, 2]
        weight[edges[p2[q], 1]] += w[q, 3]
    out = np.empty(n)
    for v in range(n):
        out[v] = k * (count[v] + weight[v])
    return out
