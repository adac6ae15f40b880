"""Numba kernels of the edge collapse: greedy independent selection, checks and writes.

Collapses whose vertex stars (faces around either end) are disjoint do not interact: their
link conditions, valences, rest fans and 3D checks read only faces of their own stars. The
kernel walks candidates best first, tests each against the faces already taken, checks it, and
writes the accepted ones straight into the face, length and UV arrays.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from foldgen.remesh.geometry import cross3, dist3, dot3
from foldgen.remesh.transfer import corner_angle_nb, min_angle_nb, unfold_length_nb

MAX_FAN = 64


@njit(cache=True)
def straight_boundary(x: np.ndarray, edges: np.ndarray, edge_count: np.ndarray,
                      max_turn: float) -> np.ndarray:
    """(n,) bool: boundary vertices with two boundary edges turning by at most ``max_turn``."""
    n = x.shape[0]
    nb = np.full((n, 2), -1, np.int64)
    cnt = np.zeros(n, np.int64)
    for e in range(edges.shape[0]):
        if edge_count[e] != 1:
            continue
        for s in range(2):
            v, w = edges[e, s], edges[e, 1 - s]
            if cnt[v] < 2:
                nb[v, cnt[v]] = w
            cnt[v] += 1
    out = np.zeros(n, np.bool_)
    for v in range(n):
        if cnt[v] != 2:
            continue
        p, q = nb[v, 0], nb[v, 1]
        u = x[v] - x[p]
        w = x[q] - x[v]
        nu, nw = math.sqrt(np.sum(u * u)), math.sqrt(np.sum(w * w))
        if nu == 0.0 or nw == 0.0:
            continue
        c = np.sum(u * w) / (nu * nw)
        out[v] = math.acos(min(1.0, max(-1.0, c))) <= max_turn
    return out


@njit(cache=True)
def _local(faces, f, v):
    for k in range(3):
        if faces[f, k] == v:
            return k
    return -1


@njit(cache=True)
def _fan(x_v, y_v, e, faces, fm, face_edges, edge_faces, nbr, theta, lxw, nface):
    """Rest fan of x from edge x–y: neighbours, angles from x→y (per metric), lengths x–w.

    Returns (count, total angle per metric (K,), closed) or count −1 when too large.
    """
    K = fm.shape[0]
    total = np.zeros(K)
    count = 0
    closed = False
    for side in range(2):
        f = edge_faces[e, side]
        if f < 0:
            break
        prev = y_v
        acc = np.zeros(K)
        guard = 0
        while True:
            guard += 1
            if guard > MAX_FAN or count >= MAX_FAN:
                return -1, total, closed
            ix = _local(faces, f, x_v)
            nxt, prv = faces[f, (ix + 1) % 3], faces[f, (ix + 2) % 3]
            w = nxt if prv == prev else prv
            for k in range(K):
                acc[k] += corner_angle_nb(fm[k, f, ix], fm[k, f, (ix + 2) % 3],
                                          fm[k, f, (ix + 1) % 3])
            if w == y_v:
                closed = True
                break
            j = ix if nxt == w else (ix + 2) % 3
            nbr[count] = w
            nface[count] = f
            for k in range(K):
                theta[k, count] = acc[k]
                lxw[k, count] = fm[k, f, j]
            count += 1
            ee = face_edges[f, j]
            g = edge_faces[ee, 0] if edge_faces[ee, 0] != f else edge_faces[ee, 1]
            if g < 0:
                break
            prev = w
            f = g
        for k in range(K):
            total[k] += acc[k]
        if closed:
            break
    if closed:
        for j in range(count):
            for k in range(K):
                theta[k, j] = min(theta[k, j], total[k] - theta[k, j])
    return count, total, closed


@njit(cache=True)
def collapse(order: np.ndarray, faces: np.ndarray, fm: np.ndarray, uv: np.ndarray,
             x: np.ndarray, edges: np.ndarray, face_edges: np.ndarray, edge_faces: np.ndarray,
             edge_count: np.ndarray, vf_indptr: np.ndarray, vf_faces: np.ndarray,
             vboundary: np.ndarray, movable: np.ndarray, calm: np.ndarray,
             straight: np.ndarray, refuse: np.ndarray, size: np.ndarray, max_len_factor: float,
             min_angle: float, cos_normal: float, boundary_turn: float, improve_only: bool
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Greedy batched collapses; edits ``faces``, ``fm`` (K,m,3) and ``uv`` in place.

    Returns (edge (s,), keep (s,), drop (s,), t (s,), face_alive (m,)); the merged vertex keeps the id
    ``keep`` and lies at (1 − t)·keep + t·drop.
    """
    m = faces.shape[0]
    n = x.shape[0]
    K = fm.shape[0]
    taken = np.zeros(m, np.bool_)
    alive = np.ones(m, np.bool_)
    stamp = np.full(n, -1, np.int64)
    stamp2 = np.full(n, -1, np.int64)
    slot = np.zeros(n, np.int64)
    acc_keep = np.empty(order.shape[0], np.int64)
    acc_drop = np.empty(order.shape[0], np.int64)
    acc_t = np.empty(order.shape[0])
    acc_edge = np.empty(order.shape[0], np.int64)
    n_acc = 0
    nbr = np.empty(MAX_FAN, np.int64)
    nface = np.empty(MAX_FAN, np.int64)
    theta = np.empty((K, MAX_FAN))
    lxw = np.empty((K, MAX_FAN))
    newlen = np.empty((K, MAX_FAN))
    buf_face = np.empty(2 * MAX_FAN, np.int64)
    buf_vert = np.empty((2 * MAX_FAN, 3), np.int64)
    buf_len = np.empty((K, 2 * MAX_FAN, 3))
    for i in range(order.shape[0]):
        e = order[i]
        if refuse[e] or edge_count[e] > 2:
            continue
        a, b = edges[e, 0], edges[e, 1]
        busy = False
        for v in (a, b):
            for s in range(vf_indptr[v], vf_indptr[v + 1]):
                if taken[vf_faces[s]]:
                    busy = True
                    break
        if busy or not (calm[a] and calm[b]):
            continue
        boundary_edge = edge_count[e] == 1
        if boundary_edge:
            t = 0.0
            if straight[b] and movable[b]:
                keep, drop = a, b
            elif straight[a] and movable[a]:
                keep, drop = b, a
            else:
                continue
        else:
            if vboundary[a] and vboundary[b]:
                continue
            ma = movable[a] and not vboundary[a]
            mb = movable[b] and not vboundary[b]
            if ma and mb:
                keep, drop, t = a, b, 0.5
            elif mb:
                keep, drop, t = a, b, 0.0
            elif ma:
                keep, drop, t = b, a, 0.0
            else:
                continue
        # Link condition: the ends share exactly the edge's opposite corners.
        for s in range(vf_indptr[keep], vf_indptr[keep + 1]):
            f = vf_faces[s]
            for k in range(3):
                stamp[faces[f, k]] = i
        common = 0
        for s in range(vf_indptr[drop], vf_indptr[drop + 1]):
            f = vf_faces[s]
            for k in range(3):
                w = faces[f, k]
                if w != keep and w != drop and stamp[w] == i and stamp2[w] != i:
                    stamp2[w] = i
                    common += 1
        if common != (1 if boundary_edge else 2):
            continue
        ok = True
        for side in range(2):
            f = edge_faces[e, side]
            if f < 0:
                continue
            o = faces[f, 0] + faces[f, 1] + faces[f, 2] - a - b
            valence = vf_indptr[o + 1] - vf_indptr[o] + (1 if vboundary[o] else 0)
            if valence - 1 < (2 if vboundary[o] else 3):
                ok = False
        if not ok:
            continue
        # Old worst quality of both stars (rest and 3D).
        q_old = 10.0
        for v in (a, b):
            for s in range(vf_indptr[v], vf_indptr[v + 1]):
                f = vf_faces[s]
                q = min_angle_nb(fm[0, f, 0], fm[0, f, 1], fm[0, f, 2])
                p0, p1, p2 = x[faces[f, 0]], x[faces[f, 1]], x[faces[f, 2]]
                q3 = min_angle_nb(dist3(p0, p1), dist3(p1, p2), dist3(p2, p0))
                q_old = min(q_old, min(q, q3))
        floor = min(min_angle, q_old)
        P = np.empty(3)
        for j in range(3):
            P[j] = (1.0 - t) * x[keep, j] + t * x[drop, j]
        h_p = (1.0 - t) * size[keep] + t * size[drop]
        n_buf = 0
        for pass_ in range(2):
            xv, yv = (drop, keep) if pass_ == 0 else (keep, drop)
            if pass_ == 1 and t == 0.0:
                break
            frac = (1.0 - t) if xv == drop else t
            count, total, closed = _fan(xv, yv, e, faces, fm, face_edges, edge_faces, nbr,
                                        theta, lxw, nface)
            if count < 0:
                ok = False
                break
            if boundary_edge:
                for k in range(K):
                    if abs(total[k] - math.pi) > boundary_turn:
                        ok = False
            for j in range(count):
                slot[nbr[j]] = j
                for k in range(K):
                    newlen[k, j] = unfold_length_nb(frac * _edge_len(fm, k, face_edges, edges,
                                                                     e, edge_faces),
                                                    lxw[k, j], theta[k, j])
            for s in range(vf_indptr[xv], vf_indptr[xv + 1]):
                f = vf_faces[s]
                if f == edge_faces[e, 0] or f == edge_faces[e, 1]:
                    continue
                ix = _local(faces, f, xv)
                u, w = faces[f, (ix + 1) % 3], faces[f, (ix + 2) % 3]
                buf_face[n_buf] = f
                buf_vert[n_buf, ix] = keep
                buf_vert[n_buf, (ix + 1) % 3] = u
                buf_vert[n_buf, (ix + 2) % 3] = w
                for k in range(K):
                    buf_len[k, n_buf, ix] = newlen[k, slot[u]]
                    buf_len[k, n_buf, (ix + 1) % 3] = fm[k, f, (ix + 1) % 3]
                    buf_len[k, n_buf, (ix + 2) % 3] = newlen[k, slot[w]]
                # Checks: 3D normal turn / fold-over, qualities, lengths.
                old_n = cross3(x[faces[f, 0]], x[faces[f, 1]], x[faces[f, 2]])
                c0 = P if ix == 0 else x[faces[f, 0]]
                c1 = P if ix == 1 else x[faces[f, 1]]
                c2 = P if ix == 2 else x[faces[f, 2]]
                new_n = cross3(c0, c1, c2)
                no, nn = math.sqrt(dot3(old_n, old_n)), math.sqrt(dot3(new_n, new_n))
                if nn <= 0.0 or no <= 0.0 or dot3(old_n, new_n) < cos_normal * no * nn:
                    ok = False
                    break
                d01, d12, d20 = dist3(c0, c1), dist3(c1, c2), dist3(c2, c0)
                qn = min(min_angle_nb(d01, d12, d20),
                         min_angle_nb(buf_len[0, n_buf, 0], buf_len[0, n_buf, 1],
                                      buf_len[0, n_buf, 2]))
                if improve_only:
                    if qn <= q_old + 1e-9:
                        ok = False
                elif qn < floor - 1e-12:
                    ok = False
                for other, side_k in ((u, ix), (w, (ix + 2) % 3)):
                    limit = max_len_factor * 0.5 * (h_p + size[other])
                    real = dist3(P, x[other])
                    if buf_len[0, n_buf, side_k] > limit or real > limit:
                        ok = False
                n_buf += 1
                if not ok:
                    break
            if not ok:
                break
        if not ok:
            continue
        f0 = edge_faces[e, 0]
        lk, ld = _local(faces, f0, keep), _local(faces, f0, drop)
        uv_p0 = (1.0 - t) * uv[f0, lk, 0] + t * uv[f0, ld, 0]
        uv_p1 = (1.0 - t) * uv[f0, lk, 1] + t * uv[f0, ld, 1]
        for j in range(n_buf):
            f = buf_face[j]
            for k in range(3):
                if faces[f, k] == drop or (t > 0.0 and faces[f, k] == keep):
                    uv[f, k, 0] = uv_p0
                    uv[f, k, 1] = uv_p1
            for k in range(3):
                faces[f, k] = buf_vert[j, k]
                for q in range(K):
                    fm[q, f, k] = buf_len[q, j, k]
        for v in (a, b):
            for s in range(vf_indptr[v], vf_indptr[v + 1]):
                taken[vf_faces[s]] = True
        for side in range(2):
            if edge_faces[e, side] >= 0:
                alive[edge_faces[e, side]] = False
        acc_keep[n_acc] = keep
        acc_drop[n_acc] = drop
        acc_t[n_acc] = t
        acc_edge[n_acc] = e
        n_acc += 1
    return (acc_edge[:n_acc].copy(), acc_keep[:n_acc].copy(), acc_drop[:n_acc].copy(),
            acc_t[:n_acc].copy(), alive)


@njit(cache=True)
def _edge_len(fm, k, face_edges, edges, e, edge_faces):
    f = edge_faces[e, 0]
    for j in range(3):
        if face_edges[f, j] == e:
            return fm[k, f, j]
    return 0.0
