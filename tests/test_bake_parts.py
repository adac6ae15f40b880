"""Unit tests of the bake's parts: LOD, atlas, tangents, raster, map files, mesh files."""
import struct

import numpy as np
import pytest

import foldgen  # noqa: F401
from foldgen.bake.exr import encode_png, read_exr, write_exr, write_png
from foldgen.bake.export import write_glb, write_obj, write_ply
from foldgen.bake.fidelity import read_glb
from foldgen.bake.lod import _closest_on_segments, boundary_corners, simplify
from foldgen.bake.raster import dilate, rasterise
from tests.helpers.synthetic import folded_sheet
from foldgen.bake.tangents import decode_normals, encode_in_frames, pixel_frames, vertex_tangents
from foldgen.bake.uv import split_corner_uv, unwrap
from foldgen.errors import MeshError, RecipeError
from foldgen.surface.topology import boundary_edges, face_normals_and_areas
from foldgen.textures import load_texture, sample_texture


@pytest.fixture(scope="module")
def sheet():
    folded, base, faces, corner_uv = folded_sheet(120)
    return folded, faces


# --- LOD -------------------------------------------------------------------------------------

def test_simplify_keeps_pins_corners_and_outline(sheet):
    v, f = sheet
    rng = np.random.default_rng(3)
    interior = np.setdiff1d(np.arange(len(v)), boundary_edges(f).ravel())
    pins = rng.choice(interior, 25, replace=False)
    mask = np.zeros(len(v), bool)
    mask[pins] = True
    lod = simplify(v, f, 1500, fixed_mask=mask)
    assert 0.85 * 1500 <= len(lod.faces) <= 1.15 * 1500
    # Isolated interior pins are LOD vertices at their exact positions.
    from scipy.spatial import cKDTree

    from foldgen.surface.topology import mesh_edges

    edges, _ = mesh_edges(f)
    pinned_edge = mask[edges].all(axis=1)
    isolated = np.setdiff1d(pins, edges[pinned_edge].ravel())
    assert len(isolated) >= 20
    d, _ = cKDTree(lod.vertices).query(v[isolated])
    np.testing.assert_array_equal(d, 0.0)
    corners = boundary_corners(v, f)
    assert corners.sum() == 4
    d, _ = cKDTree(lod.vertices).query(v[corners])
    np.testing.assert_array_equal(d, 0.0)
    # Every LOD outline vertex lies on the high-res outline.
    hb = boundary_edges(f)
    ring = np.unique(boundary_edges(lod.faces))
    on = _closest_on_segments(lod.vertices[ring], v[hb[:, 0]], v[hb[:, 1]])
    assert np.abs(on - lod.vertices[ring]).max() < 1e-12
    # Orientation survives: LOD face normals agree with the sheet's. The decimator leaves a few
    # near-vertical slivers on fold flanks at this 19:1 ratio (6 of 1524 measured); none upside down.
    n, _ = face_normals_and_areas(lod.vertices, lod.faces)
    assert np.mean(n[:, 2] > 0) >= 0.99
    assert n[:, 2].min() > -0.5


def test_simplify_rejects_bad_input(sheet):
    v, f = sheet
    with pytest.raises(MeshError, match="fixed_mask"):
        simplify(v, f, 1000, fixed_mask=np.zeros(3, bool))
    with pytest.raises(MeshError, match="faces index vertices"):
        simplify(v, f + len(v), 1000)
    with pytest.raises(MeshError, match="lod_faces"):
        simplify(v, f, 2)


# --- atlas -----------------------------------------------------------------------------------

def test_unwrap_fills_one_atlas_without_overlap(sheet):
    v, f = sheet
    lod = simplify(v, f, 1500)
    atlas = unwrap(lod.vertices, lod.faces, resolution=512, padding=4)
    assert atlas.uv.min() >= 0.0 and atlas.uv.max() <= 1.0
    np.testing.assert_array_equal(atlas.vertex_index[atlas.faces], lod.faces)
    t = atlas.uv[atlas.faces]
    det = (t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1]) - (t[:, 2, 0] - t[:, 0, 0]) * (t[:, 1, 1] - t[:, 0, 1])
    uv_area = 0.5 * np.abs(det).sum()
    raster = rasterise(atlas.uv, atlas.faces, 512)
    # Overlapping charts would cover fewer texels than their summed area.
    assert raster.covered.mean() == pytest.approx(uv_area, rel=0.03)
    assert 0.9 * 512 <= max(atlas.uv.max(0)) * 512 <= 512  # atlas spans the texture


def test_split_corner_uv_splits_only_at_seams():
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]], float)
    a = split_corner_uv(faces, uv)
    assert len(a.vertex_index) == 4 and a.chart_count == 1
    seam = uv.copy()
    seam[1] += 2.0  # second triangle in its own island
    b = split_corner_uv(faces, seam)
    assert len(b.vertex_index) == 6 and b.chart_count == 2
    np.testing.assert_array_equal(b.uv[b.faces], seam)
    with pytest.raises(MeshError, match="base_corner_uv"):
        split_corner_uv(faces, uv[:1])


# --- tangents --------------------------------------------------------------------------------

def _plane(n=6):
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    v = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    f = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return v, f


def test_tangents_of_a_plane_follow_u_and_flag_mirroring():
    v, f = _plane()
    n = np.tile([0.0, 0.0, 1.0], (len(v), 1))
    t = vertex_tangents(v, n, v[:, :2] * [2.0, 3.0], f)
    np.testing.assert_allclose(t, np.tile([1, 0, 0, 1.0], (len(v), 1)), atol=1e-12)
    mirrored = vertex_tangents(v, n, v[:, :2] * [-1.0, 1.0], f)
    np.testing.assert_allclose(mirrored, np.tile([-1, 0, 0, -1.0], (len(v), 1)), atol=1e-12)
    # In both cases the bitangent w * (N x T) points along increasing v (+y).
    for tan in (t, mirrored):
        np.testing.assert_allclose(tan[:, 3:4] * np.cross(n, tan[:, :3]), np.tile([0, 1.0, 0], (len(v), 1)), atol=1e-12)


def test_tangents_rotate_with_the_mesh():
    v, f = _plane()
    rng = np.random.default_rng(0)
    v = v + 0.05 * rng.standard_normal(v.shape) * [1, 1, 0]
    v[:, 2] = 0.1 * np.sin(3 * v[:, 0])
    from foldgen.surface.topology import vertex_normals

    uv = v[:, :2].copy()
    n = vertex_normals(v, f)
    t = vertex_tangents(v, n, uv, f)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    q *= np.sign(np.linalg.det(q))
    tr = vertex_tangents(v @ q.T, n @ q.T, uv, f)
    np.testing.assert_allclose(tr[:, :3], t[:, :3] @ q.T, atol=1e-10)
    np.testing.assert_array_equal(tr[:, 3], t[:, 3])
    np.testing.assert_allclose(np.einsum("ij,ij->i", t[:, :3], n), 0.0, atol=1e-12)


def test_encode_then_decode_is_identity_in_skewed_frames():
    rng = np.random.default_rng(1)
    vT, vB, vN = (rng.standard_normal((500, 3)) for _ in range(3))
    vN += 3 * np.array([0, 0, 1.0])
    target = rng.standard_normal((500, 3))
    target /= np.linalg.norm(target, axis=1, keepdims=True)
    coeff = encode_in_frames(target, vT, vB, vN)
    coeff /= np.linalg.norm(coeff, axis=1, keepdims=True)
    np.testing.assert_allclose(decode_normals(coeff, vT, vB, vN), target, atol=1e-9)


def test_pixel_frames_interpolate_and_use_w():
    normals = np.array([[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0]])
    tangents = np.array([[1, 0, 0, -1.0]] * 3)
    vT, vB, vN = pixel_frames(normals, tangents, np.array([[0, 1, 2]]), np.array([0]), np.array([[0.2, 0.3, 0.5]]))
    np.testing.assert_allclose(vB, [[0, -1.0, 0]])


# --- raster ----------------------------------------------------------------------------------

def test_rasterise_half_square_exactly():
    uv = np.array([[0, 0], [1, 0], [0, 1.0]])
    r = rasterise(uv, np.array([[0, 1, 2]]), 8, band=1.5)
    j, i = np.nonzero(r.covered)
    # Centres (i + .5, j + .5) / 8 with (i + .5) + (j + .5) <= 8: i + j <= 7 -> 36 texels.
    assert r.covered.sum() == 36
    assert np.all(i + j <= 7)
    b = r.bary[j, i]
    centre = np.stack([(i + 0.5) / 8, (j + 0.5) / 8], 1)
    np.testing.assert_allclose(b @ uv, centre, atol=1e-12)
    band = r.filled & ~r.covered
    assert band.any() and np.all(r.bary[band].min(axis=1) < 0)
    jb, ib = np.nonzero(band)
    assert np.all((ib + 0.5 + jb + 0.5 - 8) / np.sqrt(2) <= 1.5 + 1e-9)


def test_dilate_grows_one_ring_per_pass():
    vals = np.zeros((7, 7))
    known = np.zeros((7, 7), bool)
    vals[3, 3], known[3, 3] = 5.0, True
    out, filled = dilate(vals, known, 1)
    assert filled.sum() == 9 and np.all(out[2:5, 2:5] == 5.0)
    out, filled = dilate(vals, known, 3)
    assert filled.all()
    assert vals[0, 0] == 0.0  # input untouched


# --- map files -------------------------------------------------------------------------------

def test_exr_round_trip_keeps_named_channels_and_orientation(tmp_path):
    h, w = 6, 5
    y = np.arange(h * w, dtype=np.float32).reshape(h, w)
    write_exr(tmp_path / "d.exr", {"Y": y, "A": y * 0 + 1}, {"foldgen_units": "metres"})
    back = read_exr(tmp_path / "d.exr")
    assert set(back) == {"Y", "A"}
    # The bake's arrays have row 0 at v = 0; the reader gives file order, top row first.
    np.testing.assert_array_equal(back["Y"], y[::-1])
    # The project's texture reader sees row 0 at v = 0: texel (i=1, j=0) centre.
    tex = load_texture(tmp_path / "d.exr")
    assert sample_texture(tex, np.array([[1.5 / w, 0.5 / h]]), "r")[0] == y[0, 1]
    import OpenEXR

    f = OpenEXR.File(str(tmp_path / "d.exr"))
    assert f.header()["compression"] == OpenEXR.ZIP_COMPRESSION
    assert f.header()["foldgen_units"] == "metres"


def test_png16_is_16_bit_and_exact(tmp_path):
    rng = np.random.default_rng(2)
    vals = rng.random((9, 7, 3))
    path = write_png(tmp_path / "n.png", vals, bits=16)
    blob = path.read_bytes()
    width, height, depth, colour = struct.unpack(">IIBB", blob[16:26])
    assert (width, height, depth, colour) == (7, 9, 16, 2)
    tex = load_texture(path)
    np.testing.assert_allclose(tex.data, np.round(vals * 65535) / 65535, atol=1e-12)
    from PIL import Image

    with Image.open(path) as im:  # a third-party decoder accepts the stream
        assert im.size == (7, 9)
        im.load()
    assert len(encode_png(vals, bits=8)) < len(blob)


# --- mesh files ------------------------------------------------------------------------------

def test_ply_and_obj_load_back_with_trimesh(tmp_path, sheet):
    import trimesh

    v, f = sheet
    strain = np.linspace(0, 1, len(v))
    write_ply(tmp_path / "m.ply", v, f, {"strain": strain, "growth": np.stack([strain, 2 * strain], 1)})
    m = trimesh.load(tmp_path / "m.ply", process=False)
    np.testing.assert_array_equal(m.vertices, v)
    np.testing.assert_array_equal(m.faces, f)
    np.testing.assert_allclose(m.metadata["_ply_raw"]["vertex"]["data"]["strain"], strain, rtol=1e-6)
    np.testing.assert_allclose(m.metadata["_ply_raw"]["vertex"]["data"]["growth_1"], 2 * strain, rtol=1e-6)
    write_obj(tmp_path / "m.obj", v, f, uv=v[:, :2] + 0.5, normals=np.tile([0, 0, 1.0], (len(v), 1)))
    o = trimesh.load(tmp_path / "m.obj", process=False)
    assert len(o.faces) == len(f)
    np.testing.assert_allclose(o.visual.uv, v[:, :2] + 0.5, atol=1e-8)


def test_glb_loads_back_with_uvs_tangents_and_normal_texture(tmp_path):
    v, f = _plane(4)
    uv = v[:, :2]
    n = np.tile([0, 0, 1.0], (len(v), 1))
    t = vertex_tangents(v, n, uv, f)
    png = encode_png(np.full((4, 4, 3), 0.5), bits=8)
    write_glb(tmp_path / "l.glb", v, n, t, uv, f, png)
    pygltflib = pytest.importorskip("pygltflib")
    g = pygltflib.GLTF2().load(str(tmp_path / "l.glb"))
    attrs = g.meshes[0].primitives[0].attributes
    assert attrs.TANGENT is not None and attrs.TEXCOORD_0 is not None and attrs.NORMAL is not None
    assert g.materials[0].normalTexture.index == 0
    assert g.images[0].mimeType == "image/png"
    back = read_glb(tmp_path / "l.glb")
    np.testing.assert_allclose(back["TEXCOORD_0"], np.column_stack([uv[:, 0], 1 - uv[:, 1]]), atol=1e-7)
    np.testing.assert_allclose(back["TANGENT"], t, atol=1e-7)
    import trimesh

    scene = trimesh.load(tmp_path / "l.glb")
    mesh = next(iter(scene.geometry.values()))
    assert mesh.visual.uv.shape == (len(v), 2)
    assert mesh.visual.material.normalTexture is not None


def test_bake_rejects_bad_options(tmp_path, sheet):
    from foldgen.bake import bake

    v, f = sheet
    # The rules are the recipe's own ([bake] in foldgen/settings/bake.py).
    with pytest.raises(RecipeError, match=r"bake.lod: Input should be 'simplified' or 'base'"):
        bake(v, f, lod="coarse", out_dir=tmp_path)
    with pytest.raises(RecipeError, match="bake.formats"):
        bake(v, f, formats=("fbx",), out_dir=tmp_path)
    with pytest.raises(RecipeError, match="base surface"):
        bake(v, f, lod="base", out_dir=tmp_path)
    with pytest.raises(RecipeError, match="max_distance"):
        bake(v, f, max_distance=-1.0, out_dir=tmp_path)


def test_bake_writes_every_file_and_lists_it(tmp_path, sheet):
    import json

    from foldgen.bake import bake

    v, f = sheet
    res = bake(v, f, out_dir=tmp_path, lod_faces=[800, 400], resolution=128, padding=2,
               formats=("ply", "obj", "glb"), vertex_attributes={"strain": v[:, 2]})
    summary = json.loads((tmp_path / "bake.json").read_text())
    for key in ("folded_ply", "folded_obj", "lod_glb", "lod_obj", "lod_mtl", "normal_exr", "normal_png",
                "displacement_exr", "vector_displacement_exr"):
        assert (tmp_path / summary["files"][key]).is_file(), key
    assert summary["mitsuba_variant"] == res.variant
    assert len(res.others) == 1 and (tmp_path / "lod_400.glb").is_file()
    assert (tmp_path / "maps" / "lod_400" / "normal.exr").is_file()
    assert set(read_exr(res.paths["normal_exr"])) == {"R", "G", "B", "coverage"}
    assert set(read_exr(res.paths["vector_displacement_exr"])) == {"R", "G", "B"}
    assert set(summary["timings"]) >= {"simplify", "unwrap", "rasterise", "cast", "write", "total"}
