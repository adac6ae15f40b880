"""Λ as a control (issue #12, docs/regularity.md): the fold filter's drive and its template.

The template (diffusion.RegularityDrive) has a ridge coherence that grows with Λ and is about
Λ; the drive keeps the sheet's own fold amplitude and leaves isotropic growth alone; the
noise under it does not depend on the mesh; an unseeded filter is the plain linear one. The
reduced solve (a small tarp, Λ 0.5 λ against 10 λ) shows the solver's ridges following it.
"""
from __future__ import annotations

import numpy as np
import pytest

from foldgen.analysis import height_field, ridge_coherence
from foldgen.solver.diffusion import BandPassFilter, lattice_noise

from reference_forces import grid_mesh

LAM = 0.1


@pytest.fixture(scope="module")
def sheet():
    """The 1 m tarp's grid at λ/8 (6,561 vertices), growth along x."""
    v, f = grid_mesh(81, 81)
    return v, f, np.tile([1.0, 0.0, 0.0], (len(v), 1))


def _template_coherence(sheet, regularity, seed):
    v, f, d = sheet
    filt = BandPassFilter(v, f, d, LAM, regularity, np.ones(len(v)), drive_seed=seed)
    x = v.copy()
    x[:, 2] += 1e-3 * filt.drive.template
    return ridge_coherence(height_field(v, f, x), [1.0, 0.0, 0.0])


def test_template_coherence_grows_with_regularity_and_is_about_it(sheet):
    for seed in (0, 1):
        short = _template_coherence(sheet, 0.5 * LAM, seed)
        long = _template_coherence(sheet, 3 * LAM, seed)
        assert not short.saturated
        # about Λ: measured 1.5-2.1 Λ at 0.5 λ, 0.9-1.8 Λ at 2-10 λ (λ = 0.05, 3 seeds)
        assert 0.8 < short.length / (0.5 * LAM) < 3.0, short.length
        assert long.length > 2.5 * short.length, (short.length, long.length)
        assert abs(short.wavelength / LAM - 1) < 0.08, short.wavelength


def test_drive_keeps_the_local_amplitude_and_can_leave_isotropic_growth_alone(sheet, monkeypatch):
    from foldgen.solver import diffusion

    # the template alone (w = 1): with w < 1 the mix is weaker where the input is out of
    # phase with the template (class docstring); ISOTROPIC_DRIVE 0: isotropic growth untouched
    monkeypatch.setattr(diffusion, "DRIVE_WEIGHT", 1.0)
    monkeypatch.setattr(diffusion, "ISOTROPIC_DRIVE", 0.0)
    v, f, d = sheet
    n = len(v)
    aniso = np.where(v[:, 1] > 0, 1.0, 0.0)          # unidirectional above y = 0 only
    filt = BandPassFilter(v, f, d, LAM, 0.5 * LAM, aniso, drive_seed=3)
    plain = BandPassFilter(v, f, d, LAM, 0.5 * LAM, aniso)
    assert plain.drive is None
    # straight folds, twice as high on the right half
    u = np.cos(2 * np.pi * v[:, 0] / LAM) * np.where(v[:, 0] > 0, 2.0, 1.0)
    g, out = plain.apply(u), filt.apply(u)
    np.testing.assert_allclose(out[aniso == 0], g[aniso == 0], rtol=0, atol=1e-12)
    core = (v[:, 1] > 0.1) & (v[:, 1] < 0.4)
    for side in (v[:, 0] < -0.1, v[:, 0] > 0.1):
        sel = core & side & (np.abs(v[:, 0]) < 0.4)
        ratio = np.sqrt(np.mean(out[sel] ** 2) / np.mean(g[sel] ** 2))
        # measured 0.85-0.89: τ/sqrt(mean τ²) has an rms a little under 1
        assert 0.75 < ratio < 1.25, ratio
    # ... with the template's pattern, not the input's
    upper = core & (np.abs(v[:, 0]) < 0.4)
    assert abs(np.corrcoef(out[upper], filt.drive.template[upper])[0, 1]) > 0.6
    assert n == len(out)


def test_isotropic_growth_follows_an_isotropic_template(sheet, monkeypatch):
    from foldgen.solver import diffusion

    # ISOTROPIC_DRIVE 1 (off by default): where the growth is isotropic the filter output
    # follows the template too, at the input's own amplitude; the template has no ridge axis
    # there, so its crests turn every way (a labyrinth), where a unidirectional one's run across
    monkeypatch.setattr(diffusion, "ISOTROPIC_DRIVE", 1.0)
    v, f, d = sheet
    iso = np.zeros(len(v))
    filt = BandPassFilter(v, f, d, LAM, 0.5 * LAM, iso, drive_seed=3)
    plain = BandPassFilter(v, f, d, LAM, 0.5 * LAM, iso)
    assert filt.drive is not None and plain.drive is None
    u = np.cos(2 * np.pi * v[:, 0] / LAM)               # straight folds along y
    g, out = plain.apply(u), filt.apply(u)
    core = (np.abs(v[:, 0]) < 0.4) & (np.abs(v[:, 1]) < 0.4)
    assert abs(np.corrcoef(out[core], filt.drive.template[core])[0, 1]) > 0.6
    assert abs(np.corrcoef(out[core], g[core])[0, 1]) < 0.6
    ratio = np.sqrt(np.mean(out[core] ** 2) / np.mean(g[core] ** 2))
    assert 0.6 < ratio < 1.25, ratio
    # the isotropic template's gradients point every way; the unidirectional one's mostly ±x
    uni = BandPassFilter(v, f, d, LAM, 0.5 * LAM, np.ones(len(v)), drive_seed=3)

    def spread(t):
        e = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
        dt = t[f[:, 1]] - t[f[:, 0]], t[f[:, 2]] - t[f[:, 0]]
        gx = (dt[0] * e[1][:, 1] - dt[1] * e[0][:, 1])
        gy = (dt[1] * e[0][:, 0] - dt[0] * e[1][:, 0])
        # the gradients' structure tensor: 1 for one direction, 0 for all of them
        a, b, c = (gx * gx).sum(), (gy * gy).sum(), (gx * gy).sum()
        return np.sqrt((a - b) ** 2 + 4 * c * c) / (a + b)

    # measured 0.23 / 0.82 (seed 3; seeds 4, 5: 0.16, 0.35 / 0.86, 0.91)
    assert spread(filt.drive.template) < 0.45 and spread(uni.drive.template) > 0.7, (
        spread(filt.drive.template), spread(uni.drive.template))


def test_by_default_isotropic_growth_builds_no_drive(sheet):
    v, f, d = sheet
    assert BandPassFilter(v, f, d, LAM, LAM, np.zeros(len(v)), drive_seed=3).drive is None


def test_unseeded_filter_is_the_plain_one_and_seeds_differ(sheet):
    v, f, d = sheet
    u = np.random.default_rng(0).normal(size=len(v))
    a = BandPassFilter(v, f, d, LAM, LAM).apply(u)
    b = BandPassFilter.with_drive(5)(v, f, d, LAM, LAM)
    c = BandPassFilter(v, f, d, LAM, LAM, drive_seed=5)
    e = BandPassFilter(v, f, d, LAM, LAM, drive_seed=6)
    np.testing.assert_array_equal(b.drive.template, c.drive.template)
    assert abs(np.corrcoef(c.drive.template, e.drive.template)[0, 1]) < 0.3
    assert b.matrix.nnz and np.abs(b.matrix @ a - b.mass * u).max() < 1e-10 * np.abs(b.mass * u).max()


def test_lattice_noise_is_the_same_on_any_mesh_and_white():
    rng = np.random.default_rng(0)
    p = rng.uniform(-1, 1, size=(20_000, 3))
    a = lattice_noise(p, 0.05, seed=1)
    b = lattice_noise(p[::-1], 0.05, seed=1)[::-1]
    np.testing.assert_array_equal(a, b)
    # the lattice's own values (trilinear weights 0/1) have unit variance
    corners = np.round(p / 0.05) * 0.05
    c = lattice_noise(corners, 0.05, seed=1)
    assert abs(np.std(c) - 1) < 0.05 and abs(np.mean(c)) < 0.05
    assert abs(np.corrcoef(c, lattice_noise(corners, 0.05, seed=2))[0, 1]) < 0.05


def _solve_tarp(monkeypatch, regularity, seed, wavelength=0.2):
    """The tarp at λ = 0.2 (1,681 vertices) with the Λ drive on, as the solver builds it once
    ``Solver`` seeds its filter (docs/regularity.md: the patch to solve.py); the class is
    swapped in here so that the test holds with or without that patch."""
    import importlib

    from foldgen.solver import SolverParams, solve
    from foldgen.solver.constraints import Constraints, ConstraintSpec

    from reference_forces import tarp_problem

    monkeypatch.setattr(importlib.import_module("foldgen.solver.solve"), "BandPassFilter",
                        BandPassFilter.with_drive(seed))
    v, f, rest, d, pins = tarp_problem(wavelength=wavelength)
    res = solve(v, f, rest, vertex_direction=d, vertex_wavelength=wavelength,
                vertex_regularity=regularity, vertex_side=0.0, params=SolverParams(),
                constraints=Constraints(v, [ConstraintSpec("pin", pins)]), seed=seed)
    return v, f, res


def test_reduced_tarp_ridges_lengthen_with_regularity(monkeypatch):
    from foldgen import metrics

    lengths = []
    for ratio in (0.5, 5.0):
        v, f, res = _solve_tarp(monkeypatch, ratio * 0.2, seed=0)
        x = res.vertex_position
        assert res.converged
        assert abs(metrics.dominant_wavelength(v, f, x, direction=[1, 0, 0]) / 0.2 - 1) < 0.1
        assert abs(metrics.area_gain(v, x, f) / 1.5 - 1) < 0.02
        lengths.append(ridge_coherence(height_field(v, f, x), [1.0, 0.0, 0.0]))
    # measured (seed 0): 0.18 m at Λ = 0.1, straight across (0.76 m window) at Λ = 1
    assert not lengths[0].saturated and lengths[0].length < 0.4, lengths[0].length
    assert lengths[1].length > 2.5 * lengths[0].length, [c.length for c in lengths]


def test_the_recipe_key_turns_the_drive_on_and_off_leaves_the_filter_plain():
    from foldgen.solver import SolverParams
    from foldgen.solver.solve import Solver

    from foldgen.surface.topology import mesh_edges

    v, f = grid_mesh(33, 33)
    n = len(v)
    edges, _ = mesh_edges(f)
    length = np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1) * 1.2

    def build(**params):
        return Solver(v, f, length,
                      vertex_direction=np.tile([1.0, 0.0, 0.0], (n, 1)),
                      vertex_wavelength=0.25, vertex_regularity=0.25, vertex_side=0.0,
                      params=SolverParams(multilevel=0, **params), seed=3)

    plain, driven = build(), build(regularity_drive=True)
    assert plain.levels[-1].filter.drive is None
    assert driven.levels[-1].filter.drive is not None
    # the same curvature excess, filtered: the drive changes it, the plain filter does not
    u = np.cos(2 * np.pi * v[:, 0] / 0.25) + 0.1 * lattice_noise(v, 0.05, 1)
    ref = BandPassFilter(v, f, np.tile([1.0, 0.0, 0.0], (n, 1)), np.full(n, 0.25),
                         np.full(n, 0.25)).apply(u)
    np.testing.assert_array_equal(plain.levels[-1].filter.apply(u), ref)
    assert np.abs(driven.levels[-1].filter.apply(u) - ref).max() > 1e-3 * np.abs(ref).max()
