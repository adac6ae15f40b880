"""Mesh colliders of the fold solver: solids bounded by closed triangle meshes.

:class:`MeshCollider` samples the signed distance on a regular grid whose nodes near the surface
hold exact point-triangle distances, and interpolates trilinearly; where the grid cannot vouch
that a resolved point is outside (sharp features, thin parts) an exact closest-point projection
finishes the job. See the class docstring for the error figures. Re-exported by
:mod:`foldgen.solver.colliders`, which builds it from ``type = "mesh"`` recipe tables.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy import ndimage
from scipy.spatial import cKDTree

from foldgen.errors import MeshError, RecipeError
from foldgen.solver._collider_base import _TINY, Collider, _dot, _normalise_rows, _points
from foldgen.surface.topology import mesh_edges

__all__ = ["MeshCollider"]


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

    def __init__(self, vertices: npt.ArrayLike, faces: npt.ArrayLike, margin: float = 0.002,
                 friction: float = 0.0, spacing: float | None = None, name: str = "") -> None:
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

    def exact_signed_distance(self, points: npt.ArrayLike) -> np.ndarray:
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

    def grid_signed_distance(self, points: npt.ArrayLike) -> np.ndarray:
        """Trilinear grid signed distance (k,) (what :meth:`signed_distance` returns)."""
        return self._lookup(_points(points))[0]

    def signed_distance(self, points: npt.ArrayLike) -> np.ndarray:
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
