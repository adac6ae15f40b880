"""The comparison sheet's folded panel taken from the turntable's frame 0 (foldgen/render/reuse.py).

When the recipe's film, spp and ground are the sheet's, the two are one scene and view, so the
sheet must not render it again, and what it shows must be what a render would give; any
difference in the inputs (film size, spp, seed, ground, mesh) must make it render its own.
"""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from foldgen.render import reuse
from foldgen.render.compare import render_comparison
from foldgen.render.scenes import Asset, LookdevScene
from foldgen.render.turntable import render_turntable
from tests.helpers.lod_sheet import folded_highres, synthetic_lod

RES = (48, 48)


@pytest.fixture(autouse=True)
def _empty():
    reuse.clear()
    yield
    reuse.clear()


@pytest.fixture
def counted(monkeypatch):
    """Beauty renders (no AOV integrator) per call of LookdevScene.render_linear."""
    calls = []
    real = LookdevScene.render_linear

    def render_linear(self, *a, integrator=None, **k):
        if integrator is None:
            calls.append(self.spp)
        return real(self, *a, integrator=integrator, **k)

    monkeypatch.setattr(LookdevScene, "render_linear", render_linear)
    return calls


def _sheet(tmp_path, name, **kw):
    hv, bv, hf = folded_highres(41)
    lod = synthetic_lod(cells=6, resolution=64)
    # The LOD and displaced LOD reach below the folded sheet here; the ground must be the
    # folded sheet's own for the views to be one, so lift them (what the bake's LODs do: the
    # demo's lies 2e-9 m below the folded surface, the same float32 ground).
    lod["vertices"] = lod["vertices"] + [0.0, 0.0, float(hv[:, 2].min()) + 0.02]
    lod.pop("displacement")
    args = dict(resolution=RES, spp=4, distance=3, difference_spp=0, denoise=False)
    args.update(kw)
    return (hv, hf), render_comparison((bv, hf), (hv, hf), lod, tmp_path / f"{name}.png",
                                       **args)


def _panel(res, key="folded"):
    path = next(p for p in res["panels"] if p.endswith(f"/{key}.png"))
    return np.asarray(Image.open(path).convert("RGB"))


def test_the_sheet_takes_the_turntables_frame_0_and_shows_the_same_picture(tmp_path, counted,
                                                                          monkeypatch):
    monkeypatch.setenv("FOLDGEN_RENDER_REUSE", "0")
    _, alone = _sheet(tmp_path, "alone")
    alone_renders = len(counted)
    monkeypatch.setenv("FOLDGEN_RENDER_REUSE", "1")
    (hv, hf), _ = _sheet(tmp_path, "warm")  # the same renders once more, nothing kept
    assert len(counted) == 2 * alone_renders
    turn = render_turntable(hv, hf, tmp_path / "tt", frames=2, resolution=RES, spp=4,
                            animation=None, progress=False)
    del counted[:]
    _, sheet = _sheet(tmp_path, "after")
    assert len(counted) == alone_renders - 1  # the folded panel was not rendered again
    frame0 = np.asarray(Image.open(turn["frames"][0]).convert("RGB"))
    np.testing.assert_array_equal(_panel(sheet), frame0)
    np.testing.assert_array_equal(_panel(sheet), _panel(alone))
    for key in ("noise_floor", "lod_normal_map", "lod_bare"):
        assert sheet["difference"][key] == alone["difference"][key], key


@pytest.mark.parametrize("change", [dict(spp=16), dict(resolution=(48, 36)), dict(seed=1),
                                    dict(elevation=40.0), dict(denoise=True)])
def test_a_different_view_renders_its_own(tmp_path, counted, change):
    hv, _, hf = folded_highres(41)
    render_turntable(hv, hf, tmp_path / "tt", frames=1, resolution=RES, spp=4, animation=None,
                     progress=False)
    del counted[:]
    _sheet(tmp_path, "s", **change)
    # 3 panels (no displacement map here), the bare LOD and the noise floor's second seed.
    assert len(counted) == 5


def test_view_keys_tell_scenes_apart():
    hv, _, hf = folded_highres(21)
    a = LookdevScene([Asset(hv, hf)], resolution=RES, spp=4)
    b = LookdevScene([Asset(hv, hf)], resolution=RES, spp=4)
    assert a.view_key(seed=0) == b.view_key(seed=0)
    assert a.view_key(seed=0) != a.view_key(seed=1)
    assert a.view_key(azimuth=-60.0) != a.view_key(azimuth=-61.0)
    moved = hv.copy()
    moved[0, 2] += 1e-4
    assert LookdevScene([Asset(moved, hf)], resolution=RES, spp=4).view_key() != a.view_key()
    low = LookdevScene([Asset(hv, hf)], resolution=RES, spp=4, ground_z=float(hv[:, 2].min()) - 0.01)
    assert low.view_key() != a.view_key()
    a.set_resolution(40, 40)
    assert a.view_key() != b.view_key()
