"""One adaptive remeshing pass (paper §4.2 and §4.6): split, collapse, flip, remove slivers.

A pass runs each kind of operation in batched rounds until it has nothing left to do (or
``max_rounds``): splits of edges longer than split_ratio · h, bent more than normal_angle or
growing more than growth_step; collapses of edges shorter than collapse_ratio · h (under the
smaller thresholds documented in ops.collapse_edges, so no split undoes them); max-min-angle
flips; then sliver removal (collapse a sliver's shortest side where that improves its star, or
split a sliver's boundary side) followed by flips. Lengths are measured as the larger of the
rest length and the current 3D length, so the mesh is fine enough in both.
"""
from __future__ import annotations

import os
import time
from typing import Any

import numpy as np
import numpy.typing as npt

from foldgen.errors import FoldgenError, MeshError
from foldgen.remesh import geometry
from foldgen.remesh.invariants import assert_invariants
from foldgen.remesh.ops import (face_quality, flip_edges, split_edges, vertex_normals_of,
                                collapse_edges)
from foldgen.remesh.params import RemeshParams
from foldgen.remesh.sizing import GRADING, grade_sizing
from foldgen.remesh.state import RemeshState

_SIZE, _GROWTH = "__remesh_size", "__remesh_growth"
# Longest-edge propagation steps per split round.
LEPP_STEPS = 8
# Strict mode for every pass of a process (tests/conftest.py sets it for the test suite).
STRICT_ENV = "FOLDGEN_STRICT"
_ENV_TRUE, _ENV_FALSE = ("1", "true", "yes", "on"), ("", "0", "false", "no", "off")


def strict_from_env() -> bool:
    """Whether ``FOLDGEN_STRICT`` turns strict mode on for every :func:`remesh_pass`.

    Read here only. ``1``/``true``/``yes``/``on`` (any case): on; unset, empty,
    ``0``/``false``/``no``/``off``: the caller's ``strict`` and ``params.strict`` decide.
    """
    raw = os.environ.get(STRICT_ENV, "")
    value = raw.strip().lower()
    if value in _ENV_TRUE:
        return True
    if value in _ENV_FALSE:
        return False
    raise FoldgenError(f"environment variable {STRICT_ENV}={raw!r} is not a switch; expected "
                       f"one of {', '.join(_ENV_TRUE)} (on) or {', '.join(_ENV_FALSE[1:])} "
                       f"or unset (off)")


def edge_measure(state: RemeshState) -> np.ndarray:
    """Larger of the rest and the current 3D length of each canonical edge, (E,)."""
    return geometry.edge_measure(state.vertex_position, state.topology.edges,
                                 state.edge_rest_length)


def edge_size(state: RemeshState, vertex_size: np.ndarray) -> np.ndarray:
    """Sizing at each canonical edge: the mean of its ends' h, (E,)."""
    e = state.topology.edges
    return 0.5 * (vertex_size[e[:, 0]] + vertex_size[e[:, 1]])


def _with_carried(state, vertex_size, vertex_growth):
    data = dict(state.vertex_data)
    data[_SIZE] = vertex_size
    if vertex_growth is not None:
        data[_GROWTH] = vertex_growth
    return RemeshState(state.vertex_position, state.faces, state.edge_rest_length,
                       edge_metric=state.edge_metric, vertex_data=data,
                       vertex_axial=state.vertex_axial, vertex_locked=state.vertex_locked,
                       corner_uv=state.corner_uv, face_data=state.face_data,
                       _topology=state.topology)


def _without_carried(state):
    data = {k: v for k, v in state.vertex_data.items() if k not in (_SIZE, _GROWTH)}
    return RemeshState(state.vertex_position, state.faces, state.edge_rest_length,
                       edge_metric=state.edge_metric, vertex_data=data,
                       vertex_axial=state.vertex_axial, vertex_locked=state.vertex_locked,
                       corner_uv=state.corner_uv, face_data=state.face_data,
                       _topology=state.topology)


def _split_candidates(s, p, min_length):
    """Edges to split and their priorities; lowers h at the ends of edges split for bending
    or growth, so that collapses (which read h) do not undo those splits in the same pass."""
    size = s.vertex_data[_SIZE]
    e = s.topology.edges
    L = edge_measure(s)
    ratio = L / edge_size(s, size)
    want = ratio > p.split_ratio
    turn = geometry.edge_turn(vertex_normals_of(s), e)
    other = (turn > p.normal_angle_rad) & (L > 2 * min_length)
    if _GROWTH in s.vertex_data:
        lg = np.log(s.vertex_data[_GROWTH])
        other |= (np.abs(lg[e[:, 0]] - lg[e[:, 1]]) > p.growth_step) & (L > 2 * min_length)
    other &= ~want
    if other.any():
        size = size.copy()
        np.minimum.at(size, e[other].ravel(), np.repeat(L[other] * (p.split_ratio / 2), 2))
        data = dict(s.vertex_data)
        data[_SIZE] = size
        s = RemeshState(s.vertex_position, s.faces, s.edge_rest_length,
                        edge_metric=s.edge_metric, vertex_data=data, vertex_axial=s.vertex_axial,
                        vertex_locked=s.vertex_locked, corner_uv=s.corner_uv,
                        face_data=s.face_data, _topology=s.topology)
    want |= other
    ids = _longest_edge_paths(s.topology, L, np.flatnonzero(want))
    return s, ids, L[ids]


def _longest_edge_paths(topo, L, ids, steps=LEPP_STEPS):
    """Replace each edge by the longest edge of its faces, repeatedly (Rivara's LEPP).

    Splitting an edge that is not its triangles' longest makes thinner triangles each time;
    bisecting along longest-edge paths keeps the smallest angle bounded (at least half of the
    input's), so refinement needs no vertex smoothing to stay well shaped.
    """
    fe = topo.face_edges
    for _ in range(steps):
        best = ids.copy()
        for side in (0, 1):
            f = topo.edge_faces[ids, side]
            ok = f >= 0
            sides = fe[f[ok]]
            longest = sides[np.arange(len(sides)), np.argmax(L[sides], axis=1)]
            cur = best[ok]
            best[ok] = np.where(L[longest] > L[cur] * (1 + 1e-9), longest, cur)
        if np.array_equal(best, ids):
            break
        ids = best
    return np.unique(ids)


def remesh_pass(state: RemeshState, sizing: npt.ArrayLike, params: RemeshParams | None = None, *,
                strict: bool | None = None, vertex_growth: npt.ArrayLike | None = None
                ) -> tuple[RemeshState, dict[str, Any]]:
    """One full remeshing pass.

    Parameters
    ----------
    state : RemeshState
    sizing : (n,) float
        Target edge length h per vertex (:func:`foldgen.remesh.sizing.sizing_field`);
        graded first (lowered where it rises faster than sizing.GRADING per metre), then
        interpolated onto new vertices during the pass.
    params : RemeshParams, optional
    strict : bool, optional
        Check the invariants (foldgen.remesh.invariants) after every batched operation;
        default ``params.strict``. ``FOLDGEN_STRICT=1`` in the environment turns it on
        whatever this says (:func:`strict_from_env`).
    vertex_growth : (n,) float, optional
        Growth factor per vertex: edges along which ln(growth) changes by more than
        ``params.growth_step`` are split, and collapses are held back where it changes.

    Returns
    -------
    new_state : RemeshState
    stats : dict
        Counts (``splits``, ``collapses``, ``flips``, ``sliver_collapses``,
        ``sliver_splits``), ``rounds``, ``seconds``, ``vertices``, ``faces``,
        ``min_angle_fraction`` (faces whose smallest angle, rest and 3D, is at least
        min_angle), ``vertex_size`` (h on the new vertices).
    """
    t0 = time.perf_counter()
    p = params if params is not None else RemeshParams()
    strict = (p.strict if strict is None else bool(strict)) or strict_from_env()
    n = state.n_vertices
    size = np.asarray(sizing, np.float64)
    if size.shape != (n,) or not (np.isfinite(size).all() and (size > 0).all()):
        raise MeshError(f"remesh: sizing must be ({n},) finite and > 0; received shape "
                        f"{size.shape}")
    growth = None
    if vertex_growth is not None:
        growth = np.asarray(vertex_growth, np.float64)
        if growth.shape != (n,) or not (growth > 0).all():
            raise MeshError(f"remesh: vertex_growth must be ({n},) and > 0")
    # Sizes that jump between neighbours leave fans of slivers at the jump: grade first
    # (only ever lowers h, so a graded field such as sizing_field's is unchanged).
    size = grade_sizing(size, state.vertex_position, state.faces, GRADING,
                        edge_measure(state))
    min_length = p.min_length if p.min_length is not None else 0.25 * float(size.min())
    stats: dict[str, Any] = dict(splits=0, collapses=0, flips=0, sliver_collapses=0,
                                 sliver_splits=0, rounds=0, vertices_in=n,
                                 faces_in=state.n_faces)
    s = _with_carried(state, size, growth)

    def step(op_name, new, done):
        nonlocal s
        if strict and len(done):
            assert_invariants(new, s, where=f"remesh {op_name} round {stats['rounds']}")
        stats["rounds"] += 1
        s = new
        return len(done)

    def flip_all():
        for _ in range(p.max_rounds):
            k = step("flip", *flip_edges(s, normal_angle=p.normal_angle))
            stats["flips"] += k
            if k == 0:
                break

    for _ in range(p.max_rounds):
        s, ids, prio = _split_candidates(s, p, min_length)
        if len(ids) == 0:
            break
        stats["splits"] += step("split", *split_edges(s, ids, prio))
    flip_all()
    for _ in range(p.max_rounds):
        ratio = edge_measure(s) / edge_size(s, s.vertex_data[_SIZE])
        ids = np.flatnonzero(ratio < p.collapse_ratio)
        if len(ids) == 0:
            break
        k = step("collapse", *collapse_edges(s, ids, -ratio[ids],
                                             vertex_size=s.vertex_data[_SIZE], params=p,
                                             vertex_growth=s.vertex_data.get(_GROWTH)))
        stats["collapses"] += k
        if k == 0:
            break
    flip_all()
    for _ in range(3):
        if not _remove_slivers(s, p, step, stats, min_length):
            break
        flip_all()
    q = face_quality(s)
    out = _without_carried(s)
    stats.update(vertices=out.n_vertices, faces=out.n_faces,
                 min_angle_fraction=float(np.mean(q >= p.min_angle_rad - 1e-9)),
                 vertex_size=s.vertex_data[_SIZE], seconds=time.perf_counter() - t0)
    return out, stats


def _remove_slivers(s0, p, step, stats, min_length):
    """One round of sliver removal; returns whether anything changed."""
    q = face_quality(s0)
    bad = np.flatnonzero(q < p.min_angle_rad)
    if len(bad) == 0:
        return False
    topo = s0.topology
    L = edge_measure(s0)
    side = L[topo.face_edges[bad]]
    shortest = topo.face_edges[bad, np.argmin(side, axis=1)]
    new, done = collapse_edges(s0, shortest, -q[bad], vertex_size=s0.vertex_data[_SIZE],
                               params=p, vertex_growth=s0.vertex_data.get(_GROWTH),
                               improve_only=True)
    k = step("sliver collapse", new, done)
    stats["sliver_collapses"] += k
    if k:
        return True
    # Caps on the boundary cannot be flipped away: split their long boundary side.
    longest = topo.face_edges[bad, np.argmax(side, axis=1)]
    cap = (topo.edge_count[longest] == 1) & (L[longest] > 2 * min_length)
    if not cap.any():
        return False
    new, done = split_edges(s0, longest[cap], L[longest[cap]])
    k = step("sliver split", new, done)
    stats["sliver_splits"] += k
    return k > 0
