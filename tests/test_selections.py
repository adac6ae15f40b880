"""select_vertices: every selection key, inversion and the messages for bad specs."""
import numpy as np
import pytest
from PIL import Image

from foldgen.errors import RecipeError
from foldgen.surface.mesh import Surface
from foldgen.surface.primitives import make_primitive
from foldgen.surface.selections import select_vertices
from foldgen.surface.topology import boundary_vertex_mask


@pytest.fixture(scope="module")
def grid():
    return make_primitive("grid", 0.1)  # 11 × 11 vertices on [-0.5, 0.5]²


def test_groups_and_union(grid):
    x, y = grid.vertices[:, 0], grid.vertices[:, 1]
    left = select_vertices(grid, {"group": "left"})
    assert np.array_equal(left, np.isclose(x, -0.5)) and left.sum() == 11
    both = select_vertices(grid, {"groups": ["left", "top"]})
    assert np.array_equal(both, np.isclose(x, -0.5) | np.isclose(y, 0.5)) and both.sum() == 21
    assert np.array_equal(select_vertices(grid, {"group": "left", "invert": True}), ~left)


def test_unknown_group_lists_the_groups_that_exist(grid):
    with pytest.raises(RecipeError, match=r"constraint\[0\].select.group: surface 'grid' has no vertex group 'lft' "
                                          r"\(did you mean 'left'\?\); its groups are: bottom, boundary, left, right, top"):
        select_vertices(grid, {"group": "lft"}, where="constraint[0].select")
    bare = Surface(grid.vertices, grid.faces)
    with pytest.raises(RecipeError, match=r"its groups are: none"):
        select_vertices(bare, {"groups": ["a"]})


def test_boundary(grid):
    s = make_primitive("annulus", 0.1)
    selected = select_vertices(s, {"boundary": True})
    assert np.array_equal(selected, s.vertex_groups["inner"] | s.vertex_groups["outer"])
    assert np.array_equal(select_vertices(grid, {"boundary": True}), boundary_vertex_mask(grid.faces, grid.n_vertices))
    assert not select_vertices(make_primitive("sphere", 0.2), {"boundary": True}).any()
    with pytest.raises(RecipeError, match=r"expected boundary = true \(use invert = true to select the interior\), got False"):
        select_vertices(grid, {"boundary": False})


def test_box_sphere_halfspace(grid):
    x, y = grid.vertices[:, 0], grid.vertices[:, 1]
    box = select_vertices(grid, {"box": {"min": [-0.5, -0.5, -1], "max": [-0.3, 0.5, 1]}})
    assert np.array_equal(box, x <= -0.3 + 1e-12) and box.sum() == 33  # faces of the box included
    ball = select_vertices(grid, {"sphere": {"center": [0, 0, 0], "radius": 0.2}})
    assert np.array_equal(ball, np.hypot(x, y) <= 0.2 + 1e-12) and ball.sum() == 13
    half = select_vertices(grid, {"halfspace": {"point": [0.2, 0, 0], "normal": [2, 0, 0]}})
    assert np.array_equal(half, x >= 0.2 - 1e-12) and half.sum() == 44
    tilted = select_vertices(grid, {"halfspace": {"point": [0, 0, 0], "normal": [-1, -1, 0]}})
    assert np.array_equal(tilted, x + y <= 1e-12)


def test_none_valued_keys_of_a_schema_dump_are_ignored(grid):
    spec = {"group": None, "groups": None, "boundary": None, "box": None, "sphere": {"center": [0, 0, 0], "radius": 0.2},
            "halfspace": None, "image": None, "invert": False}
    assert select_vertices(grid, spec).sum() == 13


@pytest.mark.parametrize(
    "spec, message",
    [
        ({}, r"select: expected exactly one of group, groups, .* got none"),
        ({"group": "left", "boundary": True}, r"expected exactly one of .* got group, boundary"),
        ({"grop": "left"}, r"unknown key 'grop' \(did you mean 'group'\?\)"),
        ({"box": {"min": [0, 0, 0]}}, r"select.box: expected keys min, max; missing max"),
        ({"box": {"min": [1, 0, 0], "max": [0, 1, 1]}}, r"expected min ≤ max"),
        ({"sphere": {"center": [0, 0], "radius": 1}}, r"select.sphere.center: expected 3 finite numbers, got \[0, 0\]"),
        ({"sphere": {"center": [0, 0, 0], "radius": -1}}, r"select.sphere.radius: expected a number > 0, got -1"),
        ({"halfspace": {"point": [0, 0, 0], "normal": [0, 0, 0]}}, r"normal: expected a non-zero vector"),
        ({"group": "left", "invert": "yes"}, r"select.invert: expected true or false"),
        ({"groups": []}, r"expected a non-empty list of group names"),
    ],
)
def test_bad_specs(grid, spec, message):
    with pytest.raises(RecipeError, match=message):
        select_vertices(grid, spec)


def test_image_mask_through_uvs_bottom_left_origin(grid, tmp_path):
    # 4×4 mask, white only in the bottom-left quarter of the picture (file rows run top to bottom).
    pixels = np.zeros((4, 4), np.uint8)
    pixels[2:, :2] = 255
    Image.fromarray(pixels, mode="L").save(tmp_path / "mask.png")
    selected = select_vertices(grid, {"image": {"file": "mask.png", "threshold": 0.5}}, base_dir=tmp_path)
    u, v = grid.vertex_uv[:, 0], grid.vertex_uv[:, 1]
    # Bilinear sampling crosses 0.5 halfway between texel centres 1.5/4 and 2.5/4, at uv 0.5.
    inside = (u < 0.5 - 1e-9) & (v < 0.5 - 1e-9)
    outside = (u > 0.5 + 1e-9) | (v > 0.5 + 1e-9)
    assert selected[inside & (u > 0.12) & (v > 0.12)].all()
    assert not selected[outside & (u < 0.88) & (v < 0.88)].any()
    inverted = select_vertices(grid, {"image": {"file": str(tmp_path / "mask.png")}, "invert": True})
    assert np.array_equal(inverted, ~selected)


def test_image_selection_uses_the_texture_api(grid, tmp_path, monkeypatch):
    """The texture module is called as load_texture(path), sample_texture(tex, uv, channel=, wrap=)."""
    import foldgen.textures as textures

    calls = {}

    def fake_load(path):
        calls["path"] = path
        return "texture"

    def fake_sample(texture, uv, channel="r", wrap="repeat"):
        calls.update(texture=texture, channel=channel, wrap=wrap, n=len(uv))
        return uv[:, 0]  # the mask is u itself

    monkeypatch.setattr(textures, "load_texture", fake_load)
    monkeypatch.setattr(textures, "sample_texture", fake_sample)
    (tmp_path / "m.png").write_bytes(b"")
    selected = select_vertices(grid, {"image": {"file": "m.png", "channel": "g", "threshold": 0.7}}, base_dir=tmp_path)
    assert calls == {"path": tmp_path / "m.png", "texture": "texture", "channel": "g", "wrap": "repeat", "n": grid.n_vertices}
    assert np.array_equal(selected, grid.vertex_uv[:, 0] > 0.7)


def test_image_selection_errors(grid, tmp_path):
    with pytest.raises(RecipeError, match=r"select.image.file: mask image '.*nope.png' does not exist"):
        select_vertices(grid, {"image": {"file": "nope.png"}}, base_dir=tmp_path)
    bare = Surface(grid.vertices, grid.faces)
    with pytest.raises(RecipeError, match=r"reads the mask through UVs, but surface 'surface' has none"):
        select_vertices(bare, {"image": {"file": "nope.png"}})
