"""A self-contact layer that sleeps while a flat sheet cannot touch itself (#15, #12).

The layer's Verlet lists are rebuilt whenever a vertex has moved a quarter of its thickness,
and on a sheet where nothing is near that is most of the work: the demo (recipes/tarp.toml,
a ×1.5 tarp that "auto" turns contact on for) spent 3.2 of its solve's 6.0 CPU-s listing
pairs and listed none (docs/benchmarks.md, "A sleeping contact layer").

A sheet in one piece (connected, no bow-tie vertex) whose base is a plane cannot cross itself
while it is a *graph* over that plane: every face's normal on the plane normal's side (each
triangle's projection keeps its orientation) and the projected boundary a set of simple,
disjoint loops. Then the projection is one to one
(the number of surface points over a point of the plane is the winding number of the
projected boundary there, which such loops keep at 0 or 1), so no two points of the surface
are at one place. While that holds the layer sleeps: no pair lists, no forces, an infinite gap
(so the step cap is the level's static one, which stays: a sleeping layer gives the same
steps as a waking one that lists nothing, bit for bit).

It wakes for good, at a state that is still a graph:
- at an evaluation whose positions are not (the first of a stage, an L-BFGS relaxation);
- when a FIRE step would leave the graphs (problem.StageProblem.after_step): the step is taken
  back to the positions of the last evaluation, which passed, the velocities are zeroed (as
  at a FIRE restart), and the layer lists its pairs there.
So a crossing is never made while it sleeps, nor carried into its waking.

Two more conditions only keep the sleeping solve close to a waking one (they are not needed
for the guarantee): the layer wakes where two faces sharing an edge bend by more than
WAKE_DIHEDRAL_DEG (the contact of the two-ring engages in creases sharper than that,
self_contact.EXCLUDE_RING) or a face leans more than WAKE_TILT_DEG from the plane.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

from foldgen.surface.manifold import nonmanifold_vertices
from foldgen.surface.topology import face_components, mesh_edges

# Whether a layer on a planar base may sleep (False: awake from its first evaluation, as
# before, bit for bit).
DORMANT = True
# A base is a plane when every vertex lies within this fraction of its extent of the plane
# through the centroid along the smallest principal axis.
PLANE_TOLERANCE = 1e-9
# Wake where two faces sharing an edge meet at more than this angle between their normals
# (a flat sheet's two-ring triangles come within the layer's reach only past ~135°).
WAKE_DIHEDRAL_DEG = 90.0
# Wake where a face leans further than this from the plane: the layer then lists its pairs
# where it is, still a graph (past 90° a step is taken back first).
WAKE_TILT_DEG = 80.0


def base_plane(vertices: npt.ArrayLike, faces: npt.ArrayLike) -> np.ndarray | None:
    """The unit normal (3,) of the plane of ``vertices`` (n,3), on the side every face of
    ``faces`` (m,3) faces, or None where the base is not a plane or its faces are not all
    oriented to one side of it."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(v) < 3 or len(f) == 0:
        return None
    centred = v - v.mean(axis=0)
    extent = float(np.ptp(v, axis=0).max())
    if extent <= 0.0:
        return None
    normal = np.linalg.svd(centred, full_matrices=False)[2][-1]
    if np.abs(centred @ normal).max() > PLANE_TOLERANCE * extent:
        return None
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    side = cross @ normal
    if np.all(side < 0.0):
        normal = -normal
    elif not np.all(side > 0.0):
        return None
    return np.ascontiguousarray(normal)


@njit(cache=True, fastmath=False, inline="always")
def _face_normal(x, faces, t):
    """The unnormalised normal (cross product of two edges) of face ``t``."""
    a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
    u0, u1, u2 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
    w0, w1, w2 = x[c, 0] - x[a, 0], x[c, 1] - x[a, 1], x[c, 2] - x[a, 2]
    return u1 * w2 - u2 * w1, u2 * w0 - u0 * w2, u0 * w1 - u1 * w0


@njit(cache=True, fastmath=False)
def _least_lean(x, faces, normal):
    """The smallest cosine between a face's normal and ``normal`` (−1 at once where a face
    is on the far side or has no area): one pass serves both the graph test and the tilt."""
    least = 1.0
    for t in range(faces.shape[0]):
        n0, n1, n2 = _face_normal(x, faces, t)
        along = n0 * normal[0] + n1 * normal[1] + n2 * normal[2]
        if not along > 0.0:
            return -1.0
        least = min(least, along / np.sqrt(n0 * n0 + n1 * n1 + n2 * n2))
    return least


@njit(cache=True, fastmath=False)
def _faces_ok(x, faces, normal, cos_tilt):
    """Whether every face's normal is within the tilt of ``normal`` (on its side)."""
    lean = _least_lean(x, faces, normal)
    return lean > 0.0 and lean >= cos_tilt


@njit(cache=True, fastmath=False)
def _bends_ok(x, faces, pairs, cos_bend):
    """Whether the normals of the faces of every row of ``pairs`` (P,2) are at most the bend
    angle apart."""
    for q in range(pairs.shape[0]):
        a0, a1, a2 = _face_normal(x, faces, pairs[q, 0])
        b0, b1, b2 = _face_normal(x, faces, pairs[q, 1])
        dot = a0 * b0 + a1 * b1 + a2 * b2
        size = np.sqrt((a0 * a0 + a1 * a1 + a2 * a2) * (b0 * b0 + b1 * b1 + b2 * b2))
        if not dot >= cos_bend * size:
            return False
    return True


@njit(cache=True, fastmath=False, inline="always")
def _orient(ax, ay, bx, by, cx, cy):
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit(cache=True, fastmath=False, inline="always")
def _on_segment(ax, ay, bx, by, cx, cy):
    """Whether c, collinear with a–b, lies on the closed segment a–b."""
    return min(ax, bx) <= cx <= max(ax, bx) and min(ay, by) <= cy <= max(ay, by)


@njit(cache=True, fastmath=False)
def _segments_meet(p, a, b, c, d):
    """Whether the closed 2-D segments p[a]–p[b] and p[c]–p[d] share a point."""
    o1 = _orient(p[a, 0], p[a, 1], p[b, 0], p[b, 1], p[c, 0], p[c, 1])
    o2 = _orient(p[a, 0], p[a, 1], p[b, 0], p[b, 1], p[d, 0], p[d, 1])
    o3 = _orient(p[c, 0], p[c, 1], p[d, 0], p[d, 1], p[a, 0], p[a, 1])
    o4 = _orient(p[c, 0], p[c, 1], p[d, 0], p[d, 1], p[b, 0], p[b, 1])
    if ((o1 > 0.0 and o2 < 0.0) or (o1 < 0.0 and o2 > 0.0)) and \
            ((o3 > 0.0 and o4 < 0.0) or (o3 < 0.0 and o4 > 0.0)):
        return True
    if o1 == 0.0 and _on_segment(p[a, 0], p[a, 1], p[b, 0], p[b, 1], p[c, 0], p[c, 1]):
        return True
    if o2 == 0.0 and _on_segment(p[a, 0], p[a, 1], p[b, 0], p[b, 1], p[d, 0], p[d, 1]):
        return True
    if o3 == 0.0 and _on_segment(p[c, 0], p[c, 1], p[d, 0], p[d, 1], p[a, 0], p[a, 1]):
        return True
    if o4 == 0.0 and _on_segment(p[c, 0], p[c, 1], p[d, 0], p[d, 1], p[b, 0], p[b, 1]):
        return True
    return False


@njit(cache=True, fastmath=False)
def _boundary_simple(x, bedges, e1, e2):
    """Whether the boundary edges ``bedges`` (B,2), projected on the axes ``e1``, ``e2``
    (3,), meet only where they share a vertex (the loops simple and disjoint): a sweep over
    the projected boxes sorted by their lower x."""
    nb = bedges.shape[0]
    p = np.empty((x.shape[0], 2))          # only the boundary's rows are written and read
    for q in range(nb):
        for s in range(2):
            v = bedges[q, s]
            p[v, 0] = x[v, 0] * e1[0] + x[v, 1] * e1[1] + x[v, 2] * e1[2]
            p[v, 1] = x[v, 0] * e2[0] + x[v, 1] * e2[1] + x[v, 2] * e2[2]
    lo = np.empty(nb)
    for q in range(nb):
        lo[q] = min(p[bedges[q, 0], 0], p[bedges[q, 1], 0])
    order = np.argsort(lo)
    for i in range(nb):
        q = order[i]
        a, b = bedges[q, 0], bedges[q, 1]
        hx = max(p[a, 0], p[b, 0])
        ly, hy = min(p[a, 1], p[b, 1]), max(p[a, 1], p[b, 1])
        for j in range(i + 1, nb):
            r = order[j]
            if lo[r] > hx:
                break
            c, d = bedges[r, 0], bedges[r, 1]
            if c == a or c == b or d == a or d == b:
                continue
            if min(p[c, 1], p[d, 1]) > hy or max(p[c, 1], p[d, 1]) < ly:
                continue
            if _segments_meet(p, a, b, c, d):
                return False
    return True


class SheetGuard:
    """Precomputed state of the sleeping layer's test on one planar mesh (module docstring).

    Parameters
    ----------
    faces : (m,3) int
    normal : (3,) float64
        The base plane's unit normal (:func:`base_plane`), on the faces' side.
    """

    def __init__(self, faces: npt.ArrayLike, normal: np.ndarray) -> None:
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        self.normal = np.ascontiguousarray(normal, dtype=np.float64)
        helper = np.eye(3)[int(np.argmin(np.abs(self.normal)))]
        e1 = np.cross(self.normal, helper)
        self.e1 = np.ascontiguousarray(e1 / np.linalg.norm(e1))
        self.e2 = np.ascontiguousarray(np.cross(self.normal, self.e1))
        edges, face_edges = mesh_edges(self.faces)
        count = np.bincount(face_edges.ravel(), minlength=len(edges))
        order = np.argsort(face_edges.ravel(), kind="stable")
        owner = order // 3                  # the face of each entry, in edge order
        starts = np.r_[0, np.cumsum(count)[:-1]]
        inner = np.flatnonzero(count == 2)
        self.face_pairs = np.ascontiguousarray(
            np.stack([owner[starts[inner]], owner[starts[inner] + 1]], axis=1), dtype=np.int64)
        self.boundary_edges = np.ascontiguousarray(edges[count == 1], dtype=np.int64)
        self.cos_tilt = float(np.cos(np.radians(WAKE_TILT_DEG)))
        self.cos_bend = float(np.cos(np.radians(WAKE_DIHEDRAL_DEG)))
        # the last positions that passed (StageProblem.after_step tests the positions the
        # next evaluation is at: the evaluation does not test them again)
        self._passed: np.ndarray | None = None
        self.tests = 0

    def state(self, x: np.ndarray) -> str:
        """What the layer does at positions ``x`` (n,3): "sleep" (the sheet a graph over its
        plane within the tilt and bend limits), "wake" (a graph, past a limit: it may wake
        where it is, nothing crosses) or "back" (not a graph: a crossing may have been made
        since the last positions that passed). Positions that are not finite get "sleep"
        (not remembered): they are the divergence test's to report, not a reason to wake."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        if self._passed is not None and np.array_equal(self._passed, x):
            return "sleep"
        self.tests += 1
        if not np.isfinite(x).all():
            return "sleep"
        lean = _least_lean(x, self.faces, self.normal)
        if lean <= 0.0 or not _boundary_simple(x, self.boundary_edges, self.e1, self.e2):
            return "back"
        if lean < self.cos_tilt or not _bends_ok(x, self.faces, self.face_pairs,
                                                 self.cos_bend):
            return "wake"
        if self._passed is None or self._passed.shape != x.shape:
            self._passed = x.copy()
        else:
            self._passed[:] = x
        return "sleep"

    def allows(self, x: np.ndarray) -> bool:
        """Whether the layer may sleep at positions ``x`` (n,3) (:meth:`state`)."""
        return self.state(x) == "sleep"


def one_piece(faces: npt.ArrayLike) -> bool:
    """Whether ``faces`` (m,3) form one piece (joined through edges) with no bow-tie vertex:
    then faces that all keep their orientation over a plane, with a simple projected
    boundary, project one to one. (Two pieces can lie one over the other with their
    boundaries apart, and a bow-tie's two fans can cross at their shared vertex unseen by the
    boundary test.)"""
    f = np.asarray(faces, dtype=np.int64)
    return face_components(f)[0] == 1 and len(nonmanifold_vertices(f)) == 0


def sheet_guard(vertices: npt.ArrayLike, faces: npt.ArrayLike) -> SheetGuard | None:
    """The :class:`SheetGuard` of a planar base (``vertices`` (n,3), ``faces`` (m,3)), or
    None where the layer cannot sleep (DORMANT off, a curved base, faces of both sides,
    more than one piece or a bow-tie vertex: :func:`one_piece`)."""
    if not DORMANT:
        return None
    normal = base_plane(vertices, faces)
    if normal is None or not one_piece(faces):
        return None
    return SheetGuard(faces, normal)
