"""Turntables at tiny resolution: frames not blank, the orbit turns the asset by k 360 / N."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from tests.helpers.synthetic import folded_torus, grid_faces as _grid_faces
from foldgen.render.scenes import Asset, LookdevScene
from foldgen.render.turntable import orbit_azimuths, render_turntable, rotate_z

RES = (48, 48)


def asymmetric_sheet(n=41):
    """Square folded sheet centred on the origin, with a bump off-centre so that no rotation
    but the identity maps it onto itself (its bounding box is invariant under 90 degree turns)."""
    t = np.linspace(-0.5, 0.5, n)
    x, y = np.meshgrid(t, t)
    z = 0.03 * np.sin(2 * np.pi * x / 0.2) + 0.15 * np.exp(-((x - 0.25) ** 2 + (y - 0.1) ** 2) / 0.01)
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1), _grid_faces(n, n)


def _load(path):
    return np.asarray(Image.open(path).convert("RGB"), dtype=np.float64) / 255.0


def test_orbit_azimuths_step_backwards_by_360_over_n():
    assert orbit_azimuths(4, -60.0) == [-60.0, -150.0, -240.0, -330.0]


@pytest.mark.parametrize("scene", ["studio", "clay", "backlit"])
def test_frames_are_not_blank_and_cover_the_expected_part(tmp_path, scene):
    v, f = folded_torus(120, 24, wavelength=0.1, amplitude=0.01)
    res = render_turntable(v, f, tmp_path, frames=2, resolution=RES, spp=4, scene=scene,
                           material="clay", progress=False)
    assert len(res["frames"]) == 2 and res["variant"] in ("llvm_ad_rgb", "scalar_rgb", "cuda_ad_rgb")
    sc = LookdevScene([Asset(v, f)], scene=scene, material="clay", resolution=RES, spp=1)
    background = sc.background
    for k, path in enumerate(res["frames"]):
        img = _load(path)
        assert img.shape == (48, 48, 3)
        mask = sc.asset_mask(res["azimuths"][k])
        # A torus seen from 25 degrees, its bounding sphere filling the frame: about a fifth
        # to a half of the pixels.
        assert 0.15 < mask.mean() < 0.6
        assert res["coverage"][k] == pytest.approx(mask.mean())
        # The asset is where the mask says: inside, pixels differ from the background colour
        # and vary (shading); the frame's corners are not the asset.
        inside = img[mask]
        assert np.abs(inside - background).max(axis=1).mean() > 0.08
        assert inside.mean(axis=1).std() > 0.02
        assert not mask[0, 0] and not mask[-1, -1]


def _blurred(img):
    from scipy.ndimage import gaussian_filter

    return gaussian_filter(img, (1.0, 1.0, 0.0))


def _rms(a, b):
    return float(np.sqrt(np.mean((_blurred(a) - _blurred(b)) ** 2)))


def test_frame_k_is_the_asset_turned_by_k_360_over_n(tmp_path):
    """Frame k equals frame 0 of the asset turned by +k 360/N about the vertical axis.

    Compared after a 1-pixel blur at 64 spp so the check holds whatever the sampling noise
    (measured: 0.0005 with the same seed, 0.0014 with another seed; frames of different
    turns differ by 0.012 or more).
    """
    v, f = asymmetric_sheet()
    n = 4
    common = dict(resolution=RES, spp=64, scene="clay", material="clay", progress=False,
                  animation=None)
    res = render_turntable(v, f, tmp_path / "tt", frames=n, **common)
    frames = [_load(p) for p in res["frames"]]
    for k in range(1, n):
        ref = render_turntable(rotate_z(v, 360.0 * k / n), f, tmp_path / f"ref{k}", frames=1,
                               seed=k, **common)
        same = _rms(frames[k], _load(ref["frames"][0]))
        assert same < 0.004, (k, same)
        for j in range(n):
            if j != k:
                assert _rms(frames[k], frames[j]) > 0.008, (k, j)
    # Turning the other way is frame N - 1, not frame 1.
    back = render_turntable(rotate_z(v, -360.0 / n), f, tmp_path / "back", frames=1, **common)
    assert _rms(_load(back["frames"][0]), frames[n - 1]) < 0.004
    assert _rms(_load(back["frames"][0]), frames[1]) > 0.008


def test_animation_has_every_frame(tmp_path):
    v, f = folded_torus(60, 16)
    for fmt in ("webp", "gif"):
        res = render_turntable(v, f, tmp_path / fmt, frames=3, resolution=(24, 24), spp=1,
                               material="plastic", animation=fmt, progress=False)
        with Image.open(res["animation"]) as im:
            assert im.n_frames == 3
            assert im.size == (24, 24)


def test_resolution_and_camera_overrides(tmp_path):
    v, f = folded_torus(60, 16)
    res = render_turntable(v, f, tmp_path, frames=1, resolution=(40, 24), spp=1, progress=False,
                           overrides={"camera": {"distance": 2.0}, "background": [0, 0, 0]},
                           animation=None)
    img = _load(res["frames"][0])
    assert img.shape == (24, 40, 3)
    near = render_turntable(v, f, tmp_path / "near", frames=1, resolution=(40, 24), spp=1,
                            progress=False, animation=None)
    # Twice as far: about a quarter of the covered area.
    assert res["coverage"][0] == pytest.approx(near["coverage"][0] / 4, rel=0.35)


@pytest.mark.parametrize("denoise,overlap", [(False, "1"), (True, "1"), (True, "0")])
def test_frames_rendered_beside_their_denoising_are_those_of_one_view_at_a_time(
        tmp_path, monkeypatch, denoise, overlap):
    # render_turntable renders frame k + 1 while a worker thread denoises and writes frame k
    # (FOLDGEN_RENDER_OVERLAP=0: one after the other); each frame must still be exactly
    # render_denoised of its own view, in its own file.
    from foldgen.render.denoise import denoiser_problem, render_denoised

    if denoise and denoiser_problem() is not None:
        pytest.skip(denoiser_problem())
    monkeypatch.setenv("FOLDGEN_RENDER_OVERLAP", overlap)
    v, f = asymmetric_sheet()
    res = render_turntable(v, f, tmp_path, frames=4, resolution=RES, spp=4, progress=False,
                           animation=None, denoise=denoise)
    sc = LookdevScene([Asset(v, f)], resolution=RES, spp=4)
    for k, az in enumerate(res["azimuths"]):
        want, record = render_denoised(sc, azimuth=az, seed=0, denoise=denoise)
        got = np.asarray(Image.open(res["frames"][k]).convert("RGB"))
        np.testing.assert_array_equal(got, want, err_msg=f"frame {k}")
        assert record["denoised"] is denoise
    assert res["denoised"] is denoise and len(res["frame_seconds"]) == 4
    assert [p.rsplit("/", 1)[-1] for p in res["frames"]] == [f"frame_{k:03d}.png" for k in range(4)]
