"""The self-contact layer's steps that cannot create an intersection (#12, item 2): a barrier
that diverges at contact, and each vertex's gap for a conservative step cap.

Two ways a solve made new self-intersections on the robustness matrix's artist meshes
(diagnosed on quick teapot-gradient by replaying every step into a new crossing; see
docs/solver.md, item 7, and docs/benchmarks.md, "Self-contact: steps that cannot create an
intersection"):

* **overpowering**: the penalty ½ k (h − d)² pushes back with at most k h at d = 0, and a
  compressed crumple (the teapot spout's pinned, rolled lip: edges 0.9–7 mm) pushed pairs
  from d ≈ h to 0 over 10–30 steps of 0.01–0.5 mm, far below the cap, and on through;
* **jumping**: pairs 1–1.4 mm apart (about their thickness) closed in one or two steps of up
  to the static cap (½ the vertex's thickness on each side).

So the layer adds, for d < ĥ = BARRIER_REACH × h, IPC's clamped log barrier (Li et al. 2020)

    b(d) = −κ (d − ĥ)² ln(d / ĥ),      κ = BARRIER_STIFFNESS × k × (h_max / ĥ)²,

h_max the largest thickness of the pair's vertices. It is C¹ at ĥ (b = b' = 0 there) and
diverges as d → 0, so no finite force pushes a pair through; its push at d = ĥ/2 is
1.19 κ ĥ ≥ 2.4 k h_max, more than any one penalty on those vertices can give (k h ≤ k h_max).
With κ = k instead the barrier of a pair thinned by the rest cap (a rolled lip 0.18 mm apart
at rest: h 0.11 mm where its vertices' layer is 0.6–2 mm) pushed with k ĥ at most: the thick
pairs around pressed its vertices to d ≈ 1e-7 m, where their gap cap froze them (quick
teapot-gradient: residual 7–8 for 15,000 iterations).

And every evaluation reports each vertex's smallest gap g_i over its listed pairs (the exact
distance where it could bind, else the boxes' gap, a lower bound), so that the solver caps a
vertex's step at GAP_FRACTION × g_i (problem.StageProblem.step_cap, for FIRE and L-BFGS): with
0.45 on both sides of a pair at least a tenth of its gap is left after one step, and a listed
pair never reaches 0 (IPC's conservative advancement keeps a tenth likewise). The barrier's
normal stiffness b''(d) (the n nᵀ part of its Hessian; the tangential part b'/d is negative
and left out, as the penalty's is) is returned per vertex for the FIRE masses (``bdiag``): on
the vertex and w_j² on the triangle's corners, (1 − s)², s², (1 − t)², t² on an edge pair's
ends.

numba, like the layer's other kernels: these run on every force evaluation.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from foldgen.solver.contact_edges import _edge_box_gap2, _edge_spread, _segment_gap, _segments
from foldgen.solver.contact_vertices import _box_gap2, _closest, _offset, _spread

# ĥ / h: the barrier acts on the inner part of the layer only, so a pair resting at its
# thickness (d ≈ h, where packed folds settle) sees the penalty alone.
BARRIER_REACH = 0.5
# κ / k. At d = ĥ/2 the barrier adds 1.19 κ ĥ (0.6 k h with ĥ = h/2) to the penalty's 0.75 k h;
# at d = ĥ/10, 12 κ ĥ.
BARRIER_STIFFNESS = 1.0
# Not near where the input already crosses itself (the teapot's spout through its body,
# Suzanne's eyes): there a crossing curve slides over the faces as the surface moves, vertices
# pass through the other sheet by design, and the gated count does not hold the solver to them
# (analysis.intersect.new_curve_pairs). The pairs with a vertex within this many rings of a
# face crossing at rest keep the penalty alone. Measured on quick teapot-gradient without the
# exemption: 12 vertices at rest had a gap under 1e-3 of their cap and froze (residual 4.5).
EXEMPT_RINGS = 2
# A vertex moves at most this fraction of its smallest gap in one step: both sides of a pair
# move at most 0.45 of it, so the gap keeps a tenth at least and never reaches 0. ¼ (the gap
# at most halves) made the quick mesh cases of the robustness matrix slower in iterations
# (teapot-fixed-gradient 26,903 and unconverged, against 6,987 with the static cap alone;
# 0.45: 6,193, converged), the barrier keeping the gaps open (docs/solver.md, "Self-contact").
GAP_FRACTION = 0.45


@njit(cache=True, fastmath=False, inline="always")
def _barrier(d, hb, kb):
    """(energy, −dE/dd, d²E/dd²) of κ b(d) for 0 < d < ĥ (the barrier's value, push and
    normal stiffness)."""
    r = d - hb
    lg = np.log(d / hb)
    e = -kb * r * r * lg
    push = kb * (2.0 * r * lg + r * r / d)          # −dE/dd ≥ 0 (r < 0, lg < 0)
    stiff = kb * (-2.0 * lg - 4.0 * r / d + r * r / (d * d))
    return e, push, stiff


@njit(cache=True, fastmath=False, inline="always")
def _terms(d, h, k, kb, hb, hmax):
    """(energy, force / d, barrier stiffness, whether it pushes) of a pair at distance
    d < h: the penalty, and within ``hb`` (0: none) the barrier of κ = kb (hmax / hb)²."""
    e = 0.5 * k * (h - d) * (h - d)
    if d <= 1e-9 * h:
        # no direction; at contact the barrier's infinity
        return (np.inf if d < hb else e), 0.0, 0.0, False
    f = k * (h - d) / d
    stiff = 0.0
    if d < hb:
        hr = hmax / hb
        eb, push, stiff = _barrier(d, hb, kb * hr * hr)
        e += eb
        f += push / d
    return e, f, stiff, True


@njit(cache=True, fastmath=False, inline="always")
def _lower(gap, a, b, c, d, value):
    """gap[u] = min(gap[u], value) for the four vertices a, b, c, d."""
    for u in (a, b, c, d):
        if value < gap[u]:
            gap[u] = value


@njit(cache=True, fastmath=False)
def _vt_contact_gap(x, faces, pv, pt, pair_h, k, kb, reach_b, out, add, gap_reach, gap,
                    bdiag, exempt, hv):
    """Vertex–triangle penalty + barrier over the listed pairs: contact_vertices._contact's
    energy and forces (the same sums where no pair is within the barrier), plus κ b(d) for
    d < ``reach_b`` × h; returns (energy, active count).

    ``gap`` (n,) is lowered to each pair's distance at its vertex and the triangle's corners
    where it is within the largest ``gap_reach`` (n,) of those four (else to the boxes' gap,
    a lower bound of it), ``bdiag`` (n,) gets the barrier's normal stiffness (see the module
    docstring). Both are only added to: the caller resets them. A pair with a vertex of
    ``exempt`` (n,) bool (near where the input crosses itself) gets the penalty alone and
    sets no gap. ``hv`` (n,): the vertices' thicknesses (the barrier's κ).
    """
    active = 0
    energy = 0.0
    for q in range(pv.shape[0]):
        v = pv[q]
        t = pt[q]
        a = faces[t, 0]
        b = faces[t, 1]
        c = faces[t, 2]
        h = pair_h[q]
        g2 = _box_gap2(x, v, a, b, c)
        free = exempt[v] or exempt[a] or exempt[b] or exempt[c]
        rg = 0.0 if free else max(gap_reach[v], gap_reach[a], gap_reach[b], gap_reach[c])
        if g2 > rg * rg and g2 > h * h:
            if free:
                continue
            # idle and too far to bind a cap: the boxes' gap bounds the distance
            _lower(gap, v, a, b, c, np.sqrt(g2))
            continue
        wa, wb, wc, region = _closest(x, v, a, b, c)
        r0, r1, r2 = _offset(x, v, a, b, c, wa, wb, wc)
        d = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        if not free:
            _lower(gap, v, a, b, c, d)
        if d >= h:
            continue
        e, f, stiff, live = _terms(d, h, k, kb, 0.0 if free else reach_b * h,
                                   max(hv[v], hv[a], hv[b], hv[c]))
        energy += e
        if not live:
            continue
        active += 1
        if stiff > 0.0:
            bdiag[v] += stiff
            bdiag[a] += wa * wa * stiff
            bdiag[b] += wb * wb * stiff
            bdiag[c] += wc * wc * stiff
        if add:
            _spread(out, v, a, b, c, wa, wb, wc, f, r0, r1, r2)
    return energy, active


@njit(cache=True, fastmath=False)
def _ee_contact_gap(x, edges, p1, p2, pair_h, k, kb, reach_b, out, add, gap_reach, gap,
                    bdiag, exempt, hv):
    """:func:`_vt_contact_gap` for the edge pairs (contact_edges._edge_contact plus the
    barrier, the gaps and the barrier's stiffness)."""
    active = 0
    energy = 0.0
    for q in range(p1.shape[0]):
        a = edges[p1[q], 0]
        b = edges[p1[q], 1]
        c = edges[p2[q], 0]
        d = edges[p2[q], 1]
        h = pair_h[q]
        g2 = _edge_box_gap2(x, a, b, c, d)
        free = exempt[a] or exempt[b] or exempt[c] or exempt[d]
        rg = 0.0 if free else max(gap_reach[a], gap_reach[b], gap_reach[c], gap_reach[d])
        if g2 > rg * rg and g2 > h * h:
            if not free:
                _lower(gap, a, b, c, d, np.sqrt(g2))
            continue
        s, t = _segments(x, a, b, c, d)
        r0, r1, r2 = _segment_gap(x, a, b, c, d, s, t)
        dist = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        if not free:
            _lower(gap, a, b, c, d, dist)
        if dist >= h:
            continue
        e, f, stiff, live = _terms(dist, h, k, kb, 0.0 if free else reach_b * h,
                                   max(hv[a], hv[b], hv[c], hv[d]))
        energy += e
        if not live:
            continue
        active += 1
        if stiff > 0.0:
            bdiag[a] += (1.0 - s) * (1.0 - s) * stiff
            bdiag[b] += s * s * stiff
            bdiag[c] += (1.0 - t) * (1.0 - t) * stiff
            bdiag[d] += t * t * stiff
        if add:
            _edge_spread(out, a, b, c, d, s, t, f, r0, r1, r2)
    return energy, active


def state(sc: Any, on: bool) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray, int,
                                       np.ndarray]:
    """The barrier's initial state for the self-contact layer ``sc`` (a SelfContact):
    ``barrier`` (on); ``gap_reach`` (n,): beyond it a gap cannot bind the cap (the level sets
    it to its static step cap / GAP_FRACTION); ``gap`` (n,): each vertex's smallest gap over its
    listed pairs at the last evaluation (a lower bound beyond ``gap_reach``); ``barrier_diag``
    (n,): the barrier's stiffness there; ``barrier_vertices``: how many it stiffens;
    ``exempt`` (n,) bool: the vertices near where the input crosses itself
    (:func:`crossing_at_rest`)."""
    n = sc.n
    exempt = (crossing_at_rest(sc.rest_vertices, sc.faces, sc.nbr_ptr, sc.nbr_idx) if on
              else np.zeros(n, np.bool_))
    return (on, 0.5 * sc.vertex_thickness / GAP_FRACTION, np.full(n, np.inf), np.zeros(n), 0,
            exempt)


def crossing_at_rest(vertices: np.ndarray, faces: np.ndarray, nbr_ptr: np.ndarray,
                     nbr_idx: np.ndarray, rings: int | None = None) -> np.ndarray:
    """Vertices (n,) bool within ``rings`` (EXEMPT_RINGS) rings of a face of ``faces`` (m,3)
    that crosses another in ``vertices`` (n,3) (analysis.intersect; the adjacency
    ``nbr_ptr``, ``nbr_idx`` as rest.vertex_adjacency gives it)."""
    from foldgen.analysis.intersect import intersecting_pairs   # analysis imports no solver

    n = len(vertices)
    out = np.zeros(n, np.bool_)
    pairs = intersecting_pairs(vertices, faces)
    if not len(pairs):
        return out
    out[faces[np.unique(pairs)].ravel()] = True
    rows = np.repeat(np.arange(n), np.diff(nbr_ptr))
    for _ in range(EXEMPT_RINGS if rings is None else rings):
        grown = out.copy()
        grown[rows[out[nbr_idx]]] = True
        out = grown
    return out


def evaluate(sc: Any, x: np.ndarray, out: np.ndarray, add: bool) -> float:
    """Energy of the self-contact layer ``sc`` (a SelfContact) at ``x`` (n,3) with the barrier,
    its forces added to ``out`` (n,3) when ``add``; sets its ``active``, ``active_edges``,
    ``gap``, ``barrier_diag`` and ``barrier_vertices``."""
    gap = np.full(sc.n, np.inf)
    bdiag = np.zeros(sc.n)
    kb = BARRIER_STIFFNESS * sc.stiffness
    e, sc.active = _vt_contact_gap(x, sc.faces, sc.pair_vertex, sc.pair_triangle,
                                   sc.pair_thickness, sc.stiffness, kb, BARRIER_REACH, out, add,
                                   sc.gap_reach, gap, bdiag, sc.exempt, sc.vertex_thickness)
    sc.active_edges = 0
    if sc.edges:
        ee, sc.active_edges = _ee_contact_gap(
            x, sc.mesh_edges, np.ascontiguousarray(sc.pair_edge[:, 0]),
            np.ascontiguousarray(sc.pair_edge[:, 1]), sc.pair_edge_thickness, sc.stiffness,
            kb, BARRIER_REACH, out, add, sc.gap_reach, gap, bdiag, sc.exempt,
            sc.vertex_thickness)
        e += ee
        sc.active += sc.active_edges
    sc.gap = gap
    sc.barrier_vertices = int(np.count_nonzero(bdiag))
    sc.barrier_diag = bdiag
    return float(e)
