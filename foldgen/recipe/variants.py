"""Variants of a recipe and their content ids.

``[variants]`` maps key paths to lists of values; the variants are the product of those lists,
except that the key paths of one ``zip`` group vary together. A variant's id is a short hash of
what determines its output: its resolved recipe (without ``variants``, ``name`` and
``description``) with every input file path replaced by the hash of the file's bytes, so moving
the recipe folder keeps the ids and editing an input file changes them.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from foldgen.recipe.errors import raise_problems
from foldgen.recipe.keypaths import set_key, variant_axes
from foldgen.recipe.load import NOT_HASHED as _NOT_HASHED
from foldgen.recipe.load import Recipe, combinations, reload_with
from foldgen.recipe.walk import parse_path

ID_LENGTH = 10
# Keys that do not change what a variant produces.


@dataclass(frozen=True)
class Variant:
    """One variant: its parameters (key path → value), its validated recipe and its id."""

    id: str
    params: dict[str, Any]
    recipe: Recipe


def file_digest(path: Path) -> str:
    """sha256 of a file's bytes ('missing' for an absent file, loaded with check_files=False)."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    except FileNotFoundError:
        return "missing"
    return digest.hexdigest()


def content_data(recipe: Recipe) -> dict:
    """The recipe data that determines the output, input files as content hashes."""
    data = {k: v for k, v in recipe.data.items() if k not in _NOT_HASHED}
    for where, path in sorted(recipe.files.items()):
        data = set_key(data, parse_path(where), "sha256:" + file_digest(path))
    return data


def variant_id(recipe: Recipe) -> str:
    """First hex digits of sha256 over the canonical JSON of :func:`content_data`."""
    canonical = json.dumps(content_data(recipe), sort_keys=True, separators=(",", ":"),
                           ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()[:ID_LENGTH]


def expand_variants(recipe: Recipe) -> list[Variant]:
    """Every variant of a recipe (one, with no parameters, when it has no `[variants]`)."""
    table = recipe.tree.get("variants") or {}
    if not table:
        return [Variant(variant_id(recipe), {}, recipe)]
    axes, lines = variant_axes(table, recipe.tree)
    raise_problems(recipe.display, lines)
    variants = []
    for params in combinations(axes):
        resolved = reload_with(recipe, params)
        variants.append(Variant(variant_id(resolved), params, resolved))
    return variants
