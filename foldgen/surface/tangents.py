"""Tangent frames in the MikkTSpace convention, and the per-pixel basis maps are baked in.

How the vertex tangents are computed (following MikkTSpace's construction, written here in
numpy rather than by linking the reference C library):

1. per triangle, the direction of increasing u, ``(dv2 e1 - dv1 e2) / det`` with ``e1, e2`` the
   edges from corner 0 and ``det`` the signed UV area; its orientation ``sign(det)`` tells
   whether the chart is mirrored. Triangles with a degenerate UV map (``|det|`` tiny) do not vote;
2. at each corner, that direction projected onto the plane of the corner's vertex normal,
   normalised, weighted by the corner's angle, summed per *split* vertex (one per position, UV
   and chart: xatlas never mixes mirrored and unmirrored triangles in a chart, so a split vertex
   never mixes handedness, which is why MikkTSpace's own grouping reduces to this here);
3. Gram-Schmidt against the vertex normal, normalise; ``w = +1`` where the summed signed UV
   area is positive, ``-1`` on mirrored charts.

The per-pixel basis is MikkTSpace's documented one, and glTF's (``TANGENT.w`` gives the
bitangent sign): with ``vN`` and ``vT`` the barycentric interpolants of the vertex normal and
tangent (not renormalised) and ``vB = w * cross(vN, vT)``, a tangent-space normal ``(x, y, z)``
decodes to ``normalize(x vT + y vB + z vN)``. The bake inverts exactly this map per texel, so a
renderer reading the GLB's NORMAL and TANGENT sees the normals the maps were baked from. The glTF
Sample Viewer normalises ``vT``, ``vB`` and ``vN`` separately before combining them; on a few-
thousand-face LOD that changes the decoded normal by well under a degree (measured in the tests).

+Y of the normal map points along the bitangent, i.e. toward increasing v in the OpenGL UV
convention (up in the image): the "OpenGL" / glTF normal-map convention.
"""
from __future__ import annotations

import numpy as np


def vertex_tangents(positions: np.ndarray, normals: np.ndarray, uv: np.ndarray, faces: np.ndarray
                    ) -> np.ndarray:
    """MikkTSpace-style tangents for a split mesh.

    Parameters
    ----------
    positions : (k, 3) float
    normals : (k, 3) float
        Unit vertex normals.
    uv : (k, 2) float
    faces : (l, 3) int

    Returns
    -------
    (k, 4) float64
        xyz unit tangent orthogonal to the normal, w = ±1 bitangent sign (glTF TANGENT).
    """
    p = np.asarray(positions, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    t = np.asarray(uv, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    e1 = p[f[:, 1]] - p[f[:, 0]]
    e2 = p[f[:, 2]] - p[f[:, 0]]
    d1 = t[f[:, 1]] - t[f[:, 0]]
    d2 = t[f[:, 2]] - t[f[:, 0]]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    tri_t = d2[:, 1:2] * e1 - d1[:, 1:2] * e2
    scale = np.abs(det).max() if len(det) else 0.0
    valid = np.abs(det) > 1e-12 * max(scale, 1e-300)
    tri_t = tri_t * np.sign(det)[:, None]
    tri_t_len = np.linalg.norm(tri_t, axis=1, keepdims=True)
    valid &= tri_t_len[:, 0] > 0
    tri_t = np.where(valid[:, None], tri_t / np.maximum(tri_t_len, 1e-300), 0.0)

    acc = np.zeros_like(p)
    orient = np.zeros(len(p))
    for k in range(3):
        corner = f[:, k]
        a = p[f[:, (k + 1) % 3]] - p[corner]
        b = p[f[:, (k + 2) % 3]] - p[corner]
        cos = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
        angle = np.arccos(np.clip(cos, -1.0, 1.0))
        nk = n[corner]
        proj = tri_t - nk * np.einsum("ij,ij->i", tri_t, nk)[:, None]
        proj /= np.maximum(np.linalg.norm(proj, axis=1, keepdims=True), 1e-300)
        np.add.at(acc, corner, proj * (angle * valid)[:, None])
        np.add.at(orient, corner, det * valid)

    acc -= n * np.einsum("ij,ij->i", acc, n)[:, None]
    length = np.linalg.norm(acc, axis=1)
    bad = length < 1e-12
    if bad.any():
        # No usable UV gradient around this vertex: any tangent orthogonal to the normal will do.
        nb = n[bad]
        axis = np.where(np.abs(nb[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        alt = np.cross(axis, nb)
        acc[bad] = alt
        length[bad] = np.linalg.norm(alt, axis=1)
    out = np.empty((len(p), 4))
    out[:, :3] = acc / np.maximum(length, 1e-300)[:, None]
    out[:, 3] = np.where(orient < 0, -1.0, 1.0)
    return out


def pixel_frames(normals: np.ndarray, tangents: np.ndarray, faces: np.ndarray, face: np.ndarray,
                 bary: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MikkTSpace per-pixel basis at points given by face and barycentrics.

    Parameters
    ----------
    normals : (k, 3) float
    tangents : (k, 4) float
    faces : (l, 3) int
    face : (p,) int
    bary : (p, 3) float

    Returns
    -------
    vT, vB, vN : (p, 3) float64 each
        Interpolated tangent and normal (not renormalised) and ``w * cross(vN, vT)``.
    """
    corners = np.asarray(faces)[face]
    vN = np.einsum("pk,pkj->pj", bary, normals[corners])
    vT = np.einsum("pk,pkj->pj", bary, tangents[corners, :3])
    # The sign is constant on a triangle of a well-formed atlas; take the first corner's.
    w = tangents[corners[:, 0], 3]
    vB = w[:, None] * np.cross(vN, vT)
    return vT, vB, vN


def encode_in_frames(vectors: np.ndarray, vT: np.ndarray, vB: np.ndarray, vN: np.ndarray
                     ) -> np.ndarray:
    """Coefficients (x, y, z) with ``x vT + y vB + z vN = vectors`` (exact 3x3 solve per point)."""
    # Rows of the inverse of [vT vB vN] are the cross products of column pairs over the
    # determinant (Cramer): three times faster than a batched np.linalg.solve.
    v = np.asarray(vectors, dtype=np.float64)
    bn = np.cross(vB, vN)
    det = np.einsum("ij,ij->i", vT, bn)[:, None]
    out = np.empty_like(v)
    out[:, 0] = np.einsum("ij,ij->i", bn, v)
    out[:, 1] = np.einsum("ij,ij->i", np.cross(vN, vT), v)
    out[:, 2] = np.einsum("ij,ij->i", np.cross(vT, vB), v)
    return out / det


def decode_normals(coeff: np.ndarray, vT: np.ndarray, vB: np.ndarray, vN: np.ndarray
                   ) -> np.ndarray:
    """``normalize(x vT + y vB + z vN)``: how a MikkTSpace / glTF renderer reads a normal map."""
    out = coeff[:, 0:1] * vT + coeff[:, 1:2] * vB + coeff[:, 2:3] * vN
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-300)
