"""Bake fidelity on the solver's own folds (the tarp and the scrunchie), not synthetic ones.

Issue figures: the LOD displaced by its map reproduces the high-res surface within 1 % of the
bounding-box diagonal (RMS), scalar and vector maps; the normal map decoded in the GLB's
tangent frames is within 2° (median) and 8° (95th percentile) of the high-res normal; at most
0.5 % of covered texels miss.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from foldgen.bake import bake
from foldgen.bake.fidelity import displacement_fidelity, normal_fidelity
from foldgen.pipeline import run_variant
from foldgen.recipe import expand_variants, load_recipe

ROOT = Path(__file__).resolve().parent.parent

CASES = {
    # (overrides, LOD face ratio, map resolution). Reduced so the default suite stays fast.
    "tarp": (["surface.edge_length=0.02", "folds.wavelength=0.16"], 25, 512),
    # The full scrunchie (self-contact keeps its packed gathers apart): gathers of λ = 0.06 m
    # round a 1.9 m ring. Its LOD is 10× lighter, not 25×: at 25× (754 faces) a LOD edge is as
    # long as a gather, whose walls then stand along the LOD normal where no height field can
    # follow them (RMS 1.15 % of the diagonal, normal p95 32°). Its maps are 1024²: at 512² the
    # atlas covers 50k texels, too few for the gathers' walls (scalar map RMS 0.93 %, worse than
    # the bare LOD's 0.70 %; normal p95 23°); at 1024² 0.64 % against 0.70 %, p95 5.3°.
    "scrunchie": ([], 10, 1024),
}


def _solved(name, overrides, tmp_path):
    recipe = load_recipe(ROOT / "recipes" / f"{name}.toml",
                         list(overrides) + ["bake.enabled=false", "render.enabled=false"])
    result = run_variant(expand_variants(recipe)[0], tmp_path / "out", progress=False)
    from foldgen.surface.io import load_mesh

    folded, _ = load_mesh(result.folder / "folded.ply", repair=False)
    return folded


@pytest.mark.parametrize("name", ["tarp", pytest.param("scrunchie", marks=pytest.mark.slow)])
def test_bake_of_solver_folds_meets_the_fidelity_figures(name, tmp_path):
    overrides, ratio, resolution = CASES[name]
    folded = _solved(name, overrides, tmp_path)
    # A LOD much lighter than the high-res, as a distant LOD is: then the maps carry the folds.
    result = bake(folded.vertices, folded.faces, lod_faces=max(200, len(folded.faces) // ratio),
                  resolution=resolution, padding=4,
                  out_dir=tmp_path / "bake", formats=("glb",))
    assert result.missed_texels <= 0.005 * result.covered_texels
    for kind in ("scalar", "vector"):
        fid = displacement_fidelity(result, folded.vertices, folded.faces, kind=kind)
        assert fid["relative"] <= 0.01, (kind, fid)
    bare = displacement_fidelity(result, folded.vertices, folded.faces, kind="none")
    scalar = displacement_fidelity(result, folded.vertices, folded.faces, kind="scalar")
    assert scalar["rms"] < bare["rms"]                   # the map adds what the LOD lacks
    nf = normal_fidelity(result, folded.vertices, folded.faces, samples=50_000)
    assert nf["median_deg"] <= 2.0 and nf["p95_deg"] <= 8.0, nf
