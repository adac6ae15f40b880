"""Mesh topology shared by every stage: the canonical edge list and its face incidence.

Every stage (expansion, solver, metrics, remesh) indexes per-edge arrays by the edge order that
:func:`mesh_edges` returns, so there is exactly one definition of it here.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt


def mesh_edges(faces: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges of a triangle mesh and each face's edges.

    Parameters
    ----------
    faces : (m, 3) int array

    Returns
    -------
    edges : (E, 2) int32
        Vertex pairs with ``edges[:, 0] < edges[:, 1]``, sorted lexicographically.
    face_edges : (m, 3) int32
        ``face_edges[f, k]`` is the edge joining ``faces[f, k]`` and ``faces[f, (k + 1) % 3]``.
    """
    faces = np.asarray(faces, dtype=np.int64)
    half = np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2)
    undirected = np.sort(half, axis=1)
    if len(undirected) and undirected.min() >= 0:
        # Packing (lo, hi) into one int64 sorts exactly like the rows do, and a 1-D unique is
        # about ten times faster than np.unique(axis=0) (1.0 s -> 0.1 s at 220k faces).
        base = int(undirected.max()) + 1
        keys, inverse = np.unique(undirected[:, 0] * base + undirected[:, 1], return_inverse=True)
        edges = np.column_stack([keys // base, keys % base])
    else:
        edges, inverse = np.unique(undirected.reshape(-1, 2), axis=0, return_inverse=True)
    return edges.astype(np.int32), inverse.reshape(-1, 3).astype(np.int32)


def edge_face_counts(faces: npt.ArrayLike, n_edges: int | None = None) -> np.ndarray:
    """Number of faces on each canonical edge, shape (E,) int64."""
    _, face_edges = mesh_edges(faces)
    n = int(face_edges.max()) + 1 if n_edges is None else n_edges
    return np.bincount(face_edges.ravel(), minlength=n)


def boundary_edges(faces: npt.ArrayLike) -> np.ndarray:
    """Canonical edges with exactly one incident face, shape (B, 2) int32."""
    edges, face_edges = mesh_edges(faces)
    counts = np.bincount(face_edges.ravel(), minlength=len(edges))
    return edges[counts == 1]


def boundary_vertex_mask(faces: npt.ArrayLike, n_vertices: int) -> np.ndarray:
    """(n,) bool: True for vertices on a boundary edge."""
    mask = np.zeros(n_vertices, dtype=bool)
    mask[boundary_edges(faces).ravel()] = True
    return mask


def face_normals_and_areas(vertices: npt.ArrayLike, faces: npt.ArrayLike
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals (m, 3) and face areas (m,) of a triangle mesh."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    double_area = np.linalg.norm(cross, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        normals = cross / double_area[:, None]
    normals[double_area == 0] = 0.0
    return normals, 0.5 * double_area


def vertex_normals(vertices: npt.ArrayLike, faces: npt.ArrayLike) -> np.ndarray:
    """Area-weighted unit vertex normals, shape (n, 3) float64 (zero for isolated vertices)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    # per component one bincount over the corners in order (first corners, second, third):
    # the same additions in the same order as np.add.at corner by corner, bit for bit, and
    # twice as fast (0.15 against 0.28 s at 200k vertices, 400k faces; the solver's coarse
    # levels need it at setup)
    index = f.T.ravel()
    n = len(v)
    acc = np.stack([np.bincount(index, weights=np.tile(cross[:, c], 3), minlength=n)
                    for c in range(3)], axis=1) if len(f) else np.zeros_like(v)
    norm = np.linalg.norm(acc, axis=1)
    out = np.zeros_like(acc)
    ok = norm > 0
    out[ok] = acc[ok] / norm[ok, None]
    return out


def euler_characteristic(n_vertices: int, faces: np.ndarray) -> int:
    """V - E + F of the mesh (counting only referenced vertices is the caller's choice)."""
    edges, _ = mesh_edges(faces)
    return int(n_vertices) - len(edges) + len(faces)


def boundary_loops(faces: npt.ArrayLike) -> list[np.ndarray]:
    """Ordered boundary loops of a triangle mesh.

    Each loop follows the faces' own direction along their boundary sides (the surface on the
    left, so the outer rim of a +z grid runs counter-clockwise), starts at its smallest vertex id,
    and the loops are listed by that id. Where two loops touch at one vertex (a bow-tie, which
    :func:`foldgen.surface.checks.check_surface` refuses) the split between them is arbitrary.

    Parameters
    ----------
    faces : (m, 3) int array

    Returns
    -------
    loops : list of (k,) int32 arrays
    """
    faces = np.asarray(faces, dtype=np.int64)
    if len(faces) == 0:
        return []
    _, face_edges = mesh_edges(faces)
    counts = np.bincount(face_edges.ravel())
    on_boundary = counts[face_edges] == 1
    start = faces[on_boundary]
    end = np.roll(faces, -1, axis=1)[on_boundary]
    following: dict[int, list[int]] = {}
    for a, b in zip(start.tolist(), end.tolist()):
        following.setdefault(a, []).append(b)
    loops = []
    for first in sorted(following):
        while following.get(first):
            loop = [first]
            current = following[first].pop()
            while current != first:
                loop.append(current)
                nexts = following.get(current)
                if not nexts:
                    break  # an open chain can only come from a non-manifold mesh
                current = nexts.pop()
            loops.append(np.array(loop, dtype=np.int32))
    return loops


def unique_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group equal rows of a 2-D array (a fast stand-in for ``np.unique(rows, axis=0)``).

    Parameters
    ----------
    rows : (k, c) array

    Returns
    -------
    first : (u,) int64
        Index of the first occurrence of each distinct row, distinct rows in lexicographic order.
    inverse : (k,) int64
        ``rows[first][inverse] == rows``.
    """
    rows = np.asarray(rows)
    k = len(rows)
    if k == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    # lexsort is stable, so the first row of each run is the earliest occurrence.
    order = np.lexsort(rows.T[::-1])
    ordered = rows[order]
    starts = np.ones(k, dtype=bool)
    starts[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    inverse = np.empty(k, dtype=np.int64)
    inverse[order] = np.cumsum(starts) - 1
    return order[starts].astype(np.int64), inverse


def face_components(faces: npt.ArrayLike, face_edges: np.ndarray | None = None
                    ) -> tuple[int, np.ndarray]:
    """Connected components of faces sharing an edge.

    ``face_edges`` (from :func:`mesh_edges`) may be passed to save recomputing it.

    Returns
    -------
    n_components : int
    face_component : (m,) int64 component label of each face, labels in order of first face
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    faces = np.asarray(faces, dtype=np.int64)
    m = len(faces)
    if m == 0:
        return 0, np.zeros(0, dtype=np.int64)
    if face_edges is None:
        _, face_edges = mesh_edges(faces)
    slot_edge = face_edges.ravel()
    slot_face = np.repeat(np.arange(m), 3)
    # Faces joined through an edge node: a bipartite face–edge graph has the same components.
    n_edges = int(slot_edge.max()) + 1
    graph = coo_matrix((np.ones(3 * m), (slot_face, m + slot_edge)), shape=(m + n_edges, m + n_edges))
    _, labels = connected_components(graph, directed=False)
    labels = labels[:m]
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first))
    return len(first), rank[inverse.ravel()].astype(np.int64)
