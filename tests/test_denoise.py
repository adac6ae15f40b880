"""Denoised look-dev renders (foldgen/render/denoise.py): Open Image Denoise guided by Mitsuba's
albedo and normal AOVs brings a 4-spp render clearly closer to a 256-spp one; a missing or
failing library gives the plain render with a warning; ``render.denoise`` reaches the manifest.
"""
from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from foldgen.errors import RenderError
from foldgen.render import denoise
from foldgen.render.scenes import Asset, LookdevScene
from tests.helpers.synthetic import grid_faces
from tests.tiny_recipe import tiny_recipe

PROBLEM = denoise.denoiser_problem()
needs_oidn = pytest.mark.skipif(PROBLEM is not None, reason=f"cannot test the denoiser: {PROBLEM}")
RES = (64, 64)


def wavy_sheet(n=33):
    """A unit sheet with two broad folds: features several pixels wide at 64², so what the
    denoiser removes is noise, not detail."""
    t = np.linspace(-0.5, 0.5, n)
    x, y = np.meshgrid(t, t)
    z = 0.08 * np.sin(2 * np.pi * x / 0.5) * np.cos(np.pi * y)
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1), grid_faces(n, n)


def lookdev(spp, material="cloth"):
    v, f = wavy_sheet()
    return LookdevScene([Asset(v, f)], scene="studio", material=material, resolution=RES,
                        spp=spp)


def rms(a, b):
    return float(np.sqrt(np.mean(((a.astype(np.float64) - b) / 255.0) ** 2)))


@pytest.fixture(autouse=True)
def _fresh_warnings():
    denoise._WARNED.clear()
    yield
    denoise._WARNED.clear()


@needs_oidn
def test_denoising_brings_4_spp_much_closer_to_256_spp():
    reference = lookdev(256).render_srgb(seed=11)
    sc = lookdev(4)
    plain, off = denoise.render_denoised(sc, seed=0, denoise=False)
    clean, on = denoise.render_denoised(sc, seed=0)
    assert off == {"denoised": False, "spp": 4}
    assert on["denoised"] and on["aov_spp"] == 4 and on["spp"] == 4
    assert np.array_equal(plain, sc.render_srgb(seed=0))  # denoise=False is the plain render
    before, after = rms(plain, reference), rms(clean, reference)
    # Guard: 4 spp is really noisy here, so the comparison means something.
    assert before > 0.01, f"4-spp render already within {before:.4f} of the reference"
    assert after < before / 2, f"denoised RMS {after:.4f} vs plain {before:.4f}"


@needs_oidn
def test_denoise_image_keeps_shape_and_rejects_bad_inputs():
    rng = np.random.default_rng(0)
    color = rng.random((16, 24, 3), dtype=np.float32)
    albedo = np.full_like(color, 0.5)
    normal = np.zeros_like(color)
    normal[..., 2] = 1.0
    out = denoise.denoise_image(color, albedo, normal)
    assert out.shape == (16, 24, 3) and out.dtype == np.float32 and np.all(np.isfinite(out))
    with pytest.raises(RenderError, match=r"albedo must be .* shape \(16, 24, 3\); got shape \(16, 23, 3\)"):
        denoise.denoise_image(color, albedo[:, :23])
    with pytest.raises(RenderError, match="normal image needs an albedo"):
        denoise.denoise_image(color, None, normal)
    with pytest.raises(RenderError, match="NaN or infinite"):
        denoise.denoise_image(np.where(color > 0.5, np.nan, color), albedo, normal)


def test_a_missing_library_gives_the_plain_render_and_one_warning(monkeypatch, caplog):
    def missing():
        raise ImportError("No module named 'pyoidn'")

    monkeypatch.setattr(denoise, "_oidn", missing)
    sc = lookdev(4)
    with caplog.at_level(logging.WARNING, logger="foldgen.render"):
        first, record = denoise.render_denoised(sc, seed=0)
        denoise.render_denoised(sc, seed=0)
    assert np.array_equal(first, sc.render_srgb(seed=0))
    assert record["denoised"] is False and "install pyoidn" in record["reason"]
    warnings = [r for r in caplog.records if "rendering without denoising" in r.getMessage()]
    assert len(warnings) == 1, "one warning per reason, not one per frame"


def test_a_failing_denoiser_gives_the_plain_render(monkeypatch, caplog):
    class Broken:
        @staticmethod
        def denoise(*args, **kwargs):
            raise RuntimeError("OIDN filter execution failed (error 5): unsupported hardware")

    monkeypatch.setattr(denoise, "_oidn", lambda: Broken)
    sc = lookdev(4)
    with caplog.at_level(logging.WARNING, logger="foldgen.render"):
        pixels, record = denoise.render_denoised(sc, seed=0)
    assert np.array_equal(pixels, sc.render_srgb(seed=0))
    assert record["denoised"] is False and "unsupported hardware" in record["reason"]
    assert any("unsupported hardware" in r.getMessage() for r in caplog.records)


TAIL = """[bake]
enabled = false
[render]
resolution = [32, 32]
spp = 4
turntable_frames = 1
compare = false
"""


def test_the_setting_reaches_the_render_record(tmp_path, monkeypatch):
    from foldgen.pipeline.run import run_variant
    from foldgen.recipe import expand_variants, load_recipe
    from foldgen.render import preview

    # The render stage's previews are 384² and 512²; 32² keeps the test fast, and the real
    # functions still receive what the stage passes them (denoise included).
    for name in ("render_preview", "render_field_preview"):
        real = getattr(preview, name)
        monkeypatch.setattr(preview, name,
                            lambda *a, _real=real, **kw: _real(*a, **{**kw, "resolution": (32, 32)}))

    path = tmp_path / "d.toml"
    path.write_text(tiny_recipe("d", tail=TAIL))
    records = {}
    for value in ("true", "false"):
        recipe = load_recipe(path, [f"render.denoise={value}"])
        result = run_variant(expand_variants(recipe)[0], tmp_path / "out", progress=False)
        manifest = json.loads((result.folder / "manifest.json").read_text())
        assert manifest["resolved_recipe"]["render"]["denoise"] is (value == "true")
        records[value] = manifest["render"]
    on, off = records["true"], records["false"]
    assert on["turntable"]["denoised"] is (PROBLEM is None)
    assert on["previews_denoised"] is (PROBLEM is None)
    assert on["turntable"]["denoise"]["spp"] == 4
    if PROBLEM is not None:
        assert "reason" in on["turntable"]["denoise"]
    assert off["turntable"]["denoised"] is False and off["previews_denoised"] is False
    assert "reason" not in off["turntable"]["denoise"]
