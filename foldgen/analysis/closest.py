"""Closest points on triangle meshes: one vectorised kernel, two searches over it.

* :func:`closest_points_on_triangles`: the closest point of a triangle to a point (Ericson's
  Voronoi regions, *Real-Time Collision Detection* 5.1.5), over any leading shape.
* :func:`closest_point_distances`: distance from points to a mesh (bake fidelity:
  :func:`foldgen.analysis.fidelity.surface_fidelity`).
* :func:`project_onto_base`: closest point, face and signed distance on a base mesh (the
  robustness benchmark's world-frame measures).

Both searches are exact among the few triangles whose centroids are nearest (a k-d tree over
the centroids): approximate where a large triangle's centroid is far from its nearest part.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from foldgen.surface.topology import face_normals_and_areas

__all__ = ["closest_points_on_triangles", "closest_point_distances", "project_onto_base"]


def closest_points_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
                                ) -> np.ndarray:
    """Closest point of each triangle (a, b, c) to each point p.

    Parameters
    ----------
    p, a, b, c : (..., 3) float arrays
        Points and triangle corners; shapes broadcast against each other (``p`` of shape
        (n, 1, 3) against corners (n, k, 3) tests k triangles per point).

    Returns
    -------
    (..., 3) float64 array
        The closest points, of the broadcast shape.

    Notes
    -----
    Degenerate triangles (zero area) do not divide by zero: the face-interior branch then uses
    a denominator of 1e-300, and the edge and vertex regions still give a point of the triangle.
    """
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    denom = np.where(np.abs(denom) < 1e-300, 1e-300, denom)
    v_ = vb / denom
    w_ = vc / denom
    out = a + ab * v_[..., None] + ac * w_[..., None]                  # inside the face
    # edge regions (a zero denominator only where the region needs t = 0: guarded, not nan)
    t_ab = np.clip(d1 / _nonzero(d1 - d3), 0, 1)
    t_ac = np.clip(d2 / _nonzero(d2 - d6), 0, 1)
    t_bc = np.clip((d4 - d3) / _nonzero((d4 - d3) + (d5 - d6)), 0, 1)
    e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    e_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    out = np.where(e_ab[..., None], a + ab * t_ab[..., None], out)
    out = np.where(e_ac[..., None], a + ac * t_ac[..., None], out)
    out = np.where(e_bc[..., None], b + (c - b) * t_bc[..., None], out)
    # vertex regions
    out = np.where(((d1 <= 0) & (d2 <= 0))[..., None], a, out)
    out = np.where(((d3 >= 0) & (d4 <= d3))[..., None], b, out)
    out = np.where(((d6 >= 0) & (d5 <= d6))[..., None], c, out)
    return out


def closest_point_distances(points: npt.ArrayLike, vertices: npt.ArrayLike, faces: npt.ArrayLike,
                            candidates: int = 16) -> np.ndarray:
    """Distance from each point to a triangle mesh.

    Parameters
    ----------
    points : (n, 3) float array
    vertices : (v, 3) float array
    faces : (m, 3) int array
    candidates : int
        Triangles tested per point: those whose centroids are nearest.

    Returns
    -------
    (n,) float64 array
        Exact among the ``candidates`` triangles (an upper bound of the distance to the mesh).
    """
    p = np.asarray(points, dtype=np.float64)
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    near = _candidate_faces(v[f], p, candidates)
    q = p[:, None, :]
    out = closest_points_on_triangles(q, *(v[f[near, i]] for i in range(3)))
    return np.linalg.norm(out - q, axis=2).min(axis=1)


def project_onto_base(base_vertices: npt.ArrayLike, faces: npt.ArrayLike, points: npt.ArrayLike,
                      *, candidates: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest points on the base triangles (among the ``candidates`` nearest centroids).

    Parameters
    ----------
    base_vertices : (v, 3) float array
    faces : (m, 3) int array
    points : (n, 3) float array
    candidates : int
        Triangles tested per point: those whose centroids are nearest.

    Returns
    -------
    closest : (n, 3) float64
    face : (n,) int
        The triangle ``closest`` lies on (the first nearest among ties).
    signed : (n,) float64
        Distance from that point along the face's unit normal.
    """
    v = np.asarray(base_vertices, float)
    f = np.asarray(faces)
    p = np.asarray(points, float)
    tri = v[f]
    idx = _candidate_faces(tri, p, candidates)
    k = idx.shape[1]
    best_d = np.full(len(p), np.inf)
    best_q = np.zeros_like(p)
    best_f = np.zeros(len(p), int)
    for j in range(k):
        t = tri[idx[:, j]]
        q = closest_points_on_triangles(p, t[:, 0], t[:, 1], t[:, 2])
        dist = np.linalg.norm(p - q, axis=1)
        better = dist < best_d
        best_d[better], best_q[better], best_f[better] = dist[better], q[better], idx[better, j]
    normal = face_normals_and_areas(v, f)[0][best_f]
    signed = np.einsum("ij,ij->i", p - best_q, normal)
    return best_q, best_f, signed


def _candidate_faces(tri: np.ndarray, points: np.ndarray, candidates: int) -> np.ndarray:
    """(n, k) indices of the ``k = min(candidates, m)`` triangles (m, 3, 3) whose centroids are
    nearest each point: the candidates both closest-point searches test exactly."""
    k = min(candidates, len(tri))
    _, idx = cKDTree(tri.mean(axis=1)).query(points, k=k)
    return np.asarray(idx).reshape(len(points), k)


def _dot(x, y):
    return np.einsum("...j,...j->...", x, y)


def _nonzero(x):
    return np.where(x == 0, 1e-300, x)
