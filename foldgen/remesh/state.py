"""The remesher's state (arrays only) and its topology, rebuilt in O(m) by a numba kernel.

A :class:`RemeshState` is what the solver hands over between relaxation rounds: current
positions, faces, the rest metric as one rest length per canonical edge, and whatever is carried
per vertex, per face corner (UVs) and per face. Every operation returns a new state; inputs are
never mutated.

The topology of a state (canonical edges, their faces, vertex → face lists) is rebuilt after
every batched operation. ``mesh_edges`` sorts all half-edges (≈ 60 ms at 100k faces); the
bucket build here gives the same canonical order in a few milliseconds, which is what makes a
pass of many small rounds affordable.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import cast

import numpy as np
import numpy.typing as npt
from numba import njit

from foldgen.errors import MeshError


@njit(cache=True)
def _build_topology(faces: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                         np.ndarray, np.ndarray, np.ndarray,
                                                         np.ndarray]:
    m = faces.shape[0]
    count = np.zeros(n + 1, np.int64)
    for f in range(m):
        for k in range(3):
            a, b = faces[f, k], faces[f, (k + 1) % 3]
            count[min(a, b) + 1] += 1
    indptr = np.cumsum(count)
    fill = indptr[:-1].copy()
    slot_hi = np.empty(3 * m, np.int64)
    slot_he = np.empty(3 * m, np.int64)
    for f in range(m):
        for k in range(3):
            a, b = faces[f, k], faces[f, (k + 1) % 3]
            lo, hi = min(a, b), max(a, b)
            i = fill[lo]
            fill[lo] += 1
            slot_hi[i] = hi
            slot_he[i] = 3 * f + k
    # Insertion sort inside each bucket (buckets hold about a valence's worth of half-edges).
    for v in range(n):
        for i in range(indptr[v] + 1, indptr[v + 1]):
            h, e = slot_hi[i], slot_he[i]
            j = i - 1
            while j >= indptr[v] and slot_hi[j] > h:
                slot_hi[j + 1] = slot_hi[j]
                slot_he[j + 1] = slot_he[j]
                j -= 1
            slot_hi[j + 1] = h
            slot_he[j + 1] = e
    edges = np.empty((3 * m, 2), np.int32)
    face_edges = np.empty((m, 3), np.int32)
    edge_faces = np.full((3 * m, 2), -1, np.int32)
    edge_local = np.full((3 * m, 2), -1, np.int8)
    edge_count = np.zeros(3 * m, np.int32)
    n_edges = 0
    for v in range(n):
        for i in range(indptr[v], indptr[v + 1]):
            if i == indptr[v] or slot_hi[i] != slot_hi[i - 1]:
                edges[n_edges, 0] = v
                edges[n_edges, 1] = slot_hi[i]
                n_edges += 1
            e = n_edges - 1
            f, k = slot_he[i] // 3, slot_he[i] % 3
            face_edges[f, k] = e
            c = edge_count[e]
            if c < 2:
                edge_faces[e, c] = f
                edge_local[e, c] = k
            edge_count[e] = c + 1
    vf_count = np.zeros(n + 1, np.int64)
    for f in range(m):
        for k in range(3):
            vf_count[faces[f, k] + 1] += 1
    vf_indptr = np.cumsum(vf_count)
    vf_fill = vf_indptr[:-1].copy()
    vf_faces = np.empty(3 * m, np.int32)
    for f in range(m):
        for k in range(3):
            v = faces[f, k]
            vf_faces[vf_fill[v]] = f
            vf_fill[v] += 1
    return (edges[:n_edges].copy(), face_edges, edge_faces[:n_edges].copy(),
            edge_local[:n_edges].copy(), edge_count[:n_edges].copy(), vf_indptr, vf_faces)


@dataclass(frozen=True, eq=False)
class Topology:
    """Canonical edges and incidences of a face list.

    Attributes
    ----------
    edges : (E, 2) int32
        As :func:`foldgen.surface.topology.mesh_edges` (same order).
    face_edges : (m, 3) int32
        ``face_edges[f, k]`` joins ``faces[f, k]`` and ``faces[f, (k+1) % 3]``.
    edge_faces : (E, 2) int32
        The (first two) faces of each edge, -1 where missing.
    edge_local : (E, 2) int8
        Local index k of the edge in each of those faces.
    edge_count : (E,) int32
        Number of faces on each edge.
    vf_indptr : (n+1,) int64, vf_faces : (3m,) int32
        CSR list of the faces around each vertex.
    vertex_boundary : (n,) bool
    """

    edges: np.ndarray
    face_edges: np.ndarray
    edge_faces: np.ndarray
    edge_local: np.ndarray
    edge_count: np.ndarray
    vf_indptr: np.ndarray
    vf_faces: np.ndarray
    vertex_boundary: np.ndarray


def build_topology(faces: npt.ArrayLike, n_vertices: int) -> Topology:
    """One-shot :class:`Topology` of ``faces`` (m,3) over ``n_vertices`` vertices."""
    faces = np.ascontiguousarray(faces, dtype=np.int32)
    parts = _build_topology(faces, int(n_vertices))
    edges, edge_count = parts[0], parts[4]
    boundary = np.zeros(int(n_vertices), bool)
    boundary[edges[edge_count == 1].ravel()] = True
    return Topology(*parts, vertex_boundary=boundary)


def _checked(value, shape_tail, what, n, dtype=None):
    a = np.array(value, dtype=dtype, copy=True)
    if a.ndim < 1 or len(a) != n or (shape_tail is not None and a.shape[1:] != shape_tail):
        raise MeshError(f"remesh state: {what} must have shape ({n}, ...); received {a.shape}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class RemeshState:
    """What the remesher reads and returns (arrays in, arrays out).

    Attributes
    ----------
    vertex_position : (n, 3) float64
        Current positions.
    faces : (m, 3) int32
        Consistently oriented, manifold.
    edge_rest_length : (E,) float64
        Rest metric, one length per canonical edge (``mesh_edges`` order). Rest triangles are
        built from these lengths alone and need not be embeddable.
    edge_metric : dict[str, (E,) float64]
        Further per-edge lengths transferred exactly like the rest length (e.g. the solver's
        target rest length of the final stage).
    vertex_data : dict[str, (n,) or (n, k)]
        Carried per vertex. float: interpolated (split at the midpoint, collapse at the merged
        point); bool (groups, pins, contacts): a new vertex is in a set when both ends are, and a
        collapse is refused where they differ; int: copied from the first end.
    vertex_axial : tuple of str
        Names in ``vertex_data`` of (n, 3) axial unit vectors (d ≡ −d, e.g. the fold
        direction): sign-aligned before interpolation, then renormalised.
    vertex_locked : (n,) bool or None
        Pinned / fixed vertices: never moved, never removed (new vertices between two locked
        ones are locked).
    corner_uv : (m, 3, 2) float64 or None
    face_data : dict[str, (m, ...)]
        Carried per face: split and flipped faces keep their parent's value.
    """

    vertex_position: np.ndarray
    faces: np.ndarray
    edge_rest_length: np.ndarray
    edge_metric: dict = field(default_factory=dict)
    vertex_data: dict = field(default_factory=dict)
    vertex_axial: tuple = ()
    # None: nothing locked; __post_init__ makes it (n,) bool, so a built state always has one
    vertex_locked: np.ndarray = None  # type: ignore[assignment]
    corner_uv: np.ndarray | None = None
    face_data: dict = field(default_factory=dict)
    _topology: Topology | None = field(default=None, repr=False)

    def __post_init__(self):
        x = np.array(self.vertex_position, dtype=np.float64, copy=True)
        if x.ndim != 2 or x.shape[1] != 3:
            raise MeshError(f"remesh state: vertex_position must have shape (n, 3); "
                            f"received {x.shape}")
        if not np.isfinite(x).all():
            raise MeshError("remesh state: vertex_position contains NaN or infinite values")
        n = len(x)
        f = np.asarray(self.faces)
        if f.ndim != 2 or f.shape[1] != 3 or f.dtype.kind not in "iu":
            raise MeshError(f"remesh state: faces must be (m, 3) integers; received "
                            f"{f.shape} {f.dtype}")
        if f.size and (f.min() < 0 or f.max() >= n):
            raise MeshError(f"remesh state: faces index vertices outside 0..{n - 1}: "
                            f"range {f.min()}..{f.max()}")
        f = np.array(f, dtype=np.int32, copy=True)
        x.setflags(write=False)
        f.setflags(write=False)
        object.__setattr__(self, "vertex_position", x)
        object.__setattr__(self, "faces", f)
        if self._topology is None:
            object.__setattr__(self, "_topology", build_topology(f, n))
        E = len(self.topology.edges)
        rest = _checked(self.edge_rest_length, (), "edge_rest_length", E, np.float64)
        if not (np.isfinite(rest).all() and (rest > 0).all()):
            raise MeshError("remesh state: edge_rest_length must be finite and > 0")
        object.__setattr__(self, "edge_rest_length", rest)
        object.__setattr__(self, "edge_metric", {str(k): _checked(v, (), f"edge_metric[{k!r}]",
                                                                  E, np.float64)
                                                 for k, v in dict(self.edge_metric).items()})
        data = {}
        for k, v in dict(self.vertex_data).items():
            data[str(k)] = _checked(v, None, f"vertex_data[{k!r}]", n)
        object.__setattr__(self, "vertex_data", data)
        axial = tuple(str(k) for k in self.vertex_axial)
        for k in axial:
            if k not in data or data[k].shape != (n, 3):
                raise MeshError(f"remesh state: axial field {k!r} must be an (n, 3) entry of "
                                f"vertex_data; received {None if k not in data else data[k].shape}")
        object.__setattr__(self, "vertex_axial", axial)
        locked = (np.zeros(n, bool) if self.vertex_locked is None
                  else _checked(self.vertex_locked, (), "vertex_locked", n, bool))
        object.__setattr__(self, "vertex_locked", locked)
        if self.corner_uv is not None:
            uv = _checked(self.corner_uv, (3, 2), "corner_uv", len(f), np.float64)
            object.__setattr__(self, "corner_uv", uv)
        object.__setattr__(self, "face_data", {str(k): _checked(v, None, f"face_data[{k!r}]",
                                                                len(f))
                                               for k, v in dict(self.face_data).items()})

    @property
    def topology(self) -> Topology:
        return cast(Topology, self._topology)     # built in __post_init__

    @property
    def n_vertices(self) -> int:
        return len(self.vertex_position)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    def face_metric(self) -> np.ndarray:
        """(K, m, 3) per-face-side lengths: rest first, then ``edge_metric`` in key order."""
        fe = self.topology.face_edges
        out = np.empty((1 + len(self.edge_metric), len(self.faces), 3))
        out[0] = self.edge_rest_length[fe]
        for i, v in enumerate(self.edge_metric.values()):
            out[1 + i] = v[fe]
        return out


def replace_state(state: RemeshState, *, vertex_position: np.ndarray, faces: npt.ArrayLike,
                  face_metric: np.ndarray, vertex_data: dict[str, np.ndarray],
                  vertex_locked: np.ndarray, corner_uv: np.ndarray | None,
                  face_data: dict[str, np.ndarray]) -> RemeshState:
    """New state from per-face-side lengths (K, m, 3): each edge takes the mean of its sides."""
    faces = np.ascontiguousarray(faces, dtype=np.int32)
    topo = build_topology(faces, len(vertex_position))
    fe = topo.face_edges.ravel()
    E = len(topo.edges)
    count = np.bincount(fe, minlength=E)
    edge_lengths = [np.bincount(fe, weights=fm.ravel(), minlength=E) / count
                    for fm in face_metric]
    new = RemeshState(vertex_position, faces, edge_lengths[0],
                      edge_metric=dict(zip(state.edge_metric.keys(), edge_lengths[1:])),
                      vertex_data=vertex_data, vertex_axial=state.vertex_axial,
                      vertex_locked=vertex_locked, corner_uv=corner_uv, face_data=face_data,
                      _topology=topo)
    return new


def corner_angles(face_length: np.ndarray) -> np.ndarray:
    """Interior angles (m, 3) from side lengths (m, 3) (column k joins corners k, k+1).

    Angle k sits at corner k, opposite side (k+1) % 3. Lengths breaking the triangle
    inequality give angles of 0 or π.
    """
    l0, l1, l2 = face_length[..., 0], face_length[..., 1], face_length[..., 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        c0 = (l0 * l0 + l2 * l2 - l1 * l1) / (2 * l0 * l2)
        c1 = (l0 * l0 + l1 * l1 - l2 * l2) / (2 * l0 * l1)
        c2 = (l1 * l1 + l2 * l2 - l0 * l0) / (2 * l1 * l2)
    c = np.stack([c0, c1, c2], axis=-1)
    return np.arccos(np.clip(np.nan_to_num(c, nan=1.0), -1.0, 1.0))


def face_lengths_3d(vertex_position: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m, 3) current side lengths, column k joining corners k and k+1."""
    p = vertex_position[faces]
    return np.linalg.norm(p[:, [1, 2, 0]] - p, axis=2)
