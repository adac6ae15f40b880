"""Mesh files: round trips through PLY, OBJ, GLB; STL welding; OBJ groups; PLY properties."""
import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from foldgen.errors import MeshError
from foldgen.surface.io import load_mesh, save_mesh
from foldgen.surface.primitives import make_primitive


def _match(original, loaded, tolerance):
    """Index into ``original`` of each loaded vertex (asserting a one-to-one position match)."""
    distance, index = cKDTree(original.vertices).query(loaded.vertices)
    assert distance.max() <= tolerance
    assert len(np.unique(index)) == original.n_vertices == loaded.n_vertices
    return index


def _faces_and_uvs(surface, index):
    """Faces as sorted vertex triples (in the original numbering) -> corner UVs in that order."""
    out = {}
    for face, uv in zip(index[surface.faces], surface.corner_uv):
        order = np.argsort(face)
        out[tuple(face[order])] = uv[order]
    return out


@pytest.mark.parametrize("suffix, tolerance, keeps_attributes", [(".ply", 0.0, True), (".obj", 0.0, False), (".glb", 1e-7, True)])
def test_round_trip(tmp_path, suffix, tolerance, keeps_attributes):
    s = make_primitive("cylinder", 0.1, capped=True)  # seams in u, poles, two groups
    rng = np.random.default_rng(0)
    extra = {"strain": rng.random(s.n_vertices), "growth": rng.random((s.n_vertices, 3))}
    path = tmp_path / f"m{suffix}"
    save_mesh(path, s, vertex_attributes=extra)
    loaded, report = load_mesh(path)
    assert loaded.name == "m"
    index = _match(s, loaded, tolerance)
    a, b = _faces_and_uvs(s, np.arange(s.n_vertices)), _faces_and_uvs(loaded, index)
    assert set(a) == set(b) and loaded.n_faces == s.n_faces
    assert max(np.abs(a[k] - b[k]).max() for k in a) < 1e-6  # float32 UVs in PLY and glTF
    # Orientation survives: each loaded face is a cyclic rotation of an original one.
    original = {tuple(np.roll(f, -np.argmin(f))) for f in s.faces.tolist()}
    assert all(tuple(np.roll(f, -np.argmin(f))) in original for f in index[loaded.faces].tolist())
    if keeps_attributes:
        assert set(loaded.vertex_attributes) == {"strain", "growth"}
        np.testing.assert_allclose(loaded.vertex_attributes["strain"], extra["strain"][index], atol=1e-7)
        np.testing.assert_allclose(loaded.vertex_attributes["growth"], extra["growth"][index], atol=1e-7)
        assert set(loaded.vertex_groups) == {"bottom_cap", "top_cap"}
        for name in loaded.vertex_groups:
            np.testing.assert_array_equal(loaded.vertex_groups[name], s.vertex_groups[name][index])
    if suffix == ".ply":
        assert report == []  # PLY is read unsplit: nothing to weld
    else:
        assert len(report) == 1 and report[0].startswith("welded ")


def test_ply_round_trip_keeps_vertex_order_exactly(tmp_path):
    s = make_primitive("torus", 0.1)
    save_mesh(tmp_path / "t.ply", s)
    loaded, report = load_mesh(tmp_path / "t.ply")
    np.testing.assert_array_equal(loaded.vertices, s.vertices)
    np.testing.assert_array_equal(loaded.faces, s.faces)
    np.testing.assert_allclose(loaded.corner_uv, s.corner_uv, atol=1e-7)


def test_stl_soup_is_welded_and_scaled(tmp_path):
    s = make_primitive("sphere", 0.2)
    soup = trimesh.Trimesh(s.vertices[s.faces].reshape(-1, 3), np.arange(3 * s.n_faces).reshape(-1, 3), process=False)
    path = tmp_path / "ball.stl"
    soup.export(path)
    loaded, report = load_mesh(path, scale=2.0)
    assert report == [f"welded {3 * s.n_faces - s.n_vertices} vertex copies (STL stores a triangle soup)"]
    assert loaded.n_vertices == s.n_vertices and loaded.n_faces == s.n_faces
    np.testing.assert_allclose(np.linalg.norm(loaded.vertices, axis=1), 2 * 0.5, rtol=1e-6)
    assert loaded.corner_uv is None


def test_obj_groups_become_vertex_groups(tmp_path):
    path = tmp_path / "g.obj"
    path.write_text(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
        "g left\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\ng right\nf 2/1 5/2 6/3\nf 2/1 6/3 3/4\n"
    )
    s, report = load_mesh(path)
    assert s.n_vertices == 6 and s.n_faces == 4
    x = s.vertices[:, 0]
    np.testing.assert_array_equal(s.vertex_groups["left"], x <= 1)
    np.testing.assert_array_equal(s.vertex_groups["right"], x >= 1)
    # Vertex 2 (x = 1, y = 0) has UV (1, 0) in "left" and (0, 0) in "right": kept per corner.
    corner = {(tuple(s.vertices[v]), face // 1): tuple(uv) for face, (f, uvs) in enumerate(zip(s.faces, s.corner_uv)) for v, uv in zip(f, uvs)}
    uvs_at = {uv for (p, _), uv in corner.items() if p == (1.0, 0.0, 0.0)}
    assert uvs_at == {(1.0, 0.0), (0.0, 0.0)}


def test_ply_extra_properties(tmp_path):
    path = tmp_path / "p.ply"
    path.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "property float temperature\nproperty uchar pinned\nproperty uchar group_rim\nproperty float w_0\nproperty float w_1\n"
        "property uchar count\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0 1.5 1 0 1 2 0\n1 0 0 2.5 0 1 3 4 1\n0 1 0 3.5 1 1 5 6 7\n3 0 1 2\n"
    )
    s, report = load_mesh(path)
    assert report == []
    np.testing.assert_allclose(s.vertex_attributes["temperature"], [1.5, 2.5, 3.5])
    np.testing.assert_allclose(s.vertex_attributes["w"], [[1, 2], [3, 4], [5, 6]])
    np.testing.assert_allclose(s.vertex_attributes["count"], [0, 1, 7])  # an int, but not 0/1
    assert s.vertex_groups["pinned"].tolist() == [True, False, True]
    assert s.vertex_groups["rim"].tolist() == [False, True, True]
    assert set(s.vertex_groups) == {"pinned", "rim"}


def test_file_errors(tmp_path):
    with pytest.raises(MeshError, match=r"missing.obj: mesh file does not exist"):
        load_mesh(tmp_path / "missing.obj")
    (tmp_path / "m.off").write_text("OFF\n")
    with pytest.raises(MeshError, match=r"unsupported mesh format '.off'; expected one of .obj, .ply"):
        load_mesh(tmp_path / "m.off")
    (tmp_path / "bad.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nend_header\n\x00")
    with pytest.raises(MeshError, match=r"bad.ply: "):
        load_mesh(tmp_path / "bad.ply")
    with pytest.raises(MeshError, match=r"cannot write format '.stl'"):
        save_mesh(tmp_path / "x.stl", make_primitive("grid", 0.5))
    with pytest.raises(MeshError, match=r"vertex attribute 'a' must have shape \(9,\)"):
        save_mesh(tmp_path / "x.ply", make_primitive("grid", 0.5), {"a": np.zeros(3)})


def test_gltf_with_separate_buffer_loads(tmp_path):
    s = make_primitive("box", 0.25)
    glb = tmp_path / "b.glb"
    save_mesh(glb, s)
    scene = trimesh.load(glb, process=False)
    files = trimesh.exchange.gltf.export_gltf(scene, include_normals=False)
    for name, blob in files.items():
        (tmp_path / name).write_bytes(blob)
    loaded, report = load_mesh(tmp_path / "model.gltf")
    index = _match(s, loaded, 1e-7)
    assert loaded.n_faces == s.n_faces
    assert set(loaded.vertex_groups) == set(s.vertex_groups)
    for name in s.vertex_groups:
        np.testing.assert_array_equal(loaded.vertex_groups[name], s.vertex_groups[name][index])
