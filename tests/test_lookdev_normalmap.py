"""Normal-map re-expression (MikkTSpace -> Mitsuba frame) on a hand-made LOD with a mirrored chart.

The helpers here build, without the bake stage, a flat LOD sheet with two UV charts (the right
one mirrored in u, as xatlas mirrors about half its charts), its MikkTSpace tangents, and a
tangent-space normal map and displacement map holding the analytic normals and heights of a
diagonal sinusoid; plus the matching high-res folded sheet. test_lookdev_compare.py uses them.
"""
from __future__ import annotations

import numpy as np
import pytest

from foldgen.bake.raster import dilate, rasterise
from foldgen.bake.tangents import decode_normals, encode_in_frames, pixel_frames, vertex_tangents
from foldgen.bake.synthetic import _grid_faces
from foldgen.errors import RenderError
from foldgen.render.normalmap import (decode_mitsuba, load_normal_map, mikk_to_mitsuba,
                                      mitsuba_frames)

WAVELENGTH = 0.125
AMPLITUDE = 0.008


def height(x, y):
    """Diagonal folds: the normal has x and y slopes, so a y flip on a chart shows."""
    return AMPLITUDE * np.sin(2 * np.pi * (x + y) / WAVELENGTH)


def height_normal(x, y):
    g = AMPLITUDE * 2 * np.pi / WAVELENGTH * np.cos(2 * np.pi * (x + y) / WAVELENGTH)
    n = np.stack([-g, -g, np.ones_like(g)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def folded_highres(n=121):
    t = np.linspace(-0.5, 0.5, n)
    x, y = np.meshgrid(t, t)
    v = np.stack([x.ravel(), y.ravel(), height(x, y).ravel()], axis=1)
    return v, np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1), _grid_faces(n, n)


def _chart_uv(x, y, mirrored):
    u = 0.99 - 0.96 * x if mirrored else 0.01 + 0.96 * (x + 0.5)
    return np.stack([u, 0.01 + 0.98 * (y + 0.5)], axis=-1)


def _uv_to_xy(uv, mirrored):
    x = np.where(mirrored, (0.99 - uv[..., 0]) / 0.96, (uv[..., 0] - 0.01) / 0.96 - 0.5)
    return x, (uv[..., 1] - 0.01) / 0.98 - 0.5


def synthetic_lod(cells=6, resolution=128, mirror=True):
    """Flat LOD in z = 0 over [-0.5, 0.5]^2, split at x = 0 into two charts.

    Returns a dict in render_comparison's ``lod`` format with array maps (row 0 at v = 0):
    ``vertices, faces, uv, tangents, normals, normal_map (MikkTSpace), displacement``.
    """
    half = cells // 2
    xs_left = np.linspace(-0.5, 0.0, half + 1)
    xs_right = np.linspace(0.0, 0.5, half + 1)
    ys = np.linspace(-0.5, 0.5, cells + 1)
    verts, uvs, faces = [], [], []
    offset = 0
    for xs, mirrored in ((xs_left, False), (xs_right, mirror)):
        x, y = np.meshgrid(xs, ys)
        verts.append(np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1))
        uvs.append(_chart_uv(x.ravel(), y.ravel(), mirrored))
        f = _grid_faces(len(ys), len(xs)) + offset
        faces.append(f)
        offset += x.size
    v = np.concatenate(verts)
    uv = np.concatenate(uvs)
    f = np.concatenate(faces).astype(np.int32)
    normals = np.tile([0.0, 0.0, 1.0], (len(v), 1))
    tangents = vertex_tangents(v, normals, uv, f)
    raster = rasterise(uv, f, resolution, band=1.5)
    filled = raster.filled
    h, w = filled.shape
    jj, ii = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    tex_uv = np.stack([(ii + 0.5) / w, (jj + 0.5) / h], axis=-1)[filled]
    face = raster.face[filled]
    mirrored = (tangents[f[face, 0], 3] < 0) if mirror else np.zeros(len(face), bool)
    x, y = _uv_to_xy(tex_uv, mirrored)
    vT, vB, vN = pixel_frames(normals, tangents, f, face, raster.bary[filled])
    coeff = encode_in_frames(height_normal(x, y), vT, vB, vN)
    nm = np.zeros((h, w, 3))
    nm[..., 2] = 1.0
    nm[filled] = coeff / np.linalg.norm(coeff, axis=1, keepdims=True)
    nm, _ = dilate(nm, filled, 8)
    disp = np.zeros((h, w))
    disp[filled] = height(x, y)
    disp, _ = dilate(disp, filled, 8)
    return {"vertices": v, "faces": f, "uv": uv, "tangents": tangents, "normals": normals,
            "normal_map": nm, "displacement": disp}


def test_synthetic_lod_has_a_mirrored_chart():
    lod = synthetic_lod()
    w = lod["tangents"][:, 3]
    right = lod["vertices"][:, 0] > 1e-9
    left = lod["vertices"][:, 0] < -1e-9
    assert np.all(w[left] == 1.0) and np.all(w[right] == -1.0)


def test_mikktspace_map_decodes_to_the_analytic_normals():
    """Sanity of the fixture: the MikkTSpace decode gives the sinusoid's normals."""
    lod = synthetic_lod(resolution=64)
    raster = rasterise(lod["uv"], lod["faces"], 64)
    cov = raster.covered
    vT, vB, vN = pixel_frames(lod["normals"], lod["tangents"], lod["faces"], raster.face[cov],
                              raster.bary[cov])
    world = decode_normals(lod["normal_map"][cov], vT, vB, vN)
    p = np.einsum("pk,pkj->pj", raster.bary[cov], lod["vertices"][lod["faces"][raster.face[cov]]])
    err = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", world, height_normal(p[:, 0], p[:, 1])), -1, 1)))
    assert err.max() < 1e-4  # degrees; arccos near 1 is the limit


@pytest.mark.parametrize("mirror", [False, True])
def test_reexpressed_map_decodes_in_mitsubas_frame_to_the_same_normals(mirror):
    lod = synthetic_lod(resolution=64, mirror=mirror)
    out = mikk_to_mitsuba(lod["normal_map"], lod["vertices"], lod["faces"], lod["uv"],
                          lod["normals"], lod["tangents"])
    assert out.shape == (64, 64, 3) and out.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(out, axis=2), 1.0, atol=1e-5)
    raster = rasterise(lod["uv"], lod["faces"], 64)
    cov = raster.covered
    face, bary = raster.face[cov], raster.bary[cov]
    s, t, n = mitsuba_frames(lod["vertices"], lod["normals"], lod["uv"], lod["faces"], face, bary)
    mitsuba_world = decode_mitsuba(out[cov].astype(np.float64), s, t, n)
    p = np.einsum("pk,pkj->pj", bary, lod["vertices"][lod["faces"][face]])
    truth = height_normal(p[:, 0], p[:, 1])
    err = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", mitsuba_world, truth), -1, 1)))
    assert err.max() < 0.01  # float32 storage
    # Read as it is, the MikkTSpace map is wrong in Mitsuba exactly on the mirrored chart.
    naive = decode_mitsuba(lod["normal_map"][cov], s, t, n)
    naive_err = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", naive, truth), -1, 1)))
    mirrored = lod["tangents"][lod["faces"][face, 0], 3] < 0
    if mirror:
        assert naive_err[mirrored].max() > 20.0
    assert naive_err[~mirrored].max() < 0.01


def test_load_normal_map_flips_files_to_row_0_at_v_0(tmp_path):
    from foldgen.bake.exr import write_exr, write_png

    nm = np.zeros((4, 5, 3))
    nm[..., 2] = 1.0
    nm[0, :, 0] = 0.6  # bottom row (v = 0) tilted towards +x
    nm[0, :, 2] = 0.8
    write_exr(tmp_path / "n.exr", {"R": nm[..., 0], "G": nm[..., 1], "B": nm[..., 2]})
    write_png(tmp_path / "n.png", 0.5 * (nm + 1.0), bits=16)
    for name in ("n.exr", "n.png"):
        back = load_normal_map(tmp_path / name)
        assert back.shape == (4, 5, 3)
        np.testing.assert_allclose(back, nm, atol=2e-5)


def test_load_normal_map_missing_file_names_it(tmp_path):
    with pytest.raises(RenderError, match="nope.exr"):
        load_normal_map(tmp_path / "nope.exr")


def test_shape_mismatch_is_refused():
    lod = synthetic_lod(resolution=32)
    with pytest.raises(RenderError, match="tangents"):
        mikk_to_mitsuba(lod["normal_map"], lod["vertices"], lod["faces"], lod["uv"],
                        lod["normals"], lod["tangents"][:, :3])
