"""The generated key reference lists exactly the schema's key paths, so docs cannot drift."""
from __future__ import annotations

import re
import typing

from pydantic import BaseModel

from foldgen.recipe import keys_reference, schema_key_paths
from foldgen.recipe.schema import RecipeModel


def _models_in(annotation, in_list=False):
    """(model, reached through a list) for every model inside an annotation, at any depth."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        yield annotation, in_list
        return
    origin = typing.get_origin(annotation)
    for arg in typing.get_args(annotation):
        yield from _models_in(arg, in_list or origin is list)


def walk_model(model: type[BaseModel], prefix: str = "") -> set[str]:
    """Our own walk of pydantic's model_fields: every key path, arrays written name[]."""
    paths = set()
    for name, info in model.model_fields.items():
        path = prefix + (info.alias or name)
        paths.add(path)
        if typing.get_origin(info.annotation) is dict:
            paths.add(path + ".zip")
        for sub, in_list in _models_in(info.annotation):
            paths |= walk_model(sub, path + ("[]" if in_list else "") + ".")
    return paths


def parse_reference(text: str) -> set[str]:
    paths = set()
    for section in text.split("\n## ")[1:]:
        used = re.search(r"^Used at: (.*)$", section, re.M).group(1)
        prefixes = [p for p in re.findall(r"`([^`]*)`", used) if p != "(top level)"] or [""]
        keys = re.findall(r"^\| `([^`]+)` \|", section, re.M)
        for prefix in prefixes:
            paths |= {f"{prefix}.{k}" if prefix else k for k in keys
                      if k != "variants.<key path>"}
    return paths


def test_schema_key_paths_match_an_independent_walk():
    walked = walk_model(RecipeModel)
    assert schema_key_paths() == walked
    for path in ("surface.primitive", "expansion[].factors", "expansion[].magnitude.start",
                 "expansion[].mask.box.min", "constraint[].select.image.threshold",
                 "collider[].major_radius", "folds.wavelength.from", "render.scene",
                 "variants.zip", "solver.backend", "bake.lod_faces"):
        assert path in walked, path
    assert len(walked) > 150


def test_markdown_reference_lists_every_key_path():
    assert parse_reference(keys_reference(markdown=True)) == walk_model(RecipeModel)


def test_reference_rows_carry_types_defaults_and_meanings():
    text = keys_reference()
    assert "| `edge_length` | float 0..1000 (open) | `0.02` | target edge length" in text
    assert "| `samples` | int 1..64 | `5` |" in text
    assert '| `stages` | "auto" or int >= 1 | `"auto"` |' in text
    assert "| `surface` | table | `required` |" in text
    assert '| `type` | "unidirectional" \\| "isotropic" \\| "ellipse" | `"unidirectional"` |' \
        in text
    assert "| `wavelength` | float > 0 or scalar field | `0.05` | λ, metres |" in text
    for title in ('Scalar field `type = "stroke"`', '`[[collider]]` `type = "torus"`',
                  "Selection: exactly one", "`[render]`"):
        assert f"## {title}" in text, title
    # every row has a non-empty meaning
    rows = re.findall(r"^\| `[^`]+` \|.*\| (.*) \|$", text, re.M)
    assert rows and all(meaning.strip() for meaning in rows)


def test_plain_text_reference_has_the_same_tables():
    plain = keys_reference(markdown=False)
    assert plain.startswith("RECIPE KEYS")
    assert "|---|" not in plain and "## " not in plain
    for key in ("edge_length", "turntable_frames", "seed_offset", "follow_stroke", "margin"):
        assert re.search(rf"^\s+{key}\s", plain, re.M), key
