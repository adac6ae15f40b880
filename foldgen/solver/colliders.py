"""Obstacles of the fold solver: analytic shapes, closed meshes, and their contact response.

Every collider answers ``signed_distance`` (negative inside), ``gradient`` (unit outward normal)
and ``resolve``: points closer than ``margin`` (inside included) are moved along the outward
normal to distance ``margin``; every other point is returned bit for bit. The relaxation calls
:meth:`ColliderSet.resolve` after each step, so the hot path is one vectorised distance pass over
all points and then work on the (usually few) points in contact only.

Mesh colliders (:class:`MeshCollider`) sample the signed distance on a regular grid whose nodes
near the surface hold exact point-triangle distances, and interpolate trilinearly; where the grid
cannot vouch that a resolved point is outside (sharp features, thin parts) an exact closest-point
projection finishes the job. See the class docstring for the error figures.
"""
from __future__ import annotations

import os

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from foldgen.errors import MeshError, RecipeError
from foldgen.surface.topology import mesh_edges

_TINY = 1e-300


def _points(points):
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be (k, 3), got shape {p.shape}")
    return p


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _sq_dist(points, center):
    """Squared distances (k,) of points (k, 3) to one point, column by column (fast path)."""
    return sum((points[:, k] - center[k]) ** 2 for k in range(3))


def _vec3(value, label, key):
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


def _normalise_rows(v, fallback):
    """Unit rows of ``v``; rows of zero length get the matching row of ``fallback``."""
    length = np.linalg.norm(v, axis=1)
    ok = length > _TINY
    out = np.where(ok[:, None], v / np.where(ok, length, 1.0)[:, None], fallback)
    return out, length


def _any_perpendicular(axis):
    """A unit vector perpendicular to the unit ``axis``."""
    trial = np.eye(3)[int(np.argmin(np.abs(axis)))]
    v = np.cross(axis, trial)
    return v / np.linalg.norm(v)


class Collider:
    """Common contact logic; subclasses provide the distance and the outward normal.

    Parameters
    ----------
    margin : float >= 0
        Thickness kept between the surface and the collider.
    friction : float in [0, 1]
        Tangential velocity damping of contacts (see :meth:`ColliderSet.apply_friction`).
    name : str
        Label for error messages.
    """

    kind = "collider"

    def __init__(self, margin=0.002, friction=0.0, name=""):
        self.name = name
        label = self._label()
        margin = float(margin)
        friction = float(friction)
        if not (np.isfinite(margin) and margin >= 0.0):
            raise RecipeError(f"{label}: `margin` must be >= 0, got {margin!r}")
        if not (0.0 <= friction <= 1.0):
            raise RecipeError(f"{label}: `friction` must be in [0, 1], got {friction!r}")
        self.margin = margin
        self.friction = friction

    def _label(self):
        return f"{self.kind} collider" + (f" {self.name}" if self.name else "")

    # Subclasses implement these two on (k, 3) float64 arrays.
    def signed_distance(self, points):
        """Signed distance (k,) float64, negative inside, of points (k, 3)."""
        raise NotImplementedError

    def _distance_normal(self, points):
        """Signed distance (k,) and unit outward normal (k, 3) at the points."""
        raise NotImplementedError

    def gradient(self, points):
        """Unit outward normal (k, 3): the gradient of the signed distance."""
        return self._distance_normal(_points(points))[1]

    def _contacts(self, points):
        """Points with distance < margin: mask (k,), their new positions and outward normals."""
        sd = self.signed_distance(points)
        mask = sd < self.margin
        sub = points[mask]
        sd_sub, normal = self._distance_normal(sub)
        return mask, sub + (self.margin - sd_sub)[:, None] * normal, normal

    def resolve(self, points):
        """Push points closer than ``margin`` out to distance ``margin`` along the normal.

        Parameters
        ----------
        points : (k, 3) float64

        Returns
        -------
        points : (k, 3) float64
            A new array; rows not in ``inside_mask`` are bit-equal to the input.
        inside_mask : (k,) bool
            Rows that were closer than ``margin`` (and were moved).
        """
        p = _points(points)
        mask, moved, _ = self._contacts(p)
        out = p.copy()
        out[mask] = moved
        return out, mask


class Plane(Collider):
    """Half-space below the plane through ``point`` with normal ``normal`` (outside = normal side)."""

    kind = "plane"

    def __init__(self, point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), margin=0.002,
                 friction=0.0, name=""):
        super().__init__(margin, friction, name)
        self.point = _vec3(point, self._label(), "point")
        self.normal = _unit(normal, self._label(), "normal")

    def signed_distance(self, points):
        return (_points(points) - self.point) @ self.normal

    def _distance_normal(self, points):
        return self.signed_distance(points), np.broadcast_to(self.normal, points.shape).copy()


class Sphere(Collider):
    """Solid ball. At the centre itself the normal is +z (any direction is a closest one)."""

    kind = "sphere"

    def __init__(self, center=(0.0, 0.0, 0.0), radius=None, margin=0.002, friction=0.0, name=""):
        super().__init__(margin, friction, name)
        self.center = _vec3(center, self._label(), "center")
        self.radius = _positive(radius, self._label(), "radius")

    def signed_distance(self, points):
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

    def __init__(self, center=(0.0, 0.0, 0.0), size=None, margin=0.002, friction=0.0, name=""):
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

    def signed_distance(self, points):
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

    def __init__(self, start=None, end=None, radius=None, margin=0.002, friction=0.0, name=""):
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

    def signed_distance(self, points):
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

    def __init__(self, center=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0), major_radius=None,
                 minor_radius=None, margin=0.002, friction=0.0, name=""):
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

    def signed_distance(self, points):
        p = _points(points)
        z = p @ self.axis - self.center @ self.axis
        rho = np.sqrt(np.maximum(_sq_dist(p, self.center) - z * z, 0.0))
        return np.sqrt((rho - self.major_radius) ** 2 + z * z) - self.minor_radius

    def _distance_normal(self, points):
        offset, radial_dir = self._offset(points)
        normal, dist = _normalise_rows(offset, radial_dir)    # on the circle: outward radial
        return dist - self.minor_radius, normal


# ----------------------------------------------------------------------------------------------
# Mesh collider
# ----------------------------------------------------------------------------------------------
def _closest_on_triangles(p, a, b, c):
    """Closest points of triangles (a, b, c) to points p, all (P, 3); Ericson's region test.

    Returns
    -------
    closest : (P, 3) float64
    region : (P,) int8
        0 face interior, 1/2/3 vertex a/b/c, 4 edge ab, 5 edge bc, 6 edge ca.
    """
    ab = b - a
    ac = c - a
    ap = p - a
    bp = p - b
    cp = p - c
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    conditions = [
        (d1 <= 0) & (d2 <= 0),
        (d3 >= 0) & (d4 <= d3),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),
        (d6 >= 0) & (d5 <= d6),
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        (va <= 0) & (d4 >= d3) & (d5 >= d6),
    ]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        denom = va + vb + vc
        fv, fw = vb / denom, vc / denom
    zero = np.zeros_like(d1)
    one = np.ones_like(d1)
    wb = np.select(conditions, [zero, one, t_ab, zero, zero, 1.0 - t_bc], fv)
    wc = np.select(conditions, [zero, zero, zero, one, t_ac, t_bc], fw)
    region = np.select(conditions, [1, 2, 4, 3, 6, 5], 0).astype(np.int8)
    closest = a + wb[:, None] * ab + wc[:, None] * ac
    return closest, region


def _winding_numbers(queries, tri):
    """Generalised winding number (van Oosterom-Strackee solid angles) of (R, 3) queries."""
    out = np.empty(len(queries))
    for k, x in enumerate(queries):           # few queries (one per far-field component)
        a, b, c = tri[:, 0] - x, tri[:, 1] - x, tri[:, 2] - x
        la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
        det = _dot(a, np.cross(b, c))
        den = la * lb * lc + _dot(a, b) * lc + _dot(b, c) * la + _dot(c, a) * lb
        out[k] = np.arctan2(det, den).sum() / (2.0 * np.pi)
    return out


class MeshCollider(Collider):
    """Solid bounded by a closed, consistently oriented triangle mesh.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int
        Closed 2-manifold (every edge in exactly two faces). Inside-out meshes (negative
        volume) are flipped.
    margin, friction, name : see :class:`Collider`
    spacing : float, optional
        Grid voxel spacing h; default: bounding-box diagonal / 100.

    Notes
    -----
    Grid: nodes within ``band = margin + 3 h`` of the surface hold the exact distance to the
    mesh (every node inside a triangle's box grown by ``band`` is tested against it, so the
    nearest triangle of such a node is always among those tested); the sign there comes from
    the angle-weighted pseudo-normal of the nearest feature (Baerentzen & Aanaes), which is
    exact for closed manifolds. Farther nodes get an upper bound (nearest band node's distance
    plus the way to it) and a sign per connected far region: outside if it touches the grid's
    border, else from the generalised winding number at one of its nodes.

    Errors of :meth:`signed_distance` (the trilinear interpolant): at most
    ``grid_error_bound = sqrt(3)/2 h`` inside the band (the distance is 1-Lipschitz); for a
    smooth surface of curvature radius R it is about ``h**2 / (2 R)``. ``grid_error`` is the
    largest error measured at build time over sample points of band cells. ``cell_error``
    (per cell, from second differences of the node values, times 2) flags cells where the
    grid cannot be trusted; :meth:`resolve` re-projects exactly any point it cannot certify
    as outside, so no resolved point ends inside the mesh.
    """

    kind = "mesh"

    def __init__(self, vertices, faces, margin=0.002, friction=0.0, spacing=None, name=""):
        super().__init__(margin, friction, name)
        label = self._label()
        v = np.array(vertices, dtype=np.float64)
        f = np.array(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise MeshError(f"{label}: expected vertices (n, 3) and faces (m >= 1, 3), got "
                            f"{v.shape} and {f.shape}")
        if not np.all(np.isfinite(v)):
            raise MeshError(f"{label}: vertices contain NaN or infinite coordinates")
        if f.min() < 0 or f.max() >= len(v):
            raise MeshError(f"{label}: face indices must be in [0, {len(v)}), got "
                            f"[{f.min()}, {f.max()}]")
        edges, face_edges = mesh_edges(f)
        counts = np.bincount(face_edges.ravel(), minlength=len(edges))
        if np.any(counts != 2):
            raise MeshError(f"{label}: the mesh must be closed (every edge in exactly two faces); "
                            f"{int(np.sum(counts == 1))} boundary and {int(np.sum(counts > 2))} "
                            f"non-manifold edges found")
        if len(f) >= 1 << 24:
            raise MeshError(f"{label}: at most {1 << 24} faces supported, got {len(f)}")
        tri = v[f]
        volume = np.einsum("ij,ij->", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
        if volume < 0:
            f = f[:, [0, 2, 1]]
            edges, face_edges = mesh_edges(f)
            tri = v[f]
        self.vertices, self.faces = v, f
        self._tri = tri
        self._pseudo_normals = self._feature_normals(v, f, tri, face_edges, len(edges))

        lo, hi = v.min(axis=0), v.max(axis=0)
        diag = float(np.linalg.norm(hi - lo))
        h = float(spacing) if spacing is not None else diag / 100.0
        if not (np.isfinite(h) and h > 0):
            raise RecipeError(f"{label}: grid spacing must be > 0, got {spacing!r}")
        self.spacing = h
        self.band = self.margin + 3.0 * h
        pad = self.band + h
        self.origin = lo - pad
        shape = np.ceil((hi + pad - self.origin) / h).astype(np.int64) + 1
        if int(np.prod(shape - 1)) > 4_000_000:
            # each cell keeps its 8 corner values (64 bytes) for a single gather per lookup
            raise MeshError(f"{label}: grid of {shape.tolist()} nodes is too fine; expected at "
                            f"most 4M cells, raise the spacing (got {h:g})")
        self.shape = tuple(int(s) for s in shape)
        self._strides = np.array([shape[1] * shape[2], shape[2], 1], dtype=np.int64)
        self._cell_strides = np.array([(shape[1] - 1) * (shape[2] - 1), shape[2] - 1, 1])
        self._top_int = shape - 1
        self._top = (shape - 1).astype(np.float64)
        self.grid_error_bound = 0.5 * np.sqrt(3.0) * h
        self._tree = None
        self._build_grid()

    # -- construction ---------------------------------------------------------------------------
    @staticmethod
    def _feature_normals(v, f, tri, face_edges, n_edges):
        """(m, 7, 3) pseudo-normal of each triangle's face, vertices and edges (region order)."""
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        face_n, _ = _normalise_rows(cross, np.zeros(3))
        edge_n = np.zeros((n_edges, 3))
        for k in range(3):
            np.add.at(edge_n, face_edges[:, k], face_n)
        vert_n = np.zeros_like(v)
        for k in range(3):
            e1 = tri[:, (k + 1) % 3] - tri[:, k]
            e2 = tri[:, (k + 2) % 3] - tri[:, k]
            cos = _dot(e1, e2) / np.maximum(np.linalg.norm(e1, axis=1)
                                            * np.linalg.norm(e2, axis=1), _TINY)
            np.add.at(vert_n, f[:, k], np.arccos(np.clip(cos, -1, 1))[:, None] * face_n)
        table = np.stack([face_n, vert_n[f[:, 0]], vert_n[f[:, 1]], vert_n[f[:, 2]],
                          edge_n[face_edges[:, 0]], edge_n[face_edges[:, 1]],
                          edge_n[face_edges[:, 2]]], axis=1)
        return table

    def _build_grid(self):
        h, band, origin = self.spacing, self.band, self.origin
        shape = np.array(self.shape)
        tri = self._tri
        tmin, tmax = tri.min(axis=1), tri.max(axis=1)
        lo = np.clip(np.ceil((tmin - band - origin) / h), 0, shape - 1).astype(np.int64)
        hi = np.clip(np.floor((tmax + band - origin) / h), 0, shape - 1).astype(np.int64)
        ext = hi - lo + 1
        count = ext.prod(axis=1)
        n_nodes = int(shape.prod())
        never = np.iinfo(np.int64).max
        best = np.full(n_nodes, never, dtype=np.int64)
        # Chunks of triangles bounded in pair count keep the temporaries to ~100 MB.
        chunk = (np.cumsum(count) - 1) // 400_000
        cuts = np.concatenate([[0], np.flatnonzero(np.diff(chunk)) + 1, [len(tri)]])
        for start, stop in zip(cuts[:-1], cuts[1:]):
            sel = np.arange(start, stop)
            c = count[sel]
            t_pair = np.repeat(sel, c)
            offs = np.arange(int(c.sum())) - np.repeat(np.cumsum(c) - c, c)
            e = ext[t_pair]
            i = offs // (e[:, 1] * e[:, 2])
            rem = offs - i * (e[:, 1] * e[:, 2])
            j = rem // e[:, 2]
            k = rem - j * e[:, 2]
            node = lo[t_pair] + np.stack([i, j, k], axis=1)
            x = origin + h * node
            closest, _ = _closest_on_triangles(x, tri[t_pair, 0], tri[t_pair, 1], tri[t_pair, 2])
            d2 = np.einsum("ij,ij->i", x - closest, x - closest)
            d2 = np.where(np.isfinite(d2), d2, np.inf)
            # Non-negative float64 bits sort like the floats: keep the top 40, pack the triangle.
            key = ((d2.view(np.int64) >> 24) << 24) | t_pair
            np.minimum.at(best, node @ self._strides, key)

        seen = np.flatnonzero(best != never)
        tri_id = (best[seen] & ((1 << 24) - 1)).astype(np.int64)
        x = origin + h * np.stack(np.unravel_index(seen, self.shape), axis=1)
        sd, _, _ = self._signed_on(x, tri_id)
        in_band = np.abs(sd) <= band
        node_tri = np.full(n_nodes, -1, dtype=np.int32)
        node_tri[seen[in_band]] = tri_id[in_band]
        values = np.zeros(n_nodes)
        values[seen[in_band]] = sd[in_band]

        far = (node_tri < 0).reshape(self.shape)
        if far.any():
            idx = ndimage.distance_transform_edt(far, return_distances=False,
                                                 return_indices=True)
            far_flat = np.flatnonzero(far)
            far_node = np.stack(np.unravel_index(far_flat, self.shape), axis=1)
            near_node = idx.reshape(3, -1)[:, far_flat].T
            magnitude = (np.abs(values[near_node @ self._strides])
                         + h * np.linalg.norm(far_node - near_node, axis=1))
            label, n_label = ndimage.label(far)
            border = np.unique(np.concatenate([
                label[0].ravel(), label[-1].ravel(), label[:, 0].ravel(), label[:, -1].ravel(),
                label[:, :, 0].ravel(), label[:, :, -1].ravel()]))
            sign = np.ones(n_label + 1)
            flat_label = label.ravel()
            ids, first = np.unique(flat_label, return_index=True)
            enclosed = [(lab, fi) for lab, fi in zip(ids, first) if lab > 0 and lab not in border]
            if enclosed:
                reps = origin + h * np.stack(np.unravel_index([fi for _, fi in enclosed],
                                                              self.shape), axis=1)
                wn = _winding_numbers(reps, tri)
                for (lab, _), w in zip(enclosed, wn):
                    sign[lab] = -1.0 if w > 0.5 else 1.0
            values[far_flat] = sign[flat_label[far_flat]] * magnitude
        self._values = values
        grid = values.reshape(self.shape)
        self._corner_values = np.stack(
            [grid[dx:dx + self.shape[0] - 1, dy:dy + self.shape[1] - 1,
                  dz:dz + self.shape[2] - 1].ravel()
             for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)], axis=0)
        self._node_tri = node_tri
        self._cell_error = self._second_difference_error(values.reshape(self.shape))
        # Per node, a lower bound of (trilinear value - cell error) over the cells touching it:
        # a point whose nearest node has a bound >= margin cannot be a contact, so the hot
        # path skips its trilinear lookup (a single gather instead of eight).
        cell_lb = (self._corner_values.min(axis=0) - self._cell_error).reshape(
            tuple(s - 1 for s in self.shape))
        padded = np.pad(cell_lb, 1, constant_values=np.inf)
        node_lb = ndimage.minimum_filter(padded, size=2, mode="nearest", origin=-1)
        self._node_bound = np.ascontiguousarray(
            node_lb[:self.shape[0], :self.shape[1], :self.shape[2]]).ravel()
        self.grid_error = self._measure_grid_error()

    @staticmethod
    def _second_difference_error(grid):
        """Per-cell trilinear error estimate: 2 x (1/8) sum over axes of |second difference|."""
        d2 = np.zeros_like(grid)
        for axis in range(3):
            lo = [slice(None)] * 3
            mid = [slice(None)] * 3
            up = [slice(None)] * 3
            lo[axis], mid[axis], up[axis] = slice(0, -2), slice(1, -1), slice(2, None)
            d2[tuple(mid)] += np.abs(grid[tuple(up)] - 2 * grid[tuple(mid)] + grid[tuple(lo)])
        corner_max = ndimage.maximum_filter(d2, size=2, mode="nearest", origin=-1)
        return (0.25 * corner_max[:-1, :-1, :-1]).ravel()

    def _measure_grid_error(self):
        """Largest |trilinear - exact| over random points of (up to 4000) band cells."""
        band_node = np.flatnonzero(self._node_tri >= 0)
        rng = np.random.default_rng(0)
        pick = rng.choice(band_node, size=min(4000, len(band_node)), replace=False)
        base = np.stack(np.unravel_index(pick, self.shape), axis=1)
        base = np.minimum(base, np.array(self.shape) - 2)
        x = self.origin + self.spacing * (base + rng.random((len(pick), 3)))
        keep = np.abs(self.grid_signed_distance(x)) < self.band - self.grid_error_bound
        x = x[keep]
        if len(x) == 0:
            return 0.0
        return float(np.max(np.abs(self.grid_signed_distance(x) - self.exact_signed_distance(x))))

    # -- exact queries --------------------------------------------------------------------------
    def _signed_on(self, points, tri_id):
        """Signed distance, closest point and outward normal of points w.r.t. given triangles."""
        t = self._tri[tri_id]
        closest, region = _closest_on_triangles(points, t[:, 0], t[:, 1], t[:, 2])
        offset = points - closest
        dist = np.linalg.norm(offset, axis=1)
        feature_n = self._pseudo_normals[tri_id, region]
        side = np.where(_dot(offset, feature_n) < 0.0, -1.0, 1.0)
        fallback, _ = _normalise_rows(feature_n, np.array([0.0, 0.0, 1.0]))
        normal, _ = _normalise_rows(offset * side[:, None], fallback)
        return side * dist, closest, normal

    def _nearest(self, points):
        """Exact nearest triangle of each point (k,): k-nearest centroids, then certified."""
        if self._tree is None:
            centroid = self._tri.mean(axis=1)
            self._tree = cKDTree(centroid)
            self._reach = float(np.max(np.linalg.norm(self._tri - centroid[:, None], axis=2)))
        m = len(self._tri)
        kq = min(8, m)
        cdist, cand = self._tree.query(points, k=kq)
        cand = cand.reshape(len(points), kq)
        cdist = cdist.reshape(len(points), kq)
        rep = np.repeat(points, kq, axis=0)
        t = self._tri[cand.ravel()]
        closest, _ = _closest_on_triangles(rep, t[:, 0], t[:, 1], t[:, 2])
        d = np.linalg.norm(rep - closest, axis=1).reshape(len(points), kq)
        arg = np.argmin(d, axis=1)
        rows = np.arange(len(points))
        best, best_d = cand[rows, arg], d[rows, arg]
        # Any triangle within best_d has its centroid within best_d + reach; if the farthest of
        # the k candidates is beyond that, no triangle outside them can be nearer.
        unsure = np.flatnonzero((cdist[:, -1] <= best_d + self._reach) & (kq < m))
        if len(unsure):
            lists = self._tree.query_ball_point(points[unsure], best_d[unsure] + self._reach)
            lengths = np.array([len(x) for x in lists])
            flat = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists])
            owner = np.repeat(np.arange(len(unsure)), lengths)
            t = self._tri[flat]
            q = points[unsure][owner]
            closest, _ = _closest_on_triangles(q, t[:, 0], t[:, 1], t[:, 2])
            dd = np.linalg.norm(q - closest, axis=1)
            order = np.lexsort((dd, owner))
            first = order[np.r_[0, np.flatnonzero(np.diff(owner[order])) + 1]]
            best[unsure] = flat[first]
        return best

    def exact_signed_distance(self, points):
        """Exact signed distance (k,) to the mesh (no grid): for checks and hard cases."""
        p = _points(points)
        return self._signed_on(p, self._nearest(p))[0]

    def _exact_projection(self, points):
        """Exact closest point plus ``margin`` along the outward normal, and that normal."""
        _, closest, normal = self._signed_on(points, self._nearest(points))
        return closest + self.margin * normal, normal

    # -- grid queries ---------------------------------------------------------------------------
    def _lookup(self, points, gradient=False):
        """Trilinear value (k,), optional gradient (k, 3), and flat cell index (k,).

        Points outside the grid get the value at the nearest grid point plus the way to it.
        """
        inv_h = 1.0 / self.spacing
        top = self._top
        u, uc, i, t = [], [], [], []
        for k in range(3):          # columns: numpy is slow on length-3 axes
            uk = (points[:, k] - self.origin[k]) * inv_h
            uck = np.minimum(np.maximum(uk, 0.0), top[k])
            ik = np.minimum(uck.astype(np.int64), self._top_int[k] - 1)
            u.append(uk)
            uc.append(uck)
            i.append(ik)
            t.append(uck - ik)
        cell = i[0] * self._cell_strides[0] + i[1] * self._cell_strides[1] + i[2]
        # One gather per corner from (8, cells) rows: faster than a (k, 8) gather here.
        c = [np.take(row, cell) for row in self._corner_values]   # c[4 dx + 2 dy + dz]
        tx, ty, tz = t
        c00 = c[0] + tx * (c[4] - c[0])
        c01 = c[1] + tx * (c[5] - c[1])
        c10 = c[2] + tx * (c[6] - c[2])
        c11 = c[3] + tx * (c[7] - c[3])
        c0 = c00 + ty * (c10 - c00)
        c1 = c01 + ty * (c11 - c01)
        value = c0 + tz * (c1 - c0)
        beyond2 = (u[0] - uc[0]) ** 2 + (u[1] - uc[1]) ** 2 + (u[2] - uc[2]) ** 2
        away = np.flatnonzero(beyond2 > 0.0)
        if len(away):
            value[away] += self.spacing * np.sqrt(beyond2[away])
        if not gradient:
            return value, None, cell
        gx = ((1 - ty) * (1 - tz) * (c[4] - c[0]) + ty * (1 - tz) * (c[6] - c[2])
              + (1 - ty) * tz * (c[5] - c[1]) + ty * tz * (c[7] - c[3]))
        gy = (1 - tz) * (c10 - c00) + tz * (c11 - c01)
        gz = c1 - c0
        grad = np.stack([gx, gy, gz], axis=1) * inv_h
        if len(away):
            out = np.stack([u[k][away] - uc[k][away] for k in range(3)], axis=1)
            grad[away] = out / np.sqrt(beyond2[away])[:, None]
        return value, grad, cell

    def grid_signed_distance(self, points):
        """Trilinear grid signed distance (k,) (what :meth:`signed_distance` returns)."""
        return self._lookup(_points(points))[0]

    def signed_distance(self, points):
        """Trilinear grid signed distance; errors in the class docstring."""
        return self._lookup(_points(points))[0]

    def _distance_normal(self, points):
        value, grad, _ = self._lookup(points, gradient=True)
        normal, _ = _normalise_rows(grad, np.array([0.0, 0.0, 1.0]))
        return value, normal

    def _contacts(self, points):
        margin = self.margin
        inv_h = 1.0 / self.spacing
        node = 0
        for k in range(3):
            uk = np.rint((points[:, k] - self.origin[k]) * inv_h)
            node = node + np.clip(uk, 0, self._top[k]).astype(np.int64) * self._strides[k]
        maybe = np.flatnonzero(np.take(self._node_bound, node) < margin)
        value, _, cell = self._lookup(points[maybe])
        keep = value - self._cell_error[cell] < margin
        idx = maybe[keep]
        sub = points[idx]
        val = value[keep]
        moved_rows = val < margin
        # Newton steps on the grid towards value = margin for the points inside the margin
        # (3 steps reach 1e-15 for points near the surface; deep points take a few more).
        work = np.flatnonzero(moved_rows)
        pos = sub.copy()
        normal = np.zeros_like(sub)
        for _ in range(10):
            if len(work) == 0:
                break
            v, g, _ = self._lookup(pos[work], gradient=True)
            g2 = _dot(g, g)
            step = np.where(g2 > _TINY, (margin - v) / np.maximum(g2, _TINY), 0.0)
            pos[work] += step[:, None] * g
            normal[work], _ = _normalise_rows(g, np.array([0.0, 0.0, 1.0]))
            work = work[np.abs(margin - v) > 1e-13 * max(1.0, margin)]
        v, _, cell2 = self._lookup(pos)
        certified = (v - self._cell_error[cell2] >= 0.0) & (v >= margin - 1e-9)
        certified[work] = False
        # Exact fallback: points the grid cannot vouch for (inside the margin or not provably
        # outside the mesh) go to the exact closest point plus margin.
        unsure = np.flatnonzero(~certified)
        if len(unsure):
            exact_sd = self.exact_signed_distance(sub[unsure])
            fix = unsure[exact_sd < margin]
            keep = unsure[exact_sd >= margin]
            moved_rows[keep] = False
            if len(fix):
                pos[fix], normal[fix] = self._exact_projection(sub[fix])
                moved_rows[fix] = True
        mask = np.zeros(len(points), dtype=bool)
        mask[idx[moved_rows]] = True
        return mask, pos[moved_rows], normal[moved_rows]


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

    def __init__(self, colliders, iterations=4):
        self.colliders = tuple(colliders)
        self.iterations = int(iterations)
        self.max_friction = max((c.friction for c in self.colliders), default=0.0)

    def __len__(self):
        return len(self.colliders)

    def resolve_contacts(self, positions):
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

    def resolve(self, positions):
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

    def apply_friction(self, velocity, contact_mask, contact_normal, contact_friction=None):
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


_KEYS = ("type", "point", "normal", "center", "radius", "size", "start", "end",
         "major_radius", "minor_radius", "axis", "file", "margin", "friction")


def build_colliders(specs):
    """Colliders from ``[[collider]]`` tables (docs/recipe-spec.md), as plain dicts.

    ``file`` must be an absolute path (the pipeline resolves it against the recipe's folder);
    the mesh is loaded with trimesh and refused unless closed. Keys a type does not use are
    ignored (a schema may fill defaults for all of them); unknown keys are refused.
    """
    colliders = []
    for index, spec in enumerate(specs):
        label = f"collider[{index}]"
        unknown = sorted(set(spec) - set(_KEYS))
        if unknown:
            raise RecipeError(f"{label}: unknown keys {unknown}; expected some of {list(_KEYS)}")
        kind = spec.get("type")

        def get(key, default=None):
            value = spec.get(key)
            return default if value is None else value

        common = dict(margin=get("margin", 0.002), friction=get("friction", 0.0), name=label)

        if kind == "plane":
            col = Plane(get("point", (0, 0, 0)), get("normal", (0, 0, 1)), **common)
        elif kind == "sphere":
            col = Sphere(get("center", (0, 0, 0)), get("radius"), **common)
        elif kind == "box":
            col = Box(get("center", (0, 0, 0)), get("size"), **common)
        elif kind == "capsule":
            col = Capsule(get("start"), get("end"), get("radius"), **common)
        elif kind == "torus":
            col = Torus(get("center", (0, 0, 0)), get("axis", (0, 0, 1)), get("major_radius"),
                        get("minor_radius"), **common)
        elif kind == "mesh":
            col = _load_mesh_collider(get("file"), label, common)
        else:
            raise RecipeError(f"{label}: `type` must be one of plane, sphere, box, capsule, "
                              f"torus, mesh; got {kind!r}")
        colliders.append(col)
    return ColliderSet(colliders)


def _load_mesh_collider(path, label, common):
    import trimesh

    if path is None:
        raise RecipeError(f"{label}: type 'mesh' needs `file` (path to a closed mesh), got none")
    path = os.fspath(path)
    if not os.path.isabs(path):
        raise RecipeError(f"{label}: `file` must be an absolute path here, got {path!r}")
    if not os.path.isfile(path):
        raise RecipeError(f"{label}: mesh file not found: {path}")
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except (ValueError, OSError, KeyError, IndexError) as exc:
        raise MeshError(f"{label}: cannot read mesh {path}: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{label}: {path} holds no triangle mesh")
    if not mesh.is_watertight:
        raise MeshError(f"{label}: collider mesh {path} is not closed (watertight); expected a "
                        f"closed triangle mesh with every edge shared by exactly two faces")
    return MeshCollider(mesh.vertices, mesh.faces, **common)
