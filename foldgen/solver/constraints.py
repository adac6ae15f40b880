"""Kinematic constraints of the fold solver: pins, axis and plane sliders, rigid regions.

The relaxation calls :meth:`Constraints.project_displacement` (or ``project_velocity``) on every
step and :meth:`Constraints.apply` after it, so everything that does not depend on the current
positions is precomputed once, here, into flat index arrays.

Composition. A vertex named by several pin/axis/plane constraints may move only in the
*intersection* of their allowed subspaces (pin: {0}; axis a: span{a}; plane n: n-perp).
The projection is the orthogonal projection onto that intersection, not the product of the
single projectors in spec order: the product depends on the order and is not idempotent when
an axis is oblique to a plane, while the projection onto the intersection is both. An axis
lying in a plane keeps the axis; an axis oblique to a plane, or two different axes, or three
independent planes leave nothing, and the vertex is treated as pinned (it is then in
``fixed_mask``). Rigid regions are applied first in :meth:`Constraints.apply`; pin, axis and
plane constraints then override on their own vertices (a pinned vertex inside a rigid region
stays at its rest position, so such a region is only as rigid as its pins allow).
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from foldgen.errors import RecipeError

CONSTRAINT_TYPES = ("pin", "axis", "plane", "rigid")

# Eigenvalues of the blocked-direction Gram matrix below this count as "direction allowed".
# The Gram entries are sums of products of unit vectors, so round-off is ~1e-16; an axis and a
# plane normal must be within ~1e-4 rad of perpendicular to be read as "axis in the plane".
_NULL_TOL = 1e-8


@dataclass(frozen=True, eq=False)
class ConstraintSpec:
    """One constraint on a vertex selection.

    Parameters
    ----------
    type : {"pin", "axis", "plane", "rigid"}
    vertex_mask : (n,) bool
        The selected vertices.
    axis : (3,) float or None
        Direction of motion for ``axis`` (any non-zero length).
    normal : (3,) float or None
        Plane normal for ``plane`` (any non-zero length).
    name : str
        Label used in error messages.
    """

    type: str
    vertex_mask: np.ndarray
    axis: np.ndarray | None = None
    normal: np.ndarray | None = None
    name: str = ""


def _label(index, spec):
    label = f"constraint[{index}]"
    return label + (f" '{spec.name}'" if spec.name and spec.name != label else "")


def _unit_vector(value, index, spec, key):
    if value is None:
        raise RecipeError(f"{_label(index, spec)} of type '{spec.type}' needs `{key}` "
                          f"(a 3-vector), got none")
    vec = np.asarray(value, dtype=np.float64)
    if vec.shape != (3,) or not np.all(np.isfinite(vec)):
        raise RecipeError(f"{_label(index, spec)}: `{key}` must be 3 finite numbers, "
                          f"got {np.asarray(value).tolist()!r}")
    length = float(np.linalg.norm(vec))
    if length == 0.0:
        raise RecipeError(f"{_label(index, spec)}: `{key}` must have non-zero length, "
                          f"got {vec.tolist()!r}")
    return vec / length


def _checked_mask(index, spec, n):
    if spec.type not in CONSTRAINT_TYPES:
        raise RecipeError(f"{_label(index, spec)}: type must be one of {list(CONSTRAINT_TYPES)}, "
                          f"got {spec.type!r}")
    mask = np.asarray(spec.vertex_mask)
    if mask.shape != (n,) or mask.dtype != bool:
        raise RecipeError(f"{_label(index, spec)}: vertex mask must be ({n},) bool, "
                          f"got shape {mask.shape} dtype {mask.dtype}")
    if not mask.any():
        raise RecipeError(f"{_label(index, spec)}: selection is empty; expected at least one "
                          f"of the {n} vertices")
    return mask


def _rigid_components(rigid_masks, n, faces):
    """Vertex index arrays of the rigid bodies (see :class:`Constraints`)."""
    bodies = []
    for mask in rigid_masks:
        if faces is None:
            bodies.append(np.flatnonzero(mask))
            continue
        f = np.asarray(faces, dtype=np.int64)
        a = f.ravel()
        b = np.roll(f, -1, axis=1).ravel()
        keep = mask[a] & mask[b]
        graph = coo_matrix((np.ones(int(keep.sum())), (a[keep], b[keep])), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        sel = np.flatnonzero(mask)
        _, comp = np.unique(label[sel], return_inverse=True)
        order = np.argsort(comp, kind="stable")
        split = np.flatnonzero(np.diff(comp[order])) + 1
        bodies.extend(np.split(sel[order], split))
    # Bodies sharing a vertex cannot move independently: merge them through the bipartite
    # body-vertex graph (bodies are nodes 0..nb-1, vertices nb..nb+n-1).
    nb = len(bodies)
    if nb > 1:
        rows = np.concatenate([np.full(len(b), k) for k, b in enumerate(bodies)])
        cols = nb + np.concatenate(bodies)
        graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(nb + n, nb + n))
        _, label = connected_components(graph, directed=False)
        body_label = label[:nb]
        bodies = [np.unique(np.concatenate([bodies[k] for k in np.flatnonzero(body_label == lab)]))
                  for lab in np.unique(body_label)]
    return [np.asarray(b, dtype=np.int64) for b in bodies]


def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Best rigid transform (proper rotation, no scaling) taking ``source`` onto ``target``.

    Parameters
    ----------
    source, target : (k, 3) float64
        Corresponding points.

    Returns
    -------
    rotation : (3, 3) float64
        ``det = +1``; minimises ``sum |R (s - cs) + ct - t|^2``.
    source_centroid, target_centroid : (3,) float64
    """
    s = np.asarray(source, dtype=np.float64)
    t = np.asarray(target, dtype=np.float64)
    cs = s.mean(axis=0)
    ct = t.mean(axis=0)
    h = (s - cs).T @ (t - ct)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    if d == 0.0:
        d = 1.0
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rotation, cs, ct


class Constraints:
    """Precomputed constraint state for one mesh.

    Parameters
    ----------
    rest_positions : (n, 3) float64
        Positions the pins hold and the lines/planes/rigid bodies pass through.
    specs : sequence of ConstraintSpec
    faces : (m, 3) int, optional
        When given, each rigid spec's selection is split into its edge-connected components,
        each its own rigid body (``boundary`` on a cylinder gives two independent rims).
        Without faces each rigid spec is one body. Bodies that share a vertex are merged.

    Attributes
    ----------
    fixed_mask : (n,) bool
        Vertices that cannot move (pins, and vertices whose combined constraints leave nothing).
    rigid_groups : list of (k,) int64
        Vertex indices of each rigid body.
    """

    def __init__(self, rest_positions: npt.ArrayLike, specs: Iterable[ConstraintSpec],
                 faces: np.ndarray | None = None) -> None:
        rest = np.array(rest_positions, dtype=np.float64)  # own copy: never aliases the input
        if rest.ndim != 2 or rest.shape[1] != 3:
            raise RecipeError(f"constraints: rest positions must be (n, 3), got {rest.shape}")
        n = len(rest)
        self.rest_positions = rest
        self.n_vertices = n
        self.specs = tuple(specs)

        gram = np.zeros((n, 3, 3))
        sliding = np.zeros(n, dtype=bool)
        count = np.zeros(n, dtype=np.int64)
        single_dir = np.zeros((n, 3))       # the axis / normal of a vertex with one constraint
        single_kind = np.zeros(n, dtype=np.int8)  # 1 axis, 2 plane
        fixed = np.zeros(n, dtype=bool)
        rigid_masks = []
        for index, spec in enumerate(self.specs):
            mask = _checked_mask(index, spec, n)
            if spec.type == "pin":
                fixed |= mask
            elif spec.type == "axis":
                a = _unit_vector(spec.axis, index, spec, "axis")
                gram[mask] += np.eye(3) - np.outer(a, a)
                single_dir[mask] = a
                single_kind[mask] = 1
            elif spec.type == "plane":
                m = _unit_vector(spec.normal, index, spec, "normal")
                gram[mask] += np.outer(m, m)
                single_dir[mask] = m
                single_kind[mask] = 2
            else:
                rigid_masks.append(mask)
            if spec.type in ("axis", "plane"):
                sliding |= mask
                count[mask] += 1

        # Vertices in several sliders: the allowed subspace is the null space of the Gram
        # matrix of blocked directions; reduce it to the same line / plane / nothing forms.
        multi = np.flatnonzero(sliding & (count > 1) & ~fixed)
        if len(multi):
            w, vec = np.linalg.eigh(gram[multi])
            free = w < _NULL_TOL
            n_free = free.sum(axis=1)
            fixed[multi[n_free == 0]] = True
            line = n_free == 1
            single_kind[multi[line]] = 1
            single_dir[multi[line]] = vec[line, :, 0]   # eigh sorts ascending: column 0
            plane = n_free == 2
            single_kind[multi[plane]] = 2
            single_dir[multi[plane]] = vec[plane, :, 2]
            # three free directions cannot happen with count > 1 (each slider blocks one)
        sliding &= ~fixed
        self.fixed_mask = fixed
        self._fixed_index = np.flatnonzero(fixed)
        self._axis_index = np.flatnonzero(sliding & (single_kind == 1))
        self._axis_dir = single_dir[self._axis_index].copy()
        self._plane_index = np.flatnonzero(sliding & (single_kind == 2))
        self._plane_normal = single_dir[self._plane_index].copy()
        self.rigid_groups = _rigid_components(rigid_masks, n, faces)
        self._applied: np.ndarray | None = None     # positions returned by the last apply() (rigid projection)

    @property
    def pins_only(self) -> bool:
        """Whether every constraint is a pin (no axis, plane or rigid body)."""
        return not (self.rigid_groups or len(self._axis_index) or len(self._plane_index))

    def hold_pins(self, positions: np.ndarray, velocity: np.ndarray) -> None:
        """:meth:`apply` and :meth:`project_velocity` in place, for pins only (``pins_only``):
        pinned rows of ``positions`` (n,3) set to their rest positions and of ``velocity``
        (n,3) to zero — the same values, without the two (n,3) copies of an iteration."""
        if not self.pins_only:
            raise ValueError("hold_pins handles pins only; these constraints have axes, "
                             "planes or rigid bodies: use apply and project_velocity")
        if positions.shape != (self.n_vertices, 3) or velocity.shape != (self.n_vertices, 3):
            raise ValueError(f"positions and velocity must be ({self.n_vertices}, 3); received "
                             f"{positions.shape} and {velocity.shape}")
        positions[self._fixed_index] = self.rest_positions[self._fixed_index]
        velocity[self._fixed_index] = 0.0

    # -- velocity-like quantities -------------------------------------------------------------
    def project_displacement(self, dx: npt.ArrayLike, positions: np.ndarray | None = None
                             ) -> np.ndarray:
        """Remove the forbidden part of a per-vertex displacement (or force, or velocity).

        Parameters
        ----------
        dx : (n, 3) float64
        positions : (n, 3) float64, optional
            Current positions. Each rigid body's displacements are replaced by their
            least-squares infinitesimal rigid motion ``v + w x (p - c)`` about the body's
            current centroid. Without it the positions returned by the last :meth:`apply`
            are used (the relaxation projects forces and velocities right after applying
            the constraints, and passes no positions); before any :meth:`apply` rigid bodies
            are left to :meth:`apply`. Unprojected, a rigid band's internal forces never
            vanish (its residual cannot fall) and its vertices gather velocity that the
            snap in :meth:`apply` throws away: the sleeve with two bands diverged
            (residual 1e5 after 1,026 iterations).

        Returns
        -------
        (n, 3) float64
            Pins: zero; axis: ``(dx.a) a``; plane: ``dx - (dx.n) n``; several: the
            projection onto the intersection (module docstring).
        """
        out = np.array(dx, dtype=np.float64)
        if out.shape != (self.n_vertices, 3):
            raise ValueError(f"dx must be ({self.n_vertices}, 3), got {out.shape}")
        if positions is None:
            positions = self._applied
        if positions is not None and self.rigid_groups:
            pos = np.asarray(positions, dtype=np.float64)
            for body in self.rigid_groups:
                out[body] = _rigid_velocity_projection(pos[body], out[body])
        if len(self._axis_index):
            d = out[self._axis_index]
            a = self._axis_dir
            out[self._axis_index] = np.einsum("ij,ij->i", d, a)[:, None] * a
        if len(self._plane_index):
            d = out[self._plane_index]
            m = self._plane_normal
            out[self._plane_index] = d - np.einsum("ij,ij->i", d, m)[:, None] * m
        out[self._fixed_index] = 0.0
        return out

    def project_velocity(self, velocity: npt.ArrayLike, positions: np.ndarray | None = None
                         ) -> np.ndarray:
        """Same projection as :meth:`project_displacement`, for velocities."""
        return self.project_displacement(velocity, positions)

    # -- positions ------------------------------------------------------------------------------
    def apply(self, positions: npt.ArrayLike) -> np.ndarray:
        """Return positions that satisfy every constraint.

        Rigid bodies are snapped to the Kabsch transform of their rest positions onto the
        current ones; axis/plane vertices are projected onto the line/plane through their
        rest position; pinned vertices are set bit-for-bit to their rest positions.

        Parameters
        ----------
        positions : (n, 3) float64

        Returns
        -------
        (n, 3) float64, a new array.
        """
        out = np.array(positions, dtype=np.float64)
        if out.shape != (self.n_vertices, 3):
            raise ValueError(f"positions must be ({self.n_vertices}, 3), got {out.shape}")
        rest = self.rest_positions
        for body in self.rigid_groups:
            r0 = rest[body]
            rotation, c0, c1 = kabsch(r0, out[body])
            out[body] = (r0 - c0) @ rotation.T + c1
        if len(self._axis_index):
            r = rest[self._axis_index]
            a = self._axis_dir
            t = np.einsum("ij,ij->i", out[self._axis_index] - r, a)
            out[self._axis_index] = r + t[:, None] * a
        if len(self._plane_index):
            r = rest[self._plane_index]
            m = self._plane_normal
            p = out[self._plane_index]
            out[self._plane_index] = p - np.einsum("ij,ij->i", p - r, m)[:, None] * m
        out[self._fixed_index] = rest[self._fixed_index]
        if self.rigid_groups:
            self._applied = out.copy()
        return out


def _rigid_velocity_projection(points, dx):
    """Least-squares rigid velocity field ``v + w x (p - c)`` fitting ``dx`` on ``points``."""
    c = points.mean(axis=0)
    r = points - c
    v = dx.mean(axis=0)
    # Minimise sum |dx_i - v - w x r_i|^2 over w: (sum |r|^2 I - r r^T) w = sum r x dx.
    inertia = np.eye(3) * np.einsum("ij,ij->", r, r) - r.T @ r
    torque = np.cross(r, dx - v).sum(axis=0)
    w = np.linalg.lstsq(inertia, torque, rcond=None)[0]
    return v + np.cross(w, r)


def apply_constraints(positions: npt.ArrayLike, rest_positions: npt.ArrayLike,
                      specs: Iterable[ConstraintSpec], faces: np.ndarray | None = None
                      ) -> np.ndarray:
    """One-shot :meth:`Constraints.apply` (builds the state, applies it once)."""
    return Constraints(rest_positions, specs, faces=faces).apply(positions)
