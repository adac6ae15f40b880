"""Coarse levels of a midpoint-subdivided mesh, for the coarse-to-fine fold solve.

A fine mesh is a subdivision of a coarse one when its vertices are the coarse vertices plus
one midpoint per coarse edge, both halves of every coarse edge are fine edges, and every fine
face lies in one coarse triangle (four fine faces each, however that patch of six vertices is
triangulated). That covers 1-to-4 midpoint subdivision (``foldgen.surface.refine``) and the
checkerboard grids of ``foldgen.surface.primitives.grid`` with an even number of cells (two
bisection levels of the coarse checkerboard: midpoint subdivision with the inner diagonal
flipped). :func:`unsubdivide` finds the coarse vertices from the base positions (a midpoint
is the middle of two of its neighbours), colours them by a walk from a vertex that is no
midpoint, and checks the whole structure exactly; anything else returns None and the solver
runs on the fine mesh alone.

Why: FIRE's iteration count grows with the grid size (docs/solver.md, "Equilibrium"); the
equilibrium of the coarse mesh, subdivided, is already the fine equilibrium up to mesh-scale
detail (the paper's remark that subdividing an equilibrium preserves its shape), which the fine
solve removes in few iterations.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numba import njit

from foldgen.solver import kernels
from foldgen.solver.constraints import Constraints
from foldgen.solver.rest import vertex_adjacency
from foldgen.surface.topology import mesh_edges, vertex_normals

# A fine vertex is the midpoint of two neighbours a, b when it lies within this fraction of
# |ab| of their middle (exact subdivisions are at round-off).
MIDPOINT_TOLERANCE = 1e-6


@dataclass
class Coarsening:
    """One coarse level of a fine mesh.

    Attributes
    ----------
    coarse_vertex : (n_c,) int64
        Fine index of each coarse vertex.
    faces : (m_c,3) int32
        Coarse faces (coarse vertex indices), oriented like the fine faces.
    edges : (E_c,2) int32
        Canonical coarse edges (``mesh_edges(faces)``).
    edge_midpoint : (E_c,) int64
        Fine index of the midpoint of each coarse edge.
    edge_halves : (E_c,2) int64
        Fine canonical edge indices of the two halves of each coarse edge.
    """

    coarse_vertex: np.ndarray
    faces: np.ndarray
    edges: np.ndarray
    edge_midpoint: np.ndarray
    edge_halves: np.ndarray

    def restrict(self, values: np.ndarray) -> np.ndarray:
        """Per-vertex values (n, ...) of the fine mesh at the coarse vertices (n_c, ...)."""
        return np.asarray(values)[self.coarse_vertex]

    def restrict_length(self, fine_edge_length: np.ndarray) -> np.ndarray:
        """Coarse edge lengths (E_c,): the sum of the two fine halves."""
        fine_edge_length = np.asarray(fine_edge_length, dtype=np.float64)
        return fine_edge_length[self.edge_halves[:, 0]] + fine_edge_length[self.edge_halves[:, 1]]

    def prolong(self, coarse_values: np.ndarray, n_fine: int) -> np.ndarray:
        """Fine per-vertex values (n_fine, ...): coarse vertices copied, midpoints averaged."""
        coarse_values = np.asarray(coarse_values, dtype=np.float64)
        out = np.empty((n_fine,) + coarse_values.shape[1:])
        out[self.coarse_vertex] = coarse_values
        out[self.edge_midpoint] = 0.5 * (coarse_values[self.edges[:, 0]]
                                         + coarse_values[self.edges[:, 1]])
        return out


@njit(cache=True)
def _midpoint_pairs(x, indptr, indices, tol):
    """Per vertex, the neighbour pairs (a, b) it is the middle of: (count (n,), pairs (P,3))."""
    n = x.shape[0]
    cap = 4 * n + 16
    out = np.empty((cap, 3), np.int64)
    count = 0
    for m in range(n):
        for s in range(indptr[m], indptr[m + 1]):
            a = indices[s]
            for t in range(s + 1, indptr[m + 1]):
                b = indices[t]
                d2 = 0.0
                l2 = 0.0
                for c in range(3):
                    d2 += (x[m, c] - 0.5 * (x[a, c] + x[b, c])) ** 2
                    l2 += (x[a, c] - x[b, c]) ** 2
                if l2 > 0.0 and d2 <= tol * tol * l2:
                    if count == cap:
                        return out[:0]
                    out[count, 0] = m
                    out[count, 1] = a
                    out[count, 2] = b
                    count += 1
    return out[:count]


@njit(cache=True)
def _colour(n, indptr, indices, pair_ptr, pairs, seed, parity):
    """Coarse (1) / midpoint (0) colouring from ``seed`` (coarse); False on a conflict."""
    stack = np.empty(2 * n + len(pairs) * 2 + 2, np.int64)
    top = 0
    if parity[seed] == 0:
        return False
    parity[seed] = 1
    stack[0] = seed
    top = 1
    while top > 0:
        top -= 1
        v = stack[top]
        if parity[v] == 1:
            for s in range(indptr[v], indptr[v + 1]):
                w = indices[s]
                if parity[w] == 1:
                    return False
                if parity[w] == -1:
                    parity[w] = 0
                    stack[top] = w
                    top += 1
        else:
            for s in range(pair_ptr[v], pair_ptr[v + 1]):
                a = pairs[s, 1]
                b = pairs[s, 2]
                if parity[a] == 1 or parity[b] == 1:
                    o = b if parity[a] == 1 else a
                    if parity[o] == 0:
                        return False
                    if parity[o] == -1:
                        parity[o] = 1
                        stack[top] = o
                        top += 1
    return True


def unsubdivide(faces: np.ndarray, n_vertices: int, vertices: np.ndarray,
                edges: np.ndarray | None = None) -> Coarsening | None:
    """The coarse level of a subdivided mesh (module docstring), or None.

    Parameters
    ----------
    faces : (m,3) int
    n_vertices : int
    vertices : (n,3) float64
        Base positions (midpoints are recognised from them).
    edges : (E,2) int, optional
        ``mesh_edges(faces)[0]`` when the caller has it (a RestModel's ``edges``): not
        computed again (0.15 s at 400k faces).

    Returns
    -------
    Coarsening or None
    """
    faces = np.asarray(faces, dtype=np.int64)
    x = np.ascontiguousarray(vertices, dtype=np.float64)
    m = len(faces)
    if m < 4 or m % 4 or len(x) != n_vertices:
        return None
    if edges is None:
        edges, _ = mesh_edges(faces)
    indptr, indices = vertex_adjacency(edges, n_vertices)
    pairs = _midpoint_pairs(x, indptr, indices, MIDPOINT_TOLERANCE)
    is_mid = np.zeros(n_vertices, bool)
    is_mid[pairs[:, 0]] = True
    pair_ptr = np.searchsorted(pairs[:, 0], np.arange(n_vertices + 1))
    parity = np.full(n_vertices, -1, np.int64)
    while (parity == -1).any():
        left = np.flatnonzero((parity == -1) & ~is_mid)
        if len(left) == 0:
            return None
        if not _colour(n_vertices, indptr, indices, pair_ptr, pairs, int(left[0]), parity):
            return None
    coarse_vertex = np.flatnonzero(parity == 1)
    odd = np.flatnonzero(parity == 0)
    index = np.full(n_vertices, -1, np.int64)
    index[coarse_vertex] = np.arange(len(coarse_vertex))
    # One coarse edge per midpoint: its first pair with both ends coarse.
    both = (parity[pairs[:, 1]] == 1) & (parity[pairs[:, 2]] == 1)
    cp = pairs[both]
    first = np.unique(cp[:, 0], return_index=True)[1]
    cp = cp[first]
    if not np.array_equal(cp[:, 0], odd):
        return None
    a, b = index[cp[:, 1]], index[cp[:, 2]]
    nc = len(coarse_vertex)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * nc + hi
    order = np.argsort(key)
    if (np.diff(key[order]) == 0).any():
        return None
    cedges = np.stack([lo[order], hi[order]], 1)
    mid = cp[order, 0]
    # Coarse faces: the fine faces' midpoints name the coarse edges of their triangle.
    mid_edge = np.full(n_vertices, -1, np.int64)
    mid_edge[mid] = np.arange(len(mid))
    fe = mid_edge[faces]                                  # (m,3), -1 at coarse corners
    if ((fe < 0).sum(axis=1) > 1).any():
        return None                                        # a fine edge joins two coarse vertices
    e1 = np.where(fe[:, 0] >= 0, fe[:, 0], fe[:, 1])
    e2 = np.where(fe[:, 2] >= 0, fe[:, 2], fe[:, 1])
    tri = np.concatenate([cedges[e1], cedges[e2]], axis=1)
    tri = np.sort(tri, axis=1)
    # the coarse triangle has three distinct corners among the four ends
    distinct = np.concatenate([tri[:, :1], np.where(tri[:, 1:] != tri[:, :-1], tri[:, 1:], -1)],
                              axis=1)
    distinct = np.sort(distinct, axis=1)[:, 1:]
    if (distinct[:, 0] < 0).any():
        return None
    fkey = (distinct[:, 0] * nc + distinct[:, 1]) * nc + distinct[:, 2]
    ukey, owner, count = np.unique(fkey, return_inverse=True, return_counts=True)
    if len(ukey) * 4 != m or (count != 4).any():
        return None
    cfaces = np.stack([ukey // (nc * nc), (ukey // nc) % nc, ukey % nc], 1)
    cedges2, cface_edges = mesh_edges(cfaces)
    if not np.array_equal(cedges2.astype(np.int64), cedges):
        return None
    # every fine vertex of a fine face belongs to its coarse triangle's patch of six
    patch = np.concatenate([coarse_vertex[cfaces], mid[cface_edges]], axis=1)[owner]
    if not (faces[:, :, None] == patch[:, None, :]).any(axis=2).all():
        return None
    # orient like the fine surface: coarse normal against the fine vertex normals
    cv = x[coarse_vertex]
    cn = np.cross(cv[cfaces[:, 1]] - cv[cfaces[:, 0]], cv[cfaces[:, 2]] - cv[cfaces[:, 0]])
    fn = vertex_normals(x, faces)[coarse_vertex[cfaces]].sum(axis=1)
    flip = np.einsum("mc,mc->m", cn, fn) < 0
    cfaces[flip] = cfaces[flip][:, ::-1]
    # (a reversed face has the same canonical edges: cedges2 stays the coarse edge list)
    fine_key = edges[:, 0].astype(np.int64) * n_vertices + edges[:, 1]
    halves = np.empty((len(cedges), 2), np.int64)
    for j in range(2):
        u = coarse_vertex[cedges[:, j]]
        k2 = np.minimum(u, mid) * n_vertices + np.maximum(u, mid)
        p2 = np.minimum(np.searchsorted(fine_key, k2), len(fine_key) - 1)
        if not np.array_equal(fine_key[p2], k2):
            return None
        halves[:, j] = p2
    return Coarsening(coarse_vertex, cfaces.astype(np.int32), cedges2, mid, halves)


class _RestrictedConstraints:
    """Constraints of a fine mesh seen from a coarse level: positions and velocities are
    prolonged (midpoints), constrained on the fine mesh and read back at the coarse vertices.
    Used for constraint objects other than :class:`Constraints` (which are rebuilt)."""

    def __init__(self, fine, coarsening, n_fine):
        self.fine, self.coarsening, self.n_fine = fine, coarsening, n_fine
        self.fixed_mask = coarsening.restrict(np.asarray(fine.fixed_mask, bool))

    def project_velocity(self, v):
        return np.asarray(self.fine.project_velocity(self.coarsening.prolong(v, self.n_fine)))[
            self.coarsening.coarse_vertex]

    def apply(self, x):
        return np.asarray(self.fine.apply(self.coarsening.prolong(x, self.n_fine)))[
            self.coarsening.coarse_vertex]


def coarse_constraints(constraints: Any, coarsening: Coarsening, n_fine: int,
                       coarse_vertices: np.ndarray, coarse_faces: np.ndarray) -> Any:
    """The constraints of a fine mesh on its coarse level.

    Parameters
    ----------
    constraints : Constraints, or object with ``project_velocity``, ``apply``, ``fixed_mask``
        Of the fine mesh; None for none.
    coarsening : Coarsening
    n_fine : int
    coarse_vertices : (n_c,3) float64
    coarse_faces : (m_c,3) int32

    Returns
    -------
    Constraints, _RestrictedConstraints or None
        A :class:`Constraints` is rebuilt on the coarse mesh from its specs, their vertex
        masks restricted to the coarse vertices; any other object is applied through
        prolongation (:class:`_RestrictedConstraints`).
    """
    if constraints is None:
        return None
    if type(constraints) is Constraints:
        cv = coarsening.coarse_vertex
        specs = [replace(s, vertex_mask=np.asarray(s.vertex_mask, bool)[cv])
                 for s in constraints.specs]
        return Constraints(coarse_vertices, specs, faces=coarse_faces)
    return _RestrictedConstraints(constraints, coarsening, n_fine)


def filter_wavelength(wavelength: np.ndarray | float, h_fine: float,
                      h_coarse: float) -> np.ndarray:
    """λ for the fold filter of a coarse level, so that its pass band falls where the fine
    level's does. The discrete Laplacian of spacing h sees a wave of wavenumber k as
    (2/h)·sin(kh/2): the fine filter passes k_f with sin(k_f h_f/2) = h_f/2ν; the coarse one
    passes the same k_f with ν_c = h_c / (2 sin(k_f h_c/2)). (At 4 edges per λ this is 8 %:
    uncorrected, the coarse folds came out that much shorter than the fine mesh's.)"""
    nu = wavelength / (2 * np.pi)
    k = (2.0 / h_fine) * np.arcsin(np.minimum(h_fine / (2 * nu), 1.0))
    arg = np.minimum(k * h_coarse / 2, 0.5 * np.pi)
    return 2 * np.pi * h_coarse / (2 * np.sin(arg))
