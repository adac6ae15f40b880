"""Normal-map re-expression (MikkTSpace -> Mitsuba frame) on a hand-made LOD with a mirrored chart
(tests/helpers/lod_sheet.py builds it)."""
from __future__ import annotations

import numpy as np
import pytest

from foldgen.bake.raster import rasterise
from foldgen.bake.tangents import decode_normals, pixel_frames
from foldgen.errors import RenderError
from foldgen.render.normalmap import (decode_mitsuba, load_normal_map, mikk_to_mitsuba,
                                      mitsuba_frames)
from tests.helpers.lod_sheet import height_normal, synthetic_lod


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
