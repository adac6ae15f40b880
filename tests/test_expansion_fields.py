"""Scalar fields and brush strokes: exact values, determinism, errors."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image

from foldgen.errors import FieldError
from foldgen.expansion.fields import make_field, normalise_spec
from foldgen.settings.fields import FIELD_TYPES
from foldgen.expansion.strokes import Stroke, falloff_profile, nearest_on_polyline

RNG = np.random.default_rng(11)


def _pts(uv):
    uv = np.asarray(uv, dtype=np.float64)
    return np.column_stack([uv, np.zeros(len(uv))]), uv


def test_float_is_uniform_and_scale_by_add_apply_to_every_type(tmp_path):
    p, uv = _pts(RNG.uniform(0, 1, size=(30, 2)))
    np.testing.assert_array_equal(make_field(2.5, seed=0).evaluate(p, uv), 2.5)
    Image.fromarray(RNG.integers(0, 256, (4, 4)).astype(np.uint8)).save(tmp_path / "m.png")
    specs = {
        "uniform": {"value": 0.3},
        "gradient": {"start": [0, 0], "end": [1, 0]},
        "bands": {"axis": "u", "period": 0.2, "width": 0.05, "softness": 0.02},
        "spots": {"count": 5, "radius": 0.2},
        "noise": {"scale": 0.3},
        "radial": {"center": [0.5, 0.5], "radius": 0.4},
        "image": {"file": str(tmp_path / "m.png")},
        "stroke": {"points": [[0.1, 0.1], [0.9, 0.8]], "radius": 0.3},
    }
    assert set(specs) == set(FIELD_TYPES)
    for kind, keys in specs.items():
        base = make_field({"type": kind, **keys}, seed=4).evaluate(p, uv)
        scaled = make_field({"type": kind, **keys, "scale_by": -2.0, "add": 0.25},
                            seed=4).evaluate(p, uv)
        np.testing.assert_allclose(scaled, -2.0 * base + 0.25, rtol=0, atol=1e-14)


def test_gradient_uv_and_world_clamped():
    f = make_field({"type": "gradient", "start": [0.2, 0.0], "end": [0.6, 0.0], "from": 1.0,
                    "to": 3.0}, seed=0)
    p, uv = _pts([[0.0, 0.3], [0.2, 0.9], [0.3, 0.1], [0.6, 0.0], [1.0, 0.5]])
    np.testing.assert_allclose(f.evaluate(p, uv), [1.0, 1.0, 1.5, 3.0, 3.0], atol=1e-14)
    g = make_field({"type": "gradient", "start": [0, 0, 0], "end": [0, 0, 2], "from": 0.0,
                    "to": 1.0}, seed=0)
    pts = np.array([[5.0, 1.0, 0.5], [0.0, 0.0, 1.5]])
    np.testing.assert_allclose(g.evaluate(pts, None), [0.25, 0.75], atol=1e-15)


def test_bands_hard_and_soft():
    f = make_field({"type": "bands", "axis": "v", "period": 0.25, "width": 0.1, "offset": 0.05},
                   seed=0)
    v = np.array([0.0, 0.049, 0.051, 0.149, 0.151, 0.31, 0.42, -0.15])
    p, uv = _pts(np.column_stack([np.zeros_like(v), v]))
    np.testing.assert_array_equal(f.evaluate(p, uv), [0, 0, 1, 1, 0, 1, 0, 1])
    soft = make_field({"type": "bands", "axis": "u", "period": 1.0, "width": 0.4,
                       "softness": 0.1}, seed=0)
    p, uv = _pts([[0.0, 0], [0.4, 0], [0.2, 0], [0.7, 0], [0.45, 0], [-0.05, 0]])
    np.testing.assert_allclose(soft.evaluate(p, uv), [0.5, 0.5, 1.0, 0.0, 0.0, 0.0], atol=1e-14)
    world = make_field({"type": "bands", "axis": [0, 0, 2], "space": "world", "period": 1.0,
                        "width": 0.5}, seed=0)
    np.testing.assert_array_equal(world.evaluate(np.array([[9, 9, 0.25], [0, 0, 0.75]]), None),
                                  [1, 0])


def test_spots_deterministic_centred_and_spaced():
    spec = {"type": "spots", "count": 12, "radius": 0.05, "softness": 0.5, "min_distance": 0.15}
    a, b = make_field(spec, seed=3), make_field(spec, seed=3)
    np.testing.assert_array_equal(a.centres, b.centres)
    assert not np.allclose(make_field({**spec, "seed_offset": 1}, seed=3).centres, a.centres)
    assert len(a.centres) == 12 and not a.notes
    diff = a.centres[:, None] - a.centres[None]
    diff -= np.round(diff)  # spots tile the unit square
    dist = np.linalg.norm(diff, axis=2) + np.eye(12)
    assert dist.min() >= 0.15
    p, uv = _pts(a.centres)
    np.testing.assert_array_equal(a.evaluate(p, uv), 1.0)
    # Flat to (1 - softness) r, half way down at 0.75 r (smoothstep midpoint), 0 at r.
    c = a.centres[0]
    for frac, expected in ((0.4, 1.0), (0.75, 0.5), (1.01, 0.0)):
        p, uv = _pts([c + [frac * 0.05, 0.0]])
        assert abs(a.evaluate(p, uv)[0] - expected) < 1e-12
    crowded = make_field({**spec, "count": 200, "min_distance": 0.3}, seed=3)
    assert len(crowded.centres) < 200 and "placed" in crowded.notes[0]


def test_world_spots_lie_on_the_surface():
    v = np.array([[0, 0, 1.0], [1, 0, 1], [1, 1, 1], [0, 1, 1]])
    surf = SimpleNamespace(vertices=v, faces=np.array([[0, 1, 2], [0, 2, 3]]))
    f = make_field({"type": "spots", "space": "world", "count": 20, "radius": 0.1}, seed=0,
                   surface=surf)
    assert np.allclose(f.centres[:, 2], 1.0) and np.all((f.centres >= 0) & (f.centres <= 1))
    with pytest.raises(FieldError, match="surface"):
        make_field({"type": "spots", "space": "world", "count": 2, "radius": 0.1}, seed=0)


def test_noise_deterministic_bounded_smooth():
    spec = {"type": "noise", "scale": 0.2, "low": 0.5, "high": 2.0}
    p = RNG.uniform(-1, 1, size=(20000, 3))
    a = make_field(spec, seed=5).evaluate(p, None)
    np.testing.assert_array_equal(a, make_field(spec, seed=5).evaluate(p, None))
    other = make_field(spec, seed=6).evaluate(p, None)
    assert np.mean(np.abs(a - other)) > 0.05
    assert a.min() >= 0.5 and a.max() <= 2.0 and abs(np.mean(a) - 1.25) < 0.05
    assert np.std(a) > 0.15  # uses its range
    # Continuous: a step of 1e-4 feature sizes changes the value by a tiny amount.
    b = make_field(spec, seed=5).evaluate(p + 2e-5, None)
    assert np.max(np.abs(a - b)) < 0.01
    uv = RNG.uniform(0, 1, size=(500, 2))
    u2 = make_field({**spec, "space": "uv"}, seed=5).evaluate(np.zeros((500, 3)), uv)
    assert u2.shape == (500,) and np.ptp(u2) > 0.3


def test_radial_profiles():
    for falloff, half in (("linear", 0.5), ("smooth", 0.5), ("gaussian", None)):
        f = make_field({"type": "radial", "center": [0.5, 0.5], "radius": 0.2,
                        "falloff": falloff, "inner": 3.0, "outer": 1.0}, seed=0)
        p, uv = _pts([[0.5, 0.5], [0.7, 0.5], [0.9, 0.9], [0.6, 0.5]])
        got = f.evaluate(p, uv)
        np.testing.assert_allclose(got[:3], [3.0, 1.0, 1.0], atol=1e-14)
        if half is not None:
            assert abs(got[3] - (1.0 + 2.0 * half)) < 1e-12
        else:
            expected = (np.exp(-4.5 * 0.25) - np.exp(-4.5)) / (1 - np.exp(-4.5))
            assert abs(got[3] - (1.0 + 2.0 * expected)) < 1e-12


def test_image_field_texel_centres_and_base_dir(tmp_path):
    img = RNG.integers(0, 256, size=(3, 4)).astype(np.uint8)
    Image.fromarray(img).save(tmp_path / "mag.png")
    f = make_field({"type": "image", "file": "mag.png", "low": 1.0, "high": 2.0}, seed=0,
                   base_dir=tmp_path)
    i, r = np.meshgrid(np.arange(4), np.arange(3))
    uv = np.column_stack([((i + 0.5) / 4).ravel(), ((2 - r + 0.5) / 3).ravel()])
    np.testing.assert_array_equal(f.evaluate(np.zeros((12, 3)), uv), 1.0 + img.ravel() / 255.0)
    with pytest.raises(FieldError, match="nope.png"):
        make_field({"type": "image", "file": "nope.png"}, seed=0, base_dir=tmp_path)


def test_spec_errors():
    # The messages come from the recipe's own field models (foldgen/settings/fields.py).
    with pytest.raises(FieldError, match="scalar field colour: unknown key"):
        make_field({"type": "uniform", "colour": 3}, seed=0)
    with pytest.raises(FieldError, match="unknown scalar field type; expected one of"):
        make_field({"type": "plaid"}, seed=0)
    with pytest.raises(FieldError, match="scalar field period: missing required key"):
        make_field({"type": "bands", "axis": "u", "width": 0.1}, seed=0)
    with pytest.raises(FieldError, match="scalar field width: is not smaller than period 0.2"):
        make_field({"type": "bands", "axis": "u", "width": 0.3, "period": 0.2}, seed=0)
    with pytest.raises(FieldError, match="scalar field center: has 2-D points but space is .world."):
        make_field({"type": "radial", "center": [0, 0], "radius": 1, "space": "world"}, seed=0)
    with pytest.raises(FieldError, match="without UVs"):
        make_field({"type": "gradient", "start": [0, 0], "end": [1, 0]}, seed=0).evaluate(
            np.zeros((2, 3)), None)
    # None values count as absent (a flat schema may dump every key)
    assert normalise_spec({"type": "uniform", "value": 2.0, "period": None})["value"] == 2.0


# --- strokes ---------------------------------------------------------------------------------

def test_polyline_distance_and_falloff():
    pts = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]
    d, seg, t = nearest_on_polyline(pts, [[0.5, 0.2], [1.3, 0.5], [-1.0, 0.0], [2.0, 2.0]])
    np.testing.assert_allclose(d, [0.2, 0.3, 1.0, np.sqrt(2)], atol=1e-15)
    np.testing.assert_array_equal(seg, [0, 1, 0, 1])
    np.testing.assert_allclose(t, [0.5, 0.5, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(falloff_profile([0, 0.5, 1, 2], "linear"), [1, 0.5, 0, 0])
    np.testing.assert_allclose(falloff_profile([0, 0.5, 1], "smooth"), [1, 0.5, 0])
    np.testing.assert_allclose(falloff_profile([0, 1, 3], "gaussian"), [1, 0, 0], atol=1e-15)


def test_l_shaped_stroke_orients_along_its_path():
    s = Stroke([[0.1, 0.1], [0.6, 0.1], [0.6, 0.7]], radius=0.1, strength=2.0)
    first = np.column_stack([np.linspace(0.15, 0.5, 8), 0.1 + RNG.uniform(-0.05, 0.05, 8)])
    second = np.column_stack([0.6 + RNG.uniform(-0.05, 0.05, 8), np.linspace(0.2, 0.65, 8)])
    np.testing.assert_allclose(s.tangent(first), [[1.0, 0.0]] * 8, atol=1e-15)
    np.testing.assert_allclose(s.tangent(second), [[0.0, 1.0]] * 8, atol=1e-15)
    # Beyond the corner's outer side the direction is the bisector.
    np.testing.assert_allclose(s.tangent([[0.65, 0.05]]), [[np.sqrt(0.5), np.sqrt(0.5)]],
                               atol=1e-15)
    np.testing.assert_allclose(s.value([[0.3, 0.1], [0.3, 0.15], [0.3, 0.25]]), [2.0, 1.0, 0.0],
                               atol=1e-14)
    with pytest.raises(FieldError, match="radius"):
        Stroke([[0, 0], [1, 0]], radius=0.0)
