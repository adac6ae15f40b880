"""Bad recipes: every problem reported at once, one plain-words line each.

Each case writes TOML strings into tmp_path and asserts the exact problem lines; ``{d}`` stands
for the case's folder (resolved paths appear in 'file not found' lines).
"""
from __future__ import annotations

import pytest

from foldgen.errors import FoldgenError, RecipeError
from foldgen.recipe import load_recipe

GRID = 'surface = {primitive = "grid"}\n'
PRIMS = ("'grid', 'disk', 'annulus', 'cylinder', 'torus', 'sphere', 'capsule' or 'box'")
FIELDS = '"uniform", "gradient", "bands", "spots", "noise", "radial", "image", "stroke"'

# name: (files {relative path: text}, expected lines); the recipe is always r.toml.
CASES = {
    "misspelled top-level key": (
        {"r.toml": 'surfac = {primitive = "grid"}\n'},
        ["  missing key 'surface': the base surface ([surface] table)",
         "  unknown key 'surfac' (value {primitive = 'grid'}); did you mean 'surface'?"]),
    "two stray keys at once": (
        {"r.toml": '[surface]\nprimitive = "grid"\nsizee = [1, 1]\nedge_lenght = 0.02\n'},
        ["  unknown key 'surface.sizee' (value [1, 1]); did you mean 'surface.size'?",
         "  unknown key 'surface.edge_lenght' (value 0.02); did you mean "
         "'surface.edge_length'?"]),
    "stray key with nothing close": (
        {"r.toml": GRID + '[render]\nzzz = 1\n'},
        ["  unknown key 'render.zzz' (value 1)"]),
    "wrong type": (
        {"r.toml": GRID + 'seed = "one"\n'},
        ["  seed = 'one': wrong type (a string); expected an integer"]),
    "boolean for a number": (
        {"r.toml": GRID + '[[expansion]]\nfactor = true\n'},
        ["  expansion[0].factor = true: wrong type (a boolean); expected a number"]),
    "out-of-range factor in the second layer": (
        {"r.toml": GRID + '[[expansion]]\nfactor = 1.2\n[[expansion]]\nfactor = 0\n'},
        ["  expansion[1].factor = 0: too small; expected a number > 0"]),
    "negative wavelength": (
        {"r.toml": GRID + '[folds]\nwavelength = -0.05\n'},
        ["  folds.wavelength = -0.05: out of range; expected a number > 0"]),
    "not a finite number": (
        {"r.toml": GRID + '[solver]\ntolerance = nan\n'},
        ["  solver.tolerance = nan: not a finite number; expected a finite number"]),
    "unknown primitive name": (
        {"r.toml": '[surface]\nprimitive = "sphre"\n'},
        [f"  surface.primitive = 'sphre': not an allowed value; expected one of {PRIMS}; "
         "did you mean 'sphere'?"]),
    "missing surface": (
        {"r.toml": 'seed = 1\n'},
        ["  missing key 'surface': the base surface ([surface] table)"]),
    "surface with neither primitive nor file": (
        {"r.toml": '[surface]\nedge_length = 0.01\n'},
        ["  missing key 'surface.primitive': the base surface needs primitive = \"grid\" (or "
         "another primitive) or file = \"mesh.obj\""]),
    "both primitive and file": (
        {"r.toml": '[surface]\nprimitive = "grid"\nfile = "m.obj"\n', "m.obj": "v 0 0 0\n"},
        ["  surface.file = '{d}/m.obj': given together with primitive = 'grid'; expected "
         "exactly one of 'primitive' and 'file'"]),
    "missing mesh file": (
        {"r.toml": '[surface]\nfile = "meshes/nope.obj"\n'},
        ["  surface.file = 'meshes/nope.obj': file not found (resolved to "
         "{d}/meshes/nope.obj)"]),
    "missing image file": (
        {"r.toml": GRID + '[[expansion]]\nmagnitude = {type = "image", file = "paint.png"}\n'},
        ["  expansion[0].magnitude.file = 'paint.png': file not found (resolved to "
         "{d}/paint.png)"]),
    "missing files in a mask selection and a direction map": (
        {"r.toml": GRID + '[[expansion]]\ndirection = {map = "dir.png"}\n'
                          'mask = {image = {file = "m.png"}}\n'},
        ["  expansion[0].direction.map = 'dir.png': file not found (resolved to {d}/dir.png)",
         "  expansion[0].mask.image.file = 'm.png': file not found (resolved to {d}/m.png)"]),
    "bad extends path": (
        {"r.toml": 'extends = "missing.toml"\n'},
        ["  extends = 'missing.toml': file not found (resolved to {d}/missing.toml)"]),
    "extends cycle": (
        {"r.toml": 'extends = "b.toml"\n', "b.toml": 'extends = "r.toml"\n'},
        ["  extends cycle: r.toml -> b.toml -> r.toml"]),
    "TOML syntax error": (
        {"r.toml": GRID + '[folds]\nwavelength = = 0.03\n'},
        ["  TOML syntax error at line 3, column 14: Invalid value"]),
    "ellipse without factors": (
        {"r.toml": GRID + '[[expansion]]\ntype = "ellipse"\n'},
        ["  missing key 'expansion[0].factors': ellipse layers need factors = [s1, s2] (along "
         "and across direction)"]),
    "factors without ellipse": (
        {"r.toml": GRID + '[[expansion]]\nfactors = [1.5, 1.1]\n'},
        ["  expansion[0].factors = [1.5, 1.1]: is only used by type 'ellipse' (this layer is "
         "'unidirectional'); expected type = \"ellipse\" or no 'factors'"]),
    "axis constraint without axis": (
        {"r.toml": GRID + '[[constraint]]\ntype = "axis"\nselect = {group = "left"}\n'},
        ["  missing key 'constraint[0].axis': type 'axis' constraints need axis = [x, y, z]"]),
    "plane constraint without normal": (
        {"r.toml": GRID + '[[constraint]]\ntype = "plane"\nselect = {boundary = true}\n'},
        ["  missing key 'constraint[0].normal': type 'plane' constraints need normal = "
         "[x, y, z]"]),
    "unknown selection key": (
        {"r.toml": GRID + '[[constraint]]\nselect = {grop = "left"}\n'},
        ["  unknown key 'constraint[0].select.grop' (value 'left'); did you mean "
         "'constraint[0].select.group'?",
         "  constraint[0].select = {grop = 'left'}: has no selection key; expected exactly one "
         "of group, groups, boundary, box, sphere, halfspace, image"]),
    "two direction keys": (
        {"r.toml": GRID + '[[expansion]]\ndirection = {uv_angle = 0, vector = [1, 0, 0]}\n'},
        ["  expansion[0].direction = {uv_angle = 0, vector = [1, 0, 0]}: has 2 direction keys "
         "(uv_angle, vector); expected exactly one of uv_angle, vector, around, along, radial, "
         "map, follow_stroke"]),
    "unknown scalar field type": (
        {"r.toml": GRID + '[[expansion]]\nmagnitude = {type = "gradiant"}\n'},
        [f"  expansion[0].magnitude.type = 'gradiant': unknown scalar field type; expected one "
         f"of {FIELDS}; did you mean 'gradient'?"]),
    "field table without type": (
        {"r.toml": GRID + '[folds]\nregularity = {value = 0.1}\n'},
        [f"  missing key 'folds.regularity.type': a scalar field table needs its kind: one of "
         f"{FIELDS}"]),
    "missing required key of a field": (
        {"r.toml": GRID + '[[expansion]]\nmagnitude = {type = "noise"}\n'},
        ["  missing key 'expansion[0].magnitude.scale': feature size"]),
    "annulus inner radius not below radius": (
        {"r.toml": '[surface]\nprimitive = "annulus"\nradius = 0.3\ninner_radius = 0.4\n'},
        ["  surface.inner_radius = 0.4: is not below radius 0.3; expected 0 < inner_radius < "
         "radius"]),
    "collider missing its own key, and a key of another type": (
        {"r.toml": GRID + '[[collider]]\ntype = "sphere"\n[[collider]]\ntype = "plane"\n'
                          'radius = 0.2\n'},
        ["  missing key 'collider[0].radius': sphere radius",
         "  unknown key 'collider[1].radius' (value 0.2): not used by type 'plane'; that type "
         "takes type, margin, friction, point, normal"]),
    "vector of the wrong length": (
        {"r.toml": GRID + '[forces]\ngravity = [0, -9.8]\n'},
        ["  forces.gravity = [0, -9.8]: has 2 numbers; expected a list of 3 numbers [x, y, z]"]),
    "array of tables written as a table": (
        {"r.toml": GRID + '[expansion]\nfactor = 2\n'},
        ["  expansion = {factor = 2}: wrong type (a table); expected an array of tables "
         "([[...]] entries)"]),
    "zip of unequal lengths": (
        {"r.toml": GRID + '[variants]\nseed = [0, 1]\n"folds.wavelength" = [0.03, 0.04, 0.05]\n'
                          'zip = [["seed", "folds.wavelength"]]\n'},
        ["  variants.zip[0] = ['seed', 'folds.wavelength']: lists of unequal lengths (seed: 2, "
         "folds.wavelength: 3); expected lists of equal length"]),
    "variants key path that does not exist": (
        {"r.toml": GRID + '[variants]\n"folds.wavelenght" = [0.03, 0.05]\n'},
        ["  variants.\"folds.wavelenght\" = [0.03, 0.05]: unknown key path 'folds.wavelenght'; "
         "did you mean 'folds.wavelength'?"]),
    "variants value that is not a list": (
        {"r.toml": GRID + '[variants]\nseed = 3\n'},
        ["  variants.seed = 3: is not a list; expected a non-empty list of values, one per "
         "variant"]),
    "bad value inside variants": (
        {"r.toml": GRID + '[variants]\n"folds.wavelength" = [0.03, -1]\n'},
        ["  folds.wavelength = -1: out of range; expected a number > 0 (variant "
         "folds.wavelength = -1)"]),
    "bad literal inside a list": (
        {"r.toml": GRID + '[bake]\nformats = ["ply", "fbx"]\n'},
        ["  bake.formats[1] = 'fbx': not an allowed value; expected one of 'ply', 'obj', "
         "'glb' or 'usd'"]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_recipe_lines(tmp_path, case):
    files, expected = CASES[case]
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    with pytest.raises(RecipeError) as info:
        load_recipe(tmp_path / "r.toml")
    error = info.value
    assert isinstance(error, FoldgenError) and error.exit_status == 2
    assert str(error).splitlines()[0] == f"recipe {tmp_path / 'r.toml'}:"
    assert error.problems == [line.replace("{d}", str(tmp_path)) for line in expected]
    assert str(error).splitlines()[1:] == error.problems


def test_messages_use_plain_words(tmp_path):
    """Every line of every case is ours: no 'Input should be', no pydantic type names."""
    lines = []
    for index, (files, _) in enumerate(CASES.values()):
        folder = tmp_path / str(index)
        for name, text in files.items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_text(text)
        with pytest.raises(RecipeError) as info:
            load_recipe(folder / "r.toml")
        lines += info.value.problems
    for word in ("Input should", "pydantic", "Extra inputs", "Field required", "validation",
                 "union_tag", "model_type"):
        assert not [line for line in lines if word in line], word


def test_many_problems_in_one_recipe_all_reported(tmp_path):
    path = tmp_path / "r.toml"
    path.write_text('[surface]\nprimitive = "grid"\nsizee = 1\n[[expansion]]\nfactor = -1\n'
                    '[[expansion]]\ntype = "ellipse"\n[folds]\nside = "outt"\n'
                    '[render]\nspp = 0\n')
    with pytest.raises(RecipeError) as info:
        load_recipe(path)
    assert info.value.problems == [
        "  unknown key 'surface.sizee' (value 1); did you mean 'surface.size'?",
        "  expansion[0].factor = -1: too small; expected a number > 0",
        "  missing key 'expansion[1].factors': ellipse layers need factors = [s1, s2] (along "
        "and across direction)",
        "  folds.side = 'outt': not an allowed value; expected one of 'random', 'out' or 'in'; "
        "did you mean 'out'?",
        "  render.spp = 0: too small; expected an integer >= 1",
    ]
