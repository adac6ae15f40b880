"""The Surface container: validation, copy-in, read-only arrays, helpers."""
import numpy as np
import pytest

from foldgen.errors import MeshError
from foldgen.surface.mesh import Surface, vertex_uv_from_corners
from foldgen.surface.topology import mesh_edges

SQUARE_V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
SQUARE_F = np.array([[0, 1, 2], [0, 2, 3]])


def test_arrays_are_copied_converted_and_read_only():
    v = SQUARE_V.copy()
    f = SQUARE_F.astype(np.int64)
    groups = {"left": np.array([1, 0, 0, 1])}
    s = Surface(v, f, vertex_groups=groups, vertex_attributes={"t": [1, 2, 3, 4]})
    assert s.vertices.dtype == np.float64 and s.faces.dtype == np.int32
    assert s.vertex_groups["left"].dtype == bool
    assert s.vertex_attributes["t"].dtype == np.float64
    v[0, 0] = 99.0
    f[0, 0] = 3
    groups["left"][1] = 1
    assert s.vertices[0, 0] == 0.0 and s.faces[0, 0] == 0 and not s.vertex_groups["left"][1]
    with pytest.raises(ValueError):
        s.vertices[0, 0] = 5.0
    with pytest.raises(ValueError):
        s.vertex_groups["left"][0] = False
    with pytest.raises(AttributeError):
        s.name = "other"


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(vertices=np.zeros((4, 2)), faces=SQUARE_F), r"vertices must have shape \(n, 3\), got \(4, 2\)"),
        (dict(vertices=SQUARE_V, faces=np.zeros((2, 4), int)), r"faces must have shape \(m, 3\)"),
        (dict(vertices=SQUARE_V, faces=[[0, 1, 4]]), r"face indices must lie in \[0, 3\] for 4 vertices, got range \[0, 4\]"),
        (dict(vertices=SQUARE_V, faces=[[0, 1, -1]]), r"face indices must lie in"),
        (dict(vertices=SQUARE_V, faces=np.array([[0, 1, 2.5]])), r"faces must be integer vertex indices"),
        (dict(vertices=SQUARE_V, faces=SQUARE_F, corner_uv=np.zeros((3, 3, 2))), r"corner_uv must have shape \(2, 3, 2\)"),
        (dict(vertices=SQUARE_V, faces=SQUARE_F, vertex_uv=np.zeros((3, 2))), r"vertex_uv must have shape \(4, 2\)"),
        (dict(vertices=SQUARE_V, faces=SQUARE_F, vertex_groups={"g": np.ones(3, bool)}), r"vertex group 'g' must have shape \(4,\)"),
        (dict(vertices=SQUARE_V, faces=SQUARE_F, vertex_groups={"g": np.array([0, 2, 0, 1])}), r"must be boolean"),
        (dict(vertices=SQUARE_V, faces=SQUARE_F, vertex_attributes={"a": np.ones((4, 2, 2))}), r"vertex attribute 'a' must have shape"),
    ],
)
def test_bad_shapes_are_refused_with_the_received_shape(kwargs, message):
    with pytest.raises(MeshError, match=message):
        Surface(**kwargs)


def test_vertex_uv_is_derived_from_the_first_corner():
    corner_uv = np.arange(12, dtype=float).reshape(2, 3, 2)
    s = Surface(SQUARE_V, SQUARE_F, corner_uv)
    # vertex 0 is corner 0 of face 0, vertex 2 corner 2 of face 0, vertex 3 corner 2 of face 1.
    np.testing.assert_array_equal(s.vertex_uv, [[0, 1], [2, 3], [4, 5], [10, 11]])
    unused = vertex_uv_from_corners([[0, 1, 2]], corner_uv[:1], 5)
    np.testing.assert_array_equal(unused[3:], 0.0)


def test_edges_area_counts_and_with_vertices():
    s = Surface(SQUARE_V, SQUARE_F, vertex_attributes={"t": np.arange(4.0)}, name="sq")
    edges, face_edges = mesh_edges(SQUARE_F)
    np.testing.assert_array_equal(s.edges, edges)
    np.testing.assert_array_equal(s.face_edges, face_edges)
    assert s.edges is s.edges  # cached
    assert (s.n_vertices, s.n_faces, s.n_edges) == (4, 2, 5)
    assert s.area() == pytest.approx(1.0)
    moved = s.with_vertices(SQUARE_V * 2.0)
    assert moved.area() == pytest.approx(4.0)
    assert moved.name == "sq" and np.array_equal(moved.vertex_attributes["t"], np.arange(4.0))
    assert s.area() == pytest.approx(1.0)
    with pytest.raises(MeshError, match=r"with_vertices needs shape \(4, 3\), got \(3, 3\)"):
        s.with_vertices(SQUARE_V[:3])


def test_replace_rederives_vertex_uv_for_new_corner_uvs():
    s = Surface(SQUARE_V, SQUARE_F, np.zeros((2, 3, 2)))
    t = s.replace(corner_uv=np.ones((2, 3, 2)))
    np.testing.assert_array_equal(t.vertex_uv, 1.0)
    with pytest.raises(TypeError):
        s.replace(colour=1)
