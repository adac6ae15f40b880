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
pair never reaches 0 (IPC's conservative advancement keeps a tenth likewise).

The barrier's normal stiffness b''(d) (the n nᵀ part of its Hessian; the tangential part b'/d
is negative and left out, as the penalty's is) goes into the FIRE masses (``bdiag``) by the
Hessian's absolute row sums (MASS_RULE "rows", session s26): the pair's Hessian is
b'' u uᵀ ⊗ n nᵀ with u = (1, −w_a, −w_b, −w_c) (an edge pair: (1 − s, s, −(1 − t), −t)), so
vertex j gets b'' |u_j| Σ|u| = 2 |u_j| b'' and λ(M⁻¹H) ≤ 1 (Gershgorin). The diagonal b'' u_j²
(before) gave λ up to 4 where the barrier outweighs the membrane on all four vertices, which is
FIRE's stability limit at dt = 1: on quick suzanne-spots the largest force sat on a barrier
vertex in 72 % of the evaluations, 87 % of the FIRE restarts came from barrier vertices, and
the three settle rounds stalled (docs/solver.md, item 7). ``barrier_tensor`` (n,6) holds the
same stiffness as a tensor, Σ 2 |u_j| b'' n nᵀ where the closest points are inside both
features, 2 |u_j| b'' I at a corner or an end (there the distance curves by 1/d across n and
the push makes that a negative stiffness of about b''): relax.BARRIER_TENSOR lets FIRE move a
vertex across its contacts' normals at its mass without the barrier.

With DIRECTIONAL (off: measured no better, docs) each pair whose distance is measured caps
only its vertices' motion along its normal n (from its second side to its first): for the
closest points of two convex features n·(p − q) ≥ d for every point p of the first and q of the
second, so when each vertex of the first moves at least −GAP_FRACTION d along n and each of the
second at most GAP_FRACTION d, every pair of points keeps (1 − 2 GAP_FRACTION) d along n over
the whole (linear) step — as conservative as the norm cap, but free along the contact.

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
# How the gaps cap a step. True: each pair whose exact distance was measured caps only its
# vertices' motion along its normal (its closest points' direction), GAP_FRACTION × its
# distance each (limit_steps; relax.relax and lbfgs.minimise call it), and ``gap`` holds only
# the boxes' bounds (pairs too far to bind a cap); False: ``gap`` holds every pair's distance
# and a vertex's whole step is capped at GAP_FRACTION of the smallest. Off (session s26): with
# relax.BARRIER_TENSOR on the quick teapot-spots converged but crossed itself (7 pairs, all
# between vertices of the exempt zone round the input's crossing, which no cap covers, reached
# on another path), and the final settles had restart storms (teapot-fixed-gradient 16,028
# iterations, 393 restarts).
DIRECTIONAL = False
# What the barrier adds to the FIRE masses (and the L-BFGS preconditioner) per pair: "rows",
# its Hessian's absolute row sums b'' |c_j| Σ|c| = 2 |c_j| b'' (Gershgorin: λ(M⁻¹H) ≤ 1 for
# the pair); "diagonal", the diagonal b'' c_j² (before s26; λ(M⁻¹H) up to 4 where the barrier
# dominates all four vertices, FIRE's stability limit at dt = 1).
MASS_RULE = "rows"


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


@njit(cache=True, fastmath=False, inline="always")
def _weigh(bdiag, bten, u, w, n0, n1, n2, flat):
    """The barrier's stiffness ``w`` along the unit normal (n0, n1, n2) on vertex ``u``:
    ``bdiag[u]`` += w, ``bten[u]`` += w n nᵀ (xx, yy, zz, xy, xz, yz) where the pair's closest
    points are inside both features (``flat``: a triangle's interior, two edges' interiors,
    whose distance does not curve along them), else w I: at a corner or an end the distance
    curves by 1/d across the normal, and the barrier's push makes that a negative stiffness
    as large as b''(d) (see the module docstring)."""
    bdiag[u] += w
    if not flat:
        bten[u, 0] += w
        bten[u, 1] += w
        bten[u, 2] += w
        return
    bten[u, 0] += w * n0 * n0
    bten[u, 1] += w * n1 * n1
    bten[u, 2] += w * n2 * n2
    bten[u, 3] += w * n0 * n1
    bten[u, 4] += w * n0 * n2
    bten[u, 5] += w * n1 * n2


@njit(cache=True, fastmath=False, inline="always")
def _record(dn, dd, dq, m, u0, u1, u2, u3, sides, n0, n1, n2, d):
    """Entry ``m`` of the directional gaps (:func:`approach`): a pair ``d`` apart along the
    unit normal (n0, n1, n2), which points from its second side to its first; its vertices
    u0 … u3, the first ``sides`` of them on the first side (a vertex–triangle pair: 1, the
    vertex; an edge pair: 2, the first edge's ends), stored as dq[m] = (u0, u1, u2, u3, sides).
    Returns m + 1."""
    dn[m, 0] = n0
    dn[m, 1] = n1
    dn[m, 2] = n2
    dd[m] = d
    dq[m, 0] = u0
    dq[m, 1] = u1
    dq[m, 2] = u2
    dq[m, 3] = u3
    dq[m, 4] = sides
    return m + 1


@njit(cache=True, fastmath=False)
def _approach(x0, x1, dn, dd, dq, count, fraction, ratio):
    """``ratio`` (n,) raised, for each of the ``count`` directional gaps, at each of its
    vertices to its approach along the pair's normal over the step x0 → x1 over ``fraction``
    × the gap (> 1: the step must shrink by that factor)."""
    for m in range(count):
        n0 = dn[m, 0]
        n1 = dn[m, 1]
        n2 = dn[m, 2]
        lim = fraction * dd[m]
        sides = dq[m, 4]
        for j in range(4):
            u = dq[m, j]
            along = (n0 * (x1[u, 0] - x0[u, 0]) + n1 * (x1[u, 1] - x0[u, 1])
                     + n2 * (x1[u, 2] - x0[u, 2]))
            # the first side approaches moving against n, the second moving along it
            app = -along if j < sides else along
            if app > ratio[u] * lim:
                ratio[u] = app / lim


@njit(cache=True, fastmath=False)
def _vt_contact_gap(x, faces, pv, pt, pair_h, k, kb, reach_b, out, add, gap_reach, gap,
                    bdiag, bten, exempt, hv, rows, dn, dd, dq):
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
    m = 0
    directional = dd.shape[0] > 0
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
            if directional and d > 1e-9 * h:
                m = _record(dn, dd, dq, m, v, a, b, c, 1, r0 / d, r1 / d, r2 / d, d)
            else:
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
            n0, n1, n2 = r0 / d, r1 / d, r2 / d
            flat = region == 0
            if rows:
                # |c| = (1, wa, wb, wc), Σ|c| = 2
                _weigh(bdiag, bten, v, 2.0 * stiff, n0, n1, n2, flat)
                _weigh(bdiag, bten, a, 2.0 * wa * stiff, n0, n1, n2, flat)
                _weigh(bdiag, bten, b, 2.0 * wb * stiff, n0, n1, n2, flat)
                _weigh(bdiag, bten, c, 2.0 * wc * stiff, n0, n1, n2, flat)
            else:
                _weigh(bdiag, bten, v, stiff, n0, n1, n2, flat)
                _weigh(bdiag, bten, a, wa * wa * stiff, n0, n1, n2, flat)
                _weigh(bdiag, bten, b, wb * wb * stiff, n0, n1, n2, flat)
                _weigh(bdiag, bten, c, wc * wc * stiff, n0, n1, n2, flat)
        if add:
            _spread(out, v, a, b, c, wa, wb, wc, f, r0, r1, r2)
    return energy, active, m


@njit(cache=True, fastmath=False)
def _ee_contact_gap(x, edges, p1, p2, pair_h, k, kb, reach_b, out, add, gap_reach, gap,
                    bdiag, bten, exempt, hv, rows, dn, dd, dq, m):
    """:func:`_vt_contact_gap` for the edge pairs (contact_edges._edge_contact plus the
    barrier, the gaps and the barrier's stiffness)."""
    active = 0
    energy = 0.0
    directional = dd.shape[0] > 0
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
            if directional and dist > 1e-9 * h:
                m = _record(dn, dd, dq, m, a, b, c, d, 2, r0 / dist, r1 / dist, r2 / dist,
                            dist)
            else:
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
            n0, n1, n2 = r0 / dist, r1 / dist, r2 / dist
            flat = 0.0 < s < 1.0 and 0.0 < t < 1.0
            if rows:
                # |c| = (1 − s, s, 1 − t, t), Σ|c| = 2
                _weigh(bdiag, bten, a, 2.0 * (1.0 - s) * stiff, n0, n1, n2, flat)
                _weigh(bdiag, bten, b, 2.0 * s * stiff, n0, n1, n2, flat)
                _weigh(bdiag, bten, c, 2.0 * (1.0 - t) * stiff, n0, n1, n2, flat)
                _weigh(bdiag, bten, d, 2.0 * t * stiff, n0, n1, n2, flat)
            else:
                _weigh(bdiag, bten, a, (1.0 - s) * (1.0 - s) * stiff, n0, n1, n2, flat)
                _weigh(bdiag, bten, b, s * s * stiff, n0, n1, n2, flat)
                _weigh(bdiag, bten, c, (1.0 - t) * (1.0 - t) * stiff, n0, n1, n2, flat)
                _weigh(bdiag, bten, d, t * t * stiff, n0, n1, n2, flat)
        if add:
            _edge_spread(out, a, b, c, d, s, t, f, r0, r1, r2)
    return energy, active, m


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
    ``gap``, ``barrier_diag``, ``barrier_tensor``, ``barrier_vertices`` and (DIRECTIONAL) the
    directional gaps ``gap_normal``, ``gap_distance``, ``gap_vertices``, ``gap_count``."""
    gap = np.full(sc.n, np.inf)
    bdiag = np.zeros(sc.n)
    bten = np.zeros((sc.n, 6))
    kb = BARRIER_STIFFNESS * sc.stiffness
    rows = MASS_RULE == "rows"
    size = (len(sc.pair_vertex) + (len(sc.pair_edge) if sc.edges else 0)) if DIRECTIONAL else 0
    dn = np.empty((size, 3))
    dd = np.empty(size)
    dq = np.empty((size, 5), np.int64)
    e, sc.active, m = _vt_contact_gap(x, sc.faces, sc.pair_vertex, sc.pair_triangle,
                                      sc.pair_thickness, sc.stiffness, kb, BARRIER_REACH, out,
                                      add, sc.gap_reach, gap, bdiag, bten, sc.exempt,
                                      sc.vertex_thickness, rows, dn, dd, dq)
    sc.active_edges = 0
    if sc.edges:
        ee, sc.active_edges, m = _ee_contact_gap(
            x, sc.mesh_edges, np.ascontiguousarray(sc.pair_edge[:, 0]),
            np.ascontiguousarray(sc.pair_edge[:, 1]), sc.pair_edge_thickness, sc.stiffness,
            kb, BARRIER_REACH, out, add, sc.gap_reach, gap, bdiag, bten, sc.exempt,
            sc.vertex_thickness, rows, dn, dd, dq, m)
        e += ee
        sc.active += sc.active_edges
    sc.gap = gap
    sc.barrier_vertices = int(np.count_nonzero(bdiag))
    sc.barrier_diag = bdiag
    sc.barrier_tensor = bten
    sc.gap_normal, sc.gap_distance, sc.gap_vertices, sc.gap_count = dn, dd, dq, m
    return float(e)


def approach_ratio(sc: Any, x0: np.ndarray, x1: np.ndarray) -> np.ndarray | None:
    """Per vertex (n,), the largest approach along a directional gap's normal over the step
    ``x0`` → ``x1`` (x0 the positions of the last evaluation) in units of GAP_FRACTION × that
    gap: a vertex whose ratio is r > 1 must move 1/r of its step (:func:`limit_steps`). None
    without directional gaps."""
    count = getattr(sc, "gap_count", 0)
    if not count:
        return None
    ratio = np.zeros(sc.n)
    _approach(x0, x1, sc.gap_normal, sc.gap_distance, sc.gap_vertices, count, GAP_FRACTION,
              ratio)
    return ratio


def limit_steps(sc: Any, x0: np.ndarray, x1: np.ndarray, v: np.ndarray | None = None) -> int:
    """Shrink, in place, each vertex's step ``x0`` → ``x1`` (and its velocity ``v``) so that
    it approaches no pair of its directional gaps by more than GAP_FRACTION of the gap along
    the pair's normal (see the module docstring: every listed pair then keeps 1 − 2
    GAP_FRACTION of its separation along that normal, over the whole step); returns how many
    vertices it shrank."""
    ratio = approach_ratio(sc, x0, x1)
    if ratio is None:
        return 0
    over = np.flatnonzero(ratio > 1.0)
    if len(over):
        shrink = (1.0 / ratio[over])[:, None]
        x1[over] = x0[over] + (x1[over] - x0[over]) * shrink
        if v is not None:
            v[over] *= shrink
    return len(over)
