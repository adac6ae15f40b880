"""foldgen arrays → mi.Mesh: buffers, normals, UVs and the vertex_color attribute."""
import numpy as np
import pytest

import foldgen  # noqa: F401
import mitsuba as mi
from foldgen.errors import MeshError, RenderError
from foldgen.render.mesh import VERTEX_COLOR_ATTRIBUTE, to_mitsuba_mesh
from foldgen.render.variants import use_variant
from foldgen.surface.topology import vertex_normals


@pytest.fixture(params=["llvm_ad_rgb", "scalar_rgb"])
def variant(request):
    previous = mi.variant()
    try:
        use_variant(request.param)
    except RenderError as exc:
        pytest.skip(f"{request.param} cannot load here: {exc}")
    yield request.param
    if previous is not None:
        mi.set_variant(previous)


def _tent():
    # Two triangles folded along the y axis: vertex normals differ from face normals.
    v = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, 1.0, 0.5], [1.0, 0.0, 0.0],
                  [-1.0, 1.0, 0.0]])
    f = np.array([[0, 1, 2], [1, 3, 2], [0, 2, 4]], dtype=np.int32)
    return v, f


def test_buffers_round_trip(variant):
    v, f = _tent()
    uv = v[:, :2] * 0.5 + 0.5
    v_before = v.copy()
    mesh = to_mitsuba_mesh(v, f, uv=uv, name="tent")
    np.testing.assert_array_equal(v, v_before)  # inputs untouched
    assert mesh.vertex_count() == 5 and mesh.face_count() == 3
    assert mesh.has_vertex_normals() and mesh.has_vertex_texcoords()
    assert mesh.id() == "tent"
    p = mi.traverse(mesh)
    np.testing.assert_allclose(np.array(p["vertex_positions"]).reshape(-1, 3), v, atol=1e-7)
    np.testing.assert_array_equal(np.array(p["faces"]).reshape(-1, 3), f)
    np.testing.assert_allclose(np.array(p["vertex_normals"]).reshape(-1, 3),
                               vertex_normals(v, f), atol=1e-6)
    np.testing.assert_allclose(np.array(p["vertex_texcoords"]).reshape(-1, 2), uv, atol=1e-7)
    assert not mesh.has_attribute(VERTEX_COLOR_ATTRIBUTE)


def test_given_normals_are_used(variant):
    v, f = _tent()
    n = np.tile([0.0, 0.0, 1.0], (5, 1))
    mesh = to_mitsuba_mesh(v, f, normals=n)
    np.testing.assert_allclose(np.array(mi.traverse(mesh)["vertex_normals"]).reshape(-1, 3), n)
    assert not mesh.has_vertex_texcoords()


def test_vertex_color_interpolates_at_a_ray_hit(variant):
    # One triangle, red / green / blue corners: a ray through its centroid reads 1/3 each.
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    f = np.array([[0, 1, 2]])
    color = np.eye(3)
    mesh = to_mitsuba_mesh(v, f, vertex_color=color)
    assert mesh.has_attribute(VERTEX_COLOR_ATTRIBUTE)
    scene = mi.load_dict({"type": "scene", "shape": mesh})
    centroid = v.mean(axis=0)
    ray = mi.Ray3f(mi.Point3f(float(centroid[0]), float(centroid[1]), 1.0),
                   mi.Vector3f(0.0, 0.0, -1.0))
    si = scene.ray_intersect(ray)
    assert bool(np.all(si.is_valid()))
    value = np.array(mesh.eval_attribute_3(VERTEX_COLOR_ATTRIBUTE, si)).reshape(-1)
    np.testing.assert_allclose(value, [1 / 3, 1 / 3, 1 / 3], atol=1e-5)


@pytest.mark.parametrize("kwargs, match", [
    (dict(vertices=np.zeros((3, 2)), faces=[[0, 1, 2]]), r"\(n, 3\)"),
    (dict(vertices=[[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], faces=[[0, 1, 2]]), "finite"),
    (dict(vertices=np.eye(3), faces=[[0, 1, 3]]), "0..2"),
    (dict(vertices=np.eye(3), faces=[[0.0, 1.0, 2.0]]), "integer"),
    (dict(vertices=np.eye(3), faces=np.zeros((0, 3), int)), "empty"),
    (dict(vertices=np.eye(3), faces=[[0, 1, 2]], vertex_color=np.ones((2, 3))), r"\(3, 3\)"),
    (dict(vertices=np.eye(3), faces=[[0, 1, 2]], uv=np.ones((3, 3))), r"\(3, 2\)"),
])
def test_bad_arrays_raise_mesh_error(variant, kwargs, match):
    kwargs = dict(kwargs)
    vertices = kwargs.pop("vertices")
    faces = kwargs.pop("faces")
    with pytest.raises(MeshError, match=match):
        to_mitsuba_mesh(vertices, faces, **kwargs)
