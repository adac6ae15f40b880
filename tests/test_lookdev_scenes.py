"""Scene templates: loading, $params overrides, and clear errors for missing or broken files."""
from __future__ import annotations

import numpy as np
import pytest

from tests.helpers.synthetic import folded_torus
from foldgen.errors import RenderError
from foldgen.render.scenes import (MATERIALS, SCENES, Asset, LookdevScene, resolve_scene,
                                   scenes_dir, template_defaults)
from foldgen.render.turntable import render_turntable

TORUS = folded_torus(40, 12)


def test_builtin_templates_exist_and_declare_their_params():
    for name in SCENES:
        d = template_defaults(resolve_scene(name))
        assert {"width", "height", "spp", "sampler", "fov", "background"} <= set(d)
    assert "ground_z" in template_defaults(resolve_scene("studio"))
    for name in MATERIALS:
        assert "color" in template_defaults(scenes_dir() / "materials" / f"{name}.xml")


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("material", MATERIALS)
def test_every_scene_with_every_material_renders(scene, material):
    sc = LookdevScene([Asset(*TORUS)], scene=scene, material=material, resolution=(16, 16), spp=1)
    img = sc.render_srgb()
    assert img.shape == (16, 16, 3) and img.dtype == np.uint8
    assert sc.asset_mask().any()


def test_missing_scene_file_names_the_file(tmp_path):
    path = tmp_path / "nope.xml"
    with pytest.raises(RenderError, match=r"scene file not found: .*nope\.xml"):
        render_turntable(*TORUS, tmp_path / "out", frames=1, resolution=(8, 8), spp=1,
                         scene=str(path), progress=False)


def test_unknown_scene_name_lists_the_builtins():
    with pytest.raises(RenderError, match="studio, clay, backlit"):
        resolve_scene("sudio")


def test_malformed_scene_file_names_the_file_and_line(tmp_path):
    path = tmp_path / "broken.xml"
    path.write_text('<scene version="3.0.0">\n  <emitter type="constant">\n</scene>\n')
    with pytest.raises(RenderError, match=r"broken\.xml is not valid XML.*line 3"):
        render_turntable(*TORUS, tmp_path / "out", frames=1, resolution=(8, 8), spp=1,
                         scene=str(path), progress=False)


def test_scene_mitsuba_refuses_names_the_file(tmp_path):
    path = tmp_path / "badplugin.xml"
    path.write_text('<scene version="3.0.0"><emitter type="no_such_plugin"/></scene>\n')
    with pytest.raises(RenderError, match=r"Mitsuba cannot load scene file .*badplugin\.xml"):
        LookdevScene([Asset(*TORUS)], scene=path, resolution=(8, 8), spp=1)


def test_material_file_that_is_a_scene_is_refused(tmp_path):
    with pytest.raises(RenderError, match="not a material"):
        LookdevScene([Asset(*TORUS)], material=resolve_scene("clay"), resolution=(8, 8), spp=1)


def test_unknown_override_param_lists_the_known_ones():
    with pytest.raises(RenderError, match=r"no parameter 'key_radiancee'.*key_radiance"):
        LookdevScene([Asset(*TORUS)], scene="studio", resolution=(8, 8), spp=1,
                     overrides={"lights": {"key_radiancee": 3}})
    with pytest.raises(RenderError, match="set by foldgen"):
        LookdevScene([Asset(*TORUS)], resolution=(8, 8), spp=1, overrides={"scene": {"spp": 3}})
    with pytest.raises(RenderError, match="unknown render override 'light'"):
        LookdevScene([Asset(*TORUS)], resolution=(8, 8), spp=1, overrides={"light": {}})
    with pytest.raises(RenderError, match="unknown camera override"):
        LookdevScene([Asset(*TORUS)], resolution=(8, 8), spp=1, overrides={"camera": {"zoom": 2}})


def test_light_material_and_background_overrides_change_the_render():
    base = dict(scene="clay", material="clay", resolution=(24, 24), spp=4)
    ref = LookdevScene([Asset(*TORUS)], **base)
    mask = ref.asset_mask()
    img = ref.render_srgb().astype(float)
    dark = LookdevScene([Asset(*TORUS)], **base, overrides={
        "lights": {"key_radiance": 0, "environment": [0.1, 0.1, 0.1]}}).render_srgb().astype(float)
    assert dark[mask].mean() < 0.6 * img[mask].mean()
    red = LookdevScene([Asset(*TORUS)], **base, overrides={
        "material": {"color": [0.6, 0.05, 0.05]}}).render_srgb().astype(float)
    assert red[mask][:, 0].mean() > 2 * red[mask][:, 2].mean()
    black = LookdevScene([Asset(*TORUS)], **base, overrides={"background": [0, 0, 0]})
    assert np.all(black.render_srgb()[~mask].max(axis=1) <= img[~mask].max(axis=1))
    assert black.render_srgb()[0, 0].tolist() == [0, 0, 0]


def test_variant_preference_list_and_unknown_variant():
    sc = LookdevScene([Asset(*TORUS)], resolution=(8, 8), spp=1,
                      variant=["llvm_ad_rgb", "scalar_rgb"])
    assert sc.variant in ("llvm_ad_rgb", "scalar_rgb")
    sc = LookdevScene([Asset(*TORUS)], resolution=(8, 8), spp=1, variant="scalar_rgb")
    assert sc.variant == "scalar_rgb" and sc.render_srgb().shape == (8, 8, 3)
    llvm = LookdevScene([Asset(*TORUS)], resolution=(8, 8), spp=1, variant="llvm_ad_rgb")
    assert sc.asset_mask().any()
    np.testing.assert_array_equal(sc.asset_mask(), llvm.asset_mask())
    with pytest.raises(RenderError, match="unknown Mitsuba variant 'gpu_rgb'"):
        LookdevScene([Asset(*TORUS)], resolution=(8, 8), spp=1, variant="gpu_rgb")


def test_rig_shapes_come_in_a_fixed_order_whatever_the_loader_gives():
    # Mitsuba's XML loader lists the shapes in an order that changes between processes; that
    # order reaches the emitter table (the sampling noise) and the render kernels.
    from foldgen.render.scenes import resolve_scene, rig_shapes

    class Shape:
        def __init__(self, name):
            self.name = name

        def id(self):
            return self.name

    class Rig:
        def __init__(self, names):
            self.list = [Shape(n) for n in names]

        def shapes(self):
            return self.list

    path = resolve_scene("studio")
    for names in (["key", "fill", "rim", "ground"], ["rim", "fill", "ground", "key"],
                  ["ground", "fill", "", "rim", "key"]):
        got = [s.id() for s in rig_shapes(Rig(names), path)]
        assert got == ["ground", "rim", "fill", "key"] + ([""] if "" in names else []), got
