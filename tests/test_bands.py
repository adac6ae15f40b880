"""The band-spectrum wavelength of curved surfaces without UVs (foldgen.analysis.bands)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from foldgen.analysis.bands import band_energy, band_wavelength
from foldgen.analysis.world import wavenumber_wavelength
from foldgen.surface.primitives import cylinder, grid
from foldgen.surface.topology import vertex_normals


def _displaced(surface, h):
    v = surface.vertices
    return v + h[:, None] * vertex_normals(v, surface.faces)


@pytest.fixture(scope="module")
def sheet():
    return grid(edge_length=0.0125, size=(1.0, 1.0))


@pytest.mark.parametrize("lam", [0.08, 0.12])
def test_a_sinusoid_on_a_sheet(sheet, lam):
    x = sheet.vertices
    h = 0.01 * np.sin(2 * math.pi * x[:, 0] / lam)
    got = band_wavelength(x, sheet.faces, _displaced(sheet, h), lam)
    assert got == pytest.approx(lam, rel=0.03)
    # asked for another λ, the same folds are read (within the ×3 window)
    assert band_wavelength(x, sheet.faces, _displaced(sheet, h), 1.6 * lam) == pytest.approx(
        lam, rel=0.03)


def test_a_bulge_beside_the_folds_is_not_the_peak(sheet):
    # a spot's blister five times the folds' height, four wavelengths wide
    x = sheet.vertices
    lam = 0.1
    r2 = x[:, 0] ** 2 + x[:, 1] ** 2
    bulge = 0.05 * np.exp(-r2 / (2 * 0.2 ** 2))
    folds = 0.01 * np.sin(2 * math.pi * x[:, 0] / lam) * np.exp(-r2 / (2 * 0.25 ** 2))
    got = band_wavelength(x, sheet.faces, _displaced(sheet, bulge + folds), lam)
    assert got == pytest.approx(lam, rel=0.05)
    # the bulge alone has no fold band: no peak
    assert band_wavelength(x, sheet.faces, _displaced(sheet, bulge), lam) is None


def test_a_sinusoid_along_a_cylinder():
    cyl = cylinder(edge_length=0.015, radius=0.25, height=1.0)
    lam = 0.1
    h = 0.008 * np.sin(2 * math.pi * cyl.vertices[:, 2] / lam)
    got = band_wavelength(cyl.vertices, cyl.faces, _displaced(cyl, h), lam)
    assert got == pytest.approx(lam, rel=0.04)


def _split_near_end(v, f, every=5, at=0.02):
    """Split every ``every``-th interior edge (faces not yet split) at ``at`` of its length:
    four triangles, two of them slivers with tiny lumped areas (like the teapot's poles)."""
    from foldgen.surface.topology import mesh_edges

    edges, face_edges = mesh_edges(f)
    owner = {}
    for fi in range(len(f)):
        for k in range(3):
            owner.setdefault(int(face_edges[fi, k]), []).append((fi, k))
    used = np.zeros(len(f), bool)
    verts, faces, drop = [v], [], []
    nv = len(v)
    for e, sides in list(owner.items())[::every]:
        if len(sides) != 2 or any(used[fi] for fi, _ in sides):
            continue
        a, b = edges[e]
        verts.append((v[a] + at * (v[b] - v[a]))[None])
        for fi, k in sides:
            p, q, r = f[fi, k], f[fi, (k + 1) % 3], f[fi, (k + 2) % 3]   # edge p→q, apex r
            faces += [[p, nv, r], [nv, q, r]]
            used[fi] = True
            drop.append(fi)
        nv += 1
    keep = np.ones(len(f), bool)
    keep[drop] = False
    return np.concatenate(verts), np.concatenate([f[keep], np.array(faces, dtype=f.dtype)])


def test_sliver_triangles_do_not_move_the_peak(sheet):
    v2, f2 = _split_near_end(sheet.vertices, sheet.faces)
    assert len(f2) > len(sheet.faces) + 1000
    lam = 0.1
    h = 0.01 * np.sin(2 * math.pi * v2[:, 0] / lam)
    folded = v2.copy()
    folded[:, 2] += h
    got = band_wavelength(v2, f2, folded, lam)
    assert got == pytest.approx(lam, rel=0.04)
    # the wavenumber ratio estimator is what slivers break (it divides by their areas)
    ratio = wavenumber_wavelength(v2, f2, folded)
    assert ratio is not None and abs(ratio / lam - 1) > 2 * abs(got / lam - 1)


def test_band_energy_is_a_log_symmetric_window(sheet):
    x = sheet.vertices
    lam, h = 0.1, 0.0125
    heights = 0.01 * np.sin(2 * math.pi * x[:, 0] / lam)
    k0 = 2 * math.pi / lam
    centres = np.array([k0 / 1.5, k0, 1.5 * k0])
    e = band_energy(x, sheet.faces, heights, centres, spacing=h)
    assert e[1] > 0 and e[0] < e[1] and e[2] < e[1]
    # each band weighs the sinusoid's discrete eigenvalue μ₀ by cosh^-16(½ ln μ₀/μ_c)
    mu = (4 / h ** 2) * np.sin(centres * h / 2) ** 2
    window = np.cosh(0.5 * np.log(mu[1] / mu)) ** -16.0
    # (the sinusoid is not exactly one mode of the bounded sheet: its neighbours share it)
    np.testing.assert_allclose(e / e[1], window, rtol=0.3)
    assert e[0] / e[1] < 0.5 and e[2] / e[1] < 0.5
    with pytest.raises(ValueError, match="wavenumbers"):
        band_energy(x, sheet.faces, heights, [0.0])
    with pytest.raises(ValueError, match="values"):
        band_energy(x, sheet.faces, heights[:-1], [k0])


def test_the_manifest_of_a_curved_mesh_without_uvs_reads_the_band_spectrum():
    from foldgen.analysis.variant import measure_material, measure_world
    from foldgen.surface.topology import mesh_edges

    cyl = cylinder(edge_length=0.015, radius=0.25, height=1.0)
    lam = 0.1
    folded = _displaced(cyl, 0.008 * np.sin(2 * math.pi * cyl.vertices[:, 2] / lam))
    edges = mesh_edges(cyl.faces)[0]
    rest = np.linalg.norm(cyl.vertices[edges[:, 0]] - cyl.vertices[edges[:, 1]], axis=1)
    m = measure_material(cyl.vertices, cyl.faces, folded, None, lam, rest, corner_uv=None)
    assert m["wavelength_method"] == "band_spectrum"
    assert m["wavelength"] == pytest.approx(lam, rel=0.04)
    assert abs(m["wavelength_error"]) < 0.04 and m["metrics_error"] is None
    w = measure_world(cyl.vertices, cyl.faces, folded, None, lam)
    assert w["wavelength_world"] == pytest.approx(lam, rel=0.04)
    assert w["wavelength_world_reason"] is None
    # with UVs the world frame is read by the band spectrum too, and its material reading
    # comes beside the UV chart's
    wuv = measure_world(cyl.vertices, cyl.faces, folded, None, lam, corner_uv=cyl.corner_uv)
    assert wuv["wavelength_world"] == pytest.approx(lam, rel=0.04)
    assert wuv["wavelength_bands"] == pytest.approx(lam, rel=0.04)
    assert wuv["wavelength_world_reason"] is None
    # a folded sheet shifted, not folded: no band, and the reason says so
    flat = measure_world(cyl.vertices, cyl.faces, cyl.vertices + 0.01, None, lam,
                         corner_uv=cyl.corner_uv)
    assert flat["wavelength_world"] is None and "no fold band" in flat["wavelength_world_reason"]
