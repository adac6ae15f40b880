"""Analytic and mesh colliders, collider sets and build_colliders (foldgen.solver.colliders)."""
import numpy as np
import pytest
import trimesh
from scipy.spatial.distance import cdist

from foldgen.errors import MeshError, RecipeError
from foldgen.solver.colliders import (Box, Capsule, ColliderSet, MeshCollider, Plane, Sphere,
                                      Torus, build_colliders)

RNG_CLOUD = dict(low=-1.0, high=1.0, size=(4000, 3))


def _analytic():
    return {
        "plane": Plane([0.1, -0.2, 0.3], [1.0, 2.0, 2.0], margin=0.01),
        "sphere": Sphere([0.1, 0.0, -0.1], 0.4, margin=0.01),
        "box": Box([0.0, 0.1, 0.0], [0.6, 0.4, 0.8], margin=0.01),
        "capsule": Capsule([-0.4, 0.0, 0.0], [0.3, 0.2, 0.1], 0.2, margin=0.01),
        "torus": Torus([0.0, 0.0, 0.1], [0.0, 1.0, 1.0], 0.5, 0.15, margin=0.01),
    }


def test_closed_form_distances_at_sample_points():
    plane = Plane([0.0, 0.0, 1.0], [0.0, 0.0, 2.0])
    np.testing.assert_allclose(plane.signed_distance([[5.0, 3.0, 1.5], [0.0, 0.0, -1.0]]),
                               [0.5, -2.0])
    sphere = Sphere([1.0, 0.0, 0.0], 0.5)
    np.testing.assert_allclose(sphere.signed_distance([[1.0, 0.0, 2.0], [1.0, 0.0, 0.0]]),
                               [1.5, -0.5])
    box = Box([0.0, 0.0, 0.0], [2.0, 4.0, 6.0])
    np.testing.assert_allclose(
        box.signed_distance([[1.5, 0.0, 0.0], [2.0, 3.0, 0.0], [2.0, 3.0, 4.0],
                             [0.0, 0.0, 0.0], [0.5, 1.8, 0.0]]),
        [0.5, np.sqrt(2.0), np.sqrt(3.0), -1.0, -0.2])
    capsule = Capsule([0.0, 0.0, 0.0], [0.0, 0.0, 2.0], 0.5)
    np.testing.assert_allclose(
        capsule.signed_distance([[1.0, 0.0, 1.0], [0.0, 0.0, 3.0], [0.0, 0.3, -0.4],
                                 [0.0, 0.0, 1.0]]),
        [0.5, 0.5, 0.0, -0.5])
    torus = Torus([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 1.0, 0.25)
    np.testing.assert_allclose(
        torus.signed_distance([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0],
                               [1.0, 0.0, 1.0], [0.0, 0.0, 3.0]]),
        [0.75, -0.25, 0.75, 0.75, np.sqrt(10.0) - 0.25])


def test_capsule_and_torus_agree_with_brute_force_distances():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1.0, 1.0, size=(500, 3))
    capsule = Capsule([-0.4, 0.1, 0.0], [0.3, 0.2, 0.5], 0.2)
    s = np.linspace(0.0, 1.0, 20001)[:, None]
    seg = capsule.start + s * (capsule.end - capsule.start)
    brute = cdist(pts, seg).min(axis=1) - 0.2
    np.testing.assert_allclose(capsule.signed_distance(pts), brute, atol=1e-4)

    axis = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    torus = Torus([0.1, 0.0, -0.1], axis, 0.5, 0.15)
    u = np.array([0.0, 0.0, 1.0])
    w = np.cross(axis, u)
    phi = np.linspace(0.0, 2 * np.pi, 20000, endpoint=False)[:, None]
    circle = torus.center + 0.5 * (np.cos(phi) * u + np.sin(phi) * w)
    brute = cdist(pts, circle).min(axis=1) - 0.15
    np.testing.assert_allclose(torus.signed_distance(pts), brute, atol=1e-4)


@pytest.mark.parametrize("name", ["plane", "sphere", "box", "capsule", "torus"])
def test_gradient_is_the_unit_derivative_of_the_distance(name):
    col = _analytic()[name]
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1.0, 1.0, size=(300, 3))
    g = col.gradient(pts)
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0, atol=1e-12)
    eps = 1e-6
    fd = np.stack([(col.signed_distance(pts + eps * e) - col.signed_distance(pts - eps * e))
                   / (2 * eps) for e in np.eye(3)], axis=1)
    # away from the distance's kinks (box medial planes, axes) the gradient matches
    smooth = np.abs(np.linalg.norm(fd, axis=1) - 1.0) < 1e-5
    assert smooth.mean() > 0.9
    np.testing.assert_allclose(g[smooth], fd[smooth], atol=1e-5)


@pytest.mark.parametrize("name", ["plane", "sphere", "box", "capsule", "torus"])
def test_resolve_leaves_no_point_inside_and_outside_points_untouched(name):
    col = _analytic()[name]
    pts = np.random.default_rng(2).uniform(**RNG_CLOUD)
    before = pts.copy()
    out, inside = col.resolve(pts)
    assert np.array_equal(pts, before)                                 # input not mutated
    sd_before = col.signed_distance(pts)
    assert np.array_equal(inside, sd_before < col.margin) and inside.any()
    assert np.array_equal(out[~inside], pts[~inside])                  # bit for bit
    sd = col.signed_distance(out)
    assert sd.min() >= col.margin - 1e-9
    np.testing.assert_allclose(sd[inside], col.margin, atol=1e-9)     # exactly at the margin


def test_degenerate_points_get_a_valid_direction():
    centre = [[0.0, 0.0, 0.0]]
    for col in (Sphere([0, 0, 0], 0.5), Capsule([0, 0, -1], [0, 0, 1], 0.3),
                Box([0, 0, 0], [1, 1, 1])):
        out, inside = col.resolve(centre)
        assert inside[0] and col.signed_distance(out)[0] == pytest.approx(col.margin, abs=1e-12)
    on_circle = [[1.0, 0.0, 0.0]]
    out, _ = Torus([0, 0, 0], [0, 0, 1], 1.0, 0.2).resolve(on_circle)
    np.testing.assert_allclose(out, [[1.202, 0.0, 0.0]], atol=1e-12)


@pytest.fixture(scope="module")
def ico_collider():
    ico = trimesh.creation.icosphere(subdivisions=4, radius=0.5)
    return ico, MeshCollider(ico.vertices, ico.faces, margin=0.01)


def test_mesh_collider_matches_the_analytic_sphere(ico_collider):
    ico, mc = ico_collider
    sphere = Sphere([0, 0, 0], 0.5)
    # the icosphere lies between its faces' inradius and 0.5: the tessellation error
    centroid = ico.triangles.mean(axis=1)
    normal = ico.face_normals
    tess = 0.5 - np.min(np.abs(np.einsum("ij,ij->i", centroid, normal)))
    assert tess < 2e-3
    rng = np.random.default_rng(3)
    direction = rng.normal(size=(3000, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    radius = np.r_[rng.uniform(0.0, 0.8, 1500), rng.uniform(0.44, 0.56, 1500)]
    pts = direction * radius[:, None]
    exact = mc.exact_signed_distance(pts)
    ref = sphere.signed_distance(pts)
    assert np.all(exact >= ref - 1e-12) and np.all(exact <= ref + tess + 1e-12)
    # grid: within the documented bound inside the band, and the measured figure
    grid = mc.signed_distance(pts)
    band = np.abs(exact) < mc.band - 2 * mc.spacing
    assert band.sum() > 200
    err = np.abs(grid - exact)[band]
    assert err.max() <= mc.grid_error_bound
    assert err.max() <= 1.5 * mc.grid_error + 1e-12
    assert mc.grid_error < 2e-3                 # h = 0.0173: about h^2 / (2 R) + faceting
    # far away the grid still has the right sign
    assert np.all(np.sign(grid[np.abs(ref) > 0.05]) == np.sign(ref[np.abs(ref) > 0.05]))


def test_mesh_collider_resolve_leaves_nothing_inside(ico_collider):
    _, mc = ico_collider
    pts = np.random.default_rng(4).uniform(-0.8, 0.8, size=(5000, 3))
    out, inside = mc.resolve(pts)
    assert inside.sum() > 500
    assert np.array_equal(out[~inside], pts[~inside])
    assert np.all(mc.signed_distance(pts)[~inside] >= mc.margin)
    np.testing.assert_allclose(mc.signed_distance(out[inside]), mc.margin, atol=1e-9)
    exact = mc.exact_signed_distance(out)
    assert exact.min() >= mc.margin - 1.5 * mc.grid_error - 1e-12
    assert exact.min() > 0.0


def test_mesh_collider_of_a_cube_uses_exact_projection_at_sharp_features():
    cube = trimesh.creation.box(extents=[0.6, 0.4, 0.8])
    mc = MeshCollider(cube.vertices, cube.faces, margin=0.01, spacing=0.05)
    box = Box([0, 0, 0], [0.6, 0.4, 0.8], margin=0.01)
    pts = np.random.default_rng(5).uniform(-0.6, 0.6, size=(4000, 3))
    np.testing.assert_allclose(mc.exact_signed_distance(pts), box.signed_distance(pts),
                               atol=1e-12)
    out, inside = mc.resolve(pts)
    sd_box = box.signed_distance(pts)
    assert inside[sd_box < mc.margin - mc.grid_error_bound].all()
    assert np.all(((mc.signed_distance(pts) < mc.margin) | (sd_box < mc.margin))[inside])
    exact = box.signed_distance(out)
    assert exact.min() > 0.0                    # no point ends inside
    assert exact[inside].min() >= mc.margin - 1.5 * mc.grid_error - 1e-9
    assert np.array_equal(out[~inside], pts[~inside])


def test_mesh_collider_refuses_open_meshes_and_flips_inside_out_ones():
    ico = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    with pytest.raises(MeshError, match="closed"):
        MeshCollider(ico.vertices, ico.faces[1:])
    flipped = MeshCollider(ico.vertices, ico.faces[:, ::-1], spacing=0.05)
    assert flipped.exact_signed_distance([[0.0, 0.0, 0.0]])[0] < -0.4


def test_two_colliders_together():
    plane = Plane([0, 0, 0], [0, 0, 1], margin=0.01)
    sphere = Sphere([0.0, 0.0, 0.1], 0.3, margin=0.01)
    cs = ColliderSet([plane, sphere])
    pts = np.random.default_rng(6).uniform(-0.5, 0.5, size=(5000, 3))
    out, contact, normal = cs.resolve(pts)
    assert contact.any()
    assert np.array_equal(out[~contact], pts[~contact])
    assert plane.signed_distance(out).min() >= plane.margin - 1e-9
    assert sphere.signed_distance(out).min() >= sphere.margin - 1e-9
    np.testing.assert_allclose(np.linalg.norm(normal[contact], axis=1), 1.0, atol=1e-12)
    assert np.all(normal[~contact] == 0.0)
    # single projections alone leave points caught between the two: the joint step matters
    single, _, _ = ColliderSet([plane, sphere], iterations=0).resolve(pts)
    assert (plane.signed_distance(single) < plane.margin - 1e-3).sum() > 100


def test_friction_removes_inward_normal_velocity_and_damps_tangential():
    cs = ColliderSet([Plane(friction=0.25), Sphere([3, 0, 0], 1.0, friction=0.5)])
    pts = np.array([[0.0, 0.0, -0.1], [0.0, 0.0, 1.0], [3.0, 0.0, 0.9]])
    out, contact, normal, friction = cs.resolve_contacts(pts)
    assert contact.tolist() == [True, False, True]
    np.testing.assert_allclose(friction, [0.25, 0.0, 0.5])
    vel = np.array([[1.0, 2.0, -3.0], [1.0, 1.0, 1.0], [1.0, 0.0, 2.0]])
    v = cs.apply_friction(vel, contact, normal, friction)
    np.testing.assert_allclose(v[0], [0.75, 1.5, 0.0])        # inward removed, tangent x0.75
    assert np.array_equal(v[1], vel[1])
    np.testing.assert_allclose(v[2], [0.5, 0.0, 2.0])         # outward kept, tangent x0.5
    v_default = cs.apply_friction(vel, contact, normal)       # largest friction: 0.5
    np.testing.assert_allclose(v_default[0], [0.5, 1.0, 0.0])


def test_mesh_collider_is_re_exported_and_shares_the_contact_logic():
    from foldgen.solver import colliders, mesh_collider

    assert MeshCollider is mesh_collider.MeshCollider
    for cls in (Plane, Sphere, Box, Capsule, Torus, MeshCollider):
        assert issubclass(cls, colliders.Collider)
    # resolve comes from the base class, _contacts is the mesh collider's own (exact fallback).
    assert MeshCollider.resolve is Plane.resolve is colliders.Collider.resolve
    assert MeshCollider._contacts is not colliders.Collider._contacts


def test_build_colliders_from_recipe_tables(tmp_path):
    ico = trimesh.creation.icosphere(subdivisions=2, radius=0.3)
    path = tmp_path / "ball.ply"
    ico.export(path)
    cs = build_colliders([
        {"type": "plane", "point": [0, 0, -1], "normal": [0, 0, 1], "margin": 0.0},
        {"type": "sphere", "center": [0, 0, 0], "radius": 0.2, "friction": 0.3},
        {"type": "box", "size": [1, 1, 1], "center": None},
        {"type": "capsule", "start": [0, 0, 0], "end": [1, 0, 0], "radius": 0.1},
        {"type": "torus", "major_radius": 0.5, "minor_radius": 0.1},
        {"type": "mesh", "file": str(path)},
    ])
    kinds = [type(c).__name__ for c in cs.colliders]
    assert kinds == ["Plane", "Sphere", "Box", "Capsule", "Torus", "MeshCollider"]
    assert cs.colliders[0].margin == 0.0 and cs.colliders[2].margin == 0.002
    assert cs.colliders[1].friction == 0.3
    np.testing.assert_allclose(cs.colliders[4].axis, [0, 0, 1])
    assert cs.colliders[5].exact_signed_distance([[0.0, 0.0, 1.0]])[0] == pytest.approx(
        0.7, abs=0.01)

    open_mesh = trimesh.Trimesh(ico.vertices, ico.faces[1:], process=False)
    open_path = tmp_path / "open.ply"
    open_mesh.export(open_path)
    with pytest.raises(MeshError, match=r"collider\[0\].*not closed"):
        build_colliders([{"type": "mesh", "file": str(open_path)}])
    with pytest.raises(RecipeError, match=r"collider\[1\]\.radius: missing required key"):
        build_colliders([{"type": "plane"}, {"type": "sphere"}])
    with pytest.raises(RecipeError, match=r"collider\[0\]\.radus: unknown key"):
        build_colliders([{"type": "sphere", "radus": 1.0}])
    with pytest.raises(RecipeError, match="absolute path"):
        build_colliders([{"type": "mesh", "file": "ball.ply"}])
    with pytest.raises(RecipeError, match="unknown collider type; expected one of"):
        build_colliders([{"type": "cone"}])
    with pytest.raises(RecipeError, match=r"collider\[0\]\.friction: Input should be less than or equal to 1 \(received 2\.0\)"):
        build_colliders([{"type": "plane", "friction": 2.0}])
    with pytest.raises(RecipeError, match="non-zero length"):
        build_colliders([{"type": "plane", "normal": [0, 0, 0]}])
