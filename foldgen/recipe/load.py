"""Loading a recipe: TOML, `extends`, `--set` overrides, file paths, validation.

The steps, each reporting every problem it finds before the next one runs:

1. read the recipe and its `extends` chain (syntax errors name file, line and column; missing
   bases and cycles name the chain); paths are tied to the folder of the file that wrote them;
2. merge the chain (tables key by key, arrays replace) and apply the overrides;
3. resolve every file path to an absolute one and check that it exists;
4. check `[variants]` and validate the tree with the schema (and every variant's tree).
"""
from __future__ import annotations

import copy
import itertools
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from pydantic import ValidationError

from foldgen.recipe.budget import budget_problems, variant_count_problem
from foldgen.recipe.errors import raise_problems, show, validation_lines
from foldgen.recipe.keypaths import (apply_overrides, flatten_variants, get_key, set_key,
                                     variant_axes)
from foldgen.settings.recipe import RecipeModel
from foldgen.settings.types import PathKey
from foldgen.recipe.walk import (Node, choice_members, field_node, join, model_fields_by_key,
                                 node_at, node_of, parse_path, root)

# Combinations of [variants] validated at load time; beyond this only the first ones are.
MAX_CHECKED_VARIANTS = 4096
# Tables and arrays nested deeper than this are refused before any (recursive) processing:
# a recipe is a few levels deep, and hundreds of levels would exhaust Python's stack.
MAX_DEPTH = 32
# A recipe name is a folder name (out/<name>/): at most this many characters.
MAX_NAME_LENGTH = 100


# Top-level keys that do not determine a variant's output (not in its id, not in any stage key).
NOT_HASHED = ("variants", "name", "description", "limits")


@dataclass(frozen=True)
class Recipe:
    """A validated recipe.

    ``data`` is the resolved recipe as plain JSON-like values (defaults filled, file paths
    absolute); ``files`` maps the key path of each input file to its absolute path;
    ``sources`` lists the recipe files read, the recipe first, then its `extends` chain.
    """

    path: Path
    name: str
    base_dir: Path
    model: RecipeModel
    data: dict
    sources: tuple[Path, ...]
    files: dict[str, Path]
    display: str = field(default="", repr=False)
    tree: dict = field(default_factory=dict, repr=False, compare=False)
    check_files: bool = field(default=True, repr=False, compare=False)


@dataclass(frozen=True)
class _PathRef:
    """A path as written (``raw``) and where it points (``target``), from one recipe file."""

    raw: str
    target: Path


def load_recipe(path: str | os.PathLike, overrides: Iterable[str] = (), *,
                check_files: bool = True) -> Recipe:
    """Read, merge, override, resolve and validate a recipe; RecipeError lists every problem.

    ``overrides`` are ``key.path=value`` strings (``--set``); their values parse as TOML values,
    a bare word that is not TOML is a string; relative paths in them are relative to the
    current folder.
    """
    display = str(path)
    top = Path(os.path.abspath(os.fspath(path)))
    tree, sources = _read_chain(top, display)
    lines: list[str] = []
    try:
        tree = apply_overrides(tree, list(overrides or ()), lines)
    except RecursionError:
        raise_problems(display, [f"  --set: a value nested too deeply; expected at most "
                                 f"{MAX_DEPTH} levels of arrays or tables"])
    if nesting_depth(tree) > MAX_DEPTH:
        raise_problems(display, [f"  --set: tables or arrays nested more than {MAX_DEPTH} "
                                 f"levels deep; expected at most {MAX_DEPTH}"])
    tree.setdefault("name", top.stem)
    return build_recipe(tree, path=top, display=display, sources=sources,
                        check_files=check_files, lines=lines)


# ------------------------------------------------------------------ files and extends
def _read_toml(file: Path, display: str, shown: str) -> dict:
    try:
        with open(file, "rb") as handle:
            return tomllib.load(handle)
    except tomllib.TOMLDecodeError as exc:
        text = str(exc)
        match = re.search(r"\(at line (\d+), column (\d+)\)", text)
        where = f"line {match.group(1)}, column {match.group(2)}" if match else "end of file"
        reason = re.sub(r"\s*\(at (line \d+, column \d+|end of document)\)", "", text)
        raise_problems(display, [f"  {shown}TOML syntax error at {where}: {reason}"])
    except UnicodeDecodeError as exc:
        raise_problems(display, [f"  {shown}not UTF-8 text (byte {exc.start}); expected a "
                                 "TOML file"])
    except OSError as exc:
        raise_problems(display, [f"  {shown}cannot be read ({exc.strerror})"])
    except RecursionError:
        raise_problems(display, [f"  {shown}arrays or inline tables nested too deeply to "
                                 f"parse; expected at most {MAX_DEPTH} levels"])
    raise AssertionError("unreachable")


def nesting_depth(value: Any) -> int:
    """How deeply tables and arrays nest in ``value`` (0 for a scalar), without recursion;
    counting stops past MAX_DEPTH."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        node, depth = stack.pop()
        items: Iterable[Any]
        if isinstance(node, dict):
            items = node.values()
        elif isinstance(node, list):
            items = node
        else:
            continue
        deepest = max(deepest, depth + 1)
        if deepest > MAX_DEPTH:
            return deepest
        stack.extend((item, depth + 1) for item in items)
    return deepest


def _read_chain(top: Path, display: str) -> tuple[dict, tuple[Path, ...]]:
    """Read the recipe and its bases; return the merged raw tree and the files read."""
    if not top.is_file():
        raise_problems(display, [f"  file not found (resolved to {top})"])
    chain: list[Path] = []
    trees: list[dict] = []
    current = top
    while True:
        # Problems of the recipe itself need no file name; those of a base name the base.
        shown = os.path.relpath(current, top.parent) + ": " if chain else ""
        raw = _read_toml(current, display, shown)
        if nesting_depth(raw) > MAX_DEPTH:
            raise_problems(display, [f"  {shown}tables or arrays nested more than {MAX_DEPTH} "
                                     f"levels deep; expected at most {MAX_DEPTH} (a recipe is "
                                     "a few levels deep)"])
        chain.append(current)
        extends = raw.pop("extends", None)
        trees.append(tag_paths(raw, current.parent))
        if extends is None:
            break
        if not isinstance(extends, str) or not extends:
            raise_problems(display, [f"  {shown}extends = {show(extends)}: not a file name; "
                                     "expected the path of a base recipe (a string)"])
        base = Path(os.path.normpath(current.parent / extends))
        if base in chain:
            names = [os.path.relpath(p, top.parent) for p in chain + [base]]
            raise_problems(display, ["  extends cycle: " + " -> ".join(names)])
        if not base.is_file():
            raise_problems(display, [f"  {shown}extends = {show(extends)}: file not found "
                                     f"(resolved to {base})"])
        current = base
    merged: dict = {}
    for raw in reversed(trees):
        merged = merge(merged, raw)
    return merged, tuple(chain)


def merge(base: dict, over: dict) -> dict:
    """Tables merge key by key; anything else (arrays, arrays of tables) replaces."""
    result = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(result.get(key), dict):
            result[key] = merge(result[key], value)
        else:
            result[key] = value
    return result


# ------------------------------------------------------------------ paths
def map_paths(value: Any, node: Node | None, fn: Callable[[Any, str], Any], path: str = "") -> Any:
    """Apply ``fn(value, key_path)`` to every file-path value of a raw tree, by the schema."""
    if node is None:
        return value
    marker = node.marker(PathKey)
    if marker is not None:
        if isinstance(value, _PathRef) or (isinstance(value, str)
                                           and value not in marker.builtins):
            return fn(value, path)
        return value
    if node.kind == "choice" and isinstance(value, dict):
        member = choice_members(node).get(value.get("type", "selection"))
        return map_paths(value, Node("model", member), fn, path) if member else value
    if node.kind == "model" and isinstance(value, dict):
        fields = model_fields_by_key(node.tp)
        return {key: (map_paths(item, field_node(fields[key]), fn, join(path, key))
                      if key in fields else item) for key, item in value.items()}
    if node.kind == "list" and isinstance(value, list):
        item_node = node_of(node.item)
        return [map_paths(item, item_node, fn, f"{path}[{i}]") for i, item in enumerate(value)]
    if node.kind == "dict" and isinstance(value, dict):          # [variants]
        result = {}
        for key, values in value.items():
            try:
                sub = node_at(parse_path(key)) if key != "zip" else None
            except ValueError:
                sub = None
            where = join(path, key)
            result[key] = ([map_paths(v, sub, fn, f"{where}[{i}]") for i, v in enumerate(values)]
                           if isinstance(values, list) and sub is not None else values)
        return result
    return value


def tag_paths(raw: dict, folder: Path) -> dict:
    """Tie every path of one recipe file to that file's folder."""
    if "variants" in raw:
        raw = dict(raw, variants=flatten_variants(raw["variants"]))

    def tag(value, _where):
        if isinstance(value, str):
            return _PathRef(value, Path(os.path.normpath(folder / value)))
        return value

    return map_paths(raw, root(), tag)


def _resolve_paths(tree: dict, check_files: bool, lines: list[str]) -> dict:
    def resolve(value, where):
        if isinstance(value, _PathRef):
            raw, target = value.raw, value.target
        else:                                   # from --set: relative to the current folder
            raw, target = value, Path(os.path.abspath(value))
        if check_files and not target.is_file():
            if where == "render.scene" and not (raw.endswith(".xml") or "/" in raw
                                                or os.sep in raw):
                from foldgen.settings.render import SCENES

                lines.append(f"  {where} = {show(raw)}: not a built-in scene and no such file; "
                             f"expected one of {', '.join(SCENES)} or the path of a Mitsuba "
                             f"XML scene file (resolved to {target})")
            else:
                lines.append(f"  {where} = {show(raw)}: file not found (resolved to {target})")
        return str(target)

    return _strip_refs(map_paths(tree, root(), resolve))


def _strip_refs(value: Any) -> Any:
    """Paths the schema walk could not reach (a wrong structure) become plain strings."""
    if isinstance(value, _PathRef):
        return str(value.target)
    if isinstance(value, dict):
        return {k: _strip_refs(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_strip_refs(v) for v in value]
    return value


def input_files(tree: dict) -> dict[str, Path]:
    """Key path → absolute path of every input file of a resolved tree (variants excluded)."""
    found: dict[str, Path] = {}

    def record(value, where):
        found[where] = Path(str(value.target if isinstance(value, _PathRef) else value))
        return value

    map_paths({k: v for k, v in tree.items() if k != "variants"}, root(), record)
    return found


# ------------------------------------------------------------------ validation
def _type_first(value: Any) -> Any:
    if isinstance(value, dict):
        ordered = {"type": value["type"]} if "type" in value else {}
        ordered.update((k, _type_first(v)) for k, v in value.items() if k != "type")
        return ordered
    if isinstance(value, list):
        return [_type_first(v) for v in value]
    return value


def combinations(axes: list[list[tuple[str, list]]]) -> Iterable[dict[str, Any]]:
    """Every variant's parameters (key path → value), the product of the axes in order."""
    ranges = [range(len(axis[0][1])) for axis in axes]
    for choice in itertools.product(*ranges):
        params: dict[str, Any] = {}
        for axis, index in zip(axes, choice):
            for key, values in axis:
                params[key] = values[index]
        yield params


def with_params(tree: dict, params: dict[str, Any]) -> dict:
    """The tree of one variant: its parameters set, `[variants]` removed."""
    result = {k: v for k, v in tree.items() if k != "variants"}
    for key, value in params.items():
        result = set_key(result, parse_path(key), value)
    return result


def _validate(tree: dict, lines: list[str], suffix: str = "") -> RecipeModel | None:
    try:
        return RecipeModel.model_validate(tree)
    except ValidationError as exc:
        lines.extend(line + suffix for line in validation_lines(exc))
        return None


def build_recipe(tree: dict, *, path: Path, display: str, sources: tuple[Path, ...],
                 check_files: bool, lines: list[str] | None = None) -> Recipe:
    """Resolve paths, check variants and validate a merged raw tree into a Recipe."""
    lines = list(lines or [])
    tree = _resolve_paths(tree, check_files, lines)
    name = tree.get("name")
    if isinstance(name, str) and len(name) > MAX_NAME_LENGTH:
        lines.append(f"  name = {show(name, 40)}: {len(name)} characters; expected at most "
                     f"{MAX_NAME_LENGTH} (it names the output folder out/<name>/)")
    axes: list = []
    if isinstance(tree.get("variants"), dict) and tree["variants"]:
        lines += _identity_key_lines(tree["variants"])
        axes, variant_lines = variant_axes(_without_identity_keys(tree["variants"]), tree)
        lines += variant_lines
        if axes and not variant_lines:
            # Counted, never expanded: 10^6 variants must not be built to be refused.
            too_many = variant_count_problem([len(axis[0][1]) for axis in axes], tree)
            lines += [too_many] if too_many else []
    # Keys given only in [variants] take their first value in the recipe's own model.
    base = tree
    for axis in axes:
        for key, values in axis:
            if get_key(base, parse_path(key), None) is None:
                base = set_key(base, parse_path(key), values[0])
    model = _validate(base, lines)
    files = input_files(base)
    if model is not None:
        # Cost estimates and input headers, before anything is built (foldgen.recipe.budget).
        lines += budget_problems(model, files if check_files else {})
    if model is not None and axes and not lines:
        seen: set[str] = set()
        for params in itertools.islice(combinations(axes), MAX_CHECKED_VARIANTS):
            found: list[str] = []
            variant_tree = with_params(tree, params)
            variant_model = _validate(variant_tree, found)
            if variant_model is not None:
                found += budget_problems(variant_model, input_files(variant_tree)
                                         if check_files else {})
            named = ", ".join(f"{k} = {show(v)}" for k, v in params.items())
            lines += [f"{line} (variant {named})" for line in found if line not in seen]
            seen.update(found)
    raise_problems(display, lines)
    assert model is not None                       # no problem lines: it validated
    data = _type_first(model.model_dump(mode="json", by_alias=True, exclude_none=True,
                                        exclude={"extends"}))
    return Recipe(path=path, name=model.name or path.stem, base_dir=path.parent, model=model,
                  data=data,
                  sources=tuple(sources), files=files, display=display,
                  tree=tree, check_files=check_files)


def _identity_keys() -> tuple[str, ...]:
    # The keys a variant's id leaves out (name, description, ...): varying one of them would
    # give variants with one id, i.e. one job, one folder and one label for several sweep
    # points.
    return tuple(k for k in NOT_HASHED if k != "variants")


def _is_identity_key(key: str) -> bool:
    return key != "zip" and key.split(".")[0].split("[")[0].strip('"') in _identity_keys()


def _without_identity_keys(table: dict) -> dict:
    """[variants] less the keys refused by :func:`_identity_key_lines` (zip groups too, so the
    refusal is the one message about them)."""
    result = {k: v for k, v in table.items() if not _is_identity_key(k)}
    zips = table.get("zip")
    if isinstance(zips, list) and zips:
        result["zip"] = [[k for k in g if not (isinstance(k, str) and _is_identity_key(k))]
                         if isinstance(g, list) else g for g in zips]
        result["zip"] = [g for g in result["zip"] if g != []]
    return result


def _identity_key_lines(table: dict) -> list[str]:
    lines = []
    for key, values in table.items():
        if _is_identity_key(key):
            head = key.split(".")[0].split("[")[0]
            what = ("names the output folder out/<name>/ and labels every variant"
                    if head == "name" else "is not part of a variant's id")
            lines.append(f"  variants.{key} = {show(values)}: '{head}' cannot vary: it {what}, "
                         "so these variants would be merged into one; expected a key that "
                         f"changes the output (set {head} once, outside [variants])")
    return lines


def reload_with(recipe: Recipe, params: dict[str, Any]) -> Recipe:
    """The recipe of one variant (`[variants]` removed, parameters set), validated."""
    named = ", ".join(f"{k} = {show(v)}" for k, v in params.items())
    return build_recipe(with_params(copy.deepcopy(recipe.tree), params), path=recipe.path,
                        display=f"{recipe.display} (variant {named})" if params
                        else recipe.display, sources=recipe.sources,
                        check_files=recipe.check_files)
