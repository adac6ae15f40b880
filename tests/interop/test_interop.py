"""The bake's files in the tools people import them into (issue #13), run by `make test-interop`.

* Khronos glTF validator on every GLB: 0 errors, 0 warnings.
* usd-core opens lod.usda and variants.usda: upAxis, metersPerUnit, material binding, textures.
* Blender (`bpy` 4.5) imports folded.ply, lod.glb, lod.obj and lod.usda with its stock importers
  and default options: their bounding boxes coincide; the glTF material has a tangent-space
  Normal Map node reading a Non-Color image; under a grazing sun (Cycles CPU, 128², 16 samples,
  direct light, no shadows) the LOD with its normal map renders much closer to the folded surface
  than the bare LOD does; so does the LOD subdivided (Simple, to about folded.ply's vertex count)
  and displaced (displacement only) by vector_displacement.exr through a Vector Displacement node
  in Tangent space and by vector_displacement_object.exr in Object space (displacement.exr through
  a Displacement node reported beside them), in radiance and in the Z pass's height; the tangent
  map read with G and B exchanged does not (the test can fail).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.interop

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
VALIDATOR = ROOT / ".venv-interop" / "node" / "node_modules" / "gltf-validator"


def test_gltf_validator_reports_nothing(assets):
    name, folder = assets
    node = shutil.which("node")
    if node is None or not VALIDATOR.is_dir():
        pytest.fail("node and the npm package gltf-validator are needed (make test-interop installs it)")
    glbs = sorted(folder.glob("*.glb"))
    assert glbs
    done = subprocess.run([node, str(HERE / "validate_gltf.js"), *map(str, glbs)], capture_output=True,
                          text=True, timeout=300, env={**os.environ, "GLTF_VALIDATOR": str(VALIDATOR)})
    assert done.returncode == 0, done.stderr
    reports = [json.loads(line) for line in done.stdout.splitlines() if line.strip()]
    assert len(reports) == len(glbs)
    for r in reports:
        found = [(m.get("code"), m.get("pointer"), m.get("message")) for m in r["messages"]]
        assert r["numErrors"] == 0 and r["numWarnings"] == 0, (r["file"], r["numErrors"], r["numWarnings"], found)


def test_usd_core_reads_axes_units_binding_and_variants(assets):
    from pxr import Usd, UsdGeom, UsdShade

    name, folder = assets
    stage = Usd.Stage.Open(str(folder / "lod.usda"))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    lod = stage.GetPrimAtPath("/foldgen/lod")
    folded = stage.GetPrimAtPath("/foldgen/folded")
    assert lod.IsA(UsdGeom.Mesh) and folded.IsA(UsdGeom.Mesh)
    material, _ = UsdShade.MaterialBindingAPI(lod).ComputeBoundMaterial()
    assert material and material.GetPath() == "/foldgen/materials/folded"
    surface = material.ComputeSurfaceSource()[0]
    assert surface.GetIdAttr().Get() == "UsdPreviewSurface"
    for input_name in ("normal", "displacement"):
        src = surface.GetInput(input_name).GetConnectedSources()[0][0].source
        tex = UsdShade.Shader(src.GetPrim())
        assert tex.GetIdAttr().Get() == "UsdUVTexture" and tex.GetInput("sourceColorSpace").Get() == "raw"
        resolved = tex.GetInput("file").Get().resolvedPath
        assert resolved and Path(resolved).is_file(), (input_name, resolved)
    # the batch file: a VariantSet over every variant folder of the recipe
    variants = Usd.Stage.Open(str(folder.parent / "variants.usda"))
    prim = variants.GetDefaultPrim()
    vset = prim.GetVariantSets().GetVariantSet("variant")
    assert len(vset.GetVariantNames()) == len(list(folder.parent.glob("*/lod.usda")))
    assert variants.GetPrimAtPath("/foldgen/lod").IsA(UsdGeom.Mesh)
    assert UsdGeom.GetStageUpAxis(variants) == UsdGeom.Tokens.z


@pytest.fixture(scope="module")
def blender_import(assets):
    pytest.importorskip("bpy")
    import blender_scene as B

    name, folder = assets
    B.reset()
    objs = {kind: B.import_file(folder / file) for kind, file in
            (("ply", "folded.ply"), ("glb", "lod.glb"), ("obj", "lod.obj"), ("usd", "lod.usda"))}
    return name, folder, objs


def test_blender_imports_line_up(blender_import):
    import blender_scene as B

    name, folder, objs = blender_import
    assert all(objs.values()), {k: len(v) for k, v in objs.items()}
    lo, hi = B.bbox(objs["ply"])
    diag = float(np.linalg.norm(hi - lo))
    usd = {o.name.split(".")[0]: o for o in objs["usd"]}
    assert set(usd) == {"lod", "folded"}
    boxes = {"glb": B.bbox(objs["glb"]), "obj": B.bbox(objs["obj"]), "usd_lod": B.bbox([usd["lod"]]),
             "usd_folded": B.bbox([usd["folded"]])}
    for kind, (a, b) in boxes.items():
        # the LOD is a simplification: its box is the folded one's within 1 % of the diagonal
        assert np.abs(a - lo).max() < 0.01 * diag and np.abs(b - hi).max() < 0.01 * diag, (kind, a, b, lo, hi)
    # and an axis swap would show: the boxes are far from cubes
    ext = hi - lo
    assert ext.max() - ext.min() > 0.1 * diag
    np.testing.assert_allclose(B.bbox([usd["folded"]])[0], lo, atol=1e-6)


def test_blender_gltf_material_has_tangent_space_non_color_normal_map(blender_import):
    import blender_scene as B

    name, folder, objs = blender_import
    for kind in ("glb", "usd"):
        lod = next(o for o in objs[kind] if o.name.startswith("lod"))
        nm, image = B.normal_map_nodes(lod.active_material)
        assert nm is not None, kind
        assert nm.space == "TANGENT", kind
        assert image is not None and image.image.colorspace_settings.name == "Non-Color", kind


def _contact_sheet(path, images):
    """folded | LOD + normal map | bare LOD | |LOD+NM − folded| | |bare − folded| (×1, sRGB-ish),
    so a reviewer sees what the figures measure."""
    from PIL import Image

    scale = max(float(np.percentile(images[0][..., :3], 99.5)), 1e-6)
    tiles = [np.flipud(np.clip(im[..., :3] / scale, 0, 1) ** (1 / 2.2)) for im in images]
    sheet = np.concatenate(tiles, axis=1)
    Image.fromarray((sheet * 255 + 0.5).astype(np.uint8)).save(path)


def test_blender_render_normal_map_restores_the_folds(blender_import, tmp_path):
    import blender_scene as B

    name, folder, objs = blender_import
    folded = objs["ply"][0]
    lod = objs["glb"][0]
    for o in objs["obj"] + objs["usd"]:
        o.hide_render = True
    material = lod.active_material
    bare = B.bare_copy(material)
    B.shade_smooth(folded)
    folded.data.materials.clear()
    folded.data.materials.append(bare)
    scene = B.setup_render([folded])
    B.show_only([folded])
    ref = B.render(scene, tmp_path / "folded.exr")
    ref2 = B.render(scene, tmp_path / "folded_seed.exr", seed=7)
    B.show_only([lod])
    with_map = B.render(scene, tmp_path / "lod_nm.exr")
    lod.data.materials[0] = bare
    without = B.render(scene, tmp_path / "lod_bare.exr")
    lod.data.materials[0] = material
    mask = (ref[..., 3] > 0.99) & (with_map[..., 3] > 0.99) & (without[..., 3] > 0.99)
    assert mask.mean() > 0.3

    def rms(a, b):
        return float(np.sqrt(np.mean((a[..., :3].mean(-1) - b[..., :3].mean(-1))[mask] ** 2)))

    figures = {"lod_normal_map": rms(with_map, ref), "bare_lod": rms(without, ref), "noise_floor": rms(ref2, ref),
               "mean_radiance": float(ref[..., :3].mean(-1)[mask].mean())}
    print(f"\n{name} render RMS vs folded: {json.dumps(figures)}")
    (ROOT / "out").mkdir(exist_ok=True)
    (ROOT / "out" / f"interop-render-{name}.json").write_text(json.dumps(figures, indent=2))
    _contact_sheet(ROOT / "out" / f"interop-render-{name}.png",
                   [ref, with_map, without, np.abs(with_map - ref), np.abs(without - ref)])
    assert figures["bare_lod"] > 3 * figures["noise_floor"], figures   # the folds show at all
    # Clearly closer: by a quarter at least, and by more than three times the render noise.
    # (Measured: tarp 0.017 against 0.050, noise 0.002; scrunchie 0.089 against 0.136, noise
    # 0.012: its gathers' walls stand steep under the top view, where a normal map cannot move
    # what the LOD's flatter triangles cover.)
    assert figures["lod_normal_map"] < 0.75 * figures["bare_lod"], figures
    assert figures["bare_lod"] - figures["lod_normal_map"] > 3 * figures["noise_floor"], figures


VDISP_MAPS = {"scalar_displacement": ("scalar", "displacement.exr"),
              "vector_tangent": ("tangent", "vector_displacement.exr"),
              "vector_object": ("object", "vector_displacement_object.exr"),
              "vector_tangent_gb_swapped": ("tangent_gb_swapped", "vector_displacement.exr")}
CONTROLS = {"vector_tangent_gb_swapped"}


def _blender_tangents_against_glb(glb_path, corners):
    """Blender's MikkTSpace tangents on the imported LOD against the GLB's TANGENT (the frames the
    tangent-space maps were baked in), each corner matched to its GLB vertex by position, UV and
    normal."""
    from scipy.spatial import cKDTree

    from foldgen.bake.fidelity import read_glb

    g = read_glb(glb_path)
    uv = g["TEXCOORD_0"].copy()
    uv[:, 1] = 1.0 - uv[:, 1]      # glTF's (u, 1 - v) back to Blender's (and foldgen's) v
    key = lambda p, t, n: np.column_stack([p, t, 0.01 * n])   # noqa: E731
    dist, j = cKDTree(key(g["POSITION"], uv, g["NORMAL"])).query(
        key(corners["position"], corners["uv"], corners["normal"]))
    assert dist.max() < 1e-3, dist.max()
    dot = np.einsum("ij,ij->i", corners["tangent"], g["TANGENT"][j, :3])
    return {"corners": int(len(dot)), "sign_agreement": float(np.mean(corners["sign"] == g["TANGENT"][j, 3])),
            "median_dot": float(np.median(dot)), "p1_dot": float(np.percentile(dot, 1)),
            "min_dot": float(dot.min()), "below_0.99": float(np.mean(dot < 0.99))}


def render_displacement_figures(name, folder, objs, tmp_path):
    """Renders of folded.ply, the bare LOD, the LOD with its normal map, and the LOD subdivided
    (Simple) and displaced by each of displacement.exr, vector_displacement.exr (Tangent) and
    vector_displacement_object.exr (Object), all under the normal-map test's camera and sun.
    Returns (figures, radiance images by name, Z-pass depths by name); leaves the LOD as found."""
    import blender_scene as B

    folded = objs["ply"][0]
    lod = objs["glb"][0]
    for o in objs["obj"] + objs["usd"]:
        o.hide_render = True
    material = lod.active_material
    bare = B.bare_copy(material)
    B.shade_smooth(folded)
    folded.data.materials.clear()
    folded.data.materials.append(bare)
    # What the displacement nodes read: the one UV map, which is also the render UV map whose
    # tangents (Blender's MikkTSpace) Tangent space uses; object space = the glTF importer's, with
    # +Y up turned into Blender's +Z up in the vertex data (identity object matrix, no parent), so
    # Blender's object axes are foldgen's (x, y, z) as the object-space map stores them.
    uv_layers = lod.data.uv_layers
    assert len(uv_layers) == 1 and uv_layers[0].active_render, [u.name for u in uv_layers]
    assert lod.parent is None
    np.testing.assert_allclose(np.array(lod.matrix_world), np.eye(4), atol=1e-9)
    tangents = _blender_tangents_against_glb(folder / "lod.glb", B.corner_frames(lod, uv_layers[0].name))
    scene = B.setup_render([folded])
    images, depths = {}, {}

    def shoot(key, seed=0):
        images[key], depths[key] = B.render_with_depth(scene, tmp_path / f"{key}.exr", seed=seed)

    B.show_only([folded])
    shoot("folded")
    shoot("folded_seed", seed=7)
    B.show_only([lod])
    shoot("lod_normal_map")
    lod.data.materials[0] = bare
    shoot("bare_lod")
    target = len(folded.data.vertices)
    mod, level, count = B.subdivide(lod, target)
    try:
        shoot("bare_subdivided")
        for key, (kind, file) in VDISP_MAPS.items():
            lod.data.materials[0] = B.displacement_material(material, folder / "maps" / file, kind,
                                                            uv_layers[0].name)
            shoot(key)
    finally:
        lod.modifiers.remove(mod)
        lod.data.materials[0] = material
    # pixels every render covers (but the negative control, which may tear the surface open)
    mask = np.all([im[..., 3] > 0.99 for key, im in images.items() if key not in CONTROLS], axis=0)
    assert mask.mean() > 0.3, mask.mean()
    ref = images["folded"]

    def rms(a):
        return float(np.sqrt(np.mean((a[..., :3].mean(-1) - ref[..., :3].mean(-1))[mask] ** 2)))

    figures = {key: rms(im) for key, im in images.items() if key != "folded"}
    figures["noise_floor"] = figures.pop("folded_seed")
    # The geometry itself: the Z pass (depth along the top view) against folded.ply's, in mm.
    # Steep walls (the scrunchie's gathers) put single pixels on another layer: the median too.
    # (A negative control over the pixels it covers too: where it tears, the Z pass sees 1e10 m.)
    dz = {key: 1e3 * np.abs(z - depths["folded"])[mask & (images[key][..., 3] > 0.99)]
          for key, z in depths.items() if key != "folded"}
    for stat, f in (("rms", lambda d: np.sqrt(np.mean(d ** 2))), ("median", np.median)):
        figures[f"height_{stat}_mm"] = {("noise_floor" if k == "folded_seed" else k): float(f(d)) for k, d in dz.items()}
    figures["blender_tangents_vs_glb"] = tangents
    figures.update(mean_radiance=float(ref[..., :3].mean(-1)[mask].mean()), subdivision_level=level,
                   subdivided_vertices=count, folded_vertices=target, lod_vertices=len(lod.data.vertices),
                   mask_fraction=float(mask.mean()))
    return figures, images, depths


def test_blender_render_vector_displacement_restores_the_folds(blender_import, tmp_path):
    name, folder, objs = blender_import
    figures, images, _ = render_displacement_figures(name, folder, objs, tmp_path)
    print(f"\n{name} displacement render RMS vs folded: {json.dumps(figures)}")
    (ROOT / "out").mkdir(exist_ok=True)
    (ROOT / "out" / f"interop-vdisp-{name}.json").write_text(json.dumps(figures, indent=2))
    ref = images["folded"]
    keys = ["vector_tangent", "vector_object", "scalar_displacement"]
    # folded | vector tangent | vector object | scalar | bare | then |each - folded| in that order
    _contact_sheet(ROOT / "out" / f"interop-vdisp-{name}.png",
                   [ref] + [images[k] for k in keys] + [images["bare_lod"]]
                   + [np.abs(images[k] - ref) for k in keys + ["bare_lod"]])
    noise, bare = figures["noise_floor"], figures["bare_lod"]
    height = figures["height_median_mm"]
    assert bare > 3 * noise, figures   # the folds show at all
    # Subdividing alone (Simple, custom normals kept) changes nothing the figures could see.
    assert abs(figures["bare_subdivided"] - bare) < 0.1 * bare + 2 * noise, figures
    assert abs(height["bare_subdivided"] - height["bare_lod"]) < 0.05 * height["bare_lod"], figures
    # Both vector maps, as Blender's Vector Displacement node reads them (Tangent, Object), restore
    # the folds: radiance closer by a quarter at least and by more than three times the render
    # noise, and the surface's height under the camera (median) within half the bare LOD's error.
    # (Measured: radiance tarp 0.029 against 0.050, noise 0.002; scrunchie 0.064 / 0.061 against
    # 0.137, noise 0.012; height median 0.38 against 1.91 mm, 0.46 / 0.43 against 2.63 mm.)
    for key in ("vector_tangent", "vector_object"):
        assert figures[key] < 0.75 * bare, (key, figures)
        assert bare - figures[key] > 3 * noise, (key, figures)
        assert height[key] < 0.5 * height["bare_lod"], (key, figures)
    # And the test can tell a wrong reading: G and B exchanged (the "Z-up" tangent convention)
    # restores nothing (measured 0.068 / 0.119; height 2.0 / 2.5 mm).
    # Blender's own tangents (MikkTSpace on the imported LOD) are the GLB's, signs included
    # (measured: median dot 1.0000 both; 1st percentile 0.9994 tarp, 0.968 scrunchie).
    frames = figures["blender_tangents_vs_glb"]
    assert frames["sign_agreement"] > 0.999 and frames["median_dot"] > 0.9999, frames
    assert frames["below_0.99"] < 0.05, frames
    swapped = figures["vector_tangent_gb_swapped"]
    assert swapped - figures["vector_tangent"] > 3 * noise, figures
    assert height["vector_tangent"] < 0.5 * height["vector_tangent_gb_swapped"], figures
