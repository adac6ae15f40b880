"""Per-edge growth: the stretch field integrated along each canonical edge (paper §4.1).

Each edge is sampled at K Gauss–Legendre nodes of [0, 1] inside *one* adjacent face (the first
face in face order that holds it), so positions, UVs (from that face's corner UVs -- UV seams need
no special case), normals (vertex normals, linearly interpolated and renormalised) and the UV
Jacobian all come from one consistent place. The edge's growth factor is the quadrature of the
arc-length ratio, ``Σ_j w_j |F_j ê_j|``, with ``ê_j`` the unit edge vector projected to sample
j's tangent plane: exact for factors polynomial of degree ≤ 2K - 1 along the edge.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from foldgen.surface.topology import face_normals_and_areas, mesh_edges


def gauss_legendre_01(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes (k,) and weights (k,) of k-point Gauss–Legendre quadrature on [0, 1] (Σw = 1)."""
    if k < 1:
        raise ValueError(f"need at least one sample per edge, got {k}")
    x, w = np.polynomial.legendre.leggauss(int(k))
    return 0.5 * (x + 1.0), 0.5 * w


@dataclass(frozen=True, eq=False)
class EdgeSamples:
    """Sample points along every canonical edge, flattened edge-major to ``E * K`` rows.

    Attributes
    ----------
    edges : (E, 2) int32
        Canonical edges (``mesh_edges``).
    edge_face : (E,) int64
        The face each edge is sampled in.
    vertex_a, vertex_b : (E,) int64
        The edge's ends in that face's winding; samples run from a (t = 0) to b (t = 1).
    t, weights : (K,) float64
        Quadrature nodes and weights on [0, 1].
    positions, normals, dpdu, dpdv : (E*K, 3) float64
    uv : (E*K, 2) float64 or None
    footprint : (E*K,) float64 or None
        UV length each sample stands for (``|Δuv| / K``), for filtered image lookups.
    edge_vector : (E, 3) float64
        ``p_b - p_a``.
    """

    edges: np.ndarray
    edge_face: np.ndarray
    vertex_a: np.ndarray
    vertex_b: np.ndarray
    t: np.ndarray
    weights: np.ndarray
    positions: np.ndarray
    normals: np.ndarray
    uv: np.ndarray | None
    dpdu: np.ndarray
    dpdv: np.ndarray
    footprint: np.ndarray | None
    edge_vector: np.ndarray

    @property
    def n_samples(self) -> int:
        return len(self.t)

    def interpolate_vertex_values(self, values: npt.ArrayLike) -> np.ndarray:
        """Linear interpolation of per-vertex values (n,) to the samples, (E*K,)."""
        values = np.asarray(values, dtype=np.float64)
        t = self.t[None, :]
        out = (1.0 - t) * values[self.vertex_a][:, None] + t * values[self.vertex_b][:, None]
        return out.ravel()


def sample_edges(vertices: np.ndarray, faces: np.ndarray, corner_uv: np.ndarray | None,
                 vertex_normals: np.ndarray, face_dpdu: np.ndarray, face_dpdv: np.ndarray,
                 samples: int) -> EdgeSamples:
    """Build :class:`EdgeSamples` for a mesh.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    corner_uv : (m, 3, 2) float or None
    vertex_normals : (n, 3) float
        Unit normals (zero rows are replaced by the sampled face's normal).
    face_dpdu, face_dpdv : (m, 3) float
        UV Jacobian per face (:func:`foldgen.expansion.directions.face_uv_jacobians`).
    samples : int
        K, points per edge.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    edges, face_edges = mesh_edges(f)
    # First corner (in face order) of each edge: reversed assignment lets the first one win.
    first = np.empty(len(edges), dtype=np.int64)
    first[face_edges.ravel()[::-1]] = np.arange(face_edges.size - 1, -1, -1)
    edge_face, corner = first // 3, first % 3
    a = f[edge_face, corner]
    b = f[edge_face, (corner + 1) % 3]
    t, w = gauss_legendre_01(samples)
    tt = t[None, :, None]
    positions = ((1.0 - tt) * v[a][:, None] + tt * v[b][:, None]).reshape(-1, 3)
    normals = (1.0 - tt) * vertex_normals[a][:, None] + tt * vertex_normals[b][:, None]
    normals = normals.reshape(-1, 3)
    norm = np.linalg.norm(normals, axis=1)
    face_n, _ = face_normals_and_areas(v, f)
    fallback = np.repeat(face_n[edge_face], len(t), axis=0)
    ok = norm > 1e-12
    normals = np.where(ok[:, None], normals / np.where(ok, norm, 1.0)[:, None], fallback)
    uv = footprint = None
    if corner_uv is not None:
        cuv = np.asarray(corner_uv, dtype=np.float64)
        uv_a, uv_b = cuv[edge_face, corner], cuv[edge_face, (corner + 1) % 3]
        uv = ((1.0 - tt) * uv_a[:, None] + tt * uv_b[:, None]).reshape(-1, 2)
        footprint = np.repeat(np.linalg.norm(uv_b - uv_a, axis=1) / len(t), len(t))
    return EdgeSamples(
        edges=edges, edge_face=edge_face, vertex_a=a, vertex_b=b, t=t, weights=w,
        positions=positions, normals=normals, uv=uv,
        dpdu=np.repeat(np.asarray(face_dpdu, dtype=np.float64)[edge_face], len(t), axis=0),
        dpdv=np.repeat(np.asarray(face_dpdv, dtype=np.float64)[edge_face], len(t), axis=0),
        footprint=footprint, edge_vector=v[b] - v[a])


def integrate_edge_growth(samples: EdgeSamples, operators: np.ndarray) -> np.ndarray:
    """Growth factor of every edge: ``Σ_j w_j |F_j ê_j|``.

    Parameters
    ----------
    samples : EdgeSamples
    operators : (E*K, 3, 3) float
        Composed stretch operator at each sample.

    Returns
    -------
    (E,) float64
    """
    k = samples.n_samples
    e = np.repeat(samples.edge_vector, k, axis=0)
    n = samples.normals
    e = e - n * np.sum(e * n, axis=1, keepdims=True)
    length = np.linalg.norm(e, axis=1, keepdims=True)
    e = e / np.where(length > 0, length, 1.0)
    stretched = np.linalg.norm(np.einsum("sij,sj->si", operators, e), axis=1)
    return stretched.reshape(-1, k) @ samples.weights
