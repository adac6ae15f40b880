"""Comparison sheet and the normal map's effect, on the hand-made LOD of tests/helpers/lod_sheet.py."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from foldgen.errors import RenderError
from foldgen.render.compare import (barycentric_grid, displaced_lod, image_difference,
                                    render_comparison, welded_normals)
from foldgen.render.mesh import to_mitsuba_mesh
from foldgen.render.normalmap import mikk_to_mitsuba
from foldgen.render.scenes import normal_map_texture
from tests.helpers.lod_sheet import folded_highres, height, synthetic_lod, uv_to_xy as _uv_to_xy


def _direct_top_view(mesh, direction):
    """Orthographic view from +z, one directional light, direct lighting only: no parallax,
    no shadows or inter-reflection, so a correct normal map matches the geometry."""
    import mitsuba as mi

    from foldgen.render.variants import variant_scope

    with variant_scope():
        scene = mi.load_dict({
            "type": "scene", "integrator": {"type": "direct"},
            "sensor": {"type": "orthographic",
                       "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 3], target=[0, 0, 0], up=[0, 1, 0])
                       @ mi.ScalarTransform4f().scale([0.5, 0.5, 1]),
                       "film": {"type": "hdrfilm", "width": 64, "height": 64, "rfilter": {"type": "box"}},
                       "sampler": {"type": "independent", "sample_count": 4}},
            "light": {"type": "directional", "direction": direction, "irradiance": 1.0},
            "asset": mesh(mi)})
        return np.array(mi.render(scene))[4:60, 4:60, 0]


@pytest.mark.parametrize("direction", [[0.0, 1.0, -1.0], [1.0, 1.0, -1.0]])
def test_reexpressed_map_renders_like_the_geometry_in_mitsuba(direction):
    hv, _, hf = folded_highres(161)
    lod = synthetic_lod(cells=8, resolution=128)
    fixed = mikk_to_mitsuba(lod["normal_map"], lod["vertices"], lod["faces"], lod["uv"],
                            lod["normals"], lod["tangents"])

    def lod_mesh(nm):
        def build(mi):
            bsdf = mi.load_dict({"type": "normalmap", "bsdf": {"type": "diffuse"},
                                 "normalmap": normal_map_texture(nm)})
            return to_mitsuba_mesh(lod["vertices"], lod["faces"], normals=lod["normals"],
                                   uv=lod["uv"], bsdf=bsdf)
        return build

    def hi_mesh(mi):
        return to_mitsuba_mesh(hv, hf, bsdf=mi.load_dict({"type": "diffuse"}))

    hi = _direct_top_view(hi_mesh, direction)
    good = _direct_top_view(lod_mesh(fixed), direction)
    raw = _direct_top_view(lod_mesh(lod["normal_map"]), direction)
    rms = lambda a, b: float(np.sqrt(np.mean((a - b) ** 2)))  # noqa: E731
    assert hi.std() > 0.02  # the folds shade visibly
    assert rms(hi, good) < 0.1 * hi.std()
    # The MikkTSpace map read as it is: right on the unmirrored half (left, x < 0), wrong on the
    # mirrored half (image columns of x > 0).
    assert rms(hi[:, :24], raw[:, :24]) < 0.1 * hi.std()
    assert rms(hi[:, 32:], raw[:, 32:]) > 0.5 * hi.std()


def test_normal_map_brings_the_lod_render_closer_to_the_high_res(tmp_path):
    hv, bv, hf = folded_highres(121)
    lod = synthetic_lod(cells=8, resolution=128)
    # From 60 degrees up: at grazing views a flat LOD's parallax dominates (docs/lookdev.md).
    res = render_comparison((bv, hf), (hv, hf), lod, tmp_path / "compare.png",
                            resolution=(96, 96), spp=8, elevation=60.0, distance=1.5,
                            material="clay")
    d = res["difference"]
    assert d["lod_normal_map"]["rms"] < 0.8 * d["lod_bare"]["rms"], d
    assert d["lod_displaced"]["rms"] < d["lod_bare"]["rms"], d
    assert d["noise_floor"]["rms"] < d["lod_bare"]["rms"], d
    assert d["resolution"] == [64, 64] and d["spp"] == 256
    assert d["lod_normal_map"]["pixels"] > 500
    with Image.open(res["path"]) as sheet:
        assert sheet.width > 4 * 96 and sheet.height > 96
    assert res["labels"] == ["base surface", "folded high-res", "LOD + normal map",
                             "LOD displaced (tessellated)"]
    assert res["tessellation"] == 15  # ceil(sqrt(28800 high-res faces / 128 LOD faces))
    assert len(res["panels"]) == 4


@pytest.mark.parametrize("level", [1, 2, 5])
def test_barycentric_grid_splits_into_level_squared_triangles(level):
    bary, tris = barycentric_grid(level)
    assert len(bary) == (level + 1) * (level + 2) // 2 and len(tris) == level ** 2
    np.testing.assert_allclose(bary.sum(axis=1), 1.0)
    corners = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    p = bary @ corners
    a, b, c = p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]
    area = 0.5 * ((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    np.testing.assert_allclose(area, 0.5 / level ** 2)  # all counter-clockwise, equal


def test_displaced_lod_moves_vertices_by_the_map_and_welds_seams():
    lod = synthetic_lod(cells=4, resolution=64)
    v, f = displaced_lod(lod["vertices"], lod["faces"], lod["uv"], lod["normals"],
                         lambda uv: np.full(len(uv), 0.01), 3)
    assert len(f) == 9 * len(lod["faces"])
    np.testing.assert_allclose(v[:, 2], 0.01)
    # One vertex per position: the seam at x = 0 is closed.
    assert len(np.unique(np.round(v, 9), axis=0)) == len(v)
    assert len(v) == (4 * 3 + 1) ** 2
    # The analytic height, read back through the chart UVs.
    def disp(uv):
        mirrored = uv[:, 0] > 0.5
        x, y = _uv_to_xy(uv, mirrored)
        return height(x, y)

    v2, _ = displaced_lod(lod["vertices"], lod["faces"], lod["uv"], lod["normals"], disp, 3)
    np.testing.assert_allclose(v2[:, 2], height(v2[:, 0], v2[:, 1]), atol=1e-12)


def test_welded_normals_agree_across_seams():
    lod = synthetic_lod(cells=4, resolution=32)
    v = lod["vertices"].copy()
    v[:, 2] = 0.2 * v[:, 0] ** 2  # bend across the seam
    n = welded_normals(v, lod["faces"])
    seam = np.flatnonzero(np.abs(v[:, 0]) < 1e-12)
    for i in seam:
        same = np.flatnonzero(np.all(v == v[i], axis=1))
        assert len(same) == 2
        np.testing.assert_allclose(n[same[0]], n[same[1]])


def test_image_difference_and_its_errors():
    a = np.zeros((2, 2, 3), np.uint8)
    b = a.copy()
    b[0, 0] = 255
    mask = np.array([[True, True], [False, False]])
    d = image_difference(a, b, mask)
    assert d["pixels"] == 2 and d["rms"] == pytest.approx(np.sqrt(0.5)) and d["mean_abs"] == 0.5
    with pytest.raises(RenderError, match="empty mask"):
        image_difference(a, b, np.zeros((2, 2), bool))


def test_lod_without_tangents_is_refused(tmp_path):
    hv, bv, hf = folded_highres(11)
    lod = synthetic_lod(cells=2, resolution=16)
    del lod["tangents"]
    with pytest.raises(RenderError, match="tangents"):
        render_comparison((bv, hf), (hv, hf), lod, tmp_path / "c.png")


def test_differences_from_the_panels_agree_with_renders_at_a_distance(tmp_path):
    # difference_spp=0 (the pipeline's default): the difference images are the panels' plain
    # renders averaged over distance x distance pixels, i.e. the far film at 9 x 16 spp.
    hv, bv, hf = folded_highres(121)
    lod = synthetic_lod(cells=8, resolution=128)
    kw = dict(resolution=(96, 96), spp=16, elevation=60.0, distance=3, material="clay",
              variant="llvm_ad_rgb")
    res = render_comparison((bv, hf), (hv, hf), lod, tmp_path / "p" / "compare.png",
                            difference_spp=0, **kw)
    d = res["difference"]
    assert d["source"] == "panels" and d["spp"] == 144 and d["resolution"] == [32, 32], d
    # The noise floor bounds the LOD figures from below and stays well under the bare LOD's.
    assert d["noise_floor"]["rms"] < 0.6 * d["lod_bare"]["rms"], d
    assert d["noise_floor"]["rms"] < d["lod_normal_map"]["rms"] < 0.8 * d["lod_bare"]["rms"], d
    assert d["lod_displaced"]["rms"] < d["lod_bare"]["rms"], d
    ref = render_comparison((bv, hf), (hv, hf), lod, tmp_path / "r" / "compare.png",
                            difference_spp=256, **kw)
    assert ref["difference"]["source"] == "renders" and ref["difference"]["spp"] == 256
    for key in ("folded", "lod_normal_map"):
        a = np.asarray(Image.open(tmp_path / "p" / "compare_panels" / f"far_{key}.png"), float)
        b = np.asarray(Image.open(tmp_path / "r" / "compare_panels" / f"far_{key}.png"), float)
        # The same film up to sampling noise: within about one noise floor of each other.
        rms = np.sqrt(np.mean(((a - b) / 255.0) ** 2))
        assert rms < 1.5 * max(d["noise_floor"]["rms"], ref["difference"]["noise_floor"]["rms"]), (key, rms)
    with pytest.raises(RenderError, match="integer dividing"):
        render_comparison((bv, hf), (hv, hf), lod, tmp_path / "x.png", difference_spp=0,
                          **dict(kw, distance=2.5))


def test_downsampled_srgb_averages_premultiplied_blocks():
    from foldgen.render.compare import _downsampled_srgb
    from foldgen.render.preview import composite_srgb

    rgba = np.zeros((4, 6, 4), np.float32)
    rgba[:2, :3] = [0.2, 0.4, 0.6, 1.0]  # one block fully covered
    rgba[2:, 3:][::2] = [0.5, 0.5, 0.5, 1.0]  # another half covered (premultiplied)
    out = _downsampled_srgb(rgba, 2, (1.0, 1.0, 1.0))
    assert out.shape == (2, 3, 3)
    mean = rgba.reshape(2, 2, 3, 2, 4).mean(axis=(1, 3))
    np.testing.assert_array_equal(out, composite_srgb(mean, (1.0, 1.0, 1.0)))
    assert tuple(out[1, 2]) == tuple(composite_srgb(np.array([[[0.25] * 3 + [0.5]]]),
                                                    (1.0, 1.0, 1.0))[0, 0])
