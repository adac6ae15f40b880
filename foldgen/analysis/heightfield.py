"""Height field of a folded surface over its base, resampled on a regular grid.

The displacement of each vertex along the base surface's normal, rasterised on a square-pixel
grid over the base's 2D parameterisation: its own plane for a flat base, otherwise UVs scaled per
axis to world units by the surface's mean metric. Every spectral measure
(:mod:`foldgen.analysis.spectrum`, :mod:`foldgen.analysis.metrics`) reads this grid, and the
input checks here (``_as_vertices``, ``_as_faces``) are shared with them. The grid constants are
read here, where the grid is built (``foldgen.metrics`` and ``foldgen._heightfield`` only
re-export them).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from foldgen.errors import MeshError
from foldgen.surface.topology import face_normals_and_areas, vertex_normals

__all__ = ["HeightField", "height_field", "MAX_GRID_PIXELS", "SAMPLES_PER_EDGE",
           "FLAT_AREA_RATIO"]

MAX_GRID_PIXELS = 1024 * 1024
SAMPLES_PER_EDGE = 4.0
FLAT_AREA_RATIO = 0.99      # projected / true area below which a base is "not flat"

# --------------------------------------------------------------------------- height field
@dataclass(frozen=True, eq=False)
class HeightField:
    """Heights over the base surface, sampled on a regular grid.

    Attributes
    ----------
    height : (ny, nx) float64
        Height at pixel centres (row = y, column = x); 0 where ``valid`` is False.
    valid : (ny, nx) bool
        Pixels covered by a base triangle.
    spacing : float
        Pixel size in world units (square pixels).
    origin : (2,) float64
        Plane coordinates of pixel (0, 0).
    axes : (2, 3) float64 or None
        World directions of the grid's x and y axes for a planar parameterisation; None for UVs.
    tangent_map : (2, 3) float64
        Linear map from a 3D tangent vector to grid coordinates (the axes for a plane, the
        area-weighted mean UV Jacobian for UVs).
    parameterisation : str
        ``"plane"`` or ``"uv"``.
    vertex_height : (n,) float64
        Per-vertex height along the base normal.
    vertex_coord : (n, 2) float64 or None
        Grid coordinates of the vertices (base, or folded in the world frame; None for
        per-corner UVs).
    """

    height: np.ndarray
    valid: np.ndarray
    spacing: float
    origin: np.ndarray
    axes: np.ndarray | None
    tangent_map: np.ndarray
    parameterisation: str
    vertex_height: np.ndarray
    vertex_coord: np.ndarray | None

    @property
    def shape(self) -> tuple[int, ...]:
        return self.height.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the pixel centres, in grid coordinates."""
        ny, nx = self.height.shape
        x0, y0 = self.origin
        return (float(x0), float(x0 + (nx - 1) * self.spacing),
                float(y0), float(y0 + (ny - 1) * self.spacing))


def height_field(base_vertices: npt.ArrayLike, faces: npt.ArrayLike,
                 folded_vertices: npt.ArrayLike, *, base_normals: npt.ArrayLike | None = None,
                 resolution: int | None = None, uv: npt.ArrayLike | None = None,
                 frame: str = "base") -> HeightField:
    """Resample the heights of a folded surface over its base on a regular grid.

    Parameters
    ----------
    base_vertices, folded_vertices : (n, 3) float arrays
    faces : (m, 3) int array
    base_normals : (n, 3) float array, optional
        Unit normals of the base; default :func:`foldgen.surface.topology.vertex_normals`.
    resolution : int, optional
        Pixels along the longer side of the grid. Default: ``SAMPLES_PER_EDGE`` pixels per mean
        edge length, capped at ``MAX_GRID_PIXELS`` pixels in all.
    uv : (n, 2) or (m, 3, 2) float array, optional
        Per-vertex or per-corner UVs for a curved base; each UV axis is scaled to world units
        by the surface's mean metric. Without UVs the base must be flat (it is projected on
        its own plane; a base in z = const keeps world x and y as grid axes).
    frame : {"base", "world"}
        Where each height is placed: at its base position (material coordinates, the default)
        or, for a flat base only, at the folded vertex's projection on the base plane (world
        coordinates). They differ when the sheet also stretches in its plane (free edges):
        then folds of world wavelength λ read λ / stretch in the base frame. Where folds
        overhang, the world frame keeps one layer arbitrarily.

    Returns
    -------
    HeightField

    Raises
    ------
    MeshError
        Bad shapes, non-finite coordinates, a curved base without UVs, or folded-over UVs.
    """
    base = _as_vertices("base_vertices", base_vertices)
    folded = _as_vertices("folded_vertices", folded_vertices, len(base))
    f = _as_faces(faces, len(base))
    if base_normals is None:
        normal = vertex_normals(base, f)
    else:
        normal = _as_vertices("base_normals", base_normals, len(base))
    vertex_height = np.einsum("ij,ij->i", folded - base, normal)

    if frame not in ("base", "world"):
        raise ValueError(f"frame: expected 'base' or 'world', got {frame!r}")
    if uv is None:
        axes = _plane_axes(base)
        coord = base @ axes.T
        _check_injective(coord[f], f, base, "the base's own plane", flat_check=True)
        if frame == "world":
            coord = folded @ axes.T
        corner = coord[f]
        tangent_map, vertex_coord, kind = axes, coord, "plane"
    elif frame == "world":
        raise ValueError("frame='world' needs a flat base (no uv): a curved base has no plane "
                         "to project the folded surface on")
    else:
        corner, tangent_map, scale = _scaled_uv(uv, base, f)
        _check_injective(corner, f, base, "uv", flat_check=False)
        per_vertex = np.asarray(uv).shape == (len(base), 2)
        vertex_coord = np.asarray(uv, dtype=np.float64) * scale if per_vertex else None
        axes, kind = None, "uv"

    lo = corner.reshape(-1, 2).min(axis=0)
    hi = corner.reshape(-1, 2).max(axis=0)
    spacing = _grid_spacing(corner, hi - lo, resolution)
    shape = tuple(int(s) for s in np.floor((hi - lo)[::-1] / spacing + 1e-9).astype(int) + 1)
    height, valid = _rasterise(corner, vertex_height[f], lo, spacing, shape)
    return HeightField(height, valid, float(spacing), lo, axes, np.asarray(tangent_map), kind,
                       vertex_height, vertex_coord)


def _plane_axes(base):
    """Grid axes (2, 3): world x (or y) projected on the best-fit plane, and normal × it."""
    centred = base - base.mean(axis=0)
    _, eigvec = np.linalg.eigh(centred.T @ centred)
    normal = eigvec[:, 0]
    normal = normal * np.sign(normal[np.argmax(np.abs(normal))])
    # Project a world axis rather than take principal axes: those are arbitrary on a square.
    ref = np.eye(3)[0] if abs(normal[0]) < 0.9 else np.eye(3)[1]
    ax0 = ref - normal * (ref @ normal)
    ax0 /= np.linalg.norm(ax0)
    ax0[np.abs(ax0) < 1e-15] = 0.0
    ax1 = np.cross(normal, ax0)
    ax1[np.abs(ax1) < 1e-15] = 0.0
    return np.stack([ax0, ax1])


def _scaled_uv(uv, base, f):
    """Corner UVs (m, 3, 2) scaled per axis to world units, the 3D → grid map, the scale (2,)."""
    corner, scale, ok, pinv, weight = uv_chart_maps(uv, base, f)
    tangent_map = scale[:, None] * np.einsum("m,mij->ij", weight[ok], pinv) / weight.sum()
    return corner, tangent_map, scale


def uv_chart_maps(uv: np.ndarray, base: np.ndarray, f: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The UV chart of a curved base, face by face.

    Returns
    -------
    corner : (m, 3, 2) corner UVs scaled per axis to world units (the height-field grid)
    scale : (2,) that per-axis scale (area-weighted RMS of the chart's stretch)
    ok : (m,) bool, faces whose UV triangle is not degenerate
    pinv : (k, 2, 3) per ok face, world → UV (unscaled) pseudo-inverse of the chart Jacobian
    weight : (m,) face areas, 0 where not ok
    """
    uv = np.asarray(uv, dtype=np.float64)
    if uv.shape == (len(base), 2):
        corner = uv[f]
    elif uv.shape == (len(f), 3, 2):
        corner = uv
    else:
        raise MeshError(f"uv: expected shape ({len(base)}, 2) per vertex or ({len(f)}, 3, 2) per "
                        f"corner, got {uv.shape}")
    if not np.all(np.isfinite(corner)):
        raise MeshError("uv: expected finite UV coordinates, got NaN or inf")
    tri = base[f]
    edge3 = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]], axis=2)        # (m,3,2)
    edge2 = np.stack([corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]], axis=2)
    det = np.linalg.det(edge2)
    ok = np.abs(det) > 1e-300
    jac = np.zeros((len(f), 3, 2))
    jac[ok] = edge3[ok] @ np.linalg.inv(edge2[ok])            # world = jac @ uv
    _, area = face_normals_and_areas(base, f)
    weight = np.where(ok, area, 0.0)
    metric = np.einsum("m,mki,mkj->ij", weight, jac, jac) / weight.sum()
    scale = np.sqrt(np.diag(metric))
    gram = np.einsum("mki,mkj->mij", jac[ok], jac[ok])
    pinv = np.linalg.solve(gram, np.transpose(jac[ok], (0, 2, 1)))               # (k,2,3)
    return corner * scale, scale, ok, pinv, weight


def _check_injective(corner, f, base, what, flat_check):
    """Refuse parameterisations that fold over (and, for a plane, curved bases)."""
    e1, e2 = corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]
    signed = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    total = np.abs(signed).sum()
    flipped = min(signed[signed > 0].sum(), -signed[signed < 0].sum())
    if total == 0 or flipped > 1e-3 * total:
        share = flipped / max(total, 1e-300)
        hint = "pass uv= for a curved base" if flat_check else "pass UVs without overlaps"
        raise MeshError(f"height field: the base folds over itself in {what} ({share:.1%} of "
                        f"its area is flipped); expected a one-to-one parameterisation ({hint})")
    if flat_check:
        true_area = face_normals_and_areas(base, f)[1].sum()
        if total < FLAT_AREA_RATIO * true_area:
            raise MeshError(f"height field: the base is not flat (projected area / area = "
                            f"{total / true_area:.3f}, expected >= {FLAT_AREA_RATIO}); "
                            "pass uv= to measure over a curved base")


def _grid_spacing(corner, extent, resolution):
    if resolution is not None:
        if int(resolution) < 8:
            raise ValueError(f"resolution: expected an int >= 8 pixels, got {resolution!r}")
        return float(extent.max()) / (int(resolution) - 1)
    edge = np.linalg.norm(np.roll(corner, -1, axis=1) - corner, axis=2)
    spacing = float(edge.mean()) / SAMPLES_PER_EDGE
    pixels = np.prod(np.floor(extent / spacing) + 1)
    if pixels > MAX_GRID_PIXELS:
        spacing = math.sqrt(float(np.prod(np.maximum(extent, 1e-300))) / MAX_GRID_PIXELS)
        while np.prod(np.floor(extent / spacing) + 1) > MAX_GRID_PIXELS:
            spacing *= 1.01
    return spacing


def _rasterise(corner, corner_value, origin, spacing, shape, chunk=4_000_000):
    """Barycentric rasterisation of per-corner values on pixel centres (vectorised)."""
    ny, nx = shape
    q = (corner - origin) / spacing                                   # (m, 3, 2) pixel units
    qmin, qmax = q.min(axis=1), q.max(axis=1)
    ix0 = np.clip(np.ceil(qmin[:, 0] - 1e-9), 0, nx).astype(np.int64)
    ix1 = np.clip(np.floor(qmax[:, 0] + 1e-9), -1, nx - 1).astype(np.int64)
    iy0 = np.clip(np.ceil(qmin[:, 1] - 1e-9), 0, ny).astype(np.int64)
    iy1 = np.clip(np.floor(qmax[:, 1] + 1e-9), -1, ny - 1).astype(np.int64)
    width = np.maximum(ix1 - ix0 + 1, 0)
    count = width * np.maximum(iy1 - iy0 + 1, 0)
    e1, e2 = q[:, 1] - q[:, 0], q[:, 2] - q[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    count[np.abs(det) < 1e-12] = 0
    height = np.zeros(shape)
    valid = np.zeros(shape, dtype=bool)
    cum = np.cumsum(count)
    start = 0
    while start < len(count):
        stop = max(int(np.searchsorted(cum, cum[start] - count[start] + chunk, side="right")),
                   start + 1)
        t = np.repeat(np.arange(start, stop), count[start:stop])
        first = cum[start:stop] - count[start:stop] - (cum[start] - count[start])
        local = np.arange(len(t)) - np.repeat(first, count[start:stop])
        px = ix0[t] + local % width[t]
        py = iy0[t] + local // width[t]
        rx, ry = px - q[t, 0, 0], py - q[t, 0, 1]
        b1 = (rx * e2[t, 1] - ry * e2[t, 0]) / det[t]
        b2 = (ry * e1[t, 0] - rx * e1[t, 1]) / det[t]
        inside = (b1 >= -1e-9) & (b2 >= -1e-9) & (b1 + b2 <= 1 + 1e-9)
        t, b1, b2 = t[inside], b1[inside], b2[inside]
        val = corner_value[t]
        height[py[inside], px[inside]] = (val[:, 0] + b1 * (val[:, 1] - val[:, 0])
                                          + b2 * (val[:, 2] - val[:, 0]))
        valid[py[inside], px[inside]] = True
        start = stop
    return height, valid


# --------------------------------------------------------------------------- input checks
def _as_vertices(name, value, n=None):
    v = np.asarray(value, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(f"{name}: expected an (n, 3) array of positions, got shape {v.shape}")
    if n is not None and len(v) != n:
        raise MeshError(f"{name}: expected {n} rows (as many as base_vertices), got {len(v)}")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise MeshError(f"{name}: expected finite coordinates, got NaN or inf at row "
                        f"{int(np.flatnonzero(bad)[0])} ({int(bad.sum())} rows)")
    return v


def _as_faces(faces, n):
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or not np.issubdtype(f.dtype, np.integer):
        raise MeshError(f"faces: expected a non-empty (m, 3) integer array, got shape {f.shape} "
                        f"dtype {f.dtype}")
    if f.min() < 0 or f.max() >= n:
        raise MeshError(f"faces: expected vertex indices in [0, {n}), got range "
                        f"[{int(f.min())}, {int(f.max())}]")
    return f.astype(np.int64)
