"""Batched mesh operations (paper §4.2): edge split, edge flip, edge collapse, sliver removal.

Each function takes a :class:`~foldgen.remesh.state.RemeshState` and candidate edges, picks
greedily (best first, in a numba loop) a subset of operations that touch disjoint faces — so
they are independent and can be applied together with array operations — and returns the new
state with the canonical ids (in the input state) of the edges it operated on.
"""
from __future__ import annotations

from typing import cast

import numpy as np
import numpy.typing as npt
from numba import njit

from foldgen.remesh import geometry, kernels
from foldgen.remesh.params import RemeshParams
from foldgen.remesh.state import RemeshState, corner_angles, face_lengths_3d, replace_state
from foldgen.remesh.transfer import (edge_flags_differ, flip_diagonal, interpolate_vertex_data,
                                     stewart_length, vertex_seam_mask)

# A flip must raise the smallest angle of its pair by this much (radians); the max-min rule then
# strictly increases the sorted vector of face qualities, so flip rounds terminate.
FLIP_MIN_GAIN = 1e-4
# The crossing of the new diagonal must stay this far inside the old one (rest convexity).
FLIP_CONVEX_MARGIN = 1e-3


def face_normals(vertex_position: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals (m, 3) and twice the areas (m,)."""
    p = vertex_position[faces]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    area2 = np.linalg.norm(cross, axis=1)
    return cross / np.maximum(area2, 1e-300)[:, None], area2


def face_quality(state: RemeshState, face_metric: np.ndarray | None = None) -> np.ndarray:
    """Smallest angle (radians) of each face: the lesser of the rest metric's and the 3D one.

    Returns (m,) float64.
    """
    fm = state.face_metric()[0] if face_metric is None else face_metric[0]
    return geometry.face_quality(state.vertex_position, state.faces, np.ascontiguousarray(fm))


def face_quality_reference(state: RemeshState) -> np.ndarray:
    """Plain numpy version of :func:`face_quality` (tests check one against the other)."""
    fm = state.face_metric()[0]
    rest = corner_angles(fm).min(axis=1)
    real = corner_angles(face_lengths_3d(state.vertex_position, state.faces)).min(axis=1)
    return np.minimum(rest, real)


def vertex_normals_of(state: RemeshState) -> np.ndarray:
    """Area-weighted unit vertex normals of the current positions, (n, 3)."""
    return geometry.vertex_normals(state.vertex_position, state.faces)


@njit(cache=True)
def _select_face_disjoint(order, edge_faces, n_faces):
    taken = np.zeros(n_faces, np.bool_)
    accepted = np.zeros(order.shape[0], np.bool_)
    for i in range(order.shape[0]):
        e = order[i]
        f0, f1 = edge_faces[e, 0], edge_faces[e, 1]
        if taken[f0] or (f1 >= 0 and taken[f1]):
            continue
        taken[f0] = True
        if f1 >= 0:
            taken[f1] = True
        accepted[i] = True
    return accepted


def _ordered(edge_ids, priority):
    edge_ids = np.asarray(edge_ids, np.int64).ravel()
    if priority is None:
        return edge_ids
    return edge_ids[np.argsort(-np.asarray(priority, np.float64), kind="stable")]


def split_edges(state: RemeshState, edge_ids: npt.ArrayLike, priority: npt.ArrayLike | None = None
                ) -> tuple[RemeshState, np.ndarray]:
    """Split edges at their midpoints (rest and 3D); the new edges take rest-triangle medians.

    Parameters
    ----------
    state : RemeshState
    edge_ids : (k,) int
        Candidate canonical edges.
    priority : (k,) float, optional
        Larger first (default: the given order). Of candidates sharing a face, only the first
        is split in this call.

    Returns
    -------
    new_state : RemeshState
        ``n + s`` vertices, ``m + 2s`` faces for s interior splits (``m + 1`` per boundary one).
    split : (s,) int64
        The canonical ids (in ``state``) of the split edges.
    """
    topo = state.topology
    order = _ordered(edge_ids, priority)
    sel = order[_select_face_disjoint(order, topo.edge_faces, state.n_faces)]
    n, s = state.n_vertices, len(sel)
    if s == 0:
        return state, sel
    ends = topo.edges[sel]
    mid = n + np.arange(s)
    faces = state.faces.copy()
    fm = state.face_metric()
    new_fm = fm.copy()
    uv = None if state.corner_uv is None else state.corner_uv.copy()
    add_faces, add_fm, add_uv, add_parent = [], [], [], []
    for side in (0, 1):
        f = topo.edge_faces[sel, side].astype(np.int64)
        k = topo.edge_local[sel, side].astype(np.int64)
        ok = f >= 0
        f, k, m_id = f[ok], k[ok], mid[ok]
        k1, k2 = (k + 1) % 3, (k + 2) % 3
        p0, p1, p2 = faces[f, k], faces[f, k1], faces[f, k2]
        l01, l12, l20 = fm[:, f, k], fm[:, f, k1], fm[:, f, k2]
        med = stewart_length(l20, l12, l01, 0.5)
        half = 0.5 * l01
        faces[f] = np.stack([p0, m_id, p2], axis=1)
        new_fm[:, f] = np.stack([half, med, l20], axis=-1)
        add_faces.append(np.stack([m_id, p1, p2], axis=1))
        add_fm.append(np.stack([half, l12, med], axis=-1))
        add_parent.append(f)
        if uv is not None:
            corner_uv = cast(np.ndarray, state.corner_uv)     # not None when uv is not
            u0, u1, u2 = corner_uv[f, k], corner_uv[f, k1], corner_uv[f, k2]
            um = 0.5 * (u0 + u1)
            uv[f] = np.stack([u0, um, u2], axis=1)
            add_uv.append(np.stack([um, u1, u2], axis=1))
    parent = np.concatenate(add_parent)
    faces = np.concatenate([faces] + add_faces)
    new_fm = np.concatenate([new_fm] + add_fm, axis=1)
    if uv is not None:
        uv = np.concatenate([uv] + add_uv)
    half_t = np.full(s, 0.5)
    new_data = interpolate_vertex_data(state.vertex_data, state.vertex_axial,
                                       ends[:, 0], ends[:, 1], half_t)
    data = {k: np.concatenate([v, new_data[k]]) for k, v in state.vertex_data.items()}
    position = np.concatenate([state.vertex_position,
                               0.5 * (state.vertex_position[ends[:, 0]]
                                      + state.vertex_position[ends[:, 1]])])
    locked = np.concatenate([state.vertex_locked,
                             state.vertex_locked[ends[:, 0]] & state.vertex_locked[ends[:, 1]]])
    face_data = {k: np.concatenate([v, v[parent]]) for k, v in state.face_data.items()}
    return replace_state(state, vertex_position=position, faces=faces, face_metric=new_fm,
                         vertex_data=data, vertex_locked=locked, corner_uv=uv,
                         face_data=face_data), sel


def _edge_exists(edges, n, p, q):
    lo, hi = np.minimum(p, q).astype(np.int64), np.maximum(p, q).astype(np.int64)
    keys = edges[:, 0].astype(np.int64) * n + edges[:, 1]
    query = lo * n + hi
    pos = np.clip(np.searchsorted(keys, query), 0, len(keys) - 1)
    return keys[pos] == query


def flip_candidates(state: RemeshState, edge_ids: npt.ArrayLike | None = None, *,
                    normal_angle: float = 20.0, face_metric: np.ndarray | None = None
                    ) -> dict[str, np.ndarray]:
    """Evaluate flipping interior edges with numpy; returns a dict of per-candidate arrays.

    The readable reference of ``geometry.flip_evaluate`` (what :func:`flip_edges` runs).

    Keys: ``edge`` (k,) canonical ids, ``gain`` (k,) rise of the pair's smallest angle (rest
    and 3D, radians), ``valid`` (k,) bool — convex in every rest metric, no seam, the new
    diagonal absent, no new 3D fold-over, the two faces' normals within ``normal_angle``
    before and after — plus the quad's corners and new lengths used by :func:`flip_edges`.
    """
    topo = state.topology
    fm = state.face_metric() if face_metric is None else face_metric
    e = np.flatnonzero(topo.edge_count == 2) if edge_ids is None else np.asarray(edge_ids,
                                                                               np.int64)
    e = e[topo.edge_count[e] == 2]
    f0, f1 = topo.edge_faces[e, 0].astype(np.int64), topo.edge_faces[e, 1].astype(np.int64)
    k0, k1 = topo.edge_local[e, 0].astype(np.int64), topo.edge_local[e, 1].astype(np.int64)
    F = state.faces
    a, b, c = F[f0, k0], F[f0, (k0 + 1) % 3], F[f0, (k0 + 2) % 3]
    d = F[f1, (k1 + 2) % 3]
    l_ab, l_bc, l_ca = fm[:, f0, k0], fm[:, f0, (k0 + 1) % 3], fm[:, f0, (k0 + 2) % 3]
    l_ad, l_db = fm[:, f1, (k1 + 1) % 3], fm[:, f1, (k1 + 2) % 3]
    diag, cross = flip_diagonal(l_ab, l_bc, l_ca, l_ad, l_db)
    valid = np.all((cross > FLIP_CONVEX_MARGIN) & (cross < 1 - FLIP_CONVEX_MARGIN), axis=0)
    q_face = face_quality_reference(state)
    q_old = np.minimum(q_face[f0], q_face[f1])
    rest_new = np.minimum(
        corner_angles(np.stack([l_ad[0], diag[0], l_ca[0]], axis=-1)).min(axis=1),
        corner_angles(np.stack([l_db[0], l_bc[0], diag[0]], axis=-1)).min(axis=1))
    x = state.vertex_position
    new0 = np.stack([a, d, c], axis=1)
    new1 = np.stack([d, b, c], axis=1)
    real_new = np.minimum(corner_angles(face_lengths_3d(x, new0)).min(axis=1),
                          corner_angles(face_lengths_3d(x, new1)).min(axis=1))
    gain = np.minimum(rest_new, real_new) - q_old
    n_old0, _ = face_normals(x, F[f0])
    n_old1, _ = face_normals(x, F[f1])
    n_new0, area0 = face_normals(x, new0)
    n_new1, area1 = face_normals(x, new1)
    mean_old = n_old0 + n_old1
    bend_old = np.einsum("ij,ij->i", n_old0, n_old1)
    bend_new = np.einsum("ij,ij->i", n_new0, n_new1)
    valid &= (np.einsum("ij,ij->i", n_new0, mean_old) > 0)
    valid &= (np.einsum("ij,ij->i", n_new1, mean_old) > 0)
    cos_normal = np.cos(np.radians(normal_angle))
    valid &= (bend_new >= cos_normal) & (bend_old >= cos_normal)
    scale2 = l_ab[0] ** 2 + diag[0] ** 2
    valid &= (area0 > 1e-12 * scale2) & (area1 > 1e-12 * scale2)
    if state.corner_uv is not None:
        uv = state.corner_uv
        same_a = np.all(uv[f0, k0] == uv[f1, (k1 + 1) % 3], axis=1)
        same_b = np.all(uv[f0, (k0 + 1) % 3] == uv[f1, k1], axis=1)
        valid &= same_a & same_b
    valid &= ~_edge_exists(topo.edges, state.n_vertices, c, d)
    return dict(edge=e, gain=gain, valid=valid, f0=f0, f1=f1, k0=k0, k1=k1, a=a, b=b, c=c,
                d=d, diag=diag, l_ad=l_ad, l_db=l_db, l_bc=l_bc, l_ca=l_ca)


def flip_edges(state: RemeshState, edge_ids: npt.ArrayLike | None = None, *,
               require_gain: bool = True, normal_angle: float = 20.0
               ) -> tuple[RemeshState, np.ndarray]:
    """Flip interior edges whose flip raises the smallest angle of their two faces.

    The new diagonal's rest length joins the far corners of the two rest triangles laid flat.

    Parameters
    ----------
    state : RemeshState
    edge_ids : (k,) int, optional
        Candidates (default: every interior edge).
    require_gain : bool
        False flips every valid candidate (still refusing non-convex quads, seams, existing
        diagonals and fold-overs).
    normal_angle : float
        Degrees; only quads whose two faces' normals are within this, before and after the
        flip, are flipped (across a crease a flip changes the shape; splits handle creases).

    Returns
    -------
    new_state : RemeshState
        Same counts.
    flipped : (s,) int64
    """
    topo = state.topology
    cand = (np.flatnonzero(topo.edge_count == 2) if edge_ids is None
            else np.asarray(edge_ids, np.int64).ravel())
    fm = np.ascontiguousarray(state.face_metric())
    has_uv = state.corner_uv is not None
    uv = cast(np.ndarray, state.corner_uv).copy() if has_uv else np.zeros((state.n_faces, 3, 2))
    gain, valid, diag = geometry.flip_evaluate(
        cand, state.faces, fm, uv, has_uv, state.vertex_position, topo.edge_faces,
        topo.edge_local, topo.vf_indptr, topo.vf_faces, float(np.cos(np.radians(normal_angle))),
        FLIP_CONVEX_MARGIN)
    ok = valid & (gain > FLIP_MIN_GAIN) if require_gain else valid
    idx = np.flatnonzero(ok)
    idx = idx[np.argsort(-gain[idx], kind="stable")]
    if len(idx) == 0:
        return state, np.zeros(0, np.int64)
    faces = state.faces.copy()
    acc = geometry.flip_apply(idx, cand, diag, faces, fm, uv, topo.edge_faces, topo.edge_local,
                              state.n_vertices)
    return replace_state(state, vertex_position=state.vertex_position, faces=faces,
                         face_metric=fm, vertex_data=state.vertex_data,
                         vertex_locked=state.vertex_locked,
                         corner_uv=uv if has_uv else None,
                         face_data=state.face_data), cand[acc]


def collapse_edges(state: RemeshState, edge_ids: npt.ArrayLike,
                   priority: npt.ArrayLike | None = None, *,
                   vertex_size: np.ndarray | None = None, params: RemeshParams | None = None,
                   vertex_growth: np.ndarray | None = None, improve_only: bool = False
                   ) -> tuple[RemeshState, np.ndarray]:
    """Collapse edges, each to its midpoint (or onto the end that must stay).

    An end stays put where it is locked, on the boundary (for an interior edge) or on a UV
    seam; a boundary edge removes an end only where the boundary is straight (3D and rest
    metric within ``params.boundary_angle``). Refused: the link condition failing, a valence
    falling below 3, ends in different groups, a locked or seam vertex that would move, a new
    3D fold-over or a face normal turning by more than ``params.normal_angle``, a new side
    longer than 0.9 · split_ratio · h (no split may undo it), an end whose edges bend more than
    collapse_ratio · normal_angle or grow more than collapse_ratio · growth_step (hysteresis),
    and new faces whose smallest angle (rest and 3D) is below min(min_angle, the old worst) —
    with ``improve_only`` (sliver removal), below or equal to the old worst.

    Parameters
    ----------
    state : RemeshState
    edge_ids : (k,) int
    priority : (k,) float, optional
        Larger first.
    vertex_size : (n,) float, optional
        Sizing field h (default: no length limit).
    params : RemeshParams, optional
    vertex_growth : (n,) float, optional
        Local growth factor (ln-differences along edges are compared with growth_step).

    Returns
    -------
    new_state : RemeshState
        ``n − s`` vertices and ``m − 2s`` faces for s interior collapses (``m − s`` boundary).
    collapsed : (s,) int64
    """
    p = params if params is not None else RemeshParams()
    topo = state.topology
    n = state.n_vertices
    order = _ordered(edge_ids, priority)
    size = np.full(n, np.inf) if vertex_size is None else np.asarray(vertex_size, np.float64)
    ends = topo.edges.astype(np.int64)
    bend = geometry.vertex_max(ends, geometry.edge_turn(vertex_normals_of(state), ends), n)
    grow = np.zeros(n)
    if vertex_growth is not None:
        lg = np.log(np.asarray(vertex_growth, np.float64))
        grow = geometry.vertex_max(ends, np.abs(lg[ends[:, 0]] - lg[ends[:, 1]]), n)
    movable = ~(state.vertex_locked | vertex_seam_mask(state.faces, state.corner_uv, n))
    calm = (bend <= p.collapse_ratio * p.normal_angle_rad) & (grow <= p.collapse_ratio
                                                               * p.growth_step)
    straight = kernels.straight_boundary(state.vertex_position, ends, topo.edge_count,
                                         np.radians(p.boundary_angle))
    refuse = edge_flags_differ(state.vertex_data, topo.edges)
    fm_out = np.ascontiguousarray(state.face_metric())
    uv = (np.zeros((state.n_faces, 3, 2)) if state.corner_uv is None
          else state.corner_uv.copy())
    faces = state.faces.copy()
    acc_edge, keep, drop, acc_t, face_alive = kernels.collapse(
        order, faces, fm_out, uv, state.vertex_position, ends, topo.face_edges,
        topo.edge_faces, topo.edge_count, topo.vf_indptr, topo.vf_faces,
        topo.vertex_boundary, movable, calm, straight, refuse, size,
        0.9 * p.split_ratio, p.min_angle_rad, np.cos(p.normal_angle_rad),
        np.radians(p.boundary_angle), improve_only)
    if len(acc_edge) == 0:
        return state, acc_edge
    position = state.vertex_position.copy()
    position[keep] = ((1 - acc_t)[:, None] * state.vertex_position[keep]
                      + acc_t[:, None] * state.vertex_position[drop])
    merged = interpolate_vertex_data(state.vertex_data, state.vertex_axial, keep, drop, acc_t)
    data = {}
    for key, v in state.vertex_data.items():
        v = v.copy()
        v[keep] = merged[key]
        data[key] = v
    locked = state.vertex_locked.copy()
    alive = np.ones(n, bool)
    alive[drop] = False
    remap = np.cumsum(alive) - 1
    faces = remap[faces[face_alive]]
    return replace_state(
        state, vertex_position=position[alive], faces=faces, face_metric=fm_out[:, face_alive],
        vertex_data={k: v[alive] for k, v in data.items()}, vertex_locked=locked[alive],
        corner_uv=None if state.corner_uv is None else uv[face_alive],
        face_data={k: v[face_alive] for k, v in state.face_data.items()}), acc_edge
