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
    out = filt.apply(u, rtol=1e-10)
    core = (np.abs(v[:, 0]) < 0.2) & (np.abs(v[:, 1]) < 0.08)
    return np.dot(out[core], u[core]) / np.dot(u[core], u[core])


def test_mesh_band_pass_across_folds(strip):
    v, f = strip
    assert _mesh_gain(v, f, np.cos(2 * np.pi * v[:, 0] / LAMBDA)) > 0.9
    for wl in (2 * LAMBDA, 1.5 * LAMBDA, LAMBDA / 1.5):
        assert _mesh_gain(v, f, np.cos(2 * np.pi * v[:, 0] / wl)) < 0.4, wl
    # Along the ridges (y) the fold filter passes slow variation: a wave in y at 1/ν is not a
    # fold across the direction, and the anisotropic band keeps its k_a = 0 part only weakly.
    assert _mesh_gain(v, f, np.cos(2 * np.pi * v[:, 1] / LAMBDA)) < 0.15


def test_mesh_regularity_smooths_along_ridges(strip):
    v, f = strip
    u = np.cos(2 * np.pi * v[:, 0] / LAMBDA) * np.cos(2 * np.pi * v[:, 1] / 0.1)
    loose = _mesh_gain(v, f, u, regularity=0.005)
    tight = _mesh_gain(v, f, u, regularity=0.2)
    assert loose > 0.8
    assert tight < 0.3 * loose


def test_isotropic_band_pass_passes_every_direction(strip):
    v, f = strip
    diag = (v[:, 0] + v[:, 1]) / np.sqrt(2)
    assert _mesh_gain(v, f, np.cos(2 * np.pi * diag / LAMBDA), direction=(0.0, 0.0, 0.0)) > 0.9
    assert _mesh_gain(v, f, np.cos(2 * np.pi * diag / (2 * LAMBDA)),
                      direction=(0.0, 0.0, 0.0)) < 0.4


def test_warm_start_reaches_same_answer(strip):
    v, f = strip
    filt = BandPassFilter(v, f, np.tile((1.0, 0, 0), (len(v), 1)), LAMBDA, 0.05)
    u = np.random.default_rng(1).normal(size=len(v))
    cold = filt.apply(u, rtol=1e-10)
    cold_iters = filt.last_iterations
    warm = filt.apply(u * 1.01, x0=cold * 1.01, rtol=1e-10)
    np.testing.assert_allclose(warm, cold * 1.01, atol=1e-6 * np.abs(cold).max())
    assert filt.last_iterations < cold_iters
