"""Manifold facts of a triangle list: edges with more than two faces, bow-tie vertices.

Shared by the checks (which refuse or report them) and the repair (which fixes them), below
both so neither imports the other.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from foldgen.surface.topology import mesh_edges

__all__ = ["nonmanifold_edges", "nonmanifold_vertices"]

_SHOWN = 5


def _first(ids):
    ids = np.asarray(ids).ravel()
    shown = ", ".join(str(int(i)) for i in ids[:_SHOWN])
    return shown + (", ..." if len(ids) > _SHOWN else "")


def _plural(count, word, plural=None):
    return f"{count} {word if count == 1 else (plural or word + 's')}"


def _corner_graph_components(faces, face_edges):
    """Label each face corner by the fan (edge-connected wedge set) it belongs to."""
    m = len(faces)
    slot_edge = face_edges.ravel()
    counts = np.bincount(slot_edge)
    order = np.argsort(slot_edge, kind="stable")
    sorted_edges = slot_edge[order]
    pair_start = np.flatnonzero((counts[sorted_edges] == 2) & np.r_[True, sorted_edges[1:] != sorted_edges[:-1]])
    slot_f, slot_g = order[pair_start], order[pair_start + 1]
    f, k = slot_f // 3, slot_f % 3
    g, l = slot_g // 3, slot_g % 3
    # The corner of g at faces[f, k] is (g, l) when g runs the edge the same way, else (g, l + 1).
    same = faces[g, l] == faces[f, k]
    g_at_a = np.where(same, 3 * g + l, 3 * g + (l + 1) % 3)
    g_at_b = np.where(same, 3 * g + (l + 1) % 3, 3 * g + l)
    rows = np.concatenate([3 * f + k, 3 * f + (k + 1) % 3])
    cols = np.concatenate([g_at_a, g_at_b])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(3 * m, 3 * m))
    _, labels = connected_components(graph, directed=False)
    return labels, (f, g, same)


def nonmanifold_edges(faces: npt.ArrayLike) -> np.ndarray:
    """Canonical edges with more than two faces, shape (k, 2) int32."""
    edges, face_edges = mesh_edges(faces)
    counts = np.bincount(face_edges.ravel(), minlength=len(edges))
    return edges[counts > 2]


def nonmanifold_vertices(faces: npt.ArrayLike, face_edges: np.ndarray | None = None) -> np.ndarray:
    """Vertices whose faces form more than one fan (bow-ties), sorted (k,) int64.

    Meaningful once no edge has more than two faces. ``face_edges`` (from :func:`mesh_edges`)
    may be passed to save recomputing it.
    """
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) == 0:
        return np.zeros(0, dtype=np.int64)
    if face_edges is None:
        _, face_edges = mesh_edges(faces)
    labels, _ = _corner_graph_components(faces, face_edges)
    # Distinct (vertex, fan) pairs; labels < 3m so the pair packs into one int64.
    wedges = np.unique(faces.ravel() * (3 * len(faces)) + labels)
    fans = np.bincount(wedges // (3 * len(faces)))
    return np.flatnonzero(fans > 1)
