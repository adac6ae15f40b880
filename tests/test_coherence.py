"""Ridge coherence length (foldgen.analysis_coherence) on synthetic height fields with known
answers: straight ridges (saturated, a lower bound), ridges whose phase wanders as a random
walk, straight ridge segments of known length, a random isotropic pattern, and the manifest
entries through metrics.fold_metrics."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from foldgen import metrics as M
from foldgen._heightfield import HeightField
from foldgen.analysis_coherence import (INV_E, coherence_metrics, ridge_coherence)

N = 320                      # pixels across a 1 m square
H = 1.0 / N
LAM = 0.05                   # 20 periods across
X, Y = np.meshgrid((np.arange(N) + 0.5) * H, (np.arange(N) + 0.5) * H)
AXES = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def field(z, valid=None):
    valid = np.ones(z.shape, bool) if valid is None else valid
    return HeightField(np.where(valid, z, 0.0), valid, H, np.zeros(2), AXES, AXES, "plane",
                       z.ravel(), None)


def strips(rng, phase_of_y, width=2 * LAM, u=X, v=Y):
    """cos(2π u/λ + φ_j(v)): strips of ``width`` along u, each with its own phase along v."""
    col = np.floor((u - u.min()) / width).astype(int)
    phi = np.zeros_like(u)
    grid = np.arange(0.0, v.max() - v.min() + 2 * H, H)
    for c in range(col.max() + 1):
        inside = col == c
        phi[inside] = np.interp(v[inside] - v.min(), grid, phase_of_y(rng, grid))
    return np.cos(2 * np.pi * u / LAM + phi)


def random_walk(length):
    """Phase random walk with E cos(φ(y + s) − φ(y)) = exp(−s / length)."""
    def phase(rng, y):
        step = y[1] - y[0]
        return np.cumsum(rng.normal(0.0, math.sqrt(2.0 / length * step), len(y))) \
            + rng.uniform(0, 2 * np.pi)
    return phase


def segments(length, kind):
    """Independent uniform phases on straight segments along y: lengths exponential with
    mean ``length`` (correlation exp(−s/L)) or all ``length`` with a random offset (1 − s/L)."""
    def phase(rng, y):
        count = int(3.0 / length) + 20
        if kind == "poisson":
            breaks = np.cumsum(rng.exponential(length, count)) - 5 * length
        else:
            breaks = np.arange(count) * length - rng.uniform(0.0, length)
        return rng.uniform(0.0, 2 * np.pi, count + 1)[np.searchsorted(breaks, y)]
    return phase


def mean_length(make, seeds=range(4), direction=0.0):
    values = [ridge_coherence(field(make(np.random.default_rng(s))), direction)
              for s in seeds]
    assert not any(r.saturated for r in values)
    return float(np.mean([r.length for r in values]))


# --------------------------------------------------------------------------- known answers
@pytest.mark.parametrize("angle", [0.0, 90.0, 30.0])
def test_straight_ridges_saturate_and_say_so(angle):
    a = math.radians(angle)
    z = np.cos(2 * np.pi * (X * math.cos(a) + Y * math.sin(a)) / LAM + 0.3)
    r = ridge_coherence(field(z), angle)
    assert r.method == "growth-direction"
    assert r.saturated is True
    # the window: the separations still covering 5 % of the points, ~0.9 of the sheet
    assert r.length == r.window >= 0.85
    assert r.correlation_at_window > 0.999
    assert np.all(r.correlation > 0.999)
    out = coherence_metrics(r, 0.2)
    assert out["ridge_coherence_saturated"] is True
    assert out["ridge_coherence_length"] == pytest.approx(r.window)
    assert out["ridge_coherence_over_regularity"] == pytest.approx(r.window / 0.2)


def test_straight_ridges_saturate_with_the_local_orientation_too():
    r = ridge_coherence(field(np.cos(2 * np.pi * X / LAM)))
    assert r.method == "local-orientation"
    assert r.saturated is True and r.length >= 0.85 and r.correlation_at_window > 0.999


@pytest.mark.parametrize("length, rel", [(0.05, 0.25), (0.1, 0.15), (0.2, 0.15)])
def test_random_walk_phase_gives_its_correlation_length(length, rel):
    # measured over 8 seeds: mean 1.08, 1.02, 0.97 L, per seed within ±25 %; at L = λ the
    # band-pass (which keeps variation along the ridges down to about λ) reads long: 4 seeds 1.19
    assert mean_length(lambda rng: strips(rng, random_walk(length))) == pytest.approx(
        length, rel=rel)


def test_random_walk_phase_on_a_turned_growth_direction():
    a = math.radians(30.0)
    u, v = X * math.cos(a) + Y * math.sin(a), -X * math.sin(a) + Y * math.cos(a)
    make = lambda rng: strips(rng, random_walk(0.1), u=u, v=v)          # noqa: E731
    assert mean_length(make, direction=30.0) == pytest.approx(0.1, rel=0.15)
    # read along the wrong axis, tilted ridges decorrelate within a fraction of λ
    tilted = ridge_coherence(field(np.cos(2 * np.pi * u / LAM)), 0.0)
    assert tilted.length < 0.5 * LAM and not tilted.saturated


@pytest.mark.parametrize("length", [0.1, 0.2])
def test_segments_of_exponential_length_give_their_mean_length(length):
    # correlation exp(−s/L): the 1/e length is L (8 seeds: 1.11 L, 0.94 L; ±35 % per seed)
    assert mean_length(lambda rng: strips(rng, segments(length, "poisson"))) == pytest.approx(
        length, rel=0.2)


@pytest.mark.parametrize("length", [0.1, 0.2])
def test_segments_of_one_length_give_the_triangle_1_over_e_point(length):
    # correlation 1 − s/L: the 1/e point is (1 − 1/e) L = 0.632 L
    assert mean_length(lambda rng: strips(rng, segments(length, "fixed"))) == pytest.approx(
        (1 - INV_E) * length, rel=0.12)


def gaussian_waves(length, count=200):
    """Random-phase waves at λ whose wavenumber along the ridges spreads by σ = 1/(√2 π L)
    cycles/m: correlation exp(−(s/L)²) along the ridges, the shape of the Λ drive's template."""
    def make(rng):
        kr = rng.normal(0.0, 1.0 / (math.sqrt(2.0) * math.pi * length), count)
        kd = np.sqrt(np.maximum(1.0 / LAM ** 2 - kr ** 2, 0.0))
        phase = rng.uniform(0, 2 * np.pi, count)
        return sum(np.cos(2 * np.pi * (X * a + Y * b) + p) for a, b, p in zip(kd, kr, phase))
    return make


def test_gaussian_spread_along_the_ridges_gives_its_length():
    # measured: 6 seeds 0.76-1.38 L, mean 1.08 L at L = λ. At L = 2λ and 4λ a 1 m sheet holds
    # about one independent wavenumber along the ridges and one seed in three reads > 4 L:
    # the realisation, not the metric (its correlation is exp(−(s/L)²) only on average).
    assert mean_length(gaussian_waves(LAM), seeds=range(6)) == pytest.approx(LAM, rel=0.2)


def test_random_isotropic_pattern_is_a_fraction_of_the_wavelength():
    rng = np.random.default_rng(1)
    angle, phase = rng.uniform(0, np.pi, 300), rng.uniform(0, 2 * np.pi, 300)
    z = sum(np.cos(2 * np.pi * (X * math.cos(a) + Y * math.sin(a)) / LAM + p)
            for a, p in zip(angle, phase))
    fixed = ridge_coherence(field(z), 0.0)
    local = ridge_coherence(field(z))
    assert 0.15 * LAM < fixed.length < 0.5 * LAM
    assert 0.15 * LAM < local.length < 0.6 * LAM


def test_coherence_ignores_sag_and_noise():
    rng = np.random.default_rng(5)
    base = strips(rng, random_walk(0.1))
    clean = ridge_coherence(field(base), 0.0).length
    noisy = base + 4.0 * (X - 0.5) ** 2 - 2.0 * (Y - 0.5) ** 3 + 0.3 * rng.normal(size=X.shape)
    assert ridge_coherence(field(noisy), 0.0).length == pytest.approx(clean, rel=0.1)


def test_window_follows_a_smaller_sheet_and_a_hole():
    valid = np.hypot(X - 0.5, Y - 0.5) < 0.4                 # a disc of diameter 0.8 m
    r = ridge_coherence(field(np.cos(2 * np.pi * X / LAM), valid), 0.0)
    assert r.saturated and 0.55 < r.window < 0.8


def test_flat_field_is_unmeasured():
    r = ridge_coherence(field(np.zeros_like(X)), 0.0)
    assert r.method == "none" and math.isnan(r.length) and not r.saturated
    out = coherence_metrics(r, 0.1)
    json.dumps(out, allow_nan=False)
    assert out["ridge_coherence_length"] is None
    assert out["ridge_coherence_over_regularity"] is None


# --------------------------------------------------------------------------- manifest entries
def _grid(n, size=1.0):
    x, y = np.meshgrid(np.linspace(0, size, n + 1), np.linspace(0, size, n + 1))
    v = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n)))
    a = j * (n + 1) + i
    f = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    return v, f


def test_fold_metrics_reports_the_coherence_next_to_the_old_regularity():
    v, f = _grid(128)
    rng = np.random.default_rng(2)
    walk = random_walk(0.15)(rng, np.linspace(0.0, 1.0, 1001))
    z = 0.01 * np.cos(2 * np.pi * v[:, 0] / 0.08 + np.interp(v[:, 1], np.linspace(0, 1, 1001),
                                                                walk))
    folded = v.copy()
    folded[:, 2] = z
    out = M.fold_metrics(v, f, folded, expected_direction=[1.0, 0.0, 0.0],
                         requested_wavelength=0.08, requested_regularity=0.1, resolution=300)
    json.dumps(out, allow_nan=False)
    for key in ("regularity", "coherence_length", "regularity_saturated"):     # kept
        assert key in out
    assert out["ridge_coherence_method"] == "growth-direction"
    assert out["ridge_coherence_saturated"] is False
    assert 0.05 < out["ridge_coherence_length"] < 0.4
    assert out["ridge_coherence_window"] > 0.8
    assert out["requested_regularity"] == 0.1
    assert out["ridge_coherence_over_regularity"] == pytest.approx(
        out["ridge_coherence_length"] / 0.1)
    straight = v.copy()
    straight[:, 2] = 0.01 * np.cos(2 * np.pi * v[:, 0] / 0.08)
    s = M.fold_metrics(v, f, straight, expected_direction=0.0, resolution=300)
    assert s["ridge_coherence_saturated"] is True
    assert s["ridge_coherence_length"] == s["ridge_coherence_window"]
    assert s["ridge_coherence_at_window"] > 0.99
    assert s["requested_regularity"] is None and s["ridge_coherence_over_regularity"] is None
    blobs = M.fold_metrics(v, f, v, resolution=128)          # flat, no direction
    assert blobs["ridge_coherence_length"] is None and blobs["ridge_coherence_method"] == "none"
