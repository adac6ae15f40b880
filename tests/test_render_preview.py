"""Studio previews at 64×64, 4 spp: framing, coverage, colours, atomic PNGs, contact sheets."""
import math

import numpy as np
import pytest
from PIL import Image

import foldgen  # noqa: F401
import mitsuba as mi
from foldgen.errors import MeshError, RenderError
from foldgen.render import preview
from foldgen.render.preview import (
    PreviewScene,
    atomic_save_png,
    contact_sheet,
    frame_camera,
    render_field_preview,
    render_height_preview,
    render_preview,
)
from foldgen.render.variants import use_variant

TINY = dict(resolution=(64, 64), spp=4)


def unit_grid(n=21):
    """The unit square [0, 1]² at z = 0, (n-1)² quads split into triangles."""
    x, y = np.meshgrid(np.linspace(0.0, 1.0, n), np.linspace(0.0, 1.0, n))
    vertices = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1))
    a = (j * n + i).ravel()
    faces = np.r_[np.c_[a, a + 1, a + n + 1], np.c_[a, a + n + 1, a + n]].astype(np.int32)
    return vertices, faces


def read_png(path):
    with Image.open(path) as im:
        assert im.mode == "RGB"
        return np.asarray(im).astype(np.int64)


def covered(img, background=(255, 255, 255), threshold=40):
    """Pixels that differ clearly from the background (more than half covered, in practice)."""
    return np.abs(img - np.asarray(background)).sum(axis=-1) > threshold


def llvm_or_skip():
    try:
        use_variant("llvm_ad_rgb")
    except RenderError as exc:
        pytest.skip(f"llvm_ad_rgb cannot load in this environment: {exc}")
    return "llvm_ad_rgb"


def test_frame_camera_fits_the_bounding_sphere():
    lo, hi = np.array([-1.0, 0.0, 2.0]), np.array([3.0, 1.0, 2.5])
    pose = frame_camera(lo, hi, elevation=25.0, azimuth=-40.0, fov=35.0)
    centre = 0.5 * (lo + hi)
    radius = 0.5 * np.linalg.norm(hi - lo)
    origin = np.array(pose.origin)
    np.testing.assert_allclose(pose.target, centre)
    assert np.linalg.norm(origin - centre) == pytest.approx(radius / math.sin(math.radians(17.5)))
    view = (centre - origin) / np.linalg.norm(centre - origin)
    # Elevation 25° above the xy-plane, azimuth −40° from +x.
    assert math.degrees(math.asin(-view[2])) == pytest.approx(25.0)
    assert math.degrees(math.atan2(-view[1], -view[0])) == pytest.approx(-40.0)
    # Every bounding-box corner is inside the cone of half-angle fov/2.
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    to_corner = corners - origin
    cos = to_corner @ view / np.linalg.norm(to_corner, axis=1)
    assert np.all(np.degrees(np.arccos(np.clip(cos, -1, 1))) <= 17.5 + 1e-9)
    assert 0 < pose.near_clip < np.linalg.norm(origin - centre) - radius
    assert pose.far_clip > np.linalg.norm(origin - centre) + radius
    # Looking straight down swaps the up vector instead of producing a degenerate frame.
    assert frame_camera(lo, hi, elevation=90.0).up == (0.0, 1.0, 0.0)
    with pytest.raises(MeshError, match="zero extent"):
        frame_camera(lo, lo)


def test_top_view_of_unit_grid_covers_the_predicted_square(tmp_path):
    variant = llvm_or_skip()
    v, f = unit_grid()
    info = render_preview(v, f, tmp_path / "top.png", elevation=90.0, azimuth=-90.0,
                          variant=variant, **TINY)
    assert info["variant"] == variant and info["seconds"] > 0
    assert info["path"] == str(tmp_path / "top.png")
    img = read_png(tmp_path / "top.png")
    assert img.shape == (64, 64, 3)
    mask = covered(img)
    # The square's half-width over the frame's: 0.5 / (d tan(fov/2)) = cos(fov/2) / sqrt(2).
    side = 64 * math.cos(math.radians(17.5)) / math.sqrt(2.0)  # ≈ 43.2 px
    ys, xs = np.nonzero(mask)
    assert xs.max() - xs.min() + 1 == pytest.approx(side, abs=2.5)
    assert ys.max() - ys.min() + 1 == pytest.approx(side, abs=2.5)
    assert 0.5 * (xs.min() + xs.max()) == pytest.approx(31.5, abs=1.5)
    assert 0.5 * (ys.min() + ys.max()) == pytest.approx(31.5, abs=1.5)
    assert mask.mean() == pytest.approx((side / 64) ** 2, abs=0.05)
    # Not blank: lit grey clay, darker than the white background, not black.
    inner = img[ys.min() + 4:ys.max() - 3, xs.min() + 4:xs.max() - 3]
    assert 60 < inner.mean() < 240
    assert np.all(img[0, 0] == 255)


def test_default_view_frames_the_grid_centrally(tmp_path):
    v, f = unit_grid()
    render_preview(v, f, tmp_path / "persp.png", **TINY)
    mask = covered(read_png(tmp_path / "persp.png"))
    ys, xs = np.nonzero(mask)
    assert 0.2 < mask.mean() < 0.5
    # Corners of the square lie on the bounding sphere, so they may just touch the frame; the
    # coverage box is centred horizontally and holds the middle of the frame.
    assert 0.5 * (xs.min() + xs.max()) == pytest.approx(31.5, abs=4)
    assert mask[24:40, 24:40].all()
    assert not mask[:8].any() and not mask[-8:].any()  # a flat sheet seen from 30° is wide, not tall


def test_vertex_colors_show_red_left_blue_right(tmp_path):
    v, f = unit_grid()
    color = np.where(v[:, :1] < 0.5, [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    render_preview(v, f, tmp_path / "rb.png", vertex_color=color, elevation=90.0,
                   azimuth=-90.0, **TINY)
    img = read_png(tmp_path / "rb.png")
    left, right = img[16:48, 14:28], img[16:48, 36:50]  # +x is to the right in a top view
    assert np.all(left[..., 0] > 120) and np.all(left[..., 2] < 40) and np.all(left[..., 1] < 40)
    assert np.all(right[..., 2] > 120) and np.all(right[..., 0] < 40) and np.all(right[..., 1] < 40)


def test_field_and_height_previews_follow_the_colormap(tmp_path):
    v, f = unit_grid()
    info = render_field_preview(v, f, v[:, 0] * 2.0 + 1.0, tmp_path / "field.png",
                                elevation=90.0, azimuth=-90.0, **TINY)
    assert (info["vmin"], info["vmax"]) == (pytest.approx(1.0), pytest.approx(3.0))
    img = read_png(tmp_path / "field.png")
    low, high = img[24:40, 13:17].mean(axis=(0, 1)), img[24:40, 47:51].mean(axis=(0, 1))
    assert low[2] > low[1]  # violet-blue end at small x
    assert high[0] > high[2] and high[1] > high[2]  # yellow end at large x
    tilted = v.copy()
    tilted[:, 2] = 0.3 * tilted[:, 1]
    info = render_height_preview(tilted, f, tmp_path / "height.png", **TINY)
    assert info["vmax"] == pytest.approx(0.3)
    with pytest.raises(MeshError, match="one entry per vertex"):
        render_field_preview(v, f, np.ones(3), tmp_path / "bad.png", **TINY)


def test_png_is_written_atomically(tmp_path):
    v, f = unit_grid(5)
    out = tmp_path / "sub" / "preview.png"
    render_preview(v, f, out, resolution=(16, 12), spp=1)
    assert sorted(p.name for p in out.parent.iterdir()) == ["preview.png"]
    with Image.open(out) as im:
        assert im.size == (16, 12) and im.mode == "RGB"
    # A failed write leaves the previous file untouched and no temp file behind.
    before = out.read_bytes()
    with pytest.raises(TypeError):
        atomic_save_png(np.zeros((4, 4, 7), dtype=np.uint8), out)  # 7 channels: not an image
    assert out.read_bytes() == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["preview.png"]


def test_unknown_variant_lists_available_ones(tmp_path):
    v, f = unit_grid(5)
    with pytest.raises(RenderError) as info:
        render_preview(v, f, tmp_path / "x.png", variant="optix_rgb", **TINY)
    assert "optix_rgb" in str(info.value)
    for name in mi.variants():
        assert name in str(info.value)
    assert not (tmp_path / "x.png").exists()


def test_background_and_scalar_variant(tmp_path):
    v, f = unit_grid(5)
    previous = mi.variant()
    info = render_preview(v, f, tmp_path / "s.png", variant="scalar_rgb",
                          background=(0.0, 0.0, 0.0), resolution=(32, 32), spp=2)
    assert info["variant"] == "scalar_rgb"
    assert mi.variant() == previous  # the one-shot preview restores the active variant
    img = read_png(tmp_path / "s.png")
    assert np.all(img[0, 0] == 0) and covered(img, (0, 0, 0)).mean() > 0.15
    with pytest.raises(RenderError, match="background"):
        render_preview(v, f, tmp_path / "b.png", background=(2, 0, 0), **TINY)


def test_preview_scene_turns_without_reloading():
    v, f = unit_grid(9)
    v[:, 2] = 0.4 * v[:, 0] ** 2  # not symmetric about the vertical axis
    scene = PreviewScene(v, f, **TINY)
    a = scene.render_srgb(azimuth=-60.0)
    b = scene.render_srgb(azimuth=120.0)
    a_again = scene.render_srgb(azimuth=-60.0)
    assert a.shape == (64, 64, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, a_again)  # same pose, same seed: same picture
    assert np.abs(a.astype(int) - b.astype(int)).mean() > 5


def test_contact_sheet_tiles_images_with_labels(tmp_path):
    paths = []
    for k, color in enumerate([(255, 0, 0), (0, 255, 0), (0, 0, 255)]):
        p = tmp_path / f"img{k}.png"
        Image.new("RGB", (40, 30), color).save(p)
        paths.append(p)
    out = contact_sheet(paths, tmp_path / "sheet.png", labels=["red", "green", "a much longer "
                        "label than fits in forty pixels"], columns=2, padding=4)
    with Image.open(out) as im:
        sheet = np.asarray(im.convert("RGB")).astype(int)
    label_h = int(max(10, min(32, 40 // 22)) * 1.6)
    assert sheet.shape == (4 + 2 * (30 + label_h + 4), 4 + 2 * (40 + 4), 3)
    np.testing.assert_array_equal(sheet[4:34, 4:44], np.broadcast_to([255, 0, 0], (30, 40, 3)))
    np.testing.assert_array_equal(sheet[4:34, 48:88], np.broadcast_to([0, 255, 0], (30, 40, 3)))
    row2 = 4 + 30 + label_h + 4
    np.testing.assert_array_equal(sheet[row2:row2 + 30, 4:44],
                                  np.broadcast_to([0, 0, 255], (30, 40, 3)))
    assert (sheet[row2 - 4 - label_h:row2 - 4, 4:44].sum(axis=-1) < 300).any()  # text drawn
    # The over-long label was fitted into its cell, not spilled into the neighbour's.
    assert (sheet[row2 + 30:row2 + 30 + label_h, 4:44].sum(axis=-1) < 500).any()
    assert (sheet[row2 + 30:, 44:].sum(axis=-1) == 765).all()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["img0.png", "img1.png", "img2.png",
                                                         "sheet.png"]
    with pytest.raises(RenderError, match="3 images but 1 labels"):
        contact_sheet(paths, tmp_path / "bad.png", labels=["x"])
    with pytest.raises(RenderError, match="cannot read"):
        contact_sheet([tmp_path / "missing.png"], tmp_path / "bad.png")
    assert preview.FIELD_LIGHTING.ambient > preview.Lighting().ambient


@pytest.mark.parametrize("spp", [1, 2, 9, 10, 16])
def test_sample_count_is_kept_exactly(spp):
    v, f = unit_grid(3)
    scene = PreviewScene(v, f, resolution=(8, 8), spp=spp)
    assert scene._scene.sensors()[0].sampler().sample_count() == spp


def drjit_builds(render):
    """Seconds of each Dr.Jit kernel ``render()`` compiled (a cache miss in Dr.Jit's Info log,
    which its Python binding writes through sys.stdout); kernels found on disk or in memory
    are not counted."""
    import contextlib
    import io
    import re

    import drjit as dr

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        dr.set_log_level(dr.LogLevel.Info)
        try:
            render()
        finally:
            dr.set_log_level(dr.LogLevel.Warn)
    return re.findall(r"cache miss, build: ([0-9.]+ \w+)", buf.getvalue())


_MOVED_SCRIPT = """
import json
import numpy as np
from tests.test_render_preview import PreviewScene, drjit_builds, unit_grid
v, f = unit_grid(9)
v[:, 2] = 0.2 * np.sin(3.0 * v[:, 0])
def render(vertices):
    return PreviewScene(vertices, f, resolution=(26, 22), spp=4, variant="llvm_ad_rgb").render_linear()
first = [None]
drjit_builds(lambda: first.__setitem__(0, render(v)))  # built or loaded: either is fine
# Once more, so that any kernel Dr.Jit forms from work left pending across two scene builds is
# in its cache too (only a first run in a fresh cache would build it here).
drjit_builds(lambda: render(v))
moved = [None]
out = {"moved": drjit_builds(lambda: moved.__setitem__(0, render(v + [0.0, 0.0, 0.01]))),
       "scaled": drjit_builds(lambda: render(1.1 * v + [3.0, -2.0, 0.5]))}
out["picture"] = float(np.abs(np.asarray(moved[0]) - np.asarray(first[0])).max())
print("RESULT " + json.dumps(out))
"""


def test_moved_or_scaled_surface_reuses_the_render_kernels():
    # The scene is framed in unit-sphere units, so nothing of the asset's placement is a
    # kernel constant: before, the same mesh moved by 1 cm built its render kernel again
    # (0.5-0.7 s of LLVM at any film size), every new surface two kernels. In a process of
    # its own: a kernel Dr.Jit forms also holds whatever earlier tests in the same worker left
    # pending, so in a fresh ~/.drjit the count depended on the test order (a clean-clone CI
    # run built one 0.3 s kernel here that no run of this file alone builds).
    import json
    import subprocess
    import sys
    from pathlib import Path

    llvm_or_skip()
    root = Path(__file__).resolve().parent.parent
    run = subprocess.run([sys.executable, "-c", _MOVED_SCRIPT], cwd=root, capture_output=True,
                         text=True, timeout=240)
    lines = [l for l in run.stdout.splitlines() if l.startswith("RESULT ")]
    assert run.returncode == 0 and lines, run.stderr[-2000:]
    out = json.loads(lines[-1][len("RESULT "):])
    assert out["moved"] == [] and out["scaled"] == []
    # Moving the whole surface moves the camera and the lights with it: the same picture.
    assert out["picture"] <= 1e-4


def test_the_same_view_renders_bit_identical_float_images():
    # The Gaussian pixel filter used before splatted each sample into 16 pixels by atomic adds
    # whose order changes between runs: two renders of one scene and seed differed (in the
    # float image almost everywhere, in 8-bit sRGB in a few pixels). The box filter gives
    # every sample one pixel.
    import foldgen.render.preview as preview

    v, f = unit_grid(41)
    v[:, 2] = 0.05 * np.sin(12.0 * v[:, 0])
    scene = PreviewScene(v, f, resolution=(256, 256), spp=16)
    first = scene.render_linear(seed=0)
    assert preview.PIXEL_FILTER == "box"
    for _ in range(2):
        np.testing.assert_array_equal(first, scene.render_linear(seed=0))
