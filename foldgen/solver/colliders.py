"""Obstacles of the fold solver: analytic shapes, closed meshes, and their contact response.

Every collider answers ``signed_distance`` (negative inside), ``gradient`` (unit outward normal)
and ``resolve``: points closer than ``margin`` (inside included) are moved along the outward
normal to distance ``margin``; every other point is returned bit for bit. The relaxation calls
:meth:`ColliderSet.resolve` after each step, so the hot path is one vectorised distance pass over
all points and then work on the (usually few) points in contact only.

Mesh colliders (:class:`MeshCollider`, in :mod:`foldgen.solver.mesh_collider` and re-exported
here) sample the signed distance on a grid of exact distances near the surface and fall back
to an exact closest-point projection where the grid cannot vouch for a point.
"""
from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Any, cast

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, TypeAdapter, ValidationError

from foldgen.errors import MeshError, RecipeError
from foldgen.settings.colliders import Collider as ColliderSpec
from foldgen.settings.errors import problem_lines
from foldgen.solver._collider_base import Collider, _dot, _normalise_rows, _points
from foldgen.solver.mesh_collider import MeshCollider


def _sq_dist(points, center):
    """Squared distances (k,) of points (k, 3) to one point, column by column (fast path)."""
    return sum((points[:, k] - center[k]) ** 2 for k in range(3))


def _vec3(value: Any, label: str, key: str) -> np.ndarray:
    if value is None:
        raise RecipeError(f"{label}: `{key}` is required (3 numbers), got none")
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise RecipeError(f"{label}: `{key}` must be 3 finite numbers, got {value!r}")
    return v


def _unit(value, label, key):
    v = _vec3(value, label, key)
    length = float(np.linalg.norm(v))
    if length == 0.0:
        raise RecipeError(f"{label}: `{key}` must have non-zero length, got {v.tolist()!r}")
    return v / length


def _positive(value, label, key):
    if value is None:
        raise RecipeError(f"{label}: `{key}` is required (a number > 0), got none")
    x = float(value)
    if not (np.isfinite(x) and x > 0.0):
        raise RecipeError(f"{label}: `{key}` must be > 0, got {value!r}")
    return x


def _any_perpendicular(axis):
    """A unit vector perpendicular to the unit ``axis``."""
    trial = np.eye(3)[int(np.argmin(np.abs(axis)))]
    v = np.cross(axis, trial)
    return v / np.linalg.norm(v)


class Plane(Collider):
    """Half-space below the plane through ``point`` with normal ``normal`` (outside = normal side)."""

    kind = "plane"

    def __init__(self, point: npt.ArrayLike = (0.0, 0.0, 0.0),
                 normal: npt.ArrayLike = (0.0, 0.0, 1.0), margin: float = 0.002,
                 friction: float = 0.0, name: str = "") -> None:
        super().__init__(margin, friction, name)
        self.point = _vec3(point, self._label(), "point")
        self.normal = _unit(normal, self._label(), "normal")

    def signed_distance(self, points: npt.ArrayLike) -> np.ndarray:
        return (_points(points) - self.point) @ self.normal

    def _distance_normal(self, points):
        return self.signed_distance(points), np.broadcast_to(self.normal, points.shape).copy()


class Sphere(Collider):
    """Solid ball. At the centre itself the normal is +z (any direction is a closest one)."""

    kind = "sphere"

    def __init__(self, center: npt.ArrayLike = (0.0, 0.0, 0.0), radius: float | None = None,
                 margin: float = 0.002, friction: float = 0.0, name: str = "") -> None:
        super().__init__(margin, friction, name)
        self.center = _vec3(center, self._label(), "center")
        self.radius = _positive(radius, self._label(), "radius")

    def signed_distance(self, points: npt.ArrayLike) -> np.ndarray:
        return np.sqrt(_sq_dist(_points(points), self.center)) - self.radius

    def _distance_normal(self, points):
        normal, dist = _normalise_rows(points - self.center, np.array([0.0, 0.0, 1.0]))
        return dist - self.radius, normal


class Box(Collider):
    """Solid axis-aligned box of full extents ``size``.

    Inside, the normal is that of the nearest face (ties: lowest axis), so resolving moves a
    point straight out through that face.
    """

    kind = "box"

    def __init__(self, center: npt.ArrayLike = (0.0, 0.0, 0.0),
                 size: npt.ArrayLike | None = None, margin: float = 0.002,
                 friction: float = 0.0, name: str = "") -> None:
        super().__init__(margin, friction, name)
        label = self._label()
        self.center = _vec3(center, label, "center")
        size = _vec3(size, label, "size")
        if np.any(size <= 0):
            raise RecipeError(f"{label}: `size` must be 3 numbers > 0, got {size.tolist()!r}")
        self.half_size = 0.5 * size

    def _local(self, points):
        local = points - self.center
        return local, np.abs(local) - self.half_size

    def signed_distance(self, points: npt.ArrayLike) -> np.ndarray:
        p = _points(points)
        # Column by column: numpy reductions over a length-3 axis are several times slower.
        q = [np.abs(p[:, k] - self.center[k]) - self.half_size[k] for k in range(3)]
        outside = np.sqrt(sum(np.maximum(qk, 0.0) ** 2 for qk in q))
        return outside + np.minimum(np.maximum(np.maximum(q[0], q[1]), q[2]), 0.0)

    def _distance_normal(self, points):
        local, q = self._local(points)
        sign = np.where(local < 0.0, -1.0, 1.0)
        out_vec = np.maximum(q, 0.0) * sign
        out_len = np.sqrt(sum(out_vec[:, k] ** 2 for k in range(3)))
        # nearest face inside: the axis of largest q (columns; ties go to the lowest axis)
        axis = np.where(q[:, 0] >= q[:, 1], 0, 1)
        qa = np.where(axis == 0, q[:, 0], q[:, 1])
        axis = np.where(q[:, 2] > qa, 2, axis)
        rows = np.arange(len(points))
        inside_normal = np.zeros_like(points)
        inside_normal[rows, axis] = sign[rows, axis]
        is_out = out_len > 0.0
        normal = np.where(is_out[:, None], out_vec / np.where(is_out, out_len, 1.0)[:, None],
                          inside_normal)
        sd = np.where(is_out, out_len, q[rows, axis])
        return sd, normal


class Capsule(Collider):
    """Points within ``radius`` of the segment ``start``-``end`` (equal ends: a sphere)."""

    kind = "capsule"

    def __init__(self, start: npt.ArrayLike | None = None, end: npt.ArrayLike | None = None,
                 radius: float | None = None, margin: float = 0.002, friction: float = 0.0,
                 name: str = "") -> None:
        super().__init__(margin, friction, name)
        label = self._label()
        self.start = _vec3(start, label, "start")
        self.end = _vec3(end, label, "end")
        self.radius = _positive(radius, label, "radius")
        seg = self.end - self.start
        length2 = float(seg @ seg)
        self._seg = seg
        self._inv_len2 = 1.0 / length2 if length2 > 0 else 0.0
        self._side = _any_perpendicular(seg / np.sqrt(length2)) if length2 > 0 else \
            np.array([0.0, 0.0, 1.0])

    def _offset(self, points):
        t = np.clip(((points - self.start) @ self._seg) * self._inv_len2, 0.0, 1.0)
        return points - (self.start + t[:, None] * self._seg)

    def signed_distance(self, points: npt.ArrayLike) -> np.ndarray:
        p = _points(points)
        t = np.clip((p @ self._seg - self.start @ self._seg) * self._inv_len2, 0.0, 1.0)
        d2 = sum((p[:, k] - self.start[k] - t * self._seg[k]) ** 2 for k in range(3))
        return np.sqrt(d2) - self.radius

    def _distance_normal(self, points):
        normal, dist = _normalise_rows(self._offset(points), self._side)
        return dist - self.radius, normal


class Torus(Collider):
    """Points within ``minor_radius`` of the circle of ``major_radius`` around ``axis``.

    The distance is ``|p - q| - minor_radius`` with q the nearest point of the centre circle;
    it is exact outside, and inside as long as ``minor_radius < major_radius``.
    """

    kind = "torus"

    def __init__(self, center: npt.ArrayLike = (0.0, 0.0, 0.0),
                 axis: npt.ArrayLike = (0.0, 0.0, 1.0), major_radius: float | None = None,
                 minor_radius: float | None = None, margin: float = 0.002,
                 friction: float = 0.0, name: str = "") -> None:
        super().__init__(margin, friction, name)
        label = self._label()
        self.center = _vec3(center, label, "center")
        self.axis = _unit(axis, label, "axis")
        self.major_radius = _positive(major_radius, label, "major_radius")
        self.minor_radius = _positive(minor_radius, label, "minor_radius")
        self._side = _any_perpendicular(self.axis)

    def _offset(self, points):
        v = points - self.center
        z = v @ self.axis
        radial = v - z[:, None] * self.axis
        radial_dir, _ = _normalise_rows(radial, self._side)   # on the axis: any meridian
        return v - self.major_radius * radial_dir, radial_dir

    def signed_distance(self, points: npt.ArrayLike) -> np.ndarray:
        p = _points(points)
        z = p @ self.axis - self.center @ self.axis
        rho = np.sqrt(np.maximum(_sq_dist(p, self.center) - z * z, 0.0))
        return np.sqrt((rho - self.major_radius) ** 2 + z * z) - self.minor_radius

    def _distance_normal(self, points):
        offset, radial_dir = self._offset(points)
        normal, dist = _normalise_rows(offset, radial_dir)    # on the circle: outward radial
        return dist - self.minor_radius, normal


# ----------------------------------------------------------------------------------------------
class ColliderSet:
    """All colliders of a solve.

    Parameters
    ----------
    colliders : sequence of Collider
    iterations : int
        Joint steps for points caught between several colliders (see
        :meth:`resolve_contacts`); one collider needs none.
    """

    def __init__(self, colliders: Iterable[Collider], iterations: int = 4) -> None:
        self.colliders = tuple(colliders)
        self.iterations = int(iterations)
        self.max_friction = max((c.friction for c in self.colliders), default=0.0)

    def __len__(self):
        return len(self.colliders)

    def resolve_contacts(self, positions: npt.ArrayLike
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`resolve` plus the friction of each contact, (n,) float64 (largest if several).

        Each collider first resolves all points in turn. Points that one collider then pushed
        into another (a crease between two obstacles) would ping-pong under repeated single
        projections, so they get joint Gauss-Newton steps instead: the smallest move ``d``
        with ``sd_j + n_j . d = margin_j`` for every collider they violate or touch (a batched
        pseudo-inverse of the small Gram matrix of the normals), ``iterations`` times at most.
        """
        out = np.array(positions, dtype=np.float64)
        if out.ndim != 2 or out.shape[1] != 3:
            raise ValueError(f"positions must be (n, 3), got shape {out.shape}")
        n, n_col = len(out), len(self.colliders)
        contact = np.zeros(n, dtype=bool)
        hits = []                      # (collider, rows, normals) of every move
        for j, col in enumerate(self.colliders):
            mask, new, nrm = col._contacts(out)
            if mask.any():
                idx = np.flatnonzero(mask)
                out[idx] = new
                contact[idx] = True
                hits.append((j, idx, nrm))
        rows = np.flatnonzero(contact)
        # Per-contact bookkeeping on the contact rows only (full (n, C) reductions are slow).
        slot = np.full(n, -1, dtype=np.int64)
        slot[rows] = np.arange(len(rows))
        touched = np.zeros((len(rows), n_col), dtype=bool)
        col_normal = np.zeros((len(rows), n_col, 3))
        for j, idx, nrm in hits:
            touched[slot[idx], j] = True
            col_normal[slot[idx], j] = nrm
        if n_col > 1 and len(hits) > 1:
            self._joint_steps(out, rows, touched, col_normal)
        normal = np.zeros((n, 3))
        friction = np.zeros(n)
        if len(rows):
            normal[rows], _ = _normalise_rows(col_normal.sum(axis=1), col_normal[:, -1])
            mu = np.array([c.friction for c in self.colliders])
            friction[rows] = (touched * mu).max(axis=1)
        return out, contact, normal, friction

    def _joint_steps(self, out, rows, touched, col_normal):
        """Joint Gauss-Newton steps on the contact rows (``touched``/``col_normal`` per row)."""
        margin = np.array([c.margin for c in self.colliders])
        slack = 1e-12 * (1.0 + margin)
        local = np.arange(len(rows))
        for _ in range(self.iterations):
            p = out[rows[local]]
            sd = np.stack([c.signed_distance(p) for c in self.colliders], axis=1)
            bad = np.any(sd < margin - slack, axis=1)
            if not bad.any():
                return
            local, p, sd = local[bad], p[bad], sd[bad]
            on = sd < margin + 1e-9
            normals = np.zeros((len(p), len(margin), 3))
            for j, col in enumerate(self.colliders):
                sel = np.flatnonzero(on[:, j])
                if len(sel):
                    normals[sel, j] = col._distance_normal(p[sel])[1]
            for _attempt in range(2):       # a constraint asking to pull back is let go
                rhs = np.where(on, margin - sd, 0.0)
                nn = normals * on[:, :, None]
                gram = nn @ nn.transpose(0, 2, 1)
                alpha = (np.linalg.pinv(gram) @ rhs[:, :, None])[:, :, 0]
                release = on & (alpha < 0.0) & (sd >= margin)
                if not release.any():
                    break
                on &= ~release
            out[rows[local]] = p + np.einsum("qc,qcd->qd", alpha, nn)
            touched[local] |= on
            col_normal[local] = np.where(on[:, :, None], nn, col_normal[local])

    def resolve(self, positions: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Resolve every collider.

        Parameters
        ----------
        positions : (n, 3) float64

        Returns
        -------
        positions : (n, 3) float64, a new array; untouched rows are bit-equal
        contact_mask : (n,) bool, vertices moved by some collider
        contact_normal : (n, 3) float64, unit outward normal (normalised sum when several
            colliders touched the vertex; zero where no contact)
        """
        out, contact, normal, _ = self.resolve_contacts(positions)
        return out, contact, normal

    def apply_friction(self, velocity: npt.ArrayLike, contact_mask: np.ndarray,
                       contact_normal: npt.ArrayLike,
                       contact_friction: np.ndarray | None = None) -> np.ndarray:
        """Contact response on velocities.

        At contacts the inward normal part ``min(v.n, 0) n`` is removed and the tangential
        part is scaled by ``1 - friction`` (velocity damping, not Coulomb's cone: the solver
        seeks equilibria, so only "does the cloth slide off" matters). ``contact_friction``
        (n,) comes from :meth:`resolve_contacts`; without it the set's largest friction is used.

        Returns
        -------
        (n, 3) float64, a new array.
        """
        v = np.array(velocity, dtype=np.float64)
        idx = np.flatnonzero(contact_mask)
        if len(idx) == 0:
            return v
        n = np.asarray(contact_normal, dtype=np.float64)[idx]
        vi = v[idx]
        vn = _dot(vi, n)
        tangential = vi - vn[:, None] * n
        mu = self.max_friction if contact_friction is None else \
            np.asarray(contact_friction, dtype=np.float64)[idx][:, None]
        v[idx] = (1.0 - mu) * tangential + np.maximum(vn, 0.0)[:, None] * n
        return v


# The tagged union of settings/colliders.py, built at run time: Any to the type checker.
_COLLIDER_SPEC: TypeAdapter[Any] = TypeAdapter(cast(Any, ColliderSpec))


def _spec_model(spec, label):
    if isinstance(spec, BaseModel):
        return spec
    try:
        return _COLLIDER_SPEC.validate_python({k: v for k, v in dict(spec).items()
                                               if v is not None})
    except ValidationError as exc:
        raise RecipeError("; ".join(problem_lines(exc, label))) from None


def build_colliders(specs: Iterable[Any]) -> ColliderSet:
    """Colliders from ``[[collider]]`` specs: the settings models of
    :mod:`foldgen.settings.colliders` (what the pipeline passes), or tables of their keys.

    ``file`` must be an absolute path (the pipeline resolves it against the recipe's folder);
    the mesh is loaded with trimesh and refused unless closed. The keys, defaults and rules are
    the recipe's own (declared once, in the settings models).
    """
    colliders = []
    for index, spec in enumerate(specs):
        label = f"collider[{index}]"
        spec = _spec_model(spec, label)
        common = dict(margin=spec.margin, friction=spec.friction, name=label)
        kind = spec.type
        col: Collider
        if kind == "plane":
            col = Plane(spec.point, spec.normal, **common)
        elif kind == "sphere":
            col = Sphere(spec.center, spec.radius, **common)
        elif kind == "box":
            col = Box(spec.center, spec.size, **common)
        elif kind == "capsule":
            col = Capsule(spec.start, spec.end, spec.radius, **common)
        elif kind == "torus":
            col = Torus(spec.center, spec.axis, spec.major_radius, spec.minor_radius, **common)
        else:
            col = _load_mesh_collider(spec.file, label, common)
        colliders.append(col)
    return ColliderSet(colliders)


def _load_mesh_collider(path, label, common):
    # The surface loader welds the copies that OBJ/glTF loaders make at UV seams; without
    # that a closed mesh with UVs looks open.
    from foldgen.surface.io import load_mesh
    from foldgen.surface.topology import boundary_edges

    if path is None:
        raise RecipeError(f"{label}: type 'mesh' needs `file` (path to a closed mesh), got none")
    path = os.fspath(path)
    if not os.path.isabs(path):
        raise RecipeError(f"{label}: `file` must be an absolute path here, got {path!r}")
    if not os.path.isfile(path):
        raise RecipeError(f"{label}: mesh file not found: {path}")
    mesh, _ = load_mesh(path, repair=True)
    if mesh.n_faces == 0:
        raise MeshError(f"{label}: {path} holds no triangle mesh")
    n_open = len(boundary_edges(mesh.faces))
    if n_open:
        raise MeshError(f"{label}: collider mesh {path} is not closed: {n_open} edges have one "
                        f"face; expected a closed triangle mesh with every edge shared by two faces")
    return MeshCollider(mesh.vertices, mesh.faces, **common)
