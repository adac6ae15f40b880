"""Level of detail: a simplified copy of the folded surface that keeps its outline and pins.

We use fast-simplification (Forstmann's quadric-error decimation). Its rules already keep the
open boundary *topologically*: a vertex flagged "border" only collapses with another border vertex,
and the merged vertex lands on one of the two end points or their midpoint. Two things it does not
keep, and how we keep them:

* *the outline's shape.* Repeated midpoint merges drift inward (by up to 1 cm on a folded 1 m
  sheet decimated to 2k faces) and cut corners. After simplifying, every LOD outline vertex is
  moved to the closest point of the high-res outline, and the LOD outline vertex nearest to each
  corner (turning in the tangent plane by more than ``corner_angle``) is moved onto the corner.
  ``preserve_border=True`` would keep the outline exactly, but it keeps *every* outline vertex and
  fills a 2k-face LOD of a 200x200 sheet with 800 slivers.
* *pinned vertices.* Border flags are computed once, before the first collapse, from each
  vertex's triangle fan: a neighbour seen in only one triangle of the fan is marked border. A
  triangle ``(p, d1, d2)`` hung off a pinned interior vertex ``p`` (two new vertices off the
  surface) therefore marks ``p`` border. It collapses away at zero cost in the first sweep (its
  plane contains ``p``, so the merged vertex sits exactly at ``p``) and ``p`` stays a border vertex
  among interior neighbours, which the border rule never lets collapse: ``p`` survives at its
  exact position. Two *adjacent* pins are both border, so they may merge with each other (onto one
  of them or their midpoint): a pinned patch keeps its extent, not all its vertices.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from foldgen.errors import MeshError
from foldgen.io.arrays import check_mesh  # noqa: F401  (re-export: moved in #14)
from foldgen.surface.topology import face_normals_and_areas, mesh_edges, vertex_normals


@dataclass(frozen=True, eq=False)
class Lod:
    """A simplified surface.

    Attributes
    ----------
    vertices : (k, 3) float64
    faces : (l, 3) int32
    frozen_count : int
        How many pinned interior vertices were frozen; an isolated one is a vertex of the LOD at
        its exact input position.
    target_faces : int
        The face count asked for; ``len(faces)`` can exceed it where frozen vertices or the
        simplifier's own limits (high-valence poles) stop it short.
    """

    vertices: np.ndarray
    faces: np.ndarray
    frozen_count: int
    target_faces: int


def boundary_corners(vertices: np.ndarray, faces: np.ndarray, corner_angle: float = 30.0
                     ) -> np.ndarray:
    """Boundary vertices where the outline turns by more than ``corner_angle`` degrees.

    Returns
    -------
    (n,) bool
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    edges, face_edges = mesh_edges(f)
    counts = np.bincount(face_edges.ravel(), minlength=len(edges))
    # Directed boundary half-edges, oriented by their face: a -> b.
    half_a = f.ravel()
    half_b = np.roll(f, -1, axis=1).ravel()
    on_boundary = counts[face_edges.ravel()] == 1
    a, b = half_a[on_boundary], half_b[on_boundary]
    corner = np.zeros(len(v), dtype=bool)
    if len(a) == 0:
        return corner
    nxt = np.full(len(v), -1, dtype=np.int64)
    prv = np.full(len(v), -1, dtype=np.int64)
    nxt[a] = b
    prv[b] = a
    # A vertex where the outline touches itself (several outgoing boundary edges) is a corner.
    pinch = np.bincount(a, minlength=len(v)) > 1
    ok = (nxt >= 0) & (prv >= 0)
    idx = np.nonzero(ok)[0]
    # Measure the turn in the tangent plane: a wavy outline on a folded sheet bends along the
    # normal at every fold without being a corner of the sheet.
    normal = vertex_normals(v, f)[idx]
    d_in = v[idx] - v[prv[idx]]
    d_out = v[nxt[idx]] - v[idx]
    d_in -= normal * np.einsum("ij,ij->i", d_in, normal)[:, None]
    d_out -= normal * np.einsum("ij,ij->i", d_out, normal)[:, None]
    cos = np.einsum("ij,ij->i", d_in, d_out) / np.maximum(
        np.linalg.norm(d_in, axis=1) * np.linalg.norm(d_out, axis=1), 1e-300
    )
    corner[idx] = cos < np.cos(np.radians(corner_angle))
    corner |= pinch
    return corner


def simplify(vertices: npt.ArrayLike, faces: npt.ArrayLike, target_faces: int, *,
             fixed_mask: np.ndarray | None = None, corner_angle: float = 30.0,
             aggressiveness: float = 7.0) -> Lod:
    """Simplify a triangle mesh to about ``target_faces`` faces, keeping outline and pins.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    target_faces : int
        Wanted face count (``>= 4``). At or above ``m`` the mesh is returned as it is.
    fixed_mask : (n,) bool, optional
        Pinned vertices: interior ones are kept at their exact position (adjacent pins may merge
        with each other); pinned outline vertices stay on the outline like all outline vertices.
    corner_angle : float
        Outline vertices turning by more than this (degrees) are kept.
    aggressiveness : float
        fast-simplification's ``agg`` (higher is faster and cruder).

    Returns
    -------
    Lod
    """
    import fast_simplification

    v, f = check_mesh(vertices, faces)
    target = int(target_faces)
    if target < 4:
        raise MeshError(f"bake: lod_faces must be an integer >= 4; got {target_faces!r}")
    if fixed_mask is not None:
        fixed_mask = np.asarray(fixed_mask, dtype=bool)
        if fixed_mask.shape != (len(v),):
            raise MeshError(
                f"bake: fixed_mask must have one entry per vertex ({len(v)}); got shape {fixed_mask.shape}"
            )
    if target >= len(f):
        return Lod(v.copy(), f.copy(), 0, target)

    edges, face_edges = mesh_edges(f)
    counts = np.bincount(face_edges.ravel(), minlength=len(edges))
    outline = edges[counts == 1]
    boundary = np.zeros(len(v), dtype=bool)
    boundary[outline.ravel()] = True
    frozen = np.zeros(len(v), dtype=bool) if fixed_mask is None else fixed_mask & ~boundary
    frozen_idx = np.nonzero(frozen)[0]

    normal = vertex_normals(v, f)[frozen_idx]
    axis = np.where(np.abs(normal[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    tangent = np.cross(normal, axis)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-300)
    _, area = face_normals_and_areas(v, f)
    reach = np.sqrt(area.mean()) * 4.0  # off the surface: merging a pin *into* a helper costs a lot
    d1 = v[frozen_idx] + reach * normal
    d2 = v[frozen_idx] + reach * tangent
    k = len(frozen_idx)
    all_v = np.concatenate([v, d1, d2])
    extra = np.stack([frozen_idx, len(v) + np.arange(k), len(v) + k + np.arange(k)], axis=1)
    all_f = np.concatenate([f, extra]).astype(np.int32)

    out_v, out_f = fast_simplification.simplify(
        all_v, all_f, target_count=min(target + k, len(all_f) - 1), agg=float(aggressiveness)
    )
    out_v = np.array(out_v, dtype=np.float64)
    out_f = np.asarray(out_f, dtype=np.int64).reshape(-1, 3)
    helper = {row.tobytes() for row in np.concatenate([d1, d2])}
    is_helper = np.fromiter((row.tobytes() in helper for row in out_v), dtype=bool, count=len(out_v))
    keep_face = ~is_helper[out_f].any(axis=1)
    a, b, c = out_f[:, 0], out_f[:, 1], out_f[:, 2]
    keep_face &= (a != b) & (b != c) & (a != c)
    out_f = out_f[keep_face]
    used = np.zeros(len(out_v), dtype=bool)
    used[out_f.ravel()] = True
    remap = np.cumsum(used) - 1
    out_v = out_v[used]
    out_f = remap[out_f].astype(np.int32)
    if len(outline):
        _snap_outline(out_v, out_f, v[outline[:, 0]], v[outline[:, 1]], v[boundary_corners(v, f, corner_angle)])
    return Lod(out_v, out_f, int(k), target)


def _closest_on_segments(points, seg_a, seg_b, candidates=8):
    """Closest point to each point on a set of segments (exact among the nearest candidates)."""
    from scipy.spatial import cKDTree

    mid = 0.5 * (seg_a + seg_b)
    kk = min(candidates, len(mid))
    _, near = cKDTree(mid).query(points, k=kk)
    near = near.reshape(len(points), kk)
    a, b = seg_a[near], seg_b[near]
    ab = b - a
    t = np.einsum("pkj,pkj->pk", points[:, None] - a, ab) / np.maximum(np.einsum("pkj,pkj->pk", ab, ab), 1e-300)
    q = a + np.clip(t, 0.0, 1.0)[..., None] * ab
    d = np.linalg.norm(q - points[:, None], axis=2)
    return q[np.arange(len(points)), d.argmin(axis=1)]


def _snap_outline(lod_v, lod_f, seg_a, seg_b, corner_points):
    """Move LOD outline vertices onto the high-res outline, and one onto each corner (in place)."""
    from scipy.spatial import cKDTree

    edges, face_edges = mesh_edges(lod_f)
    counts = np.bincount(face_edges.ravel(), minlength=len(edges))
    ring = np.unique(edges[counts == 1])
    if len(ring) == 0:
        return
    lod_v[ring] = _closest_on_segments(lod_v[ring], seg_a, seg_b)
    if len(corner_points):
        _, nearest = cKDTree(lod_v[ring]).query(corner_points)
        lod_v[ring[nearest]] = corner_points
