"""foldgen.io's mesh side: the one validator (int32 faces), one writer per format, the raw reader."""
from __future__ import annotations

import json
import struct

import numpy as np
import pytest
import trimesh

from foldgen.errors import MeshError
from foldgen.io.arrays import check_mesh, check_vertex_array
from foldgen.io.gltf import write_glb
from foldgen.io.meshes import read_mesh
from foldgen.io.obj import write_obj
from foldgen.io.ply import write_ply

TRI_V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.5]])
TRI_F = np.array([[0, 1, 2], [1, 3, 2]])


def test_check_mesh_gives_the_project_dtypes():
    v, f = check_mesh(TRI_V.tolist(), TRI_F.astype(np.int64))
    assert v.dtype == np.float64 and v.shape == (4, 3)
    assert f.dtype == np.int32 and f.shape == (2, 3)
    np.testing.assert_array_equal(f, TRI_F)


@pytest.mark.parametrize("vertices, faces, message", [
    (np.zeros((3, 2)), [[0, 1, 2]], r"^m: vertices must be an \(n, 3\) array with n >= 3; got shape \(3, 2\)$"),
    (np.zeros((2, 3)), [[0, 1, 1]], r"with n >= 3; got shape \(2, 3\)"),
    ([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], [[0, 1, 2]],
     r"^m: vertices must be finite; 1 row\(s\) are not, the first is row 2: \[nan, 1.0, 0.0\]$"),
    (np.eye(3), [[0, 1]], r"^m: faces must be an \(m, 3\) array; got shape \(1, 2\)$"),
    (np.eye(3), np.zeros((0, 3), int), r"^m: faces is empty; expected at least one triangle"),
    (np.eye(3), [[0.0, 1.0, 2.0]], r"^m: faces must hold integer vertex indices; got dtype float64$"),
    (np.eye(3), [[0, 1, 3]], r"^m: faces index vertices 0..2; got indices from 0 to 3$"),
])
def test_check_mesh_says_what_was_wrong(vertices, faces, message):
    with pytest.raises(MeshError, match=message):
        check_mesh(vertices, faces, "m")


def test_check_vertex_array_names_the_array_and_shape():
    with pytest.raises(MeshError, match=r"^uv must have shape \(4, 2\) \(one row per vertex\); got \(4, 3\)$"):
        check_vertex_array("uv", np.zeros((4, 3)), 4, 2)


def test_one_ply_writer_for_attributes_uvs_and_groups(tmp_path):
    strain = np.linspace(0.0, 1.0, 4)
    corner_uv = TRI_V[TRI_F][..., :2]
    write_ply(tmp_path / "m.ply", TRI_V, TRI_F, {"strain": strain, "g": np.stack([strain, -strain], 1)},
              vertex_uv=TRI_V[:, :2], corner_uv=corner_uv, vertex_groups={"pin": strain > 0.5})
    head = (tmp_path / "m.ply").read_bytes()[:600].split(b"end_header")[0].decode("ascii")
    assert [ln.split()[-1] for ln in head.splitlines() if ln.startswith("property")] == [
        "x", "y", "z", "s", "t", "strain", "g_0", "g_1", "group_pin", "vertex_indices", "texcoord"]
    raw = read_mesh(tmp_path / "m.ply")
    np.testing.assert_array_equal(raw.vertices, TRI_V)
    np.testing.assert_array_equal(raw.faces, TRI_F)
    np.testing.assert_allclose(raw.corner_uv, corner_uv)
    np.testing.assert_allclose(raw.attributes["g"][:, 1], -strain, rtol=1e-7)
    np.testing.assert_array_equal(raw.groups["pin"], strain > 0.5)
    assert raw.split is None
    with pytest.raises(MeshError, match=r"property names \['s'\] occur twice"):
        write_ply(tmp_path / "x.ply", TRI_V, TRI_F, {"s": strain}, vertex_uv=TRI_V[:, :2])
    with pytest.raises(MeshError, match=r"^write_ply .*x.ply: vertex attribute 'a' must have shape \(4,\) or "
                                        r"\(4, k\), got \(3,\)$"):
        write_ply(tmp_path / "x.ply", TRI_V, TRI_F, {"a": np.zeros(3)})


def test_obj_writer_digits_and_comments(tmp_path):
    write_obj(tmp_path / "a.obj", TRI_V / 3, TRI_F, up="z", digits=17, comments=["mine"])
    lines = (tmp_path / "a.obj").read_text().splitlines()
    assert lines[0] == "# mine" and lines[-1] == "f 2 4 3"
    back = np.array([[float(x) for x in ln.split()[1:]] for ln in lines if ln.startswith("v ")])
    np.testing.assert_array_equal(back, TRI_V / 3)             # 17 digits: bit for bit


def _gltf_json(path):
    blob = path.read_bytes()
    (n,) = struct.unpack_from("<I", blob, 12)
    return json.loads(blob[20:20 + n])


def test_glb_without_a_texture_keeps_custom_attributes_and_uvs(tmp_path):
    uv = TRI_V[:, :2] * 0.5
    write_glb(tmp_path / "p.glb", TRI_V, TRI_F, uv=uv, attributes={"strain": np.arange(4.0)},
              y_up=False, name="p", generator="foldgen")
    gltf = _gltf_json(tmp_path / "p.glb")
    assert "images" not in gltf and "normalTexture" not in gltf["materials"][0]
    assert set(gltf["meshes"][0]["primitives"][0]["attributes"]) == {"POSITION", "TEXCOORD_0", "_strain"}
    mesh = next(iter(trimesh.load(tmp_path / "p.glb", process=False).geometry.values()))
    np.testing.assert_allclose(mesh.vertices, TRI_V, atol=1e-7)      # stored as given (y_up=False)
    np.testing.assert_allclose(mesh.visual.uv, uv, atol=1e-7)
    np.testing.assert_array_equal(np.ravel(mesh.vertex_attributes["_strain"]), np.arange(4.0))
    write_glb(tmp_path / "y.glb", TRI_V, TRI_F)
    y_up = next(iter(trimesh.load(tmp_path / "y.glb", process=False).geometry.values()))
    np.testing.assert_allclose(y_up.vertices, TRI_V[:, [0, 2, 1]] * [1, 1, -1], atol=1e-7)
    with pytest.raises(Exception, match=r"attribute 'bad name' must be named"):
        write_glb(tmp_path / "z.glb", TRI_V, TRI_F, attributes={"bad name": np.zeros(4)})
