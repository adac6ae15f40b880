"""Band-pass filter of κ − κ0 (eq. 4.7): the 1/ν harmonic passes, the others are damped."""
import numpy as np
import pytest

from foldgen.solver.diffusion import BAND_STRENGTH, BandPassFilter, band_pass_1d

from reference_forces import grid_mesh

LAMBDA = 0.05
NU = LAMBDA / (2 * np.pi)


def _gain_1d(wavelength, n=400, length=1.0):
    x = np.arange(n) * length / n
    u = np.cos(2 * np.pi * x / wavelength)
    out = band_pass_1d(u, length / n, NU)
    return np.dot(out, u) / np.dot(u, u)


def test_1d_keeps_the_harmonic_of_pulsation_one_over_nu():
    assert _gain_1d(LAMBDA) > 0.99
    for wl in (2 * LAMBDA, 1.5 * LAMBDA, LAMBDA / 1.5, LAMBDA / 2):
        assert _gain_1d(wl) < 0.4, wl
    # the constant signal: gain 1/(1 + T)
    out = band_pass_1d(np.ones(200), 0.005, NU)
    np.testing.assert_allclose(out, 1 / (1 + BAND_STRENGTH), rtol=1e-10)


@pytest.fixture(scope="module")
def strip():
    h = LAMBDA / 10
    v, f = grid_mesh(int(round(0.6 / h)) + 1, int(round(0.3 / h)) + 1, size=(0.6, 0.3))
    return v, f


def _mesh_gain(v, f, u, direction=(1.0, 0.0, 0.0), regularity=0.01):
    filt = BandPassFilter(v, f, np.tile(direction, (len(v), 1)), LAMBDA, regularity)
    out = filt.apply(u)
    core = (np.abs(v[:, 0]) < 0.2) & (np.abs(v[:, 1]) < 0.08)
    return np.dot(out[core], u[core]) / np.dot(u[core], u[core])


def test_mesh_band_pass_across_folds(strip):
    v, f = strip
    assert _mesh_gain(v, f, np.cos(2 * np.pi * v[:, 0] / LAMBDA)) > 0.9
    for wl in (2 * LAMBDA, 1.5 * LAMBDA, LAMBDA / 1.5):
        assert _mesh_gain(v, f, np.cos(2 * np.pi * v[:, 0] / wl)) < 0.4, wl
    # A wave at λ running along the ridges (y) is damped by the ridge term when Λ is large ...
    assert _mesh_gain(v, f, np.cos(2 * np.pi * v[:, 1] / LAMBDA), regularity=0.2) < 0.15
    # ... and mesh-scale variation along the ridges is damped whatever Λ (quartic band term).
    h = LAMBDA / 10
    zigzag = np.cos(2 * np.pi * v[:, 0] / LAMBDA) * np.cos(np.pi * v[:, 1] / h)
    assert _mesh_gain(v, f, zigzag, regularity=0.001) < 0.05


def test_mesh_regularity_smooths_along_ridges(strip):
    v, f = strip
    # folds at λ whose phase drifts over 0.2 m along the ridges: kept with a small Λ, smoothed
    # out with Λ = 0.6 (gain 1/(1 + (Λ/0.2)²) = 0.1 in theory)
    u = np.cos(2 * np.pi * v[:, 0] / LAMBDA) * np.cos(2 * np.pi * v[:, 1] / 0.2)
    loose = _mesh_gain(v, f, u, regularity=0.005)
    tight = _mesh_gain(v, f, u, regularity=0.6)
    assert loose > 0.8
    assert tight < 0.3 * loose


def test_isotropic_band_pass_passes_every_direction(strip):
    v, f = strip
    diag = (v[:, 0] + v[:, 1]) / np.sqrt(2)
    assert _mesh_gain(v, f, np.cos(2 * np.pi * diag / LAMBDA), direction=(0.0, 0.0, 0.0)) > 0.9
    assert _mesh_gain(v, f, np.cos(2 * np.pi * diag / (2 * LAMBDA)),
                      direction=(0.0, 0.0, 0.0)) < 0.4


def test_filter_solves_its_system_and_is_linear(strip):
    v, f = strip
    filt = BandPassFilter(v, f, np.tile((1.0, 0, 0), (len(v), 1)), LAMBDA, 0.05)
    rng = np.random.default_rng(1)
    u, w = rng.normal(size=len(v)), rng.normal(size=len(v))
    out = filt.apply(u)
    residual = filt.matrix @ out - filt.mass * u
    assert np.abs(residual).max() < 1e-10 * np.abs(filt.mass * u).max()
    np.testing.assert_allclose(filt.apply(2 * u - w), 2 * out - filt.apply(w), atol=1e-10)
