"""Primitives: counts, topology, orientation, UVs, groups and triangle quality.

Measured at edge_length 0.05 with the recipe-default sizes (edge length / request, min angle):
grid [1.000, 1.414] 45.0°; disk [0.957, 1.445] 41.5°; annulus [0.991, 1.413] 44.6°;
open cylinder [1.000, 1.423] 44.6°; capped cylinder [0.957, 1.423] 42.5°;
torus [0.980, 1.436] 43.4°; sphere [0.987, 1.432] 44.1°; capsule [0.980, 1.423] 44.2°;
box [1.000, 1.414] 45.0°. Mean edge ≈ 1.09–1.14 × the request (the diagonals are √2 long).
"""
import math

import numpy as np
import pytest

from foldgen.errors import RecipeError
from foldgen.surface import primitives
from foldgen.surface.primitives import PRIMITIVES, make_primitive
from foldgen.surface.topology import (
    boundary_vertex_mask,
    euler_characteristic,
    face_normals_and_areas,
    mesh_edges,
)

CASES = [
    ("grid", {}, 1, True),
    ("disk", {}, 1, True),
    ("annulus", {}, 0, True),
    ("cylinder", {}, 0, True),
    ("cylinder", {"capped": True}, 2, False),
    ("torus", {}, 0, False),
    ("sphere", {}, 2, False),
    ("capsule", {}, 2, False),
    ("box", {}, 2, False),
]
BAND = (0.6, 1.6)
MIN_ANGLE = 35.0  # over every case; 41.5° and more at edge_length 0.05 (docstring)


def _min_angle(vertices, faces):
    p = vertices[faces]
    out = []
    for k in range(3):
        a = p[:, (k + 1) % 3] - p[:, k]
        b = p[:, (k + 2) % 3] - p[:, k]
        cos = np.sum(a * b, 1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
        out.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return float(np.min(out))


def _signed_volume(vertices, faces):
    v = vertices[faces]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


def _uv_signed_area(corner_uv):
    a = corner_uv[:, 1] - corner_uv[:, 0]
    b = corner_uv[:, 2] - corner_uv[:, 0]
    return 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


@pytest.mark.parametrize("edge_length", [0.05, 0.031, 0.1])
@pytest.mark.parametrize("kind, params, euler, is_open", CASES, ids=[c[0] + ("_capped" if c[1] else "") for c in CASES])
def test_topology_quality_and_uvs(kind, params, euler, is_open, edge_length):
    s = make_primitive(kind, edge_length, **params)
    v, f = s.vertices, s.faces
    edges, face_edges = mesh_edges(f)
    # Welded: no two vertices at one position; every vertex used.
    assert len(np.unique(np.round(v, 12), axis=0)) == len(v)
    assert np.array_equal(np.unique(f), np.arange(len(v)))
    # Manifold and consistently oriented: no directed half-edge twice, every edge on 1 or 2 faces.
    half = np.stack([f, np.roll(f, -1, axis=1)], axis=-1).reshape(-1, 2)
    assert len(np.unique(half, axis=0)) == len(half)
    counts = np.bincount(face_edges.ravel())
    assert counts.max() == 2
    assert (counts.min() == 1) == is_open
    assert euler_characteristic(len(v), f) == euler
    # Edge band and angles.
    length = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1) / edge_length
    assert BAND[0] <= length.min() and length.max() <= BAND[1], (length.min(), length.max())
    assert _min_angle(v, f) >= MIN_ANGLE
    # UVs: all corners in [0, 1]², and no UV triangle folded over or stretched across a seam.
    uv = s.corner_uv
    assert uv.shape == (len(f), 3, 2)
    assert uv.min() >= 0.0 and uv.max() <= 1.0
    uv_area = _uv_signed_area(uv)
    assert np.all(uv_area > 0), int(np.sum(uv_area <= 0))
    assert np.ptp(uv[..., 0], axis=1).max() < 0.5
    assert s.vertex_uv.shape == (len(v), 2)
    # Orientation: planar ones face +z, closed ones outward.
    normals, area = face_normals_and_areas(v, f)
    assert np.all(area > 0)
    if kind in ("grid", "disk", "annulus"):
        assert np.all(normals[:, 2] > 0.999)
    if not is_open:
        assert _signed_volume(v, f) > 0
        # Outward per face too: the normal points away from the centre (or the axis) of the solid.
        centroid = v[f].mean(axis=1)
        if kind == "torus":
            ring = np.column_stack([centroid[:, :2], np.zeros(len(f))])
            ring *= (0.5 / np.linalg.norm(ring, axis=1))[:, None]
            away = centroid - ring
        else:
            away = centroid  # the other closed primitives are convex and centred at the origin
        assert np.all(np.einsum("ij,ij->i", normals, away) > 0)


def test_grid_counts_uv_groups_and_balanced_diagonals():
    s = make_primitive("grid", 0.1, size=[2.0, 1.0])
    nx, ny = 20, 10
    assert (s.n_vertices, s.n_faces) == ((nx + 1) * (ny + 1), 2 * nx * ny)
    v = s.vertices
    np.testing.assert_allclose(v[:, :2].min(axis=0), [-1.0, -0.5])
    np.testing.assert_allclose(v[:, :2].max(axis=0), [1.0, 0.5])
    np.testing.assert_allclose(s.vertex_uv, np.column_stack([(v[:, 0] + 1.0) / 2.0, (v[:, 1] + 0.5) / 1.0]), atol=1e-15)
    np.testing.assert_allclose(s.corner_uv, s.vertex_uv[s.faces])
    g = s.vertex_groups
    assert np.array_equal(g["left"], np.isclose(v[:, 0], -1.0))
    assert np.array_equal(g["right"], np.isclose(v[:, 0], 1.0))
    assert np.array_equal(g["bottom"], np.isclose(v[:, 1], -0.5))
    assert np.array_equal(g["top"], np.isclose(v[:, 1], 0.5))
    assert np.array_equal(g["boundary"], boundary_vertex_mask(s.faces, s.n_vertices))
    # Alternating diagonals: as many along (1, 1) as along (1, -1).
    d = v[s.edges[:, 1]] - v[s.edges[:, 0]]
    diagonal = (np.abs(d[:, 0]) > 1e-9) & (np.abs(d[:, 1]) > 1e-9)
    slope = np.sign(d[diagonal, 0] * d[diagonal, 1])
    assert diagonal.sum() == nx * ny
    assert slope.sum() == 0


def test_cylinder_closed_form_counts_rims_and_balance():
    e, r, h = 0.05, 0.5, 1.0
    s = make_primitive("cylinder", e, radius=r, height=h)
    nz = round(h / e)
    n_theta = 2 * round(2 * math.pi * r / e / 2)
    assert (s.n_vertices, s.n_faces) == ((nz + 1) * n_theta, 2 * nz * n_theta)
    np.testing.assert_allclose(np.hypot(s.vertices[:, 0], s.vertices[:, 1]), r)
    assert np.array_equal(s.vertex_groups["bottom"], np.isclose(s.vertices[:, 2], -0.5))
    assert np.array_equal(s.vertex_groups["top"], np.isclose(s.vertices[:, 2], 0.5))
    assert s.vertex_groups["bottom"].sum() == n_theta
    normals, _ = face_normals_and_areas(s.vertices, s.faces)
    centroid = s.vertices[s.faces].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", normals[:, :2], centroid[:, :2]) > 0)  # outward
    # Side diagonals alternate (checkerboard): as many rising with θ as falling.
    v = s.vertices
    a, b = v[s.edges[:, 0]], v[s.edges[:, 1]]
    dz = b[:, 2] - a[:, 2]
    dtheta = np.angle(np.exp(1j * (np.arctan2(b[:, 1], b[:, 0]) - np.arctan2(a[:, 1], a[:, 0]))))
    diagonal = (np.abs(dz) > 1e-9) & (np.abs(dtheta) > 1e-9)
    assert diagonal.sum() == nz * n_theta
    assert np.sign(dz[diagonal] * dtheta[diagonal]).sum() == 0
    # Open-cylinder UV: (θ/2π, (z + h/2)/h).
    np.testing.assert_allclose(s.corner_uv[..., 1], (v[s.faces][..., 2] + 0.5) / 1.0, atol=1e-12)


def test_capped_cylinder_caps_and_uv_profile():
    s = make_primitive("cylinder", 0.05, capped=True)
    v = s.vertices
    assert set(s.vertex_groups) == {"bottom_cap", "top_cap"}
    assert np.array_equal(s.vertex_groups["bottom_cap"], np.isclose(v[:, 2], -0.5))
    assert np.array_equal(s.vertex_groups["top_cap"], np.isclose(v[:, 2], 0.5))
    # v along the profile: bottom centre 0, bottom rim r/(2r + h) = 0.25, top rim 0.75, top centre 1.
    corner_v = s.corner_uv[..., 1]
    corner_p = v[s.faces]
    rim_bottom = np.isclose(corner_p[..., 2], -0.5) & np.isclose(np.hypot(corner_p[..., 0], corner_p[..., 1]), 0.5)
    np.testing.assert_allclose(corner_v[rim_bottom], 0.25)
    assert corner_v.min() == 0.0 and corner_v.max() == 1.0
    assert s.area() == pytest.approx(2 * math.pi * 0.5 * 1.0 + 2 * math.pi * 0.25, rel=0.01)


def test_torus_closed_form_counts():
    e, big, small = 0.05, 0.5, 0.15
    s = make_primitive("torus", e, major_radius=big, minor_radius=small)
    k_tube = max(4, 2 * round(2 * math.pi * small / e / 2))
    counts = [max(4, 2 * round(2 * math.pi * (big + small * math.cos(2 * math.pi * k / k_tube)) / e / 2)) for k in range(k_tube)]
    assert s.n_vertices == sum(counts)
    assert s.n_faces == 2 * s.n_vertices and s.n_edges == 3 * s.n_vertices
    rho = np.hypot(s.vertices[:, 0], s.vertices[:, 1])
    np.testing.assert_allclose(np.hypot(rho - big, s.vertices[:, 2]), small, atol=1e-12)
    assert s.area() == pytest.approx(4 * math.pi**2 * big * small, rel=0.01)
    assert s.vertex_groups == {}


def test_sphere_counts_radius_area_volume_and_uv():
    e, r = 0.05, 0.5
    s = make_primitive("sphere", e, radius=r)
    k_lat = round(math.pi * r / e)
    counts = [max(4, 2 * round(2 * math.pi * r * math.sin(math.pi * k / k_lat) / e / 2)) for k in range(1, k_lat)]
    assert s.n_vertices == 2 + sum(counts)
    assert s.n_faces == 2 * s.n_vertices - 4
    np.testing.assert_allclose(np.linalg.norm(s.vertices, axis=1), r, atol=1e-12)
    assert s.area() == pytest.approx(4 * math.pi * r**2, rel=0.01)
    assert _signed_volume(s.vertices, s.faces) == pytest.approx(4 / 3 * math.pi * r**3, rel=0.02)
    # v = polar angle from the bottom pole / π at every corner.
    p = s.vertices[s.faces]
    np.testing.assert_allclose(s.corner_uv[..., 1], np.arccos(-p[..., 2] / r) / math.pi, atol=1e-12)


def test_capsule_shape_and_caps():
    s = make_primitive("capsule", 0.05, radius=0.3, height=0.8)
    v = s.vertices
    z_axis = np.clip(v[:, 2], -0.4, 0.4)
    np.testing.assert_allclose(np.linalg.norm(v - np.column_stack([0 * z_axis, 0 * z_axis, z_axis]), axis=1), 0.3, atol=1e-12)
    assert np.array_equal(s.vertex_groups["bottom_cap"], v[:, 2] <= -0.4 + 1e-12)
    assert np.array_equal(s.vertex_groups["top_cap"], v[:, 2] >= 0.4 - 1e-12)
    assert s.area() == pytest.approx(4 * math.pi * 0.09 + 2 * math.pi * 0.3 * 0.8, rel=0.01)


def test_disk_and_annulus_groups_and_planar_uv():
    d = make_primitive("disk", 0.05, radius=0.4)
    r = np.hypot(d.vertices[:, 0], d.vertices[:, 1])
    assert np.array_equal(d.vertex_groups["rim"], np.isclose(r, 0.4))
    assert np.array_equal(d.vertex_groups["rim"], boundary_vertex_mask(d.faces, d.n_vertices))
    np.testing.assert_allclose(d.corner_uv, (d.vertices[d.faces][..., :2] / 0.4 + 1) / 2)
    assert d.area() == pytest.approx(math.pi * 0.16, rel=0.01)
    a = make_primitive("annulus", 0.05, radius=0.5, inner_radius=0.2)
    r = np.hypot(a.vertices[:, 0], a.vertices[:, 1])
    assert np.array_equal(a.vertex_groups["inner"], np.isclose(r, 0.2))
    assert np.array_equal(a.vertex_groups["outer"], np.isclose(r, 0.5))
    assert a.area() == pytest.approx(math.pi * (0.25 - 0.04), rel=0.01)


def test_box_counts_groups_and_atlas():
    s = make_primitive("box", 0.1, box_size=[1.0, 0.6, 0.4])
    nx, ny, nz = 10, 6, 4
    pairs = nx * ny + ny * nz + nz * nx
    assert (s.n_vertices, s.n_faces) == (2 * pairs + 2, 4 * pairs)
    v = s.vertices
    for axis, letter in enumerate("xyz"):
        half = [0.5, 0.3, 0.2][axis]
        assert np.array_equal(s.vertex_groups[f"{letter}_min"], np.isclose(v[:, axis], -half))
        assert np.array_equal(s.vertex_groups[f"{letter}_max"], np.isclose(v[:, axis], half))
    assert s.area() == pytest.approx(2 * (0.6 + 0.24 + 0.4))
    # Each side fills one cell of the 3×2 atlas.
    normals, area = face_normals_and_areas(v, s.faces)
    cell = np.floor(s.corner_uv.mean(axis=1) * [3, 2]).astype(int)
    cell_id = cell[:, 1] * 3 + cell[:, 0]
    side_id = np.argmax(np.abs(normals), axis=1) * 2 + (np.max(normals, axis=1) > 0.5)
    for side in range(6):
        assert len(np.unique(cell_id[side_id == side])) == 1
    assert len(np.unique(cell_id)) == 6


def test_make_primitive_errors_name_the_key_and_value():
    with pytest.raises(RecipeError, match=r"surface.primitive: expected one of grid, disk.*got 'cube'"):
        make_primitive("cube", 0.1)
    with pytest.raises(RecipeError, match=r"primitive 'disk' takes radius.*unexpected height"):
        make_primitive("disk", 0.1, height=1.0)
    with pytest.raises(RecipeError, match=r"surface.radius: expected a number > 0 for primitive 'sphere', got -1"):
        make_primitive("sphere", 0.1, radius=-1)
    with pytest.raises(RecipeError, match=r"surface.inner_radius: expected a value below radius = 0.5"):
        make_primitive("annulus", 0.1, radius=0.5, inner_radius=0.6)
    with pytest.raises(RecipeError, match=r"surface.size: expected 2 numbers > 0"):
        make_primitive("grid", 0.1, size=[1.0])
    with pytest.raises(RecipeError, match=r"surface.edge_length: .* would make about .* vertices"):
        make_primitive("grid", 1e-5)
    with pytest.raises(RecipeError, match=r"surface.minor_radius"):
        make_primitive("torus", 0.1, major_radius=0.2, minor_radius=0.3)


def test_defaults_match_the_recipe_spec():
    assert set(PRIMITIVES) == {"grid", "disk", "annulus", "cylinder", "torus", "sphere", "capsule", "box"}
    s = make_primitive("cylinder", 0.1)
    assert np.ptp(s.vertices[:, 2]) == pytest.approx(1.0)
    assert np.hypot(*s.vertices[0, :2]) == pytest.approx(0.5)
    assert primitives.grid(0.1).area() == pytest.approx(1.0)
