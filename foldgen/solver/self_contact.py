"""Self-contact of the folding sheet: a vertex–triangle repulsion layer of finite thickness.

The paper lets distant folds pass through each other (§5, Fig. 9: above a growth of about 3);
so did foldgen's first solver, and where growth is large or the sheet bends over onto itself
(scrunchie, bending square, sleeve, floor drape) the folds interpenetrated and, pushing through
each other, often kept the solve from settling. Here every vertex is kept at least a thickness
``h`` away from every triangle that is not in its two-ring, by the penalty energy

    E = Σ_pairs ½ k (h − d)²   for d < h,

d the distance from the vertex p to its closest point q = Σ_j w_j x_j on the triangle. The
force on p is k (h − d) n and on the triangle's vertices −w_j k (h − d) n (q is stationary on
the triangle, so this is −∂E/∂x exactly). The penalty is conservative: it is part of the
equilibrium, and the residual counts it like any other force.

No tunnelling. The distance is unsigned, so the force is continuous; a vertex that got through
a triangle would be pushed on through, so the solver limits every vertex's step to half its
thickness while self-contact is on (solve.py), and a vertex cannot cross the layer in one step.
(A side memory — pushing a crossed vertex back — was tried first: where the closest point moved
from a triangle's inside to its edge the force flipped, and vertices locked at the edge; on the
reduced scrunchie the residual froze at 0.127 for 3,000 iterations.) Pairs are listed within
h + margin (a Verlet list: uniform-grid broad phase, exact point–triangle distances) and the list
is rebuilt when a vertex has moved more than margin/2 since the last build, so no pair can come
within h unseen.

One-ring exclusion: the triangles that hold the vertex are left to the membrane and
curvature forces. The two-ring's triangles are 0.7 edge lengths away at rest (more than the
default thickness of 0.5 edge lengths), so they only touch in a crease sharper than the mesh,
which the contact then resists. At 0.5 edge lengths a vertex cannot slip through the middle of
a triangle (the centroid is 0.58 edges from its corners).

Edge–edge pairs (``edges=True``, the default). Two edges can pass through each other while
every vertex stays a thickness away from the other's triangles; the self-intersections left
with vertex–triangle pairs alone were all of that kind, between triangles one edge apart. So
every two edges that share no vertex are kept apart too, by the same ½ k (h − d)², d the
distance between the segments, h the mean of their four vertex thicknesses (half that where
the two edges span one triangle, and never more than their rest distance: see
contact_edges.SAME_TRIANGLE_THICKNESS, where the edge kernels live). The force k (h − d) n is spread on each edge's ends by the closest
points' parameters (stationary, so again −∂E/∂x exactly). Measured on the reduced scrunchie:
63 self-intersecting pairs without them, 0 with them, both converged; the 10k tarp, where
nothing touches, pays ~20 ms more per pair-list rebuild.

:meth:`SelfContact.energy` is the energy whose negative gradient :meth:`SelfContact.force`
returns, over the same pair list (for a line search).
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

from foldgen.solver.contact_edges import (SAME_TRIANGLE_THICKNESS, _edge_candidates,  # noqa: F401
                                           _edge_contact, _grid)
from foldgen.solver.rest import vertex_adjacency
from foldgen.surface.topology import mesh_edges

# Multiple of the thickness that pairs are listed within beyond it (Verlet skin): the list is
# rebuilt after a move of half the skin. 1.0 instead of 0.5 rebuilt 221 instead of 349 times
# on the 10k tarp, but each rebuild scans ~2× the cells: the same 4.3-4.6 s in all.
MARGIN_FACTOR = 0.5
# ... but triangles of the two-ring only within a thin skin: at rest they are 0.71 edge lengths
# away, and a skin reaching them would list a dozen idle pairs per vertex. Missing one for part
# of a rebuild interval only delays the resistance of a forming crease.
RING_MARGIN_FACTOR = 0.2
# Triangles holding the vertex are never its contacts; with 2, neither are those holding one
# of its neighbours. 1 measured better on the reduced scrunchie (a ×1.6 torus over a core):
# 11 self-intersections and converged against 99 and a residual of 0.014 with 2, all of them
# between triangles one edge apart — creases sharper than the mesh, which the contact of the
# two-ring resists. At rest the nearest two-ring triangle is 0.7 edge lengths away (> 0.5).
EXCLUDE_RING = 1
# Loosening of the scans' box tests, relative to the largest reach plus the coordinates' size:
# far above the rounding of a closest point (which lies in its triangle's box only to that),
# so a box test never drops a pair the distance test would keep.
BOX_SLACK = 1e-9
_NO_OUT = np.zeros((0, 3))   # the force buffer of an energy-only pass (never written)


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


@njit(cache=True, fastmath=False)
def _candidates(x, faces, reach, reach_ring, nbr_ptr, nbr_idx, ring):
    """(vertex, triangle) pairs within ``reach`` (n,) of the vertex, outside its ``ring``;
    triangles of its two-ring (ring 1) within ``reach_ring`` (n,).

    Vertices are binned in a uniform grid of cells one reach wide (one entry each); every
    triangle visits the cells its box, grown by the reach, touches.
    """
    m = faces.shape[0]
    rmax = reach.max()
    lo, cell, dims, start, order = _grid(x, rmax)
    # positions and reaches in grid order, for a box test that drops most candidates before
    # the ring and distance tests, reading consecutive memory (the pairs found are the same:
    # the box only drops vertices farther than their reach, loosened by BOX_SLACK)
    n = x.shape[0]
    slack = BOX_SLACK * (rmax + np.abs(x).max())
    pk = np.empty((n, 4))
    for s in range(n):
        v = order[s]
        pk[s, 0], pk[s, 1], pk[s, 2], pk[s, 3] = x[v, 0], x[v, 1], x[v, 2], reach[v] + slack
    out_v = []
    out_t = []
    for t in range(m):
        a = faces[t, 0]
        b = faces[t, 1]
        c = faces[t, 2]
        x0, x1 = min(x[a, 0], x[b, 0], x[c, 0]), max(x[a, 0], x[b, 0], x[c, 0])
        y0, y1 = min(x[a, 1], x[b, 1], x[c, 1]), max(x[a, 1], x[b, 1], x[c, 1])
        z0, z1 = min(x[a, 2], x[b, 2], x[c, 2]), max(x[a, 2], x[b, 2], x[c, 2])
        lo0 = max(int((x0 - rmax - lo[0]) / cell), 0)
        hi0 = min(int((x1 + rmax - lo[0]) / cell), dims[0] - 1)
        lo1 = max(int((y0 - rmax - lo[1]) / cell), 0)
        hi1 = min(int((y1 + rmax - lo[1]) / cell), dims[1] - 1)
        lo2 = max(int((z0 - rmax - lo[2]) / cell), 0)
        hi2 = min(int((z1 + rmax - lo[2]) / cell), dims[2] - 1)
        for kk in range(lo2, hi2 + 1):
            for jj in range(lo1, hi1 + 1):
                # cells (lo0..hi0, jj, kk) are consecutive keys: one range of ``order``
                row = dims[0] * (jj + dims[1] * kk)
                for s in range(start[row + lo0], start[row + hi0 + 1]):
                    rv = pk[s, 3]
                    if (pk[s, 0] < x0 - rv or pk[s, 0] > x1 + rv or pk[s, 1] < y0 - rv
                            or pk[s, 1] > y1 + rv or pk[s, 2] < z0 - rv or pk[s, 2] > z1 + rv):
                        continue
                    v = order[s]
                    if v == a or v == b or v == c:
                        continue
                    near = False        # the triangle holds a neighbour of v: two-ring
                    for q in range(nbr_ptr[v], nbr_ptr[v + 1]):
                        u = nbr_idx[q]
                        if u == a or u == b or u == c:
                            near = True
                            break
                    if near and ring == 2:
                        continue
                    rv = reach_ring[v] if near else reach[v]
                    wa, wb, wc, region = _closest(x, v, a, b, c)
                    r0 = x[v, 0] - (wa * x[a, 0] + wb * x[b, 0] + wc * x[c, 0])
                    r1 = x[v, 1] - (wa * x[a, 1] + wb * x[b, 1] + wc * x[c, 1])
                    r2 = x[v, 2] - (wa * x[a, 2] + wb * x[b, 2] + wc * x[c, 2])
                    if r0 * r0 + r1 * r1 + r2 * r2 < rv * rv:
                        out_v.append(v)
                        out_t.append(t)
    nv = len(out_v)
    pv = np.empty(nv, np.int64)
    pt = np.empty(nv, np.int64)
    for q in range(nv):
        pv[q] = out_v[q]
        pt[q] = out_t[q]
    return pv, pt


@njit(cache=True, fastmath=False)
def _contact(x, faces, pv, pt, pair_h, k, out, add):
    """Energy Σ ½ k (h − d)² of the listed pairs within their thickness, and (``add``) their
    forces added to ``out`` (n,3); returns (energy, active count).

    A pair at d ≤ 1e-9 h (the vertex in the triangle) counts its energy ½ k h² but gets no
    force: the direction is undefined there (the energy's kink); it is not counted active.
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
        wa, wb, wc, region = _closest(x, v, a, b, c)
        r0 = x[v, 0] - (wa * x[a, 0] + wb * x[b, 0] + wc * x[c, 0])
        r1 = x[v, 1] - (wa * x[a, 1] + wb * x[b, 1] + wc * x[c, 1])
        r2 = x[v, 2] - (wa * x[a, 2] + wb * x[b, 2] + wc * x[c, 2])
        d = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        if d >= h:
            continue
        energy += 0.5 * k * (h - d) * (h - d)
        if d <= 1e-9 * h:
            continue
        active += 1
        if not add:
            continue
        f = k * (h - d) / d
        for c3, rc in ((0, r0), (1, r1), (2, r2)):
            fc = f * rc
            out[v, c3] += fc
            out[a, c3] -= wa * fc
            out[b, c3] -= wb * fc
            out[c, c3] -= wc * fc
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


def vertex_edge_length(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mean length (n,) of the edges at each vertex of ``vertices`` (n,3), ``faces`` (m,3)."""
    edges, _ = mesh_edges(faces)
    n = len(vertices)
    length = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    total = np.bincount(edges.ravel(), weights=np.repeat(length, 2), minlength=n)
    return total / np.maximum(np.bincount(edges.ravel(), minlength=n), 1)


class SelfContact:
    """Precomputed state of the self-contact layer of one mesh (see the module docstring).

    Parameters
    ----------
    vertices : (n,3) float64
        Base surface: the thickness is ``thickness`` × the mean length of each vertex's edges.
    faces : (m,3) int
    stiffness : float
        Penalty stiffness k (N/m per pair).
    thickness : float
        Thickness relative to the local edge length.
    edges : bool
        Also keep edges sharing no vertex apart (edge–edge pairs, thickness the mean of the
        four vertices'); False: vertex–triangle pairs only.
    """

    def __init__(self, vertices: npt.ArrayLike, faces: npt.ArrayLike, stiffness: float,
                 thickness: float = 0.5, edges: bool = True) -> None:
        vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        n = len(vertices)
        self.n = n
        self.vertex_thickness = thickness * vertex_edge_length(vertices, self.faces)
        self.reach = self.vertex_thickness * (1.0 + MARGIN_FACTOR)
        self.reach_ring = self.vertex_thickness * (1.0 + RING_MARGIN_FACTOR)
        self.stiffness = float(stiffness)
        mesh_e, face_edges = mesh_edges(self.faces)
        self.nbr_ptr, self.nbr_idx = vertex_adjacency(mesh_e, n)
        self.edges = bool(edges)
        self.rest_vertices = np.ascontiguousarray(vertices)
        self.mesh_edges = np.ascontiguousarray(mesh_e, dtype=np.int64)
        # the corners opposite each edge in its (at most two) triangles, -1 where none
        e = face_edges.ravel()
        order = np.argsort(e, kind="stable")
        e = e[order]
        second = np.r_[False, e[1:] == e[:-1]].astype(np.int64)   # a 2nd face on the edge
        self.edge_apex = np.full((len(mesh_e), 2), -1, np.int64)
        self.edge_apex[e, second] = self.faces[:, [2, 0, 1]].ravel()[order]
        self.pair_edge = np.empty((0, 2), np.int64)
        self.pair_edge_thickness = np.empty(0)
        self.active_edges = 0
        self._x_built = None
        self.pair_vertex = np.empty(0, np.int64)
        self.pair_triangle = np.empty(0, np.int64)
        self.pair_thickness = np.empty(0)
        self.diag = np.zeros(n)
        self.builds = 0
        self.active = 0
        self.rebuilt = False

    def _rebuild(self, x):
        pv, pt = _candidates(x, self.faces, self.reach, self.reach_ring, self.nbr_ptr,
                             self.nbr_idx, EXCLUDE_RING)
        self.pair_vertex, self.pair_triangle = pv, pt
        tri_h = self.vertex_thickness[self.faces].mean(axis=1)
        # Capped at the pair's rest distance, as the edge pairs are: artist meshes have parts
        # that touch at rest (the repaired teapot and Suzanne: thousands of active pairs before
        # any growth), which the layer would otherwise push apart as if they had crossed.
        self.pair_thickness = np.minimum(0.5 * (self.vertex_thickness[pv] + tri_h[pt]),
                                         _rest_gap(self.rest_vertices, self.faces, pv, pt))
        diag = np.bincount(pv, minlength=self.n).astype(np.float64)
        for c in range(3):
            diag += np.bincount(self.faces[pt, c], minlength=self.n)
        if self.edges:
            p1, p2, ph, w = _edge_candidates(x, self.rest_vertices, self.mesh_edges,
                                             self.edge_apex, self.vertex_thickness,
                                             MARGIN_FACTOR, SAME_TRIANGLE_THICKNESS)
            self.pair_edge = np.stack([p1, p2], axis=1)
            self.pair_edge_thickness = ph
            # Each pair's stiffness on its vertices, k w² (its Hessian's diagonal at the
            # closest points of this build). k on all four, like the vertex–triangle pairs,
            # made the masses so heavy that the reduced scrunchie did not settle in 3,000
            # iterations (residual 1.6e-3, converged 6,789 with w²); none: residual 0.015.
            quad = np.concatenate([self.mesh_edges[p1], self.mesh_edges[p2]], axis=1)
            diag += np.bincount(quad.ravel(), weights=w.ravel(), minlength=self.n)
        self.diag = self.stiffness * diag
        self._x_built = x.copy()
        self.builds += 1
        self.rebuilt = True

    def update(self, x: np.ndarray) -> None:
        """Rebuild the pair list if a vertex moved more than the margin/2 since the last one."""
        if self._x_built is None:
            self._rebuild(x)
            return
        moved = np.einsum("nc,nc->n", x - self._x_built, x - self._x_built)
        if np.any(moved > (0.5 * MARGIN_FACTOR * self.vertex_thickness) ** 2):
            self._rebuild(x)

    def force(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Penalty forces (n,3) at positions ``x`` (added to ``out`` when given): −∂E/∂x of
        :meth:`energy` over the same pair list."""
        return self.energy_and_force(x, out)[1]

    def energy(self, x: np.ndarray) -> float:
        """Penalty energy Σ ½ k (h − d)² at positions ``x`` (n,3), the energy whose negative
        gradient :meth:`force` returns; the pair list is updated exactly as by ``force`` (so
        ``energy(x)`` and ``force(x)`` use the same pairs). Sets ``active`` too."""
        return self._evaluate(x, _NO_OUT, False)

    def energy_and_force(self, x: np.ndarray, out: np.ndarray | None = None
                         ) -> tuple[float, np.ndarray]:
        """(energy, forces (n,3)) at ``x`` in one pass; the forces are added to ``out`` when
        given (and ``out`` is returned)."""
        if out is None:
            out = np.zeros((self.n, 3))
        return self._evaluate(x, out, True), out

    def _evaluate(self, x, out, add):
        x = np.ascontiguousarray(x, dtype=np.float64)
        self.update(x)
        e, self.active = _contact(x, self.faces, self.pair_vertex, self.pair_triangle,
                                  self.pair_thickness, self.stiffness, out, add)
        self.active_edges = 0
        if self.edges:
            ee, self.active_edges = _edge_contact(
                x, self.mesh_edges, self.pair_edge[:, 0], self.pair_edge[:, 1],
                self.pair_edge_thickness, self.stiffness, out, add)
            e += ee
            self.active += self.active_edges
        return float(e)


def self_contact_force(vertices: npt.ArrayLike, faces: npt.ArrayLike, positions: np.ndarray,
                       stiffness: float, thickness: float = 0.5) -> np.ndarray:
    """One-shot :class:`SelfContact` force (n,3) at ``positions`` for the base ``vertices``."""
    return SelfContact(vertices, faces, stiffness, thickness).force(positions)
