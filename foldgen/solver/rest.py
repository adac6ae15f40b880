"""Rest model: the virtual rest state of the surface (paper §4.3, "State").

The rest state is given by one rest length per canonical edge. It need not be realisable as a
surface in space: each triangle is built alone in its own 2D frame from its three rest lengths.
Everything here depends on rest lengths and on the base surface only, never on the current
positions, so the solver builds it once per stage (and again after plasticity).
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

from foldgen.errors import MeshError
from foldgen.surface.topology import mesh_edges

# Smallest height of a repaired rest triangle, relative to its longest edge: a triangle whose
# lengths break the triangle inequality is widened to this height instead of being flattened.
_MIN_REPAIRED_HEIGHT = 0.05


def _rest_triangles(face_length):
    """2D rest triangles from edge lengths (l01, l12, l20), repairing inequality violations.

    Returns corner positions (m, 3, 2) and the number of repaired triangles.
    """
    l01, l12, l20 = face_length[:, 0].copy(), face_length[:, 1].copy(), face_length[:, 2].copy()
    x = (l01**2 + l20**2 - l12**2) / (2.0 * l01)
    y2 = l20**2 - x**2
    longest = face_length.max(axis=1)
    min_h = _MIN_REPAIRED_HEIGHT * longest
    bad = y2 < min_h**2
    # Keep the repaired corner's abscissa inside the base edge's span, then lift it to min_h:
    # the nearest well-shaped triangle to a degenerate length triple.
    x = np.where(bad, np.clip(x, 0.0, l01), x)
    y = np.sqrt(np.where(bad, min_h**2, y2))
    corner = np.zeros((len(face_length), 3, 2))
    corner[:, 1, 0] = l01
    corner[:, 2, 0] = x
    corner[:, 2, 1] = y
    return corner, int(bad.sum())


def shape_gradients(corner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradients of the three linear basis functions in each 2D rest triangle.

    Parameters
    ----------
    corner : (m, 3, 2) float64
        Rest corner positions.

    Returns
    -------
    grad : (m, 3, 2) float64
        ``grad[f, j]`` is ∇φ_j; the deformation gradient is ``F = Σ_j x_j ⊗ grad[f, j]``.
    area : (m,) float64
    """
    d1 = corner[:, 1] - corner[:, 0]
    d2 = corner[:, 2] - corner[:, 0]
    det = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    inv = np.empty((len(corner), 2, 2))
    inv[:, 0, 0] = d2[:, 1] / det
    inv[:, 0, 1] = -d2[:, 0] / det
    inv[:, 1, 0] = -d1[:, 1] / det
    inv[:, 1, 1] = d1[:, 0] / det
    grad = np.empty((len(corner), 3, 2))
    grad[:, 1] = inv[:, 0]
    grad[:, 2] = inv[:, 1]
    grad[:, 0] = -(inv[:, 0] + inv[:, 1])
    return grad, 0.5 * np.abs(det)


def boundary_neighbours(faces: np.ndarray, n_vertices: int,
                        topology: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """For each boundary vertex, its two neighbours along the boundary (else -1), (n, 2) int64.

    Vertices where more than two boundary edges meet (bow-ties) keep the first two found, in
    the order of ``boundary_edges(faces)`` (each edge (a, b) gives a its neighbour b, then b
    its neighbour a). ``topology``: ``mesh_edges(faces)`` when the caller has it (it is not
    computed again).
    """
    edges, face_edges = mesh_edges(faces) if topology is None else topology
    counts = np.bincount(np.asarray(face_edges).ravel(), minlength=len(edges))
    bedges = np.asarray(edges)[counts == 1].astype(np.int64)
    nbr = np.full((n_vertices, 2), -1, dtype=np.int64)
    if len(bedges) == 0:
        return nbr
    # the directed pairs in the order the edges list them: (a, b), (b, a), (a', b'), ...
    src = bedges.ravel()
    dst = bedges[:, ::-1].ravel()
    order = np.argsort(src, kind="stable")
    src, dst = src[order], dst[order]
    first = np.ones(len(src), dtype=bool)
    first[1:] = src[1:] != src[:-1]
    start = np.flatnonzero(first)
    rank = np.arange(len(src)) - np.repeat(start, np.diff(np.append(start, len(src))))
    keep = rank < 2
    nbr[src[keep], rank[keep]] = dst[keep]
    return nbr


def vertex_adjacency(edges: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR one-ring adjacency (indptr (n+1,), indices) from canonical edges."""
    both = np.concatenate([edges, edges[:, ::-1]]).astype(np.int64)
    # every directed pair is distinct, so sorting the packed key (a, b) → a·n + b orders them
    # exactly as a lexsort by (a, b) does, ~3× faster
    order = np.argsort(both[:, 0] * n_vertices + both[:, 1])
    both = both[order]
    indptr = np.zeros(n_vertices + 1, dtype=np.int64)
    indptr[1:] = np.bincount(both[:, 0], minlength=n_vertices)
    return np.cumsum(indptr), both[:, 1].copy()


class RestModel:
    """Precomputed rest state of a triangle mesh.

    Parameters
    ----------
    vertices : (n, 3) float64
        Base surface; gives the reference mean curvature κ0 and the oriented normals.
    faces : (m, 3) int
    edge_rest_length : (E,) float64
        Rest length of each canonical edge (order of ``mesh_edges``).

    Attributes
    ----------
    faces (m,3) int32, edges (E,2) int32, face_edges (m,3) int32, edge_rest_length (E,),
    tri_rest_corner (m,3,2), tri_shape_gradient (m,3,2), tri_rest_area (m,),
    vertex_rest_area (n,) (mixed Voronoi area of the rest triangles), vertex_boundary (n,) bool,
    vertex_boundary_neighbour (n,2) int64, vertex_normal0 (n,3), vertex_kappa0 (n,),
    n_repaired (int, triangles whose rest lengths broke the triangle inequality),
    mean_rest_edge_length (float).
    """

    def __init__(self, vertices: npt.ArrayLike, faces: npt.ArrayLike,
                 edge_rest_length: npt.ArrayLike, *, _topology: tuple | None = None) -> None:
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise MeshError(f"vertices must have shape (n, 3); received {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise MeshError(f"faces must have shape (m, 3) with m > 0; received {faces.shape}")
        if not np.isfinite(vertices).all():
            raise MeshError("vertices contain NaN or infinite coordinates")
        n = len(vertices)
        if faces.min() < 0 or faces.max() >= n:
            raise MeshError(f"faces index vertices outside 0..{n - 1}: "
                            f"range {faces.min()}..{faces.max()}")
        self.faces = faces.astype(np.int32)
        if _topology is None:
            edges, face_edges = mesh_edges(self.faces)
            nbr = boundary_neighbours(self.faces, n, (edges, face_edges))
            adj = vertex_adjacency(edges, n)
        else:
            edges, face_edges, nbr, adj = _topology
        self.edges, self.face_edges = edges, face_edges
        self.vertex_boundary_neighbour = nbr
        self.vertex_boundary = nbr[:, 0] >= 0
        self.adjacency = adj
        rest = np.asarray(edge_rest_length, dtype=np.float64)
        if rest.shape != (len(edges),):
            raise MeshError(f"edge_rest_length must have shape ({len(edges)},) in canonical "
                            f"edge order; received {rest.shape}")
        if not (np.isfinite(rest).all() and (rest > 0).all()):
            raise MeshError("edge_rest_length must be finite and > 0; "
                            f"received min {rest.min()!r}")
        self.edge_rest_length = rest.copy()
        self.base_vertices = vertices
        corner, self.n_repaired = _rest_triangles(rest[face_edges])
        self.tri_rest_corner = corner
        self.tri_shape_gradient, self.tri_rest_area = shape_gradients(corner)
        from foldgen.solver.forces import mixed_vertex_area

        corner_area = mixed_vertex_area(corner)
        area = np.zeros(n)
        for k in range(3):
            area += np.bincount(self.faces[:, k], weights=corner_area[:, k], minlength=n)
        self.vertex_rest_area = area
        self.mean_rest_edge_length = float(rest.mean())
        if _topology is None:
            from foldgen.solver.forces import mean_curvature

            # mean_curvature's normals are topology.vertex_normals bit for bit (the same
            # area-weighted sums, divided alike): one pass for both
            self.vertex_kappa0, self.vertex_normal0, _ = mean_curvature(vertices, self.faces, nbr)

    def with_rest_lengths(self, edge_rest_length: npt.ArrayLike) -> RestModel:
        """Same mesh and base surface with new rest lengths (staging, plasticity)."""
        other = RestModel(self.base_vertices, self.faces, edge_rest_length,
                          _topology=(self.edges, self.face_edges,
                                     self.vertex_boundary_neighbour, self.adjacency))
        other.vertex_normal0 = self.vertex_normal0
        other.vertex_kappa0 = self.vertex_kappa0
        return other


def build_rest_model(vertices: npt.ArrayLike, faces: npt.ArrayLike,
                     edge_rest_length: npt.ArrayLike) -> RestModel:
    """One-shot :class:`RestModel` (see its docstring)."""
    return RestModel(vertices, faces, edge_rest_length)
