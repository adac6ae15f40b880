"""The :class:`Surface` container every stage passes around.

A surface is a welded triangle mesh (one vertex per position, so closed surfaces stay closed for
the solver) with UVs per face corner (seams need no duplicated vertices), named vertex groups
(primitive sides, file groups) and per-vertex float attributes.

The constructor copies every array it is given into read-only arrays of the documented dtype, so
neither the caller's arrays nor the surface's can be changed behind the other's back. It checks
shapes, dtypes and index ranges, not geometry: NaN coordinates, duplicates, non-manifold edges
and orientation are :func:`foldgen.surface.checks.check_surface`'s business.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt

from foldgen.errors import MeshError
from foldgen.surface.topology import face_normals_and_areas, mesh_edges

__all__ = ["Surface", "vertex_uv_from_corners"]


def _frozen(array):
    array.setflags(write=False)
    return array


def _as_float_array(value, shape_tail, what, name):
    try:
        array = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise MeshError(f"surface {name!r}: {what} must be a float array, got {type(value).__name__}") from exc
    if array.ndim != 1 + len(shape_tail) or tuple(array.shape[1:]) != tuple(shape_tail):
        expected = "(n" + "".join(f", {k}" for k in shape_tail) + ")"
        raise MeshError(f"surface {name!r}: {what} must have shape {expected}, got {array.shape}")
    return array


def vertex_uv_from_corners(faces: np.ndarray, corner_uv: np.ndarray, n_vertices: int
                           ) -> np.ndarray:
    """One corner's UV per vertex (the first corner met in face order).

    Parameters
    ----------
    faces : (m, 3) int array
    corner_uv : (m, 3, 2) float array
    n_vertices : int

    Returns
    -------
    vertex_uv : (n, 2) float64
        Unreferenced vertices get (0, 0).
    """
    faces = np.asarray(faces, dtype=np.int64).ravel()
    corner_uv = np.asarray(corner_uv, dtype=np.float64).reshape(-1, 2)
    vertex_uv = np.zeros((n_vertices, 2), dtype=np.float64)
    # Assigning in reverse order lets the first corner of each vertex win.
    vertex_uv[faces[::-1]] = corner_uv[::-1]
    return vertex_uv


@dataclass(frozen=True, eq=False)
class Surface:
    """A welded triangle mesh with corner UVs, vertex groups and vertex attributes.

    Attributes
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int32
        Counter-clockwise seen from the side the normal points to.
    corner_uv : (m, 3, 2) float64 or None
        UV of each face corner; seams are corners of one vertex with different UVs.
    vertex_uv : (n, 2) float64 or None
        One corner's UV per vertex; derived from ``corner_uv`` when not given.
    vertex_groups : dict[str, (n,) bool]
        Named selections; primitives put their sides here.
    vertex_attributes : dict[str, (n,) or (n, k) float64]
    name : str
    """

    vertices: np.ndarray
    faces: np.ndarray
    corner_uv: np.ndarray | None = None
    vertex_uv: np.ndarray | None = None
    vertex_groups: dict = field(default_factory=dict)
    vertex_attributes: dict = field(default_factory=dict)
    name: str = "surface"

    def __post_init__(self):
        name = str(self.name)
        vertices = _as_float_array(self.vertices, (3,), "vertices", name)
        n = len(vertices)
        faces_in = np.asarray(self.faces)
        if faces_in.size == 0:
            faces_in = faces_in.reshape(0, 3)
        if faces_in.ndim != 2 or faces_in.shape[1] != 3:
            raise MeshError(f"surface {name!r}: faces must have shape (m, 3), got {faces_in.shape}")
        if faces_in.dtype.kind not in "iu":
            if faces_in.dtype.kind == "f" and np.all(np.isfinite(faces_in)) and np.all(faces_in == np.round(faces_in)):
                faces_in = faces_in.astype(np.int64)
            else:
                raise MeshError(f"surface {name!r}: faces must be integer vertex indices, got dtype {faces_in.dtype}")
        if faces_in.size and (faces_in.min() < 0 or faces_in.max() >= n):
            raise MeshError(
                f"surface {name!r}: face indices must lie in [0, {n - 1}] for {n} vertices, "
                f"got range [{faces_in.min()}, {faces_in.max()}]"
            )
        faces = np.array(faces_in, dtype=np.int32, copy=True)
        m = len(faces)

        corner_uv = None
        if self.corner_uv is not None:
            corner_uv = _as_float_array(self.corner_uv, (3, 2), "corner_uv", name)
            if len(corner_uv) != m:
                raise MeshError(f"surface {name!r}: corner_uv must have shape ({m}, 3, 2), got {corner_uv.shape}")
        vertex_uv = None
        if self.vertex_uv is not None:
            vertex_uv = _as_float_array(self.vertex_uv, (2,), "vertex_uv", name)
            if len(vertex_uv) != n:
                raise MeshError(f"surface {name!r}: vertex_uv must have shape ({n}, 2), got {vertex_uv.shape}")
        elif corner_uv is not None:
            vertex_uv = vertex_uv_from_corners(faces, corner_uv, n)

        groups = {}
        for key, mask in dict(self.vertex_groups).items():
            mask = np.asarray(mask)
            if mask.shape != (n,):
                raise MeshError(f"surface {name!r}: vertex group {key!r} must have shape ({n},), got {mask.shape}")
            if mask.dtype != bool:
                if not np.all((mask == 0) | (mask == 1)):
                    raise MeshError(f"surface {name!r}: vertex group {key!r} must be boolean (0/1), got other values")
            groups[str(key)] = _frozen(np.array(mask, dtype=bool, copy=True))
        attributes = {}
        for key, values in dict(self.vertex_attributes).items():
            values = np.array(values, dtype=np.float64, copy=True)
            if values.ndim not in (1, 2) or len(values) != n:
                raise MeshError(
                    f"surface {name!r}: vertex attribute {key!r} must have shape ({n},) or ({n}, k), got {values.shape}"
                )
            attributes[str(key)] = _frozen(values)

        set_ = object.__setattr__
        set_(self, "name", name)
        set_(self, "vertices", _frozen(vertices))
        set_(self, "faces", _frozen(faces))
        set_(self, "corner_uv", None if corner_uv is None else _frozen(corner_uv))
        set_(self, "vertex_uv", None if vertex_uv is None else _frozen(vertex_uv))
        set_(self, "vertex_groups", groups)
        set_(self, "vertex_attributes", attributes)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @cached_property
    def _edge_topology(self):
        edges, face_edges = mesh_edges(self.faces)
        return _frozen(edges), _frozen(face_edges)

    @property
    def edges(self) -> np.ndarray:
        """Canonical edges (E, 2) int32 (see :func:`foldgen.surface.topology.mesh_edges`)."""
        return self._edge_topology[0]

    @property
    def face_edges(self) -> np.ndarray:
        """(m, 3) int32 canonical edge of each face side (k joins corners k and k+1)."""
        return self._edge_topology[1]

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    def face_areas(self) -> np.ndarray:
        """(m,) float64 triangle areas."""
        return face_normals_and_areas(self.vertices, self.faces)[1]

    def area(self) -> float:
        """Total area of the triangles, in square metres."""
        return float(self.face_areas().sum())

    def with_vertices(self, new_vertices: npt.ArrayLike) -> "Surface":
        """The same surface (faces, UVs, groups, attributes, name) at new positions.

        Parameters
        ----------
        new_vertices : (n, 3) float array, same n as ``self.vertices``
        """
        new_vertices = np.asarray(new_vertices)
        if new_vertices.shape != self.vertices.shape:
            raise MeshError(
                f"surface {self.name!r}: with_vertices needs shape {self.vertices.shape}, got {new_vertices.shape}"
            )
        return Surface(
            new_vertices,
            self.faces,
            self.corner_uv,
            self.vertex_uv,
            self.vertex_groups,
            self.vertex_attributes,
            self.name,
        )

    def replace(self, **changes: Any) -> "Surface":
        """A copy with some fields replaced (validated like a new surface)."""
        fields: dict[str, Any] = dict(
            vertices=self.vertices,
            faces=self.faces,
            corner_uv=self.corner_uv,
            vertex_uv=self.vertex_uv,
            vertex_groups=self.vertex_groups,
            vertex_attributes=self.vertex_attributes,
            name=self.name,
        )
        unknown = set(changes) - set(fields)
        if unknown:
            raise TypeError(f"Surface.replace: unknown fields {sorted(unknown)}")
        fields.update(changes)
        if "vertex_uv" not in changes and fields["corner_uv"] is not None and ({"faces", "corner_uv"} & set(changes)):
            # A new topology or UV layout makes the old per-vertex pick stale: derive it again.
            fields["vertex_uv"] = None
        return Surface(**fields)

    def __repr__(self):
        uv = "corner UVs" if self.corner_uv is not None else "no UVs"
        return (
            f"Surface({self.name!r}, {self.n_vertices} vertices, {self.n_faces} faces, {uv}, "
            f"groups={sorted(self.vertex_groups)}, attributes={sorted(self.vertex_attributes)})"
        )
