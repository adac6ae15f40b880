"""Direction specs of expansion layers → unit tangent vectors.

Every direction is evaluated at k points given their positions, unit normals, UVs and the UV
Jacobian ``(dp/du, dp/dv)`` of the face the point lies in (or the area-weighted mean of the
faces around a vertex). The *UV frame* ``(t_u, t_v)`` is that Jacobian orthonormalised against the
normal: ``t_u = normalize(dp/du projected)``, ``t_v = normalize(dp/dv projected, minus its t_u
part)``, so ``uv_angle = 90`` follows +v even on mirrored charts.

Where a direction degenerates -- a vector parallel to the normal, a point on the axis of
``around``/``radial``, a zero vector in a direction map, a point where a stroke has no
direction -- the UV frame's ``t_u`` is used instead and the point is flagged; the caller reports
how many flagged points the layer actually acts on. Where the UV frame itself is undefined (no UVs, a triangle of zero UV area) ``t_u``
is the world axis least aligned with the normal, projected (also counted).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from foldgen.errors import FieldError

if TYPE_CHECKING:
    from foldgen.expansion.fields import Field, StrokeField

DIRECTION_KEYS = ("uv_angle", "vector", "around", "along", "radial", "map", "follow_stroke")


def face_uv_jacobians(vertices: np.ndarray, faces: np.ndarray, corner_uv: np.ndarray | None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Per-face ``dp/du`` and ``dp/dv`` from corner UVs.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    corner_uv : (m, 3, 2) float or None

    Returns
    -------
    dpdu, dpdv : (m, 3) float64
        Zero rows where the face has no UV area (or there are no UVs).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if corner_uv is None:
        return np.zeros((len(f), 3)), np.zeros((len(f), 3))
    uv = np.asarray(corner_uv, dtype=np.float64)
    e1, e2 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    scale = np.maximum(np.abs(d1).max(axis=1), np.abs(d2).max(axis=1)) ** 2
    ok = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)[:, None]
    dpdu = (d2[:, 1:2] * e1 - d1[:, 1:2] * e2) * inv
    dpdv = (d1[:, 0:1] * e2 - d2[:, 0:1] * e1) * inv
    return dpdu, dpdv


def vertex_uv_jacobians(vertices: np.ndarray, faces: np.ndarray, corner_uv: np.ndarray | None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted mean of the face Jacobians around each vertex, (n, 3) twice."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    dpdu, dpdv = face_uv_jacobians(v, f, corner_uv)
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]),
                                axis=1)[:, None]
    out_u, out_v = np.zeros_like(v), np.zeros_like(v)
    for k in range(3):
        np.add.at(out_u, f[:, k], area * dpdu)
        np.add.at(out_v, f[:, k], area * dpdv)
    return out_u, out_v


def _project(vec, n):
    return vec - n * np.einsum("ij,ij->i", vec, n)[:, None]


def _normalise(vec, threshold):
    """Unit rows and a mask of rows whose norm is at or below ``threshold`` (left as zeros)."""
    norm = np.sqrt(np.einsum("ij,ij->i", vec, vec))
    bad = ~(norm > threshold)
    out = vec / np.where(bad, 1.0, norm)[:, None]
    out[bad] = 0.0
    return out, bad


def world_fallback_tangent(n: np.ndarray) -> np.ndarray:
    """The world axis least aligned with each normal, projected to the tangent plane, unit."""
    axis = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    return _normalise(_project(axis, n), 0.0)[0]


def orthonormal_uv_frame(dpdu: np.ndarray, dpdv: np.ndarray, normals: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """UV frame ``(t_u, t_v)`` orthonormal in the tangent plane of ``normals``.

    Returns
    -------
    t_u, t_v : (k, 3) float64
    degenerate : (k,) bool
        Where ``dp/du`` vanished in the tangent plane and a world axis stands in for it.
    """
    n = np.asarray(normals, dtype=np.float64)
    dpdu = np.asarray(dpdu, dtype=np.float64)
    dpdv = np.asarray(dpdv, dtype=np.float64)
    scale = np.maximum(np.linalg.norm(dpdu, axis=1), np.linalg.norm(dpdv, axis=1))
    t_u, bad_u = _normalise(_project(dpdu, n), 1e-9 * scale)
    bad_u |= scale == 0
    t_u[bad_u] = world_fallback_tangent(n[bad_u])
    pv = _project(dpdv, n)
    pv -= t_u * np.sum(pv * t_u, axis=1, keepdims=True)
    t_v, bad_v = _normalise(pv, 1e-9 * np.maximum(scale, 1e-300))
    t_v[bad_v] = np.cross(n[bad_v], t_u[bad_v])
    return t_u, t_v, bad_u


class Direction:
    """A direction spec ready to evaluate; subclasses implement ``_raw``."""

    kind = "direction"

    def evaluate(self, positions: np.ndarray, normals: np.ndarray, uv: np.ndarray | None,
                 dpdu: np.ndarray, dpdv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit tangent directions at k points.

        Parameters
        ----------
        positions : (k, 3) float
        normals : (k, 3) float
            Unit normals.
        uv : (k, 2) float or None
        dpdu, dpdv : (k, 3) float
            UV Jacobian at each point (zeros where unknown).

        Returns
        -------
        directions : (k, 3) float64
            Unit tangents.
        fallback : (k,) bool
            Points where the direction (or the UV frame it is defined in) degenerated and the
            UV frame's ``t_u`` (or a world axis) was used.
        """
        n = np.asarray(normals, dtype=np.float64)
        t_u, t_v, bad_frame = orthonormal_uv_frame(dpdu, dpdv, n)
        raw, bad = self._raw(np.asarray(positions, dtype=np.float64), n, uv, t_u, t_v,
                             np.asarray(dpdu, dtype=np.float64), np.asarray(dpdv, dtype=np.float64))
        d, small = _normalise(_project(raw, n), 0.0)
        bad = bad | small
        d[bad] = t_u[bad]
        return d, bad | (bad_frame & self.uses_uv_frame)

    uses_uv_frame = True

    def _raw(self, p, n, uv, t_u, t_v, dpdu, dpdv):
        raise NotImplementedError


class UVAngleDirection(Direction):
    kind = "uv_angle"

    def __init__(self, angle_deg: float) -> None:
        self.angle = np.deg2rad(float(angle_deg))

    def _raw(self, p, n, uv, t_u, t_v, dpdu, dpdv):
        return np.cos(self.angle) * t_u + np.sin(self.angle) * t_v, np.zeros(len(p), bool)


class VectorDirection(Direction):
    """A world vector (``vector`` or ``along``) projected to the tangent plane."""

    kind = "vector"
    uses_uv_frame = False

    def __init__(self, vector: Sequence[float], kind: str = "vector") -> None:
        self.vector = _vec3(vector, kind)
        self.kind = kind

    def _raw(self, p, n, uv, t_u, t_v, dpdu, dpdv):
        raw = _project(np.broadcast_to(self.vector, p.shape), n)
        bad = np.linalg.norm(raw, axis=1) <= 1e-6 * np.linalg.norm(self.vector)
        return raw, bad


class AroundDirection(Direction):
    """Circular: ``axis × (p - center)``, tangent-projected."""

    kind = "around"
    uses_uv_frame = False

    def __init__(self, axis: Sequence[float], center: Sequence[float]) -> None:
        self.axis = _unit_axis(axis, "around")
        self.center = _vec3(center, "center")

    def _raw(self, p, n, uv, t_u, t_v, dpdu, dpdv):
        rel = p - self.center
        raw = np.cross(self.axis, rel)
        bad = np.linalg.norm(raw, axis=1) <= 1e-12 * (1.0 + np.linalg.norm(rel, axis=1))
        return raw, bad


class RadialDirection(Direction):
    """Away from the axis through ``center``: ``(p - c)`` without its axis component."""

    kind = "radial"
    uses_uv_frame = False

    def __init__(self, axis: Sequence[float], center: Sequence[float]) -> None:
        self.axis = _unit_axis(axis, "radial")
        self.center = _vec3(center, "center")

    def _raw(self, p, n, uv, t_u, t_v, dpdu, dpdv):
        rel = p - self.center
        raw = rel - np.outer(rel @ self.axis, self.axis)
        bad = np.linalg.norm(raw, axis=1) <= 1e-12 * (1.0 + np.linalg.norm(rel, axis=1))
        return raw, bad


class MapDirection(Direction):
    """RGB direction map: ``(2r - 1, 2g - 1)`` in the UV frame, bilinear, tiled."""

    kind = "map"

    def __init__(self, path: str | Path, base_dir: str | Path | None = None) -> None:
        from foldgen.textures import load_texture

        path = Path(path)
        if base_dir is not None and not path.is_absolute():
            path = Path(base_dir) / path
        self.texture = load_texture(path)

    def _raw(self, p, n, uv, t_u, t_v, dpdu, dpdv):
        from foldgen.textures import sample_texture

        if uv is None:
            raise FieldError(f"direction map {self.texture.path} on a surface without UVs")
        a = 2.0 * sample_texture(self.texture, uv, "r") - 1.0
        b = 2.0 * sample_texture(self.texture, uv, "g") - 1.0
        raw = a[:, None] * t_u + b[:, None] * t_v
        return raw, np.hypot(a, b) <= 1e-6


class StrokeDirection(Direction):
    """Along the nearest segment of a stroke field (the brush follows its path)."""

    kind = "follow_stroke"

    def __init__(self, stroke_field: StrokeField) -> None:
        self.field = stroke_field
        self.uses_uv_frame = stroke_field.space == "uv"

    def _raw(self, p, n, uv, t_u, t_v, dpdu, dpdv):
        tan = self.field.tangent(p, uv)
        if tan.shape[1] == 2:
            # A UV direction maps to the surface through the Jacobian, not the orthonormal frame.
            raw = tan[:, :1] * dpdu + tan[:, 1:] * dpdv
        else:
            raw = tan
        return raw, np.linalg.norm(tan, axis=1) == 0


def _vec3(value, key):
    try:
        vec = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        vec = np.zeros(0)
    if vec.shape != (3,) or not np.all(np.isfinite(vec)):
        raise FieldError(f"direction: {key} must be a finite [x, y, z] vector, got {value!r}")
    return vec


def _unit_axis(value, key):
    vec = _vec3(value, key)
    norm = np.linalg.norm(vec)
    if norm == 0:
        raise FieldError(f"direction: {key} axis must be non-zero, got {value!r}")
    return vec / norm


def make_direction(spec: Mapping[str, Any] | None, *, magnitude: Field | None = None,
                   base_dir: str | Path | None = None) -> Direction:
    """Build a direction from a layer's ``direction`` table.

    Parameters
    ----------
    spec : dict or None
        Exactly one of ``uv_angle vector around along radial map follow_stroke`` (``center`` goes
        with ``around``/``radial``); keys that are None or False are absent. None or {} means
        ``uv_angle = 0``.
    magnitude : Field, optional
        The layer's magnitude field; ``follow_stroke`` needs it to be a stroke.
    base_dir : path, optional
        Folder that a relative ``map`` path is relative to.
    """
    spec = {} if spec is None else spec
    if not isinstance(spec, dict):
        raise FieldError(f"direction must be a table, got {spec!r}")
    unknown = sorted(set(k for k, v in spec.items() if v is not None)
                     - set(DIRECTION_KEYS) - {"center"})
    if unknown:
        raise FieldError(f"direction: unknown key(s) {', '.join(unknown)}; expected one of "
                         f"{', '.join(DIRECTION_KEYS)} (+ center)")
    given = [k for k in DIRECTION_KEYS if k != "uv_angle" and spec.get(k) not in (None, False)]
    angle = spec.get("uv_angle")
    if len(given) > 1 or (given and angle not in (None, 0, 0.0)):
        named = given + (["uv_angle"] if angle not in (None, 0, 0.0) else [])
        raise FieldError(f"direction: give exactly one of {', '.join(DIRECTION_KEYS)}, got "
                         f"{', '.join(named)}")
    center = spec.get("center")
    if center is not None and (not given or given[0] not in ("around", "radial")):
        raise FieldError("direction: center goes only with around or radial")
    center = [0.0, 0.0, 0.0] if center is None else center
    if not given:
        return UVAngleDirection(0.0 if angle is None else angle)
    key = given[0]
    value = spec[key]
    if key in ("vector", "along"):
        return VectorDirection(value, kind=key)
    if key == "around":
        return AroundDirection(value, center)
    if key == "radial":
        return RadialDirection(value, center)
    if key == "map":
        return MapDirection(value, base_dir)
    from foldgen.expansion.fields import StrokeField

    if value is not True:
        raise FieldError(f"direction: follow_stroke must be true, got {value!r}")
    if not isinstance(magnitude, StrokeField):
        raise FieldError("direction: follow_stroke needs the layer's magnitude to be a stroke "
                         f"field, got {getattr(magnitude, 'kind', 'none')}")
    return StrokeDirection(magnitude)
