"""check_surface on small broken meshes (tests/data/meshes/ holds the file versions)."""
from pathlib import Path

import numpy as np
import pytest

from foldgen.errors import MeshError
from foldgen.surface.checks import check_surface, nonmanifold_edges, nonmanifold_vertices
from foldgen.surface.io import load_mesh
from foldgen.surface.mesh import Surface
from foldgen.surface.primitives import make_primitive

DATA = Path(__file__).parent / "data" / "meshes"


def _square(**kwargs):
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    return Surface(v, [[0, 1, 2], [0, 2, 3]], **kwargs)


@pytest.mark.parametrize("kind, params", [(k, {}) for k in ("grid", "disk", "annulus", "cylinder", "torus", "sphere", "capsule", "box")]
                         + [("cylinder", {"capped": True})])
def test_every_primitive_passes_unchanged_without_repair(kind, params):
    s = make_primitive(kind, 0.1, **params)
    out, report = check_surface(s, repair=False)
    assert out is s and report == []


def test_nan_vertex_is_refused_with_file_count_and_ids():
    with pytest.raises(MeshError, match=r"nan_vertex.obj: 1 of 4 vertices have NaN or infinite coordinates \(first vertex ids: 2\)"):
        load_mesh(DATA / "nan_vertex.obj")
    v = np.zeros((6, 3))
    v[:, 0] = np.arange(6)
    v[[1, 4], 1] = [np.inf, np.nan]
    with pytest.raises(MeshError, match=r"mem: 2 of 6 vertices .* \(first vertex ids: 1, 4\)"):
        check_surface(Surface(v, [[0, 1, 2], [3, 4, 5]]), source="mem")


def test_nonmanifold_edge_is_refused_even_with_repair():
    for repair in (True, False):
        with pytest.raises(MeshError, match=r"nonmanifold_edge.obj: 1 non-manifold edge shared by more than two faces \(up to 3\) at vertex ids 0, 1"):
            load_mesh(DATA / "nonmanifold_edge.obj", repair=repair)


def test_bowtie_vertex_is_refused():
    with pytest.raises(MeshError, match=r"1 non-manifold vertex where separate fans of faces touch \(bow-ties\) at vertex ids 0"):
        load_mesh(DATA / "nonmanifold_vertex.obj")
    # Two fans of a cone sharing the apex also make a bow-tie, even with manifold edges.
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [-1, 0, 0], [0, -1, 0], [-1, -1, 0]], float)
    f = np.array([[0, 1, 3], [0, 3, 2], [0, 4, 6], [0, 6, 5]])
    assert nonmanifold_vertices(f).tolist() == [0]
    assert nonmanifold_vertices(f[:2]).tolist() == []


def test_flipped_face_is_flipped_back_to_the_majority():
    s, report = load_mesh(DATA / "flipped_face.obj")
    assert report == ["flipped 1 face whose orientation disagreed with their neighbours"]
    normals = np.cross(s.vertices[s.faces[:, 1]] - s.vertices[s.faces[:, 0]], s.vertices[s.faces[:, 2]] - s.vertices[s.faces[:, 0]])
    assert np.all(normals[:, 2] > 0)
    with pytest.raises(MeshError, match=r"1 face oriented against their neighbours \(first face ids: 3\).*repair = true to flip them"):
        load_mesh(DATA / "flipped_face.obj", repair=False)


def test_flip_keeps_corner_uvs_with_their_vertices():
    corner_uv = np.array([[[0, 0], [1, 0], [1, 1]], [[0, 0], [0, 1], [1, 1]]], float)
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    s = Surface(v, [[0, 1, 2], [0, 3, 2]], corner_uv)  # second face reversed
    out, report = check_surface(s)
    assert report == ["flipped 1 face whose orientation disagreed with their neighbours"]
    for face, uv in zip(out.faces, out.corner_uv):
        np.testing.assert_array_equal(uv, v[face][:, :2])


def test_inward_closed_component_is_turned_outward():
    s, report = load_mesh(DATA / "inward_cube.obj")
    assert report == ["turned 1 closed component outward (12 faces flipped)"]
    p = s.vertices[s.faces]
    assert np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6 == pytest.approx(1.0)
    with pytest.raises(MeshError, match=r"1 closed component oriented inward \(12 faces\)"):
        load_mesh(DATA / "inward_cube.obj", repair=False)


def test_duplicate_faces_are_removed():
    s, report = load_mesh(DATA / "duplicate_faces.ply")
    assert report == ["removed 2 duplicate faces"]
    assert s.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    with pytest.raises(MeshError, match=r"2 duplicate faces \(first face ids: 2, 3\)"):
        load_mesh(DATA / "duplicate_faces.ply", repair=False)


def test_duplicate_vertices_are_merged_and_groups_united():
    s, report = load_mesh(DATA / "duplicate_vertices.obj")
    assert report == ["merged 2 duplicate vertices"]
    assert s.n_vertices == 4 and len(s.edges) == 5
    with pytest.raises(MeshError, match=r"2 duplicate vertices \(first vertex ids: 4, 5\).*merge them"):
        load_mesh(DATA / "duplicate_vertices.obj", repair=False)
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0], [1, 1, 1e-12]], float)
    groups = {"g": np.array([0, 0, 0, 0, 0, 1], bool)}
    out, report = check_surface(Surface(v, [[0, 1, 2], [4, 5, 3]], vertex_groups=groups, vertex_attributes={"a": np.arange(6.0)}))
    assert report == ["merged 2 duplicate vertices"]
    assert out.vertex_groups["g"].tolist() == [False, False, True, False]
    assert out.vertex_attributes["a"].tolist() == [0, 1, 2, 3]


def test_degenerate_faces_and_unreferenced_vertices():
    s, report = load_mesh(DATA / "degenerate_face.obj")
    assert report == ["removed 2 degenerate faces (zero area or a repeated vertex)", "dropped 1 unreferenced vertex"]
    assert s.n_faces == 2 and s.n_vertices == 4
    with pytest.raises(MeshError, match=r"2 degenerate faces .*\(first face ids: 2, 3\)"):
        load_mesh(DATA / "degenerate_face.obj", repair=False)
    s, report = load_mesh(DATA / "unreferenced_vertex.ply")
    assert report == ["dropped 1 unreferenced vertex"]
    np.testing.assert_array_equal(s.vertices, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert s.faces.tolist() == [[0, 1, 2]]
    with pytest.raises(MeshError, match=r"1 unreferenced vertex \(first vertex ids: 1\)"):
        load_mesh(DATA / "unreferenced_vertex.ply", repair=False)


def test_several_components_are_reported_not_refused():
    for repair in (True, False):
        s, report = load_mesh(DATA / "two_components.obj", repair=repair)
        assert report == ["2 connected components (faces: 2, 2)"]
        assert s.n_faces == 4


def test_mobius_strip_is_refused_as_non_orientable():
    n = 12
    t = 2 * np.pi * np.arange(n) / n
    v = []
    for s in (-0.1, 0.1):
        v.append(np.column_stack([(1 + s * np.cos(t / 2)) * np.cos(t), (1 + s * np.cos(t / 2)) * np.sin(t), s * np.sin(t / 2)]))
    v = np.concatenate(v)
    faces = []
    for i in range(n):
        j = (i + 1) % n
        a, b = i, n + i
        c, d = (j, n + j) if j else (n, 0)  # the half twist swaps the two rails
        faces += [[a, c, b], [b, c, d]]
    with pytest.raises(MeshError, match=r"non-orientable"):
        check_surface(Surface(v, faces))


def test_nonmanifold_edges_helper():
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    assert nonmanifold_edges(f).tolist() == [[0, 1]]
    assert len(nonmanifold_edges(f[:2])) == 0


def test_empty_mesh_is_refused():
    with pytest.raises(MeshError, match=r"no faces"):
        check_surface(Surface(np.zeros((3, 3)), np.zeros((0, 3), int)), source="empty")
