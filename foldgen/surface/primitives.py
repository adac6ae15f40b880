"""Base surfaces built from a target edge length.

Every primitive is welded, manifold and consistently oriented (closed ones outward), carries
corner UVs in [0, 1]² and names its sides as vertex groups. Two layouts are used:

* **Lattices** (grid, box faces): square cells of side ≈ ``edge_length``, each split along one
  diagonal, the diagonal alternating like a checkerboard so that no direction is preferred
  (a fold must not follow the triangulation). Legs are ≈ ``edge_length``, diagonals ≈ √2 of it.
* **Rings** (disk, annulus, cylinder, torus, sphere, capsule): circles spaced ≈ ``edge_length``
  apart, each with ``round(circumference / edge_length)`` segments, consecutive rings stitched
  by walking both in angle order. Equal neighbouring rings (cylinder sides) come out as
  checkerboard quads. Rings of surfaces with a u seam all start at angle 0 so that the seam
  follows mesh edges; disk and annulus rings start at scattered angles instead (no seam to keep)
  so that no radial line of aligned vertices forms.

Measured edge-length band (tests/test_surface_primitives.py asserts every edge of the default
sizes at ``edge_length`` 0.05 lies in [0.6, 1.6] × ``edge_length``): see the module docstring of
that test for figures. The band holds while every dimension (radius, tube radius, sizes) is at
least about two edge lengths; below that the segment counts are clamped (≥ 6 around a disk or
hole, ≥ 4 around a tube) and edges shrink.

UVs, per primitive (u, v):
  grid      ((x + w/2)/w, (y + h/2)/h)
  disk      ((x/r + 1)/2, (y/r + 1)/2)       planar, no seam
  annulus   ((x/R + 1)/2, (y/R + 1)/2)       planar over the outer radius R, no seam
  cylinder  (θ/2π, profile)                   θ = atan2(y, x) in [0, 2π), seam at θ = 0;
            open: profile = (z + h/2)/h; capped: arc length along the profile from the bottom
            centre (across the bottom cap, up the side, across the top cap) over 2r + h
  capsule   (θ/2π, arc length from the bottom pole over πr + h)
  sphere    (θ/2π, polar angle from the bottom pole / π)
  torus     (θ/2π, φ/2π)                      φ the tube angle, 0 on the outer equator, seams in u and v
  box       faces in a 3×2 atlas, columns (x_min, x_max, y_min) on the bottom row and
            (y_max, z_min, z_max) on the top row, each face filling its cell, seen from outside
            with its second axis up
Corners at a pole take the mean u of the triangle's two other corners.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from foldgen.errors import RecipeError
from foldgen.surface.mesh import Surface

__all__ = [
    "PRIMITIVES",
    "make_primitive",
    "grid",
    "disk",
    "annulus",
    "cylinder",
    "torus",
    "sphere",
    "capsule",
    "box",
]

# A request this large is almost always a unit mistake (millimetre edge on a metre surface).
MAX_VERTICES = 5_000_000
_TWO_PI = 2.0 * math.pi


# ----------------------------------------------------------------------------- validation

def _positive(name, value, kind):
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise RecipeError(f"surface.{name}: expected a number > 0 for primitive {kind!r}, got {value!r}") from exc
    if not math.isfinite(value) or value <= 0:
        raise RecipeError(f"surface.{name}: expected a number > 0 for primitive {kind!r}, got {value!r}")
    return value


def _positive_vector(name, value, length, kind):
    try:
        values = [float(x) for x in value]
    except (TypeError, ValueError) as exc:
        raise RecipeError(f"surface.{name}: expected {length} numbers > 0 for primitive {kind!r}, got {value!r}") from exc
    if len(values) != length or not all(math.isfinite(x) and x > 0 for x in values):
        raise RecipeError(f"surface.{name}: expected {length} numbers > 0 for primitive {kind!r}, got {value!r}")
    return values


def _check_budget(kind, edge_length, area):
    estimate = 2.0 * area / edge_length**2
    if estimate > MAX_VERTICES:
        raise RecipeError(
            f"surface.edge_length: {edge_length:g} m on a {kind} of area {area:.3g} m² would make about "
            f"{estimate:.3g} vertices (limit {MAX_VERTICES}); expected an edge length of at least "
            f"{math.sqrt(2.0 * area / MAX_VERTICES):.3g} m"
        )


def _count(length, edge_length, minimum=1):
    return max(minimum, int(round(length / edge_length)))


def _even_count(length, edge_length, minimum=4):
    return max(minimum, 2 * int(round(length / edge_length / 2.0)))


# ----------------------------------------------------------------------------- ring stitching

def _stitch(ring_a, param_a, ring_b, param_b, parity=0):
    """Triangles between two closed rings walked in angle order.

    Parameters
    ----------
    ring_a, ring_b : (na,), (nb,) int vertex ids, both counter-clockwise about the same axis
    param_a, param_b : (na + 1,), (nb + 1,) float
        Increasing angle parameters in turns of each ring position, the last one the first
        one's closing copy (``param[0] + 1``).
    parity : int
        Ties (vertices at the same angle) are broken alternately, starting with this parity, so
        that equal rings give checkerboard quads.

    Returns
    -------
    faces : (na + nb, 3) int64
        ``(a_i, b_j, a_i+1)`` or ``(a_i, b_j, b_j+1)``: facing away from the axis when ring a is
        above ring b (outward), towards +axis when ring a is the inner ring of a planar pair.
    corner_pos : (na + nb, 3) int64
        Position of each corner in its ring's parameter array (na or nb for a closing copy).
    corner_in_b : (na + nb, 3) bool
    """
    na, nb = len(ring_a), len(ring_b)
    step_a = np.arange(na)
    step_b = np.arange(nb)
    # Each segment joins the opposite ring's vertex nearest in angle to its midpoint, which is
    # what a Delaunay triangulation of two concentric circles does.
    key = np.concatenate([0.5 * (param_a[1:] + param_a[:-1]), 0.5 * (param_b[1:] + param_b[:-1])])
    # At a tie the a step goes first on even quads, the b step on odd ones.
    tie = np.concatenate([(step_a + parity) % 2, 1 - (step_b + parity) % 2])
    is_a = np.concatenate([np.ones(na, bool), np.zeros(nb, bool)])
    order = np.lexsort((tie, key))
    is_a = is_a[order]
    i = np.concatenate([[0], np.cumsum(is_a)[:-1]])
    j = np.concatenate([[0], np.cumsum(~is_a)[:-1]])
    third = np.where(is_a, i + 1, j + 1)
    corner_pos = np.stack([i, j, third], axis=1)
    corner_in_b = np.stack([np.zeros_like(is_a), np.ones_like(is_a), ~is_a], axis=1)
    ids_a = np.asarray(ring_a)[np.arange(na + 1) % na]
    ids_b = np.asarray(ring_b)[np.arange(nb + 1) % nb]
    faces = np.where(corner_in_b, ids_b[np.minimum(corner_pos, nb)], ids_a[np.minimum(corner_pos, na)])
    return faces, corner_pos, corner_in_b


class _RingBuilder:
    """Accumulates rings of a surface of revolution about z and the triangles between them."""

    def __init__(self):
        self.points = []
        self.n = 0
        self.faces = []
        self.corner_uv = []

    def add_points(self, points):
        ids = np.arange(self.n, self.n + len(points))
        self.points.append(np.asarray(points, dtype=np.float64))
        self.n += len(points)
        return ids

    def ring(self, radius, z, count, v, offset=0.0):
        """A ring of ``count`` points; returns (ids, angle params (count+1,), v)."""
        param = (offset + np.arange(count + 1)) / count
        theta = _TWO_PI * param[:-1]
        points = np.column_stack([radius * np.cos(theta), radius * np.sin(theta), np.full(count, z)])
        return self.add_points(points), param, v

    def stitch(self, upper, lower, parity=0, flip=False):
        ids_a, param_a, v_a = upper
        ids_b, param_b, v_b = lower
        faces, pos, in_b = _stitch(ids_a, param_a, ids_b, param_b, parity)
        u = np.where(in_b, param_b[np.minimum(pos, len(param_b) - 1)], param_a[np.minimum(pos, len(param_a) - 1)])
        v = np.where(in_b, v_b, v_a)
        uv = np.stack([u, v], axis=-1)
        if flip:
            faces, uv = faces[:, ::-1], uv[:, ::-1]
        self.faces.append(faces)
        self.corner_uv.append(uv)

    def fan(self, pole_point, ring, v_pole, flip=False):
        """Triangles (pole, r_j, r_j+1); with flip, (pole, r_j+1, r_j)."""
        ids, param, v_ring = ring
        (pole,) = self.add_points([pole_point])
        count = len(ids)
        j = np.arange(count)
        faces = np.column_stack([np.full(count, pole), ids[j], ids[(j + 1) % count]])
        u0, u1 = param[j], param[j + 1]
        uv = np.stack(
            [
                np.column_stack([0.5 * (u0 + u1), np.full(count, v_pole)]),
                np.column_stack([u0, np.full(count, v_ring)]),
                np.column_stack([u1, np.full(count, v_ring)]),
            ],
            axis=1,
        )
        if flip:
            faces, uv = faces[:, [0, 2, 1]], uv[:, [0, 2, 1]]
        self.faces.append(faces)
        self.corner_uv.append(uv)
        return pole

    def build(self):
        vertices = np.concatenate(self.points)
        faces = np.concatenate(self.faces)
        corner_uv = np.concatenate(self.corner_uv)
        return vertices, faces, corner_uv


def _scattered_offset(k):
    # Golden-ratio phases keep successive disk rings from lining up along a radius.
    return (k * 0.6180339887498949) % 1.0


def _planar_disk_rings(builder, radii, edge_length, minimum):
    """Concentric rings in z = 0 at the given radii, stitched inner to outer (normals +z)."""
    rings = []
    for k, r in enumerate(radii):
        count = max(minimum, int(round(_TWO_PI * r / edge_length)))
        rings.append(builder.ring(r, 0.0, count, 0.0, offset=_scattered_offset(k + 1)))
    for k in range(len(rings) - 1):
        builder.stitch(rings[k], rings[k + 1], parity=k)
    return rings


def _planar_uv(vertices, faces, radius):
    return (vertices[faces][..., :2] / radius + 1.0) * 0.5


# ----------------------------------------------------------------------------- lattices

def _checkerboard_cells(index, n_cols, n_rows, parity=0):
    """Two CCW triangles per cell of an (n_cols+1)×(n_rows+1) lattice indexed ``index[i, j]``."""
    i, j = np.meshgrid(np.arange(n_cols), np.arange(n_rows), indexing="ij")
    i, j = i.ravel(), j.ravel()
    v00, v10 = index[i, j], index[i + 1, j]
    v01, v11 = index[i, j + 1], index[i + 1, j + 1]
    main = ((i + j + parity) % 2 == 0)[:, None]
    first = np.where(main, np.column_stack([v00, v10, v11]), np.column_stack([v00, v10, v01]))
    second = np.where(main, np.column_stack([v00, v11, v01]), np.column_stack([v10, v11, v01]))
    return np.concatenate([first, second])


def grid(edge_length: float = 0.02, size: tuple[float, float] = (1.0, 1.0)) -> Surface:
    """Rectangle in z = 0 centred at the origin, normals +z.

    ``round(w / edge_length)`` × ``round(h / edge_length)`` cells (at least 1), checkerboard
    diagonals: V = (nx + 1)(ny + 1), F = 2 nx ny. Groups ``left right bottom top`` (x min, x max,
    y min, y max) and ``boundary``.
    """
    edge_length = _positive("edge_length", edge_length, "grid")
    w, h = _positive_vector("size", size, 2, "grid")
    _check_budget("grid", edge_length, w * h)
    nx, ny = _count(w, edge_length), _count(h, edge_length)
    s = np.linspace(0.0, 1.0, nx + 1)
    t = np.linspace(0.0, 1.0, ny + 1)
    ss, tt = np.meshgrid(s, t, indexing="ij")
    vertices = np.column_stack([(ss.ravel() - 0.5) * w, (tt.ravel() - 0.5) * h, np.zeros(ss.size)])
    index = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    faces = _checkerboard_cells(index, nx, ny)
    vertex_uv = np.column_stack([ss.ravel(), tt.ravel()])
    ii: np.ndarray
    jj: np.ndarray
    ii, jj = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    groups = {"left": ii == 0, "right": ii == nx, "bottom": jj == 0, "top": jj == ny}
    groups["boundary"] = groups["left"] | groups["right"] | groups["bottom"] | groups["top"]
    return Surface(vertices, faces, vertex_uv[faces], vertex_uv, groups, {}, "grid")


def disk(edge_length: float = 0.02, radius: float = 0.5) -> Surface:
    """Disk of ``radius`` in z = 0 centred at the origin, normals +z; group ``rim``.

    ``round(r / edge_length)`` rings (at least 1) around a centre vertex, ring k with
    ``max(6, round(2π r_k / edge_length))`` segments.
    """
    edge_length = _positive("edge_length", edge_length, "disk")
    radius = _positive("radius", radius, "disk")
    _check_budget("disk", edge_length, math.pi * radius**2)
    k = _count(radius, edge_length)
    builder = _RingBuilder()
    rings = _planar_disk_rings(builder, radius * np.arange(1, k + 1) / k, edge_length, 6)
    builder.fan([0.0, 0.0, 0.0], rings[0], 0.0)
    vertices, faces, _ = builder.build()
    rim = np.zeros(len(vertices), bool)
    rim[rings[-1][0]] = True
    return Surface(vertices, faces, _planar_uv(vertices, faces, radius), None, {"rim": rim}, {}, "disk")


def annulus(edge_length: float = 0.02, radius: float = 0.5, inner_radius: float = 0.25) -> Surface:
    """Ring between ``inner_radius`` and ``radius`` in z = 0, normals +z; groups ``inner outer``."""
    edge_length = _positive("edge_length", edge_length, "annulus")
    radius = _positive("radius", radius, "annulus")
    inner_radius = _positive("inner_radius", inner_radius, "annulus")
    if inner_radius >= radius:
        raise RecipeError(
            f"surface.inner_radius: expected a value below radius = {radius:g} for primitive 'annulus', "
            f"got {inner_radius:g}"
        )
    _check_budget("annulus", edge_length, math.pi * (radius**2 - inner_radius**2))
    k = _count(radius - inner_radius, edge_length)
    builder = _RingBuilder()
    rings = _planar_disk_rings(builder, np.linspace(inner_radius, radius, k + 1), edge_length, 6)
    vertices, faces, _ = builder.build()
    inner = np.zeros(len(vertices), bool)
    outer = np.zeros(len(vertices), bool)
    inner[rings[0][0]] = True
    outer[rings[-1][0]] = True
    return Surface(
        vertices, faces, _planar_uv(vertices, faces, radius), None, {"inner": inner, "outer": outer}, {}, "annulus"
    )


# ----------------------------------------------------------------------------- revolution surfaces

def _cap_radii(radius, edge_length):
    """Radii of a cap's rings from the rim inwards (rim excluded, centre excluded)."""
    k = _count(radius, edge_length)
    return radius * np.arange(k - 1, 0, -1) / k


def cylinder(edge_length: float = 0.02, radius: float = 0.5, height: float = 1.0,
             capped: bool = False) -> Surface:
    """Tube of ``radius`` along z from −height/2 to height/2, normals outward.

    Open: ``nz = round(h / edge_length)`` ring intervals (at least 1) of ``nθ`` segments
    (``round(2π r / edge_length)`` made even, at least 4): V = (nz + 1) nθ, F = 2 nz nθ, checkerboard
    diagonals; groups ``bottom top`` (the rims). Capped: each end closed by a disk of rings
    sharing the rim; groups ``bottom_cap top_cap`` (the disks, rims included).
    """
    edge_length = _positive("edge_length", edge_length, "cylinder")
    radius = _positive("radius", radius, "cylinder")
    height = _positive("height", height, "cylinder")
    capped = bool(capped)
    _check_budget("cylinder", edge_length, _TWO_PI * radius * height + (2 * math.pi * radius**2 if capped else 0))
    nz = _count(height, edge_length)
    n_theta = _even_count(_TWO_PI * radius, edge_length)
    builder = _RingBuilder()
    profile = 2 * radius + height if capped else height
    v_start = radius / profile if capped else 0.0
    z = np.linspace(-0.5 * height, 0.5 * height, nz + 1)
    side = [builder.ring(radius, zk, n_theta, v_start + (zk + 0.5 * height) / profile) for zk in z]
    for k in range(nz):
        builder.stitch(side[k + 1], side[k], parity=k)
    groups = {}
    if capped:
        caps = []
        for end, rim in ((-1, side[0]), (1, side[-1])):
            rings = [rim]
            for r in _cap_radii(radius, edge_length):
                count = max(6, int(round(_TWO_PI * r / edge_length)))
                v = r / profile if end < 0 else 1.0 - r / profile
                rings.append(builder.ring(r, end * 0.5 * height, count, v))
            # Planar stitching (inner ring first) faces +z: right for the top, flipped for the bottom.
            for k in range(len(rings) - 1):
                builder.stitch(rings[k + 1], rings[k], parity=k, flip=end < 0)
            pole = builder.fan([0.0, 0.0, end * 0.5 * height], rings[-1], 0.0 if end < 0 else 1.0, flip=end < 0)
            caps.append(np.concatenate([ring[0] for ring in rings] + [[pole]]))
        vertices, faces, corner_uv = builder.build()
        for name, ids in zip(("bottom_cap", "top_cap"), caps):
            mask = np.zeros(len(vertices), bool)
            mask[ids] = True
            groups[name] = mask
    else:
        vertices, faces, corner_uv = builder.build()
        for name, ring in (("bottom", side[0]), ("top", side[-1])):
            mask = np.zeros(len(vertices), bool)
            mask[ring[0]] = True
            groups[name] = mask
    return Surface(vertices, faces, corner_uv, None, groups, {}, "cylinder")


def _meridian(builder, profile_points, edge_length, length):
    """Rings along a closed-at-both-ends profile of (radius, z, arc) samples, bottom to top.

    Returns the ring list (pole rings excluded) with the poles fanned in.
    """
    rings = []
    for r, z, arc in profile_points:
        count = _even_count(_TWO_PI * r, edge_length)
        rings.append(builder.ring(r, z, count, arc / length))
    for k in range(len(rings) - 1):
        builder.stitch(rings[k + 1], rings[k], parity=k)
    return rings


def sphere(edge_length: float = 0.02, radius: float = 0.5) -> Surface:
    """Sphere of ``radius`` centred at the origin, normals outward.

    Latitude rings every ``π r / K`` of arc (K = round(π r / edge_length), at least 2), ring k with
    ``round(2π r sin φ_k / edge_length)`` segments (even, at least 4), a pole vertex at each end:
    F = 2V − 4. A latitude layout rather than an icosphere so that the u seam runs along edges and
    every corner UV stays in [0, 1].
    """
    edge_length = _positive("edge_length", edge_length, "sphere")
    radius = _positive("radius", radius, "sphere")
    _check_budget("sphere", edge_length, 4 * math.pi * radius**2)
    k_lat = _count(math.pi * radius, edge_length, minimum=2)
    phi = math.pi * np.arange(1, k_lat) / k_lat
    builder = _RingBuilder()
    profile = [(radius * math.sin(p), -radius * math.cos(p), p * radius) for p in phi]
    rings = _meridian(builder, profile, edge_length, math.pi * radius)
    builder.fan([0.0, 0.0, -radius], rings[0], 0.0, flip=True)
    builder.fan([0.0, 0.0, radius], rings[-1], 1.0)
    vertices, faces, corner_uv = builder.build()
    return Surface(vertices, faces, corner_uv, None, {}, {}, "sphere")


def capsule(edge_length: float = 0.02, radius: float = 0.5, height: float = 1.0) -> Surface:
    """Cylinder of ``radius`` and straight length ``height`` along z closed by hemispheres.

    Groups ``bottom_cap top_cap``: the hemispheres' vertices, junction rings included.
    """
    edge_length = _positive("edge_length", edge_length, "capsule")
    radius = _positive("radius", radius, "capsule")
    height = _positive("height", height, "capsule")
    _check_budget("capsule", edge_length, 4 * math.pi * radius**2 + _TWO_PI * radius * height)
    k_cap = _count(0.5 * math.pi * radius, edge_length)
    nz = _count(height, edge_length)
    length = math.pi * radius + height
    quarter = 0.5 * math.pi * radius
    profile = []
    for k in range(1, k_cap + 1):
        p = 0.5 * math.pi * k / k_cap
        profile.append((radius * math.sin(p), -0.5 * height - radius * math.cos(p), p * radius))
    for k in range(1, nz):
        profile.append((radius, -0.5 * height + height * k / nz, quarter + height * k / nz))
    for k in range(k_cap, 0, -1):
        p = 0.5 * math.pi * k / k_cap
        profile.append((radius * math.sin(p), 0.5 * height + radius * math.cos(p), length - p * radius))
    builder = _RingBuilder()
    rings = _meridian(builder, profile, edge_length, length)
    bottom_pole = builder.fan([0.0, 0.0, -0.5 * height - radius], rings[0], 0.0, flip=True)
    top_pole = builder.fan([0.0, 0.0, 0.5 * height + radius], rings[-1], 1.0)
    vertices, faces, corner_uv = builder.build()
    bottom = np.zeros(len(vertices), bool)
    top = np.zeros(len(vertices), bool)
    bottom[np.concatenate([ring[0] for ring in rings[:k_cap]] + [[bottom_pole]])] = True
    top[np.concatenate([ring[0] for ring in rings[-k_cap:]] + [[top_pole]])] = True
    return Surface(vertices, faces, corner_uv, None, {"bottom_cap": bottom, "top_cap": top}, {}, "capsule")


def torus(edge_length: float = 0.02, major_radius: float = 0.5, minor_radius: float = 0.15
          ) -> Surface:
    """Torus about z: centre circle of ``major_radius``, tube of ``minor_radius``, normals outward.

    ``K = round(2π r / edge_length)`` tube rings (even, at least 4), ring k at tube angle
    φ_k = 2πk/K with ``n_k = round(2π (R + r cos φ_k) / edge_length)`` segments (even, at least 4):
    V = Σ n_k, F = 2V, E = 3V.
    """
    edge_length = _positive("edge_length", edge_length, "torus")
    big = _positive("major_radius", major_radius, "torus")
    small = _positive("minor_radius", minor_radius, "torus")
    if small >= big:
        raise RecipeError(
            f"surface.minor_radius: expected a value below major_radius = {big:g} for primitive 'torus', "
            f"got {small:g}"
        )
    _check_budget("torus", edge_length, 4 * math.pi**2 * big * small)
    k_tube = _even_count(_TWO_PI * small, edge_length)
    builder = _RingBuilder()
    rings = []
    for k in range(k_tube):
        phi = _TWO_PI * k / k_tube
        rho = big + small * math.cos(phi)
        rings.append(builder.ring(rho, small * math.sin(phi), _even_count(_TWO_PI * rho, edge_length), k / k_tube))
    for k in range(k_tube):
        upper = rings[(k + 1) % k_tube]
        if k == k_tube - 1:
            upper = (upper[0], upper[1], 1.0)
        # On the outer equator ring k+1 lies above ring k, as on a cylinder side, so the stitch
        # faces outward there and, the strips being consistently oriented, everywhere.
        builder.stitch(upper, rings[k], parity=k)
    vertices, faces, corner_uv = builder.build()
    return Surface(vertices, faces, corner_uv, None, {}, {}, "torus")


# ----------------------------------------------------------------------------- box

def box(edge_length: float = 0.02, box_size: tuple[float, float, float] = (1.0, 1.0, 1.0)
        ) -> Surface:
    """Axis-aligned box centred at the origin, normals outward.

    ``n_a = round(size_a / edge_length)`` cells per axis, checkerboard faces sharing their edge
    vertices: V = 2(nx ny + ny nz + nz nx) + 2, F = 4(nx ny + ny nz + nz nx).
    Groups ``x_min x_max y_min y_max z_min z_max``.
    """
    edge_length = _positive("edge_length", edge_length, "box")
    size = np.array(_positive_vector("box_size", box_size, 3, "box"))
    _check_budget("box", edge_length, 2 * (size[0] * size[1] + size[1] * size[2] + size[2] * size[0]))
    n = np.array([_count(s, edge_length) for s in size])
    lattice_faces = []
    lattice_uv = []
    lattice_points = []
    offset = 0
    cells = {("x", 0): (0, 0), ("x", 1): (1, 0), ("y", 0): (2, 0), ("y", 1): (0, 1), ("z", 0): (1, 1), ("z", 1): (2, 1)}
    for axis in range(3):
        b, c = (axis + 1) % 3, (axis + 2) % 3
        for side in (0, 1):
            ib, ic = np.meshgrid(np.arange(n[b] + 1), np.arange(n[c] + 1), indexing="ij")
            points = np.zeros((ib.size, 3), dtype=np.int64)
            points[:, axis] = side * n[axis]
            points[:, b] = ib.ravel()
            points[:, c] = ic.ravel()
            index = offset + np.arange(ib.size).reshape(ib.shape)
            faces = _checkerboard_cells(index, n[b], n[c])
            s = ib.ravel() / n[b]
            t = ic.ravel() / n[c]
            if side == 0:
                # (b, c) counter-clockwise faces +axis: flip for the min side, and mirror s so the
                # face reads unmirrored from outside.
                faces = faces[:, ::-1]
                s = 1.0 - s
            col, row = cells[("xyz"[axis], side)]
            uv = np.column_stack([(col + s) / 3.0, (row + t) / 2.0])
            lattice_uv.append(uv[faces - offset])
            lattice_faces.append(faces)
            lattice_points.append(points)
            offset += ib.size
    points = np.concatenate(lattice_points)
    # Integer lattice keys weld the shared edges and corners exactly.
    unique, inverse = np.unique(points, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    faces = inverse[np.concatenate(lattice_faces)]
    corner_uv = np.concatenate(lattice_uv)
    vertices = (unique / n - 0.5) * size
    groups = {}
    for axis, letter in enumerate("xyz"):
        groups[f"{letter}_min"] = unique[:, axis] == 0
        groups[f"{letter}_max"] = unique[:, axis] == n[axis]
    return Surface(vertices, faces, corner_uv, None, groups, {}, "box")


# ----------------------------------------------------------------------------- dispatch

PRIMITIVES: dict[str, tuple[Callable[..., Surface], tuple[str, ...]]] = {
    "grid": (grid, ("size",)),
    "disk": (disk, ("radius",)),
    "annulus": (annulus, ("radius", "inner_radius")),
    "cylinder": (cylinder, ("radius", "height", "capped")),
    "torus": (torus, ("major_radius", "minor_radius")),
    "sphere": (sphere, ("radius",)),
    "capsule": (capsule, ("radius", "height")),
    "box": (box, ("box_size",)),
}


def make_primitive(kind: str, edge_length: float = 0.02, **params: Any) -> Surface:
    """Build primitive ``kind`` (a key of :data:`PRIMITIVES`) with its size parameters.

    Parameters not given take the recipe defaults (docs/recipe-keys.md, ``[surface]``).
    Raises :class:`foldgen.errors.RecipeError` for an unknown kind, a parameter the kind does not
    take, or a value out of range.
    """
    if kind not in PRIMITIVES:
        raise RecipeError(f"surface.primitive: expected one of {', '.join(PRIMITIVES)}, got {kind!r}")
    function, accepted = PRIMITIVES[kind]
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise RecipeError(
            f"surface: primitive {kind!r} takes {', '.join(accepted)} (and edge_length), "
            f"got unexpected {', '.join(unknown)}"
        )
    return function(edge_length, **params)
