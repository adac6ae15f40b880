"""Numba kernels for the per-round measurements and for batched flips.

The vectorised numpy versions of these (face qualities, vertex normals, flip evaluation) cost
20–50 ms each at 100k faces on this machine, and a pass evaluates them dozens of times; these
loops do the same work in a few milliseconds. ``ops.py`` keeps the readable array versions of
split and collapse bookkeeping.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from foldgen.remesh.transfer import min_angle_nb, seam_vertices  # noqa: F401  (seam_vertices: re-export, moved in #14)


@njit(cache=True)
def dist3(p: np.ndarray, q: np.ndarray) -> float:
    return math.sqrt((p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2)


@njit(cache=True)
def cross3(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> tuple[float, float, float]:
    """(p1 − p0) × (p2 − p0) as a tuple (no allocation inside kernels)."""
    ux, uy, uz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    vx, vy, vz = p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]
    return (uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx)


@njit(cache=True)
def dot3(u: np.ndarray | tuple[float, float, float], v: np.ndarray | tuple[float, float, float]
         ) -> float:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


@njit(cache=True)
def quality3(x: np.ndarray, a: int, b: int, c: int) -> float:
    return min_angle_nb(dist3(x[a], x[b]), dist3(x[b], x[c]), dist3(x[c], x[a]))


@njit(cache=True)
def face_quality(x: np.ndarray, faces: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """(m,) smallest angle of each face, the lesser of the rest (m,3) and the 3D one."""
    m = faces.shape[0]
    q = np.empty(m)
    for f in range(m):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        q[f] = min(quality3(x, a, b, c), min_angle_nb(rest[f, 0], rest[f, 1], rest[f, 2]))
    return q


@njit(cache=True)
def vertex_normals(x: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n,3) area-weighted unit vertex normals."""
    n = x.shape[0]
    acc = np.zeros((n, 3))
    for f in range(faces.shape[0]):
        c = cross3(x[faces[f, 0]], x[faces[f, 1]], x[faces[f, 2]])
        for k in range(3):
            v = faces[f, k]
            acc[v, 0] += c[0]
            acc[v, 1] += c[1]
            acc[v, 2] += c[2]
    for v in range(n):
        s = math.sqrt(acc[v, 0] ** 2 + acc[v, 1] ** 2 + acc[v, 2] ** 2)
        if s > 0:
            # Three scalar divisions, not ``acc[v] /= s``: the row form pulls numba's broadcast
            # checks and their error-message strings into the kernel, 2.9 s of first-use
            # compilation against 0.7 s (measured; the same quotients either way).
            acc[v, 0] /= s
            acc[v, 1] /= s
            acc[v, 2] /= s
    return acc


@njit(cache=True)
def edge_turn(normals: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """(E,) angle between the vertex normals of each edge's ends."""
    out = np.empty(edges.shape[0])
    for e in range(edges.shape[0]):
        a, b = edges[e, 0], edges[e, 1]
        c = normals[a, 0] * normals[b, 0] + normals[a, 1] * normals[b, 1] + normals[a, 2] * normals[b, 2]
        out[e] = math.acos(min(1.0, max(-1.0, c)))
    return out


@njit(cache=True)
def vertex_max(edges: np.ndarray, value: np.ndarray, n: int) -> np.ndarray:
    """(n,) largest ``value`` (E,) over the edges at each vertex (0 where none)."""
    out = np.zeros(n)
    for e in range(edges.shape[0]):
        for s in range(2):
            v = edges[e, s]
            if value[e] > out[v]:
                out[v] = value[e]
    return out


@njit(cache=True)
def edge_measure(x: np.ndarray, edges: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """(E,) larger of rest and 3D length."""
    out = np.empty(edges.shape[0])
    for e in range(edges.shape[0]):
        out[e] = max(rest[e], dist3(x[edges[e, 0]], x[edges[e, 1]]))
    return out


@njit(cache=True)
def _has_edge(vf_indptr, vf_faces, faces, c, d):
    for s in range(vf_indptr[c], vf_indptr[c + 1]):
        f = vf_faces[s]
        if faces[f, 0] == d or faces[f, 1] == d or faces[f, 2] == d:
            return True
    return False


@njit(cache=True)
def _flat_pair(l_ab, l_bc, l_ca, l_ad, l_db):
    inv = 1.0 / (2.0 * l_ab)
    xc = (l_ab * l_ab + l_ca * l_ca - l_bc * l_bc) * inv
    yc = math.sqrt(max(l_ca * l_ca - xc * xc, 0.0))
    xd = (l_ab * l_ab + l_ad * l_ad - l_db * l_db) * inv
    yd = -math.sqrt(max(l_ad * l_ad - xd * xd, 0.0))
    length = math.sqrt((xc - xd) ** 2 + (yc - yd) ** 2)
    h = yc - yd
    cross = (xc + (xd - xc) * yc / h) / l_ab if h > 0 else -1.0
    return length, cross


@njit(cache=True)
def flip_evaluate(cand: np.ndarray, faces: np.ndarray, fm: np.ndarray, uv: np.ndarray,
                  has_uv: bool, x: np.ndarray, edge_faces: np.ndarray, edge_local: np.ndarray,
                  vf_indptr: np.ndarray, vf_faces: np.ndarray, cos_normal: float,
                  convex_margin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gain (k,) and validity (k,) of flipping each candidate interior edge, new diagonals (K,k).

    The checks match ops.flip_candidates (the numpy reference used in tests).
    """
    k_n = cand.shape[0]
    K = fm.shape[0]
    gain = np.full(k_n, -1.0)
    valid = np.zeros(k_n, np.bool_)
    diag = np.zeros((K, k_n))
    for i in range(k_n):
        e = cand[i]
        f0, f1 = edge_faces[e, 0], edge_faces[e, 1]
        if f1 < 0:
            continue
        k0, k1 = edge_local[e, 0], edge_local[e, 1]
        a, b, c = faces[f0, k0], faces[f0, (k0 + 1) % 3], faces[f0, (k0 + 2) % 3]
        d = faces[f1, (k1 + 2) % 3]
        ok = True
        for k in range(K):
            length, cr = _flat_pair(fm[k, f0, k0], fm[k, f0, (k0 + 1) % 3],
                                    fm[k, f0, (k0 + 2) % 3], fm[k, f1, (k1 + 1) % 3],
                                    fm[k, f1, (k1 + 2) % 3])
            diag[k, i] = length
            if not (convex_margin < cr < 1.0 - convex_margin):
                ok = False
        if not ok:
            continue
        if has_uv:
            for j in range(2):
                if (uv[f0, k0, j] != uv[f1, (k1 + 1) % 3, j]
                        or uv[f0, (k0 + 1) % 3, j] != uv[f1, k1, j]):
                    ok = False
        if not ok or _has_edge(vf_indptr, vf_faces, faces, c, d):
            continue
        n0, n1 = cross3(x[a], x[b], x[c]), cross3(x[b], x[a], x[d])
        m0, m1 = cross3(x[a], x[d], x[c]), cross3(x[d], x[b], x[c])
        s0, s1 = math.sqrt(dot3(n0, n0)), math.sqrt(dot3(n1, n1))
        t0, t1 = math.sqrt(dot3(m0, m0)), math.sqrt(dot3(m1, m1))
        scale2 = fm[0, f0, k0] ** 2 + diag[0, i] ** 2
        if t0 <= 1e-12 * scale2 or t1 <= 1e-12 * scale2 or s0 <= 0 or s1 <= 0:
            continue
        mean = (n0[0] / s0 + n1[0] / s1, n0[1] / s0 + n1[1] / s1, n0[2] / s0 + n1[2] / s1)
        if dot3(m0, mean) <= 0 or dot3(m1, mean) <= 0:
            continue
        bend_old = dot3(n0, n1) / (s0 * s1)
        bend_new = dot3(m0, m1) / (t0 * t1)
        # Flipping across a crease changes the shape (and the laid-flat diagonal departs from
        # the chord): only nearly flat quads flip; creases get split instead.
        if bend_new < cos_normal or bend_old < cos_normal:
            continue
        q_old = min(min(quality3(x, a, b, c), quality3(x, b, a, d)),
                    min(min_angle_nb(fm[0, f0, 0], fm[0, f0, 1], fm[0, f0, 2]),
                        min_angle_nb(fm[0, f1, 0], fm[0, f1, 1], fm[0, f1, 2])))
        q_new = min(min(quality3(x, a, d, c), quality3(x, d, b, c)),
                    min(min_angle_nb(fm[0, f1, (k1 + 1) % 3], diag[0, i], fm[0, f0, (k0 + 2) % 3]),
                        min_angle_nb(fm[0, f1, (k1 + 2) % 3], fm[0, f0, (k0 + 1) % 3], diag[0, i])))
        gain[i] = q_new - q_old
        valid[i] = True
    return gain, valid, diag


@njit(cache=True)
def flip_apply(order: np.ndarray, cand: np.ndarray, diag: np.ndarray, faces: np.ndarray,
               fm: np.ndarray, uv: np.ndarray, edge_faces: np.ndarray, edge_local: np.ndarray,
               n_vertices: int) -> np.ndarray:
    """Flip the candidates ``cand[order]`` whose faces are still free; edits arrays in place.

    Returns the accepted candidate indices (into ``cand``).
    """
    K = fm.shape[0]
    taken = np.zeros(faces.shape[0], np.bool_)
    endpoint = np.zeros(n_vertices, np.bool_)
    out = np.empty(order.shape[0], np.int64)
    n_out = 0
    for i in range(order.shape[0]):
        j = order[i]
        e = cand[j]
        f0, f1 = edge_faces[e, 0], edge_faces[e, 1]
        k0, k1 = edge_local[e, 0], edge_local[e, 1]
        a, b, c = faces[f0, k0], faces[f0, (k0 + 1) % 3], faces[f0, (k0 + 2) % 3]
        d = faces[f1, (k1 + 2) % 3]
        # Two flips of one round creating the same new edge would make it non-manifold.
        if taken[f0] or taken[f1] or (endpoint[c] and endpoint[d]):
            continue
        taken[f0] = True
        taken[f1] = True
        endpoint[c] = True
        endpoint[d] = True
        for k in range(K):
            l_bc, l_ca = fm[k, f0, (k0 + 1) % 3], fm[k, f0, (k0 + 2) % 3]
            l_ad, l_db = fm[k, f1, (k1 + 1) % 3], fm[k, f1, (k1 + 2) % 3]
            fm[k, f0, 0], fm[k, f0, 1], fm[k, f0, 2] = l_ad, diag[k, j], l_ca
            fm[k, f1, 0], fm[k, f1, 1], fm[k, f1, 2] = l_db, l_bc, diag[k, j]
        for j2 in range(2):
            ua, ub = uv[f0, k0, j2], uv[f0, (k0 + 1) % 3, j2]
            uc, ud = uv[f0, (k0 + 2) % 3, j2], uv[f1, (k1 + 2) % 3, j2]
            uv[f0, 0, j2], uv[f0, 1, j2], uv[f0, 2, j2] = ua, ud, uc
            uv[f1, 0, j2], uv[f1, 1, j2], uv[f1, 2, j2] = ud, ub, uc
        faces[f0, 0], faces[f0, 1], faces[f0, 2] = a, d, c
        faces[f1, 0], faces[f1, 1], faces[f1, 2] = d, b, c
        out[n_out] = j
        n_out += 1
    return out[:n_out].copy()
