"""Loading valid recipes: defaults, every section, extends, --set overrides, file paths."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from pydantic import ValidationError

from foldgen.errors import RecipeError
from foldgen.recipe import Recipe, load_recipe

DATA = Path(__file__).parent / "data" / "recipes"
RECIPES = Path(__file__).parents[1] / "recipes"
GRID = '[surface]\nprimitive = "grid"\n'


def tiny_png(grey: int = 0) -> bytes:
    """A valid 1 x 1 8-bit grey PNG (the loader reads image headers)."""
    import struct
    import zlib

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(bytes([0, grey]))) + chunk(b"IEND", b""))


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def load_text(tmp_path: Path, text: str, overrides=(), **kw) -> Recipe:
    return load_recipe(write(tmp_path, "r.toml", text), overrides, **kw)


def test_minimal_recipe_fills_spec_defaults(tmp_path):
    recipe = load_text(tmp_path, GRID)
    data = recipe.data
    assert recipe.path == tmp_path / "r.toml" and recipe.path.is_absolute()
    assert recipe.base_dir == tmp_path
    assert recipe.name == data["name"] == "r"
    assert recipe.sources == (tmp_path / "r.toml",)
    assert recipe.files == {}
    assert data["seed"] == 0 and data["description"] == ""
    assert "extends" not in data
    assert data["surface"]["edge_length"] == 0.02 and data["surface"]["size"] == [1.0, 1.0]
    assert data["surface"]["repair"] is True and data["surface"]["capped"] is False
    assert data["expansion"] == [] and data["constraint"] == [] and data["collider"] == []
    assert data["folds"]["wavelength"] == 0.05      # a float stays a float (uniform field)
    assert data["folds"]["regularity"] == 0.05 and data["folds"]["side"] == "random"
    assert data["forces"] == {"gravity": [0.0, 0.0, 0.0], "density": 0.2,
                              "load": [0.0, 0.0, 0.0]}
    assert data["solver"]["stages"] == "auto" and data["solver"]["max_iterations"] == 20000
    assert data["solver"]["method"] == "fire" and data["solver"]["backend"] == "numba"
    assert data["remesh"]["split_ratio"] == 1.5 and data["remesh"]["edges_per_wavelength"] == 8
    assert data["bake"]["formats"] == ["ply", "glb"] and data["bake"]["max_distance"] == "auto"
    assert data["render"]["resolution"] == [512, 512] and data["render"]["scene"] == "studio"
    assert data["render"]["variants"] == ["cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb"]
    assert data["variants"] == {}


def test_model_is_frozen(tmp_path):
    recipe = load_text(tmp_path, GRID)
    with pytest.raises(ValidationError):
        recipe.model.surface.edge_length = 1.0
    assert recipe.model.surface.primitive == "grid"


@pytest.mark.parametrize("primitive", ["grid", "disk", "annulus", "cylinder", "torus", "sphere",
                                       "capsule", "box"])
def test_every_primitive(tmp_path, primitive):
    recipe = load_text(tmp_path, f'[surface]\nprimitive = "{primitive}"\n')
    assert recipe.data["surface"]["primitive"] == primitive


LAYER_SNIPPETS = {
    "isotropic": ('[[expansion]]\ntype = "isotropic"\nfactor = 1.2\n', "factor", 1.2),
    "ellipse": ('[[expansion]]\ntype = "ellipse"\nfactors = [1.5, 0.9]\nangle = 30\n',
                "factors", [1.5, 0.9]),
    "gradient": ('[[expansion]]\nmagnitude = {type = "gradient", start = [0, 0], end = [1, 0], '
                 'from = 0.2}\n', "magnitude", {"type": "gradient", "scale_by": 1.0, "add": 0.0,
                                                "start": [0.0, 0.0], "end": [1.0, 0.0],
                                                "space": "uv", "from": 0.2, "to": 1.0}),
    "bands": ('[[expansion]]\nmagnitude = {type = "bands", axis = "v", period = 0.2, '
              'width = 0.05}\n', "magnitude", None),
    "spots": ('[[expansion]]\nmagnitude = {type = "spots", count = 5, radius = 0.1}\n',
              "magnitude", None),
    "noise": ('[[expansion]]\nmagnitude = {type = "noise", scale = 0.3}\n', "magnitude", None),
    "radial": ('[[expansion]]\nmagnitude = {type = "radial", center = [0.5, 0.5], '
               'radius = 0.4}\n', "magnitude", None),
    "stroke": ('[[expansion]]\nmagnitude = {type = "stroke", points = [[0, 0], [1, 1]], '
               'radius = 0.05}\ndirection = {follow_stroke = true}\n', "direction",
               {"follow_stroke": True}),
    "vector": ('[[expansion]]\ndirection = {vector = [1, 0, 0]}\n', "direction",
               {"vector": [1.0, 0.0, 0.0]}),
    "around": ('[[expansion]]\ndirection = {around = [0, 0, 1], center = [0, 0, 1]}\n',
               "direction", {"around": [0.0, 0.0, 1.0], "center": [0.0, 0.0, 1.0]}),
    "along": ('[[expansion]]\ndirection = {along = [0, 0, 1]}\n', "direction", None),
    "radial_dir": ('[[expansion]]\ndirection = {radial = [0, 0, 1]}\n', "direction", None),
    "mask_field": ('[[expansion]]\nmask = 0.5\n', "mask", 0.5),
    "mask_uniform": ('[[expansion]]\nmask = {type = "uniform", value = 0.5}\n', "mask",
                     {"type": "uniform", "scale_by": 1.0, "add": 0.0, "value": 0.5}),
    "mask_sel": ('[[expansion]]\nmask = {sphere = {center = [0, 0, 0], radius = 0.2}, '
                 'invert = true}\n', "mask", {"sphere": {"center": [0.0, 0.0, 0.0],
                                                         "radius": 0.2}, "invert": True}),
}


@pytest.mark.parametrize("case", sorted(LAYER_SNIPPETS))
def test_expansion_layers_fields_and_directions(tmp_path, case):
    snippet, key, expected = LAYER_SNIPPETS[case]
    layer = load_text(tmp_path, GRID + snippet).data["expansion"][0]
    if expected is not None:
        assert layer[key] == expected
    assert layer["samples"] == 5 and layer["name"] == ""


def test_layer_defaults_and_space_inference(tmp_path):
    text = GRID + ('[[expansion]]\n'
                   '[[expansion]]\nmagnitude = {type = "gradient", start = [0, 0, 0], '
                   'end = [0, 0, 1]}\n'
                   '[[expansion]]\nmagnitude = {type = "bands", axis = [1, 0, 0], period = 1, '
                   'width = 0.5}\n')
    layers = load_text(tmp_path, text).data["expansion"]
    assert layers[0]["type"] == "unidirectional" and layers[0]["factor"] == 1.5
    assert layers[0]["direction"] == {"uv_angle": 0.0}
    assert layers[0]["magnitude"] == 1.0 and "mask" not in layers[0]
    assert layers[1]["magnitude"]["space"] == "world"
    assert layers[2]["magnitude"]["space"] == "world"


def test_constraints_colliders_and_stage_tables(tmp_path):
    # A closed tetrahedron (mesh colliders are refused unless closed).
    write(tmp_path, "meshes/obstacle.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
          "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n")
    write(tmp_path, "scenes/look.xml", '<scene version="3.0.0"><sensor type="perspective"/></scene>')
    text = GRID + """
[[constraint]]
select = {group = "left"}
[[constraint]]
type = "axis"
axis = [0, 0, 1]
select = {box = {min = [-1, -1, -1], max = [0, 1, 1]}}
[[constraint]]
type = "plane"
normal = [0, 1, 0]
select = {halfspace = {point = [0, 0, 0], normal = [1, 0, 0]}}
[[constraint]]
type = "rigid"
select = {groups = ["top", "bottom"]}
[[collider]]
type = "plane"
[[collider]]
type = "sphere"
radius = 0.3
[[collider]]
type = "box"
size = [1, 1, 1]
[[collider]]
type = "capsule"
start = [0, 0, 0]
end = [0, 0, 1]
radius = 0.1
[[collider]]
type = "torus"
major_radius = 0.5
minor_radius = 0.1
[[collider]]
type = "mesh"
file = "meshes/obstacle.obj"
[forces]
gravity = [0, 0, -9.81]
[solver]
stages = 4
plasticity = 0.3
[remesh]
enabled = false
[bake]
lod_faces = [5000, 1000]
max_distance = 0.01
formats = ["obj"]
[render]
scene = "scenes/look.xml"
resolution = [256, 128]
"""
    recipe = load_text(tmp_path, text)
    data = recipe.data
    assert [c["type"] for c in data["constraint"]] == ["pin", "axis", "plane", "rigid"]
    assert data["constraint"][1]["axis"] == [0.0, 0.0, 1.0]
    assert data["constraint"][3]["select"] == {"groups": ["top", "bottom"], "invert": False}
    assert [c["type"] for c in data["collider"]] == ["plane", "sphere", "box", "capsule",
                                                     "torus", "mesh"]
    assert data["collider"][0]["normal"] == [0.0, 0.0, 1.0]
    assert data["collider"][4]["axis"] == [0.0, 0.0, 1.0] and data["collider"][1]["margin"] == 0.002
    assert data["collider"][5]["file"] == str(tmp_path / "meshes" / "obstacle.obj")
    assert data["render"]["scene"] == str(tmp_path / "scenes" / "look.xml")
    assert recipe.files == {"collider[5].file": tmp_path / "meshes" / "obstacle.obj",
                            "render.scene": tmp_path / "scenes" / "look.xml"}
    assert data["forces"]["gravity"] == [0.0, 0.0, -9.81]
    assert data["solver"]["stages"] == 4 and data["remesh"]["enabled"] is False
    assert data["bake"]["lod_faces"] == [5000, 1000] and data["bake"]["max_distance"] == 0.01
    assert data["render"]["resolution"] == [256, 128]


def test_file_surface_path_is_absolute(tmp_path):
    write(tmp_path, "meshes/m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    recipe = load_text(tmp_path, '[surface]\nfile = "meshes/m.obj"\nscale = 2\n')
    assert recipe.data["surface"]["file"] == str(tmp_path / "meshes" / "m.obj")
    assert "primitive" not in recipe.data["surface"]
    assert recipe.files == {"surface.file": tmp_path / "meshes" / "m.obj"}


def test_check_files_false_accepts_missing_files(tmp_path):
    recipe = load_text(tmp_path, '[surface]\nfile = "absent.obj"\n', check_files=False)
    assert recipe.files == {"surface.file": tmp_path / "absent.obj"}


# ------------------------------------------------------------------ extends
def test_extends_merges_tables_and_keeps_base_paths(tmp_path):
    folder = tmp_path / "set"
    shutil.copytree(DATA, folder)
    recipe = load_recipe(folder / "child.toml")
    data = recipe.data
    assert recipe.sources == (folder / "child.toml", folder / "base.toml")
    assert recipe.name == "child" and data["description"] == "tarp base" and data["seed"] == 7
    assert data["surface"]["size"] == [2.0, 1.0] and data["surface"]["edge_length"] == 0.04
    assert data["folds"]["wavelength"] == 0.03 and data["folds"]["side"] == "out"
    assert data["expansion"][0]["magnitude"]["file"] == str(folder / "textures" / "mask.png")
    assert recipe.files == {"expansion[0].magnitude.file": folder / "textures" / "mask.png",
                            "collider[0].file": folder / "meshes" / "tri.obj"}


def test_extends_chain_from_other_folder_and_arrays_replace(tmp_path):
    write(tmp_path, "lib/tex/a.png", "").write_bytes(tiny_png())
    write(tmp_path, "lib/root.toml", GRID + '[[expansion]]\nfactor = 2\nmagnitude = '
          '{type = "image", file = "tex/a.png"}\n[[expansion]]\nfactor = 3\n'
          '[render]\nspp = 16\n')
    write(tmp_path, "lib/mid.toml", 'extends = "root.toml"\n[render]\nfov = 50\n')
    top = write(tmp_path, "work/top.toml", 'extends = "../lib/mid.toml"\n[[expansion]]\n'
                'factor = 1.1\n[render]\nspp = 4\n')
    recipe = load_recipe(top)
    assert recipe.sources == (top, tmp_path / "lib/mid.toml", tmp_path / "lib/root.toml")
    assert [layer["factor"] for layer in recipe.data["expansion"]] == [1.1]
    assert recipe.data["render"]["spp"] == 4 and recipe.data["render"]["fov"] == 50.0
    assert recipe.name == "top"
    base = load_recipe(tmp_path / "lib/mid.toml")
    assert base.data["expansion"][0]["magnitude"]["file"] == str(tmp_path / "lib/tex/a.png")


def test_extends_cycle_names_the_chain(tmp_path):
    write(tmp_path, "a.toml", 'extends = "b.toml"\n' + GRID)
    write(tmp_path, "b.toml", 'extends = "c.toml"\n')
    write(tmp_path, "c.toml", 'extends = "a.toml"\n')
    with pytest.raises(RecipeError) as info:
        load_recipe(tmp_path / "a.toml")
    assert info.value.problems == ["  extends cycle: a.toml -> b.toml -> c.toml -> a.toml"]


def test_syntax_error_in_base_names_the_base(tmp_path):
    write(tmp_path, "base/b.toml", "[surface\nprimitive = 1\n")
    path = write(tmp_path, "r.toml", 'extends = "base/b.toml"\n')
    with pytest.raises(RecipeError) as info:
        load_recipe(path)
    (line,) = info.value.problems
    assert line.startswith("  base/b.toml: TOML syntax error at line 1, column 9:")


# ------------------------------------------------------------------ --set
def test_set_overrides_numbers_lists_strings_and_bools(tmp_path):
    recipe = load_text(tmp_path, GRID + "[[expansion]]\nfactor = 1.5\n", [
        "folds.wavelength=0.03", "surface.size=[2,1]", "surface.primitive=disk",
        'name="renamed"', "remesh.enabled=false", "expansion[0].factor = 2",
        "solver.stages=auto", "seed=5"])
    data = recipe.data
    assert data["folds"]["wavelength"] == 0.03 and isinstance(data["folds"]["wavelength"], float)
    assert data["surface"]["size"] == [2.0, 1.0] and data["surface"]["primitive"] == "disk"
    assert recipe.name == "renamed" and data["remesh"]["enabled"] is False
    assert data["expansion"][0]["factor"] == 2.0 and data["solver"]["stages"] == "auto"
    assert data["seed"] == 5


def test_set_applies_after_extends(tmp_path):
    folder = tmp_path / "set"
    shutil.copytree(DATA, folder)
    recipe = load_recipe(folder / "child.toml", ["seed=1", "folds.side=in",
                                                 "surface.edge_length=0.05"])
    assert recipe.data["seed"] == 1 and recipe.data["folds"]["side"] == "in"
    assert recipe.data["surface"]["edge_length"] == 0.05


def test_set_inline_table_and_path_relative_to_cwd(tmp_path, monkeypatch):
    write(tmp_path, "cwd/paint.png", "").write_bytes(tiny_png())
    monkeypatch.chdir(tmp_path / "cwd")
    recipe = load_recipe(write(tmp_path, "rec/r.toml", GRID + "[[expansion]]\n"),
                         ['expansion[0].magnitude={type="image", file="paint.png"}'])
    assert recipe.data["expansion"][0]["magnitude"]["file"] == str(tmp_path / "cwd/paint.png")


def test_set_unknown_path_bad_index_and_bad_value_all_reported(tmp_path):
    with pytest.raises(RecipeError) as info:
        load_text(tmp_path, GRID, ["folds.wavelenght=0.03", "expansion[2].factor=2",
                                   "noequals", "solver.tolerance=-1"])
    assert info.value.problems == [
        "  --set 'folds.wavelenght=0.03': unknown key path 'folds.wavelenght'; did you mean "
        "'folds.wavelength'?",
        "  --set 'expansion[2].factor=2': 'expansion' is not in this recipe, so [2] names no "
        "entry",
        "  --set 'noequals': expected key.path=value",
        "  solver.tolerance = -1: too small; expected a number > 0",
    ]


def test_set_index_beyond_layers(tmp_path):
    with pytest.raises(RecipeError) as info:
        load_text(tmp_path, GRID + "[[expansion]]\n", ["expansion[1].factr=2",
                                                        "expansion[1].factor=2"])
    assert info.value.problems == [
        "  --set 'expansion[1].factr=2': unknown key path 'expansion[1].factr'; did you mean "
        "'expansion[1].factor'?",
        "  --set 'expansion[1].factor=2': 'expansion' has 1 entries, so [1] names none",
    ]


def test_header_uses_the_path_as_given(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, "recipes/x.toml", "seed = 1\n")
    with pytest.raises(RecipeError) as info:
        load_recipe("recipes/x.toml")
    assert str(info.value).splitlines()[0] == "recipe recipes/x.toml:"
    with pytest.raises(RecipeError) as info:
        load_recipe("recipes/none.toml")
    assert str(info.value) == ("recipe recipes/none.toml:\n  file not found (resolved to "
                               f"{tmp_path / 'recipes' / 'none.toml'})")


def test_project_recipes_validate():
    files = sorted(RECIPES.glob("*.toml"))
    if not files:
        pytest.skip(f"no recipes in {RECIPES} yet")
    for path in files:
        recipe = load_recipe(path)
        assert recipe.name
