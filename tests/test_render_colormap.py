"""Colour maps: perceptual uniformity, range handling, diverging symmetry."""
import numpy as np
import pytest

from foldgen.errors import FieldError
from foldgen.render.colormap import (
    COLORMAP_NAMES,
    NAN_COLOR,
    colormap,
    colormap_lut,
    diverging_colormap,
    linear_srgb_to_oklab,
    linear_to_srgb,
    oklab_to_linear_srgb,
    srgb_to_linear,
)


def _oklab(srgb):
    return linear_srgb_to_oklab(srgb_to_linear(srgb))


def test_oklab_of_white_and_black():
    lab = linear_srgb_to_oklab(np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]]))
    np.testing.assert_allclose(lab, [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]], atol=1e-4)
    rgb = np.random.default_rng(0).random((50, 3))
    np.testing.assert_allclose(oklab_to_linear_srgb(linear_srgb_to_oklab(rgb)), rgb, atol=1e-9)


def test_srgb_transfer_round_trip_and_known_values():
    c = np.linspace(0, 1, 101)
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(c)), c, atol=1e-12)
    # Mid grey 0.5 sRGB is about 21.4 % linear.
    assert srgb_to_linear(0.5) == pytest.approx(0.21404, abs=1e-4)


@pytest.mark.parametrize("name", ["viridis", "magma"])
def test_sequential_maps_rise_in_lightness_with_equal_steps(name):
    lut = colormap_lut(name)
    assert lut.shape == (256, 3)
    assert lut.min() >= 0.0 and lut.max() <= 1.0
    lab = _oklab(lut)
    assert np.all(np.diff(lab[:, 0]) > 0), "lightness must increase monotonically"
    step = np.linalg.norm(np.diff(lab, axis=0), axis=1)
    assert step.max() / step.min() < 1.05, "neighbouring entries should be equally far apart"
    assert lab[-1, 0] - lab[0, 0] > 0.6


def test_viridis_runs_from_violet_to_yellow():
    lut = colormap_lut("viridis")
    r, g, b = lut[0]
    assert b > r > g  # dark violet
    r, g, b = lut[-1]
    assert r > 0.85 and g > 0.85 and b < 0.45  # yellow
    r, g, b = lut[128]
    assert g > r and b > r  # teal in the middle


def test_colormap_range_clipping_and_interpolation():
    lut = colormap_lut("viridis")
    out = colormap([-5.0, 0.0, 10.0, 20.0, 5.0], vmin=0.0, vmax=10.0)
    np.testing.assert_allclose(out[0], lut[0])
    np.testing.assert_allclose(out[1], lut[0])
    np.testing.assert_allclose(out[2], lut[-1])
    np.testing.assert_allclose(out[3], lut[-1])
    np.testing.assert_allclose(out[4], 0.5 * (lut[127] + lut[128]))
    # Default range is the data range.
    np.testing.assert_allclose(colormap([2.0, 3.0, 4.0]), colormap([0.0, 0.5, 1.0], 0.0, 1.0))


def test_colormap_nan_constant_and_errors():
    out = colormap([np.nan, 1.0, np.inf, 3.0])
    np.testing.assert_allclose(out[0], NAN_COLOR)
    np.testing.assert_allclose(out[2], NAN_COLOR)
    np.testing.assert_allclose(out[1], colormap_lut()[0])
    const = colormap([2.0, 2.0, 2.0])
    np.testing.assert_allclose(const, np.tile(colormap([0.5], 0, 1), (3, 1)))
    with pytest.raises(FieldError, match="viridis"):
        colormap([1.0], name="jet")
    with pytest.raises(FieldError, match="vmin"):
        colormap([1.0], vmin=2.0, vmax=1.0)


def test_diverging_is_neutral_at_centre_and_symmetric():
    assert "diverging" in COLORMAP_NAMES
    out = diverging_colormap([-2.0, 0.0, 2.0, 1.0, -1.0])
    centre = out[1]
    assert np.ptp(centre) < 0.01 and centre.mean() > 0.85  # near-white neutral
    assert out[0, 2] > out[0, 0]  # negative end blue
    assert out[2, 0] > out[2, 2]  # positive end red
    lab = _oklab(out)
    assert lab[0, 0] == pytest.approx(lab[2, 0], abs=0.02)  # equal magnitude, equal lightness
    assert lab[3, 0] == pytest.approx(lab[4, 0], abs=0.02)
    # The limit defaults to the largest magnitude; an explicit limit clips.
    np.testing.assert_allclose(diverging_colormap([0.5], limit=0.5), diverging_colormap([2.0], limit=2.0))
    np.testing.assert_allclose(diverging_colormap([3.0, 2.0], center=1.0),
                               diverging_colormap([2.0, 1.0]))
    with pytest.raises(FieldError, match="diverging"):
        diverging_colormap([1.0], name="viridis")


def test_tables_match_the_oklab_computation_that_made_them():
    # The shipped tables are data; scripts/colormap_table.py is the OKLab computation (control
    # points, gamut clipping, equal-step resampling) that wrote them.
    import importlib.util
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "scripts" / "colormap_table.py"
    spec = importlib.util.spec_from_file_location("colormap_table", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    built = module.build_all()
    assert tuple(built) == COLORMAP_NAMES
    for name, lut in built.items():
        table = colormap_lut(name)
        assert table.shape == lut.shape == ((257, 3) if name == "diverging" else (256, 3))
        assert np.abs(table - lut).max() <= 1 / 255, name          # what the tables promise ...
        assert np.abs(table - lut).max() <= 0.6e-8, name           # ... and what 8 decimals give
