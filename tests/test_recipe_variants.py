"""Variants: product of lists, zip groups, content ids."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from foldgen.errors import RecipeError
from foldgen.recipe import expand_variants, load_recipe, variant_id

GRID = '[surface]\nprimitive = "grid"\n'
IMAGE_LAYER = '[[expansion]]\nmagnitude = {type = "image", file = "tex/paint.png"}\n'


def tiny_png(grey: int = 0) -> bytes:
    """A valid 1 x 1 8-bit grey PNG (the loader reads image headers)."""
    import struct
    import zlib

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(bytes([0, grey]))) + chunk(b"IEND", b""))


def write_set(folder: Path, recipe_text: str) -> Path:
    (folder / "tex").mkdir(parents=True, exist_ok=True)
    (folder / "tex" / "paint.png").write_bytes(tiny_png(0))
    (folder / "r.toml").write_text(recipe_text)
    return folder / "r.toml"


PRODUCT = GRID + IMAGE_LAYER + ('[variants]\n"folds.wavelength" = [0.03, 0.05]\n'
                                'seed = [0, 1, 2]\n')


def test_product_of_two_by_three(tmp_path):
    variants = expand_variants(load_recipe(write_set(tmp_path, PRODUCT)))
    assert [v.params for v in variants] == [
        {"folds.wavelength": w, "seed": s} for w in (0.03, 0.05) for s in (0, 1, 2)]
    assert len({v.id for v in variants}) == 6
    assert all(len(v.id) == 10 and int(v.id, 16) >= 0 for v in variants)
    for v in variants:
        assert v.recipe.data["folds"]["wavelength"] == v.params["folds.wavelength"]
        assert v.recipe.data["seed"] == v.params["seed"]
        assert v.recipe.data["variants"] == {}
        assert v.recipe.name == "r"
        assert v.recipe.files == {"expansion[0].magnitude.file": tmp_path / "tex/paint.png"}


def test_same_input_same_ids_and_moving_the_folder_keeps_them(tmp_path):
    first = [v.id for v in expand_variants(load_recipe(write_set(tmp_path / "a", PRODUCT)))]
    again = [v.id for v in expand_variants(load_recipe(tmp_path / "a" / "r.toml"))]
    shutil.copytree(tmp_path / "a", tmp_path / "moved" / "deeper")
    moved = [v.id for v in expand_variants(load_recipe(tmp_path / "moved/deeper/r.toml"))]
    assert first == again == moved


def test_input_file_bytes_change_the_id(tmp_path):
    path = write_set(tmp_path, PRODUCT)
    before = [v.id for v in expand_variants(load_recipe(path))]
    (tmp_path / "tex" / "paint.png").write_bytes(tiny_png(200))
    after = [v.id for v in expand_variants(load_recipe(path))]
    assert all(a != b for a, b in zip(before, after))


def test_id_ignores_name_and_description_but_not_values(tmp_path):
    base = variant_id(load_recipe(write_set(tmp_path / "a", GRID)))
    renamed = variant_id(load_recipe(write_set(tmp_path / "b", 'name = "other"\n'
                                                'description = "words"\n' + GRID)))
    changed = variant_id(load_recipe(write_set(tmp_path / "c", "seed = 1\n" + GRID)))
    written_differently = variant_id(load_recipe(write_set(
        tmp_path / "d", '[surface]\nprimitive = "grid"\nedge_length = 2e-2\n[folds]\n'
                        'wavelength = 0.05\n')))
    assert base == renamed == written_differently
    assert base != changed


def test_no_variants_gives_one_variant(tmp_path):
    recipe = load_recipe(write_set(tmp_path, GRID))
    (variant,) = expand_variants(recipe)
    assert variant.params == {} and variant.recipe is recipe
    assert variant.id == variant_id(recipe)


def test_variant_equals_the_recipe_written_out(tmp_path):
    """A variant's id is the id of the plain recipe with that value written in."""
    varied = expand_variants(load_recipe(write_set(
        tmp_path / "a", GRID + '[variants]\n"folds.side" = ["in", "out"]\n')))
    plain = load_recipe(write_set(tmp_path / "b", GRID + '[folds]\nside = "out"\n'))
    assert varied[1].id == variant_id(plain)


def test_zip_groups_vary_together(tmp_path):
    text = GRID + ('[[expansion]]\nfactor = 1.5\n[variants]\nseed = [0, 1]\n'
                   '"expansion[0].factor" = [1.2, 1.4, 1.6]\n"folds.wavelength" = [0.02, 0.03, '
                   '0.04]\nzip = [["expansion[0].factor", "folds.wavelength"]]\n')
    variants = expand_variants(load_recipe(write_set(tmp_path, text)))
    assert [(v.params["seed"], v.params["expansion[0].factor"], v.params["folds.wavelength"])
            for v in variants] == [(s, f, w) for s in (0, 1)
                                   for f, w in ((1.2, 0.02), (1.4, 0.03), (1.6, 0.04))]
    assert [v.recipe.data["expansion"][0]["factor"] for v in variants[:3]] == [1.2, 1.4, 1.6]
    assert len({v.id for v in variants}) == 6


def test_nested_variant_tables_and_keys_only_in_variants(tmp_path):
    text = ('[variants.surface]\nprimitive = ["grid", "disk"]\n'
            '[variants.folds]\nwavelength = [0.02]\n')
    recipe = load_recipe(write_set(tmp_path, text))
    assert recipe.data["surface"]["primitive"] == "grid"       # first value stands in
    variants = expand_variants(recipe)
    assert [v.recipe.data["surface"]["primitive"] for v in variants] == ["grid", "disk"]
    assert [v.params for v in variants] == [
        {"surface.primitive": p, "folds.wavelength": 0.02} for p in ("grid", "disk")]


def test_variant_file_values_resolve_relative_to_the_recipe(tmp_path):
    path = write_set(tmp_path, GRID + '[[expansion]]\n[variants]\n"expansion[0].magnitude" = '
                     '[0.5, {type = "image", file = "tex/paint.png"}]\n')
    variants = expand_variants(load_recipe(path))
    assert variants[0].recipe.files == {}
    assert variants[1].recipe.files == {"expansion[0].magnitude.file":
                                        tmp_path / "tex" / "paint.png"}
    assert variants[0].id != variants[1].id


def test_bad_combination_is_reported_at_load_with_its_variant(tmp_path):
    text = ('[surface]\nprimitive = "annulus"\nradius = 0.5\n'
            '[variants]\n"surface.inner_radius" = [0.2, 0.6]\n')
    with pytest.raises(RecipeError) as info:
        load_recipe(write_set(tmp_path, text))
    assert info.value.problems == [
        "  surface.inner_radius = 0.6: is not below radius 0.5; expected 0 < inner_radius < "
        "radius (variant surface.inner_radius = 0.6)"]


def test_overrides_apply_to_every_variant(tmp_path):
    recipe = load_recipe(write_set(tmp_path, PRODUCT), ["solver.tolerance=1e-4"])
    assert {v.recipe.data["solver"]["tolerance"] for v in expand_variants(recipe)} == {1e-4}
