"""Fidelity of the bake on synthetic folded surfaces (the issue's acceptance figures).

(i) displaced LOD vs high-res, RMS <= 1 % of the bounding-box diagonal, for the scalar and the
vector map, and well below the bare LOD's own error; (ii) normal map decoded in the GLB's frames:
median <= 2 deg, 95th percentile <= 8 deg; (iii) rays missing <= 0.5 % of covered texels.
"""
import numpy as np
import pytest

import foldgen  # noqa: F401
from foldgen.bake import bake
from foldgen.bake.fidelity import displacement_fidelity, normal_fidelity
from tests.helpers.synthetic import folded_sheet, folded_torus


@pytest.fixture(scope="module")
def sheet(tmp_path_factory):
    folded, base, faces, corner_uv = folded_sheet(160)  # 50k triangles
    out = tmp_path_factory.mktemp("sheet")
    res = bake(folded, faces, out_dir=out, lod_faces=2000, resolution=512, padding=4)
    return folded, faces, res


@pytest.fixture(scope="module")
def torus(tmp_path_factory):
    v, f = folded_torus()  # 51k triangles, closed
    out = tmp_path_factory.mktemp("torus")
    return v, f, bake(v, f, out_dir=out, lod_faces=2000, resolution=512, padding=4)


@pytest.mark.parametrize("case", ["sheet", "torus"])
def test_displacement_maps_reproduce_the_high_res_surface(case, request):
    v, f, res = request.getfixturevalue(case)
    bare = displacement_fidelity(res, v, f, kind="none", level=4)
    for kind in ("scalar", "vector"):
        fid = displacement_fidelity(res, v, f, kind=kind, level=4)
        assert fid["relative"] <= 0.01, (kind, fid)
        # The map must do real work: the undisplaced LOD is several times further off.
        assert fid["rms"] <= 0.35 * bare["rms"], (kind, fid, bare)
        assert fid["miss_to_hi"] <= 0.02 and fid["miss_from_hi"] <= 0.03, fid


@pytest.mark.parametrize("case", ["sheet", "torus"])
def test_normal_map_in_glb_frames_matches_high_res_normals(case, request):
    v, f, res = request.getfixturevalue(case)
    fid = normal_fidelity(res, v, f, samples=100_000, source="glb")
    assert fid["median_deg"] <= 2.0 and fid["p95_deg"] <= 8.0, fid
    assert fid["miss"] <= 0.005, fid


@pytest.mark.parametrize("case", ["sheet", "torus"])
def test_few_rays_miss(case, request):
    _, _, res = request.getfixturevalue(case)
    assert res.covered_texels > 0.1 * 512 * 512
    assert res.miss_fraction <= 0.005, (res.missed_texels, res.covered_texels)


def test_flipped_handedness_is_detected(sheet, tmp_path):
    """Decoding with the bitangent sign negated gives large errors: (ii) is a real check."""
    from foldgen.bake.export import write_glb
    from foldgen.bake.fidelity import read_glb

    v, f, res = sheet
    glb = read_glb(res.paths["lod_glb"])
    tan = glb["TANGENT"].copy()
    tan[:, 3] *= -1
    bad = tmp_path / "bad.glb"
    uv = glb["TEXCOORD_0"].copy()
    uv[:, 1] = 1 - uv[:, 1]
    write_glb(bad, glb["POSITION"], glb["NORMAL"], tan, uv, glb["indices"], glb["normal_image"])
    clone = type(res)(**{**res.__dict__, "paths": {**res.paths, "lod_glb": bad}})
    fid = normal_fidelity(clone, v, f, samples=50_000, source="glb")
    assert fid["p95_deg"] > 8.0, fid


def test_base_lod_keeps_the_primitive_uvs(tmp_path):
    folded, base, faces, corner_uv = folded_sheet(90)
    res = bake(folded, faces, base_vertices=base, base_corner_uv=corner_uv, lod="base",
               resolution=256, padding=4, out_dir=tmp_path, formats=("glb",))
    # The split vertices carry exactly the given corner UVs.
    np.testing.assert_allclose(res.split_uv[res.split_faces], corner_uv)
    assert len(res.lod_faces) == len(faces)
    fid = displacement_fidelity(res, folded, faces, kind="scalar", level=2)
    bare = displacement_fidelity(res, folded, faces, kind="none", level=2)
    assert fid["relative"] <= 0.01 and fid["rms"] <= 0.35 * bare["rms"], (fid, bare)
    assert res.miss_fraction <= 0.005


@pytest.mark.slow
def test_benchmark_sized_bake_fidelity(tmp_path):
    folded, _, faces, _ = folded_sheet(500)  # 500k triangles
    res = bake(folded, faces, out_dir=tmp_path, lod_faces=5000, resolution=2048, padding=8)
    assert res.miss_fraction <= 0.005
    for kind in ("scalar", "vector"):
        assert displacement_fidelity(res, folded, faces, kind=kind, level=4)["relative"] <= 0.01
    fid = normal_fidelity(res, folded, faces, source="glb")
    assert fid["median_deg"] <= 2.0 and fid["p95_deg"] <= 8.0, fid
