"""Brush strokes: a polyline with a radius, a strength and a falloff profile.

The paper's brush dilates a disc whose ellipse follows the mouse path; here a stroke is that
path recorded as a polyline (in UV or world coordinates). Its value at a point is
``strength * falloff(distance to the polyline / radius)`` and its direction is the tangent of the
nearest segment (the path's travel direction), so a layer with ``follow_stroke`` stretches along
the path. Near a corner of the path, points whose nearest point is the corner vertex itself get
the bisector of the two segments, so the direction turns with the path instead of jumping across
the corner's whole outer wedge.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

from foldgen.errors import FieldError

FALLOFFS = ("linear", "smooth", "gaussian")
_GAUSS = 4.5  # exp(-4.5 t^2): sigma = radius / 3, rescaled to reach exactly 0 at t = 1
_CHUNK = 4_000_000


def falloff_profile(t: np.ndarray, kind: str) -> np.ndarray:
    """Radial profile: 1 at ``t = 0`` falling to 0 at ``t >= 1``.

    ``linear``: ``1 - t``; ``smooth``: ``1 - smoothstep(t)`` (zero slope at both ends);
    ``gaussian``: ``exp(-4.5 t²)`` shifted and rescaled so that it reaches 0 at ``t = 1``.
    """
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
    if kind == "linear":
        return 1.0 - t
    if kind == "smooth":
        return 1.0 - t * t * (3.0 - 2.0 * t)
    if kind == "gaussian":
        tail = np.exp(-_GAUSS)
        return (np.exp(-_GAUSS * t * t) - tail) / (1.0 - tail)
    raise FieldError(f"falloff must be one of {', '.join(FALLOFFS)}, got {kind!r}")


def nearest_on_polyline(points: np.ndarray, coords: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance from each coordinate to a polyline, and where the nearest point lies.

    Parameters
    ----------
    points : (p, d) float
        Polyline vertices in order, d = 2 or 3, consecutive duplicates allowed.
    coords : (k, d) float

    Returns
    -------
    distance : (k,) float64
    segment : (k,) int64
        Index of the nearest segment (into the de-duplicated polyline; -1 for a single point).
    t : (k,) float64
        Parameter of the nearest point on that segment, in [0, 1].
    """
    pts = _dedupe(points)
    coords = np.asarray(coords, dtype=np.float64)
    k = len(coords)
    if len(pts) == 1:
        return (np.linalg.norm(coords - pts[0], axis=1), np.full(k, -1, np.int64), np.zeros(k))
    a, b = pts[:-1], pts[1:]
    ab = b - a
    ab2 = np.sum(ab * ab, axis=1)
    distance = np.empty(k)
    segment = np.empty(k, np.int64)
    param = np.empty(k)
    step = max(1, _CHUNK // len(a))
    for lo in range(0, k, step):
        c = coords[lo:lo + step]
        rel = c[:, None, :] - a[None, :, :]
        t = np.clip(np.einsum("ksd,sd->ks", rel, ab) / ab2, 0.0, 1.0)
        d2 = np.sum((rel - t[..., None] * ab[None]) ** 2, axis=2)
        best = np.argmin(d2, axis=1)
        rows = np.arange(len(c))
        distance[lo:lo + step] = np.sqrt(d2[rows, best])
        segment[lo:lo + step] = best
        param[lo:lo + step] = t[rows, best]
    return distance, segment, param


def _dedupe(points):
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) == 0:
        raise FieldError(f"stroke points must be a list of [u, v] or [x, y, z] points, got shape "
                         f"{pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise FieldError("stroke points must be finite")
    keep = np.ones(len(pts), bool)
    keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
    return pts[keep]


class Stroke:
    """A brush stroke with precomputed segments.

    Parameters
    ----------
    points : (p, d) float
        Path, d = 2 (UV) or 3 (world).
    radius : float > 0
    strength : float
    falloff : {"linear", "smooth", "gaussian"}
    """

    def __init__(self, points: npt.ArrayLike, radius: float, strength: float = 1.0,
                 falloff: str = "smooth") -> None:
        self.points = _dedupe(points)
        self.dim = self.points.shape[1]
        if not np.isfinite(radius) or radius <= 0:
            raise FieldError(f"stroke radius must be > 0, got {radius!r}")
        if falloff not in FALLOFFS:
            raise FieldError(f"stroke falloff must be one of {', '.join(FALLOFFS)}, got {falloff!r}")
        self.radius = float(radius)
        self.strength = float(strength)
        self.falloff = falloff
        seg = np.diff(self.points, axis=0)
        length = np.linalg.norm(seg, axis=1, keepdims=True)
        self.segment_tangent = seg / length if len(seg) else np.zeros((0, self.dim))
        # Vertex tangents: the bisector of the two segments meeting there (the segment's own
        # tangent at the ends, and where a hairpin turn makes the bisector vanish).
        if len(seg):
            tan = self.segment_tangent
            inner = tan[:-1] + tan[1:]
            norm = np.linalg.norm(inner, axis=1, keepdims=True)
            inner = np.where(norm > 1e-9, inner / np.maximum(norm, 1e-300), tan[1:])
            self.vertex_tangent = np.concatenate([tan[:1], inner, tan[-1:]])
        else:
            self.vertex_tangent = np.zeros((1, self.dim))

    def _coords(self, coords):
        coords = np.asarray(coords, dtype=np.float64)
        if coords.ndim != 2 or coords.shape[1] != self.dim:
            raise FieldError(f"stroke of {self.dim}D points evaluated at coordinates of shape "
                             f"{coords.shape}")
        return coords

    def value(self, coords: np.ndarray) -> np.ndarray:
        """``strength * falloff(distance / radius)`` at (k, d) coordinates, shape (k,)."""
        distance, _, _ = nearest_on_polyline(self.points, self._coords(coords))
        return self.strength * falloff_profile(distance / self.radius, self.falloff)

    def tangent(self, coords: np.ndarray) -> np.ndarray:
        """Unit travel direction of the path nearest to each coordinate, (k, d).

        Zero rows for a single-point stroke (it has no direction).
        """
        coords = self._coords(coords)
        _, segment, t = nearest_on_polyline(self.points, coords)
        if len(self.segment_tangent) == 0:
            return np.zeros_like(coords)
        out = self.segment_tangent[segment].copy()
        eps = 1e-9
        at_start, at_end = t <= eps, t >= 1.0 - eps
        out[at_start] = self.vertex_tangent[segment[at_start]]
        out[at_end] = self.vertex_tangent[segment[at_end] + 1]
        return out
