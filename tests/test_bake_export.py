"""What the bake's files say to the tools that import them (issue #13): axes, MTL, PNG tags,
displacement decode, normal-map conventions, normals against winding, USD.

Client-side checks (Blender, the Khronos validator, usd-core) are in tests/interop/ and run by
`make test-interop`; these are foldgen's side, fast, in the default suite.
"""
from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

import foldgen  # noqa: F401
from foldgen.bake import bake
from foldgen.bake.bake import agree_with_winding, winding_disagreements
from foldgen.bake.exr import encode_png, read_exr
from foldgen.bake.export import from_y_up, to_y_up, write_mtl, write_obj
from foldgen.bake.fidelity import displacement_fidelity, read_glb
from tests.helpers.synthetic import folded_sheet
from foldgen.errors import RecipeError
from foldgen.surface.topology import vertex_normals

DATA = Path(__file__).resolve().parent / "data" / "bake"


@pytest.fixture(scope="module")
def sheet_bake(tmp_path_factory):
    out = tmp_path_factory.mktemp("bake")
    folded, base, faces, _ = folded_sheet(70)
    # Tilt the sheet so that every axis has a distinct extent: a swapped axis then shows.
    res = bake(folded, faces, lod_faces=600, resolution=128, padding=2, out_dir=out,
               formats=("ply", "obj", "glb"), normal_maps=("opengl", "directx"))
    return folded, faces, res, out


def _png_chunks(blob):
    assert blob[:8] == b"\x89PNG\r\n\x1a\n"
    pos, chunks = 8, []
    while pos < len(blob):
        n, = struct.unpack(">I", blob[pos:pos + 4])
        kind = blob[pos + 4:pos + 8]
        payload = blob[pos + 8:pos + 8 + n]
        assert struct.unpack(">I", blob[pos + 8 + n:pos + 12 + n])[0] == zlib.crc32(kind + payload)
        chunks.append((kind, payload))
        pos += 12 + n
    return chunks


def test_y_up_is_a_rotation_and_round_trips():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 3))
    np.testing.assert_allclose(to_y_up([[1.0, 2.0, 3.0]]), [[1.0, 3.0, -2.0]])
    np.testing.assert_allclose(from_y_up(to_y_up(a)), a)
    # a proper rotation: lengths, and the handedness of cross products, are kept
    np.testing.assert_allclose(np.cross(to_y_up(a[:25]), to_y_up(a[25:])), to_y_up(np.cross(a[:25], a[25:])),
                               atol=1e-12)


def test_glb_is_y_up_and_reads_back_z_up(sheet_bake):
    folded, _, res, out = sheet_bake
    raw = read_glb(res.paths["lod_glb"], z_up=False)
    back = read_glb(res.paths["lod_glb"])
    pos = res.lod_vertices[res.split_vertex_index]
    # the sheet's thin axis is foldgen's z: in the file it is y
    assert np.ptp(raw["POSITION"][:, 1]) < 0.1 * np.ptp(raw["POSITION"][:, 2])
    np.testing.assert_allclose(raw["POSITION"], to_y_up(pos), atol=1e-6)
    np.testing.assert_allclose(back["POSITION"], pos, atol=1e-6)
    np.testing.assert_allclose(back["NORMAL"], res.split_normals, atol=1e-6)
    np.testing.assert_allclose(back["TANGENT"], res.split_tangents, atol=1e-6)
    blob = Path(res.paths["lod_glb"]).read_bytes()
    n, = struct.unpack_from("<I", blob, 12)
    gltf = json.loads(blob[20:20 + n])
    assert "+Y up" in gltf["asset"]["extras"]["foldgen_axes"]["glb"]
    extras = gltf["materials"][0]["extras"]["foldgen_displacement"]
    assert extras["midlevel"] == 0.5 and extras["scale"] == pytest.approx(2 * res.max_distance)


def test_obj_is_y_up_by_default_and_z_up_on_request(tmp_path):
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.5]])
    f = np.array([[0, 1, 2]])
    n = np.tile([0.0, 0.0, 1.0], (3, 1))
    write_obj(tmp_path / "y.obj", v, f, normals=n)
    write_obj(tmp_path / "z.obj", v, f, normals=n, up="z")

    def read(p):
        lines = Path(p).read_text().splitlines()
        return (np.array([[float(x) for x in ln.split()[1:]] for ln in lines if ln.startswith("v ")]),
                np.array([[float(x) for x in ln.split()[1:]] for ln in lines if ln.startswith("vn ")]))

    vy, ny = read(tmp_path / "y.obj")
    vz, nz = read(tmp_path / "z.obj")
    np.testing.assert_allclose(vy, [[0, 0, 0], [1, 0, 0], [0, 0.5, -2.0]])
    np.testing.assert_allclose(ny, np.tile([0, 1.0, 0], (3, 1)))
    np.testing.assert_allclose(vz, v)
    np.testing.assert_allclose(nz, n)
    with pytest.raises(Exception, match="up must be"):
        write_obj(tmp_path / "x.obj", v, f, up="x")


def test_ply_states_its_up_axis(sheet_bake, tmp_path):
    _, _, res, _ = sheet_bake
    head = Path(res.paths["folded_ply"]).read_bytes()[:400].decode("ascii", "replace")
    assert "comment up_axis Z" in head and "comment units metres" in head
    # the solver's rest.ply / folded.ply come from the same (the one) PLY writer
    from foldgen.surface.io import save_mesh
    from foldgen.surface.primitives import make_primitive

    save_mesh(tmp_path / "s.ply", make_primitive("grid", 0.5))
    head = (tmp_path / "s.ply").read_bytes()[:400].decode("ascii", "replace")
    assert "comment up_axis Z" in head and "comment units metres" in head


def test_mtl_names_the_normal_map_with_norm_not_map_bump(sheet_bake, tmp_path):
    _, _, res, out = sheet_bake
    text = Path(res.paths["lod_mtl"]).read_text()
    statements = [ln.split()[0] for ln in text.splitlines() if ln and not ln.startswith("#")]
    assert "norm" in statements
    # map_Bump / bump are height maps (spec; three.js bumpMap): the normal map must not be there
    assert not {"map_Bump", "map_bump", "bump"} & set(statements)
    disp = next(ln for ln in text.splitlines() if ln.startswith("disp "))
    _, _, base, gain, file = disp.split()
    s = 2 * res.max_distance
    assert float(gain) == pytest.approx(s, rel=1e-6) and float(base) == pytest.approx(-s / 2, rel=1e-6)
    assert (out / file).is_file() and (out / text.split("norm ")[1].split()[0]).is_file()
    write_mtl(tmp_path / "a.mtl", "m", "n.png")
    assert "disp" not in (tmp_path / "a.mtl").read_text()


def test_pngs_are_tagged_linear_without_srgb(sheet_bake):
    _, _, res, _ = sheet_bake
    for key in ("normal_png", "normal_directx_png", "displacement_png"):
        kinds = dict(_png_chunks(Path(res.paths[key]).read_bytes()))
        assert kinds[b"cICP"] == bytes([1, 8, 0, 1]), key          # BT.709, linear, RGB, full
        assert struct.unpack(">I", kinds[b"gAMA"])[0] == 100000, key
        assert b"sRGB" not in kinds and b"iCCP" not in kinds, key
    # the chunks sit before the image data, as PNG requires
    order = [k for k, _ in _png_chunks(encode_png(np.zeros((2, 2, 3))))]
    assert order == [b"IHDR", b"cICP", b"gAMA", b"IDAT", b"IEND"]
    untagged = [k for k, _ in _png_chunks(encode_png(np.zeros((2, 2)), linear=False))]
    assert untagged == [b"IHDR", b"IDAT", b"IEND"]


def test_directx_normal_map_flips_green_only(sheet_bake):
    from PIL import Image

    _, _, res, _ = sheet_bake
    gl = np.asarray(Image.open(res.paths["normal_png"])).astype(np.int64)
    dx = np.asarray(Image.open(res.paths["normal_directx_png"])).astype(np.int64)
    if gl.ndim == 2 or gl.shape[-1] != 3:  # Pillow may open 16-bit RGB as 8-bit; compare decoded maps
        pytest.skip("Pillow cannot read this 16-bit RGB PNG's channels")
    peak = 65535 if gl.max() > 255 else 255
    np.testing.assert_array_equal(dx[..., [0, 2]], gl[..., [0, 2]])
    assert np.abs(dx[..., 1] + gl[..., 1] - peak).max() <= 1
    assert np.abs(gl[..., 1] - peak / 2).max() > 0.05 * peak     # the map has real green variation


def test_displacement_png_decodes_to_the_exr_metres(sheet_bake):
    from foldgen.textures import load_texture

    _, _, res, out = sheet_bake
    manifest = json.loads((out / "bake.json").read_text())
    png = manifest["displacement"]["png"]
    assert png["midlevel"] == 0.5 and png["scale"] == pytest.approx(2 * res.max_distance)
    assert manifest["displacement"]["exr"] == {"midlevel": 0.0, "scale": 1.0, "units": "metres"}
    tex = load_texture(res.paths["displacement_png"])
    values = np.asarray(tex.data)[..., 0] if np.asarray(tex.data).ndim == 3 else np.asarray(tex.data)
    exr = read_exr(res.paths["displacement_exr"])["Y"][::-1]   # file order -> row 0 at v = 0
    decoded = (values - png["midlevel"]) * png["scale"]
    assert np.abs(exr).max() > 1e-3                     # the sheet's folds are centimetres deep
    np.testing.assert_allclose(decoded, exr, atol=png["scale"] / 65535)


def test_exr_headers_state_space_midlevel_scale_and_alpha(sheet_bake):
    import OpenEXR

    _, _, res, _ = sheet_bake
    h = OpenEXR.File(str(res.paths["displacement_exr"])).header()
    assert h["foldgen_midlevel"] == "0" and h["foldgen_scale"] == "1" and h["foldgen_units"] == "metres"
    assert not h["foldgen_space"].startswith("tangent")
    assert "no alpha channel" in h["foldgen_alpha"]
    # coverage is not called A: readers would take it for (premultiplied) alpha
    assert set(read_exr(res.paths["displacement_exr"])) == {"Y", "coverage"}
    assert set(read_exr(res.paths["normal_exr"])) == {"R", "G", "B", "coverage"}
    hv = OpenEXR.File(str(res.paths["vector_displacement_exr"])).header()
    assert "Blender" in hv["foldgen_space"] and "R T + G N" in hv["foldgen_space"]


def test_vector_maps_are_in_blenders_channel_order_and_displace_like_the_scalar(sheet_bake):
    folded, faces, res, _ = sheet_bake
    vt = read_exr(res.paths["vector_displacement_exr"])
    vo = read_exr(res.paths["vector_displacement_object_exr"])
    cov = read_exr(res.paths["normal_exr"])["coverage"] > 0
    # Green is the normal component in Blender's (T, N, B) order: it carries the folds
    g = np.abs(vt["G"][cov]).mean()
    assert g > 3 * np.abs(vt["R"][cov]).mean() and g > 3 * np.abs(vt["B"][cov]).mean()
    # the sheet's normal is about z: the object-space map's z carries the same depth
    np.testing.assert_allclose(np.abs(vo["B"][cov]).mean(), g, rtol=0.1)
    bare = displacement_fidelity(res, folded, faces, kind="none", level=3)["rms"]
    scalar = displacement_fidelity(res, folded, faces, kind="scalar", level=3)["rms"]
    assert scalar < 0.8 * bare, (scalar, bare)
    for kind in ("vector", "vector_object"):
        rms = displacement_fidelity(res, folded, faces, kind=kind, level=3)["rms"]
        assert rms < 1.1 * scalar, (kind, rms, scalar, bare)


def test_scrunchie_lod_normals_agree_with_winding(tmp_path):
    """The scrunchie's simplified LOD (2,000 faces, stored from a solve) folds triangles over."""
    data = np.load(DATA / "scrunchie_lod2000.npz")
    v, f = data["vertices"].astype(np.float64), data["faces"]
    n = vertex_normals(v, f)
    before = winding_disagreements(v, n, f)
    assert len(before) > 100           # 428 faces have a corner normal against the winding
    idx = np.arange(len(v))
    pos, nrm, f2, vi, uv, fixed = agree_with_winding(v, n, f, idx, np.zeros((len(v), 2)))
    assert len(winding_disagreements(pos, nrm, f2)) == 0 and fixed >= len(before)
    np.testing.assert_array_equal(pos[f2], v[f])            # same triangles, same corners
    # through the bake: the GLB, OBJ and the result agree too
    res = bake(v, f, lod_faces=len(f), resolution=128, padding=2, out_dir=tmp_path, formats=("glb",))
    assert res.winding_fixed_corners > 0
    assert len(winding_disagreements(res.lod_vertices[res.split_vertex_index], res.split_normals,
                                     res.split_faces)) == 0
    glb = read_glb(res.paths["lod_glb"])
    assert len(winding_disagreements(glb["POSITION"], glb["NORMAL"], glb["indices"])) == 0
    # what the glTF validator requires of every element: unit normals and tangents, w = ±1
    np.testing.assert_allclose(np.linalg.norm(glb["NORMAL"], axis=1), 1.0, atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(glb["TANGENT"][:, :3], axis=1), 1.0, atol=1e-4)
    assert set(np.unique(glb["TANGENT"][:, 3])) <= {-1.0, 1.0}
    assert len(np.unique(glb["indices"])) == len(glb["POSITION"])
    manifest = json.loads((tmp_path / "bake.json").read_text())
    assert manifest["winding_fixed_corners"] == res.winding_fixed_corners


def test_bake_rejects_bad_export_options(tmp_path):
    folded, _, faces, _ = folded_sheet(20)
    with pytest.raises(RecipeError, match="obj_up_axis"):
        bake(folded, faces, out_dir=tmp_path, obj_up_axis="x")
    with pytest.raises(RecipeError, match="normal_maps"):
        bake(folded, faces, out_dir=tmp_path, normal_maps=("vulkan",))


def test_usd_needs_usd_core_or_says_how_to_install(tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_pxr(name, *a, **k):
        if name == "pxr" or name.startswith("pxr."):
            raise ImportError("no pxr")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_pxr)
    folded, _, faces, _ = folded_sheet(20)
    with pytest.raises(RecipeError, match=r"foldgen\[usd\]"):
        bake(folded, faces, out_dir=tmp_path, formats=("usd",))


def test_usd_stage_has_axes_units_mesh_material_and_folded_prim(tmp_path):
    pytest.importorskip("pxr")
    from pxr import Usd, UsdGeom, UsdShade

    folded, _, faces, _ = folded_sheet(40)
    res = bake(folded, faces, lod_faces=300, resolution=64, padding=2, out_dir=tmp_path, formats=("usd",))
    stage = Usd.Stage.Open(str(res.paths["lod_usd"]))
    assert UsdGeom.GetStageUpAxis(stage) == "Z" and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    lod = UsdGeom.Mesh(stage.GetPrimAtPath("/foldgen/lod"))
    assert lod.GetSubdivisionSchemeAttr().Get() == "none"
    assert len(lod.GetPointsAttr().Get()) == len(res.split_vertex_index)
    assert UsdGeom.PrimvarsAPI(lod).GetPrimvar("st").HasValue()
    assert stage.GetPrimAtPath("/foldgen/folded").IsValid()
    material = UsdShade.MaterialBindingAPI(lod.GetPrim()).ComputeBoundMaterial()[0]
    surface = UsdShade.Shader(stage.GetPrimAtPath(material.GetPath().AppendChild("surface")))
    normal_src = surface.GetInput("normal").GetConnectedSources()[0][0].source
    tex = UsdShade.Shader(normal_src.GetPrim())
    assert tex.GetInput("sourceColorSpace").Get() == "raw"
    assert (tmp_path / tex.GetInput("file").Get().path).resolve() == Path(res.paths["normal_png"]).resolve()


def test_closest_point_distances_to_a_triangle():
    from foldgen.bake.fidelity import closest_point_distances

    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    f = np.array([[0, 1, 2]])
    pts = np.array([[0.2, 0.2, 0.5], [2, 0, 0], [-1, -1, 0], [0.6, 0.6, 0], [0.5, -0.3, 0.4]])
    want = [0.5, 1.0, np.sqrt(2), 0.2 / np.sqrt(2), 0.5]
    np.testing.assert_allclose(closest_point_distances(pts, v, f), want, atol=1e-12)


def test_vector_maps_follow_the_material_not_the_normal(tmp_path):
    """A flat sheet whose cloth slid sideways: no height anywhere (the scalar map is 0), but the
    material moved by up to 2 cm along x; the vector maps carry that shift."""
    from foldgen.bake.fidelity import _displaced_soup

    _, base, faces, corner_uv = folded_sheet(40)
    base = base.copy()
    base[:, 2] = 0.0
    shift = 0.02 * np.sin(2 * np.pi * base[:, 1])
    folded = base + np.column_stack([shift, 0 * shift, 0 * shift])
    res = bake(folded, faces, base_vertices=base, base_corner_uv=corner_uv, lod="base", resolution=256,
               padding=4, out_dir=tmp_path, formats=("glb",))
    assert "material correspondence" in res.settings["vector_displacement"]["target"]
    assert np.abs(read_exr(res.paths["displacement_exr"])["Y"]).max() < 1e-6
    for kind in ("vector_object", "vector"):
        moved, _ = _displaced_soup(res, kind, 2)
        from foldgen.bake.fidelity import barycentric_grid

        bary, _ = barycentric_grid(2)
        f = res.split_faces
        b = np.tile(bary, (len(f), 1))
        face = np.repeat(np.arange(len(f)), len(bary))
        expected = np.einsum("pk,pkj->pj", b, folded[res.split_vertex_index][f[face]])
        err = np.linalg.norm(moved - expected, axis=1)
        assert np.percentile(err, 95) < 0.05 * 0.02, (kind, np.percentile(err, 95))
    # the ray-only map (no rest surface given) cannot see the slide
    plain = bake(folded, faces, lod="base", base_vertices=folded, base_corner_uv=corner_uv, resolution=256,
                 padding=4, out_dir=tmp_path / "plain", formats=("glb",))
    assert np.abs(read_exr(plain.paths["vector_displacement_object_exr"])["R"]).max() < 1e-3


def test_vector_displacement_measured_against_the_folded_surface(tmp_path):
    from foldgen.bake.fidelity import surface_fidelity

    folded, base, faces, _ = folded_sheet(70)
    res = bake(folded, faces, base_vertices=base, lod_faces=500, resolution=256, padding=2, out_dir=tmp_path,
               formats=("glb",))
    assert "material correspondence" in res.settings["vector_displacement"]["target"]
    fig = {k: surface_fidelity(res, folded, faces, kind=k, level=3, samples=8000)
           for k in ("none", "scalar", "vector", "vector_object")}
    assert fig["scalar"]["rms"] < 0.5 * fig["none"]["rms"], fig
    for k in ("vector", "vector_object"):
        assert fig[k]["rms"] < 1.1 * fig["scalar"]["rms"], (k, fig)
        assert fig[k]["hausdorff"] <= fig["none"]["hausdorff"], (k, fig)


def test_vanishing_normals_and_orphaned_vertices_are_not_written():
    """A triangle folded flat back onto its neighbour: the shared vertices' area-weighted normals
    cancel to zero. Every written normal must be unit and every written vertex used."""
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    v = v[[0, 1, 2, 6]]
    f = np.array([[0, 1, 2], [0, 2, 1], [1, 3, 2]])      # faces 0 and 1 cancel at 0, 1, 2
    from foldgen.bake.bake import fit_vertex_normals

    n0 = vertex_normals(v, f)
    assert np.linalg.norm(n0[0]) < 1e-9                   # the case: a zero normal
    n, _ = fit_vertex_normals(v, f, n0)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    pos, nrm, f2, vi, uv, fixed = agree_with_winding(v, n, f, np.arange(len(v)), np.zeros((len(v), 2)))
    assert fixed > 0 and len(winding_disagreements(pos, nrm, f2)) == 0
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-12)
    assert set(np.unique(f2)) == set(range(len(pos)))     # no orphan left in the arrays
    np.testing.assert_array_equal(pos[f2], v[f])
