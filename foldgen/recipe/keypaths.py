"""Key paths on raw recipe trees: `--set key.path=value` and the `[variants]` table.

A key path is written ``folds.wavelength`` or ``expansion[0].factor``; it must name a key of the
schema (checked with a did-you-mean). Overrides and variant values are set on the raw recipe
tree (plain dicts and lists from TOML) before validation, so they are validated like any value.
"""
from __future__ import annotations

import copy
import tomllib
from typing import Any

from foldgen.recipe.errors import show
from foldgen.recipe.walk import display, normalise, parse_path, schema_key_paths, suggest_path

_MISSING = object()
NOT_SETTABLE = ("extends", "variants")


class KeyPathError(ValueError):
    """A key path that names no key, or that cannot be set on this recipe."""


def parse_value(text: str) -> Any:
    """A TOML value (``0.03``, ``[2, 1]``, ``true``, ``"x"``); a bare word is a string."""
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text


def check_key_path(path: str) -> list[str | int]:
    """Parse and check a key path against the schema; KeyPathError says what is wrong."""
    try:
        parts = parse_path(path)
    except ValueError as exc:
        raise KeyPathError(f"malformed key path ({exc}); expected a path like "
                           "folds.wavelength or expansion[0].factor") from None
    if parts[0] in NOT_SETTABLE:
        raise KeyPathError(f"'{parts[0]}' cannot be set this way; expected a recipe key path")
    if normalise(parts) not in schema_key_paths():
        hint = suggest_path(path)
        raise KeyPathError(f"unknown key path '{path}'"
                           + (f"; did you mean '{hint}'?" if hint else ""))
    return parts


def get_key(tree: dict, parts: list[str | int], default: Any = _MISSING) -> Any:
    node: Any = tree
    for part in parts:
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                return default
        elif not isinstance(node, dict) or part not in node:
            return default
        node = node[part]
    return node


def check_indices(tree: dict, parts: list[str | int]) -> None:
    """Every ``[i]`` of the path must name an existing array item of the tree."""
    node: Any = tree
    for i, part in enumerate(parts):
        where = display(parts[:i])
        if node is _MISSING:
            if isinstance(part, int):
                raise KeyPathError(f"'{where}' is not in this recipe, so [{part}] names no entry")
            continue
        if isinstance(part, int):
            if not isinstance(node, list):
                raise KeyPathError(f"'{where}' is not an array in this recipe; expected "
                                   f"{where}[{part}] to name an existing entry")
            if part >= len(node):
                raise KeyPathError(f"'{where}' has {len(node)} entries, so [{part}] names none")
        elif not isinstance(node, dict):
            raise KeyPathError(f"'{where}' is {show(node)}, not a table, so it has no key "
                               f"'{part}'")
        node = node.get(part, _MISSING) if isinstance(node, dict) else node[part]


def set_key(tree: dict, parts: list[str | int], value: Any) -> dict:
    """A copy of ``tree`` with ``value`` at the path (missing tables are created)."""
    check_indices(tree, parts)
    result = copy.deepcopy(tree)
    node: Any = result
    for part, following in zip(parts[:-1], parts[1:]):
        if isinstance(part, str) and part not in node:
            node[part] = [] if isinstance(following, int) else {}
        node = node[part]
    node[parts[-1]] = copy.deepcopy(value)
    return result


def apply_overrides(tree: dict, overrides, lines: list[str]) -> dict:
    """Apply ``key.path=value`` strings; problems are appended to ``lines``."""
    for text in overrides:
        key, sep, raw = str(text).partition("=")
        try:
            if not sep or not key.strip():
                raise KeyPathError("expected key.path=value")
            parts = check_key_path(key.strip())
            tree = set_key(tree, parts, parse_value(raw.strip()))
        except KeyPathError as exc:
            lines.append(f"  --set {text!r}: {exc}")
    return tree


def flatten_variants(table: Any) -> Any:
    """``[variants.folds] wavelength = [..]`` is the same as ``"folds.wavelength" = [..]``."""
    if not isinstance(table, dict):
        return table
    flat: dict[str, Any] = {}

    def visit(prefix: str, node: dict) -> None:
        for key, value in node.items():
            path = f"{prefix}.{key}" if prefix else key
            if isinstance(value, dict) and path != "zip":
                visit(path, value)
            else:
                flat[path] = value

    visit("", table)
    return flat


def variant_axes(table: dict, tree: dict) -> tuple[list[list[tuple[str, list]]], list[str]]:
    """Check a `[variants]` table; return its axes and the problem lines.

    Each axis is a list of (key path, values) that vary together: one key alone, or a `zip`
    group. The variants are the product of the axes, in the table's order.
    """
    lines: list[str] = []
    keys: dict[str, list] = {}
    for key, values in table.items():
        if key == "zip":
            continue
        where = f"variants.{_quote(key)}"
        try:
            parts = check_key_path(key)
            check_indices(tree, parts)
        except KeyPathError as exc:
            lines.append(f"  {where} = {show(values)}: {exc}")
            continue
        if not isinstance(values, list) or not values:
            what = "is empty" if isinstance(values, list) else "is not a list"
            lines.append(f"  {where} = {show(values)}: {what}; expected a non-empty list of "
                         "values, one per variant")
            continue
        keys[key] = values
    groups = _zip_groups(table.get("zip", []), table, keys, lines)
    axes: list[list[tuple[str, list]]] = []
    grouped: set[str] = set()
    for key in keys:
        if key in grouped:
            continue
        group = next((g for g in groups if key in g), [key])
        grouped.update(group)
        axes.append([(k, keys[k]) for k in group])
    return axes, lines


def _zip_groups(zips: Any, table: dict, keys: dict, lines: list[str]) -> list[list[str]]:
    if not isinstance(zips, list) or not all(
            isinstance(g, list) and g and all(isinstance(k, str) for k in g) for g in zips):
        lines.append(f"  variants.zip = {show(zips)}: not a list of key path lists; expected "
                     'zip = [["a.b", "c.d"], ...]')
        return []
    groups, seen = [], set()
    for i, group in enumerate(zips):
        where = f"variants.zip[{i}] = {show(group)}"
        unknown = [k for k in group if k not in table]
        if unknown:
            lines.append(f"  {where}: names {', '.join(repr(k) for k in unknown)}, which "
                         "[variants] does not list; expected keys of [variants]")
            continue
        again = [k for k in group if k in seen]
        if again:
            lines.append(f"  {where}: {', '.join(repr(k) for k in again)} already in another "
                         "zip group; expected each key in one group")
            continue
        seen.update(group)
        if not all(k in keys for k in group):
            continue                       # already reported above
        lengths = {k: len(keys[k]) for k in group}
        if len(set(lengths.values())) > 1:
            sizes = ", ".join(f"{k}: {n}" for k, n in lengths.items())
            lines.append(f"  {where}: lists of unequal lengths ({sizes}); expected lists of "
                         "equal length")
            continue
        groups.append(group)
    return groups


def _quote(key: str) -> str:
    return key if key.replace("_", "").isalnum() else f'"{key}"'
