"""Invariants every remeshing operation keeps (issue 4, item 4), checked in strict mode.

Absolute: every edge has one or two faces, no vertex is a bow-tie, neighbouring faces are
oriented alike, no face repeats a vertex, no 3D face is degenerate, every rest triangle meets
the triangle inequality with margin, rest lengths are finite and positive, carried arrays match
the counts. Relative to the state before the operation: the Euler characteristic and the number
of boundary loops are unchanged (all three operations preserve them), and the total 3D length
of the folded-over edges (neighbouring faces facing away from each other, normals more than
120° apart) does not grow. Length, not number: remeshing between solver stages splits the
crests of folds that are already sharp, and a split fold-over edge is two fold-over halves of
the same total length (counted, the tent test of tests/test_stage_remesh.py "rose from 10 to
20" at its first split round), while a flip or collapse that turns faces back onto each other
adds length.
"""
from __future__ import annotations

import numpy as np

from foldgen.errors import MeshError
from foldgen.remesh.ops import face_normals
from foldgen.remesh.state import RemeshState, corner_angles
from foldgen.surface.checks import nonmanifold_vertices
from foldgen.surface.topology import boundary_loops

# Smallest rest angle (radians) a triangle may have and still count as a triangle.
MIN_REST_ANGLE = 1e-6
# Smallest 3D area, relative to the squared mean edge length.
MIN_RELATIVE_AREA = 1e-12


# A fold-over turns a face back onto its neighbour (normals near opposite). The threshold sits
# well past the right-angle creases of modelled input (a nut's edges are exactly 90°, and their
# splits come out a rounding error either side of it), so only real fold-overs count.
FOLD_OVER_COS = -0.5   # normals more than 120° apart


def folded_edge_count(state: RemeshState) -> int:
    """Interior edges whose two face normals are more than 120° apart (fold-overs)."""
    topo = state.topology
    interior = topo.edge_count == 2
    normals, _ = face_normals(state.vertex_position, state.faces)
    f0, f1 = topo.edge_faces[interior, 0], topo.edge_faces[interior, 1]
    return int(np.sum(np.einsum("ij,ij->i", normals[f0], normals[f1]) < FOLD_OVER_COS))


def folded_edge_length(state: RemeshState) -> float:
    """Total 3D length of the fold-over edges of :func:`folded_edge_count`."""
    topo = state.topology
    interior = np.flatnonzero(topo.edge_count == 2)
    normals, _ = face_normals(state.vertex_position, state.faces)
    f0, f1 = topo.edge_faces[interior, 0], topo.edge_faces[interior, 1]
    over = interior[np.einsum("ij,ij->i", normals[f0], normals[f1]) < FOLD_OVER_COS]
    x, e = state.vertex_position, topo.edges[over]
    return float(np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1).sum())


# Round-off allowed in the fold-over length, relative to the mesh's total 3D edge length.
FOLD_LENGTH_TOLERANCE = 1e-9


def euler_and_loops(state: RemeshState) -> tuple[int, int]:
    """(V − E + F over referenced vertices, number of boundary loops)."""
    used = np.unique(state.faces).size
    return used - len(state.topology.edges) + state.n_faces, len(boundary_loops(state.faces))


def check_invariants(state: RemeshState, reference: RemeshState | None = None) -> list[str]:
    """Violated invariants of ``state`` (and of the step from ``reference``), as sentences.

    Parameters
    ----------
    state : RemeshState
    reference : RemeshState, optional
        The state before the operation, for the relative invariants.

    Returns
    -------
    list of str
        Empty when every invariant holds.
    """
    out = []
    topo = state.topology
    f = state.faces
    n, m = state.n_vertices, state.n_faces
    if m == 0:
        return ["the mesh has no faces"]
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])
    if repeated.any():
        out.append(f"{repeated.sum()} faces repeat a vertex (first {np.flatnonzero(repeated)[0]})")
    over = topo.edge_count > 2
    if over.any():
        out.append(f"{over.sum()} non-manifold edges (first {topo.edges[over][0].tolist()})")
    else:
        bow = nonmanifold_vertices(f, topo.face_edges)
        if len(bow):
            out.append(f"{len(bow)} non-manifold vertices (first {int(bow[0])})")
    interior = np.flatnonzero(topo.edge_count == 2)
    f0, k0 = topo.edge_faces[interior, 0], topo.edge_local[interior, 0].astype(np.int64)
    f1, k1 = topo.edge_faces[interior, 1], topo.edge_local[interior, 1].astype(np.int64)
    same_way = f[f0, k0] == f[f1, k1]
    if same_way.any():
        out.append(f"{same_way.sum()} edges join faces of opposite orientation "
                   f"(first {topo.edges[interior[same_way][0]].tolist()})")
    rest = state.edge_rest_length
    if not (np.isfinite(rest).all() and (rest > 0).all()):
        out.append("rest lengths are not all finite and positive")
    else:
        for name, fm in zip(["rest"] + list(state.edge_metric), state.face_metric()):
            ang = corner_angles(fm).min(axis=1)
            bad = ang < MIN_REST_ANGLE
            if bad.any():
                out.append(f"{bad.sum()} {name} triangles are degenerate (first face "
                           f"{np.flatnonzero(bad)[0]}, sides {fm[bad][0].tolist()})")
    _, area2 = face_normals(state.vertex_position, f)
    scale2 = np.mean(rest) ** 2 if len(rest) else 1.0
    flat = area2 <= 2 * MIN_RELATIVE_AREA * scale2
    if flat.any():
        out.append(f"{flat.sum()} faces are degenerate in 3D (first {np.flatnonzero(flat)[0]})")
    for key, v in state.vertex_data.items():
        if len(v) != n:
            out.append(f"vertex_data[{key!r}] has {len(v)} rows for {n} vertices")
    if state.corner_uv is not None and len(state.corner_uv) != m:
        out.append(f"corner_uv has {len(state.corner_uv)} rows for {m} faces")
    if reference is not None:
        chi0, loops0 = euler_and_loops(reference)
        chi1, loops1 = euler_and_loops(state)
        if chi1 != chi0:
            out.append(f"Euler characteristic changed from {chi0} to {chi1}")
        if loops1 != loops0:
            out.append(f"boundary loops changed from {loops0} to {loops1}")
        folds0, folds1 = folded_edge_length(reference), folded_edge_length(state)
        x, e = reference.vertex_position, reference.topology.edges
        total = float(np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1).sum())
        if folds1 > folds0 + FOLD_LENGTH_TOLERANCE * total:
            out.append(f"folded-over edges rose from {folded_edge_count(reference)} "
                       f"({folds0:.6g} m) to {folded_edge_count(state)} ({folds1:.6g} m)")
    return out


def assert_invariants(state: RemeshState, reference: RemeshState | None = None, *,
                      where: str = "remesh") -> None:
    """Raise MeshError naming every violated invariant (see :func:`check_invariants`)."""
    problems = check_invariants(state, reference)
    if problems:
        raise MeshError(f"{where}: strict remeshing invariants violated: " + "; ".join(problems))
