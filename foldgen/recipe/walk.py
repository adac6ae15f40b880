"""Walking the recipe schema: key paths, the node under a path or an error location.

A *node* is what the schema says about one position of a recipe: a table (pydantic model), an
array (list), a union of tables chosen by tag (:class:`Choice`), the free `[variants]` table, or a
leaf value. Key paths are written like the error messages: ``expansion[0].mask.box.min``; the
schema's own paths use ``[]`` for "any index": ``expansion[].factor``.
"""
from __future__ import annotations

import difflib
import re
import types
import typing
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Annotated, Any

from pydantic import BaseModel
from pydantic.fields import FieldInfo

from foldgen.settings.types import Choice

_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


@dataclass(frozen=True, eq=False)
class Node:
    """What the schema says about one position: kind is model, list, choice, dict or leaf."""

    kind: str
    tp: Any
    meta: tuple = ()
    info: FieldInfo | None = None
    item: Any = None                      # list: annotation of the items
    extras: dict = field(default_factory=dict)

    def marker(self, cls):
        return next((m for m in self.meta if isinstance(m, cls)), None)


def _unwrap(annotation: Any) -> tuple[Any, list]:
    meta: list = []
    while True:
        origin = typing.get_origin(annotation)
        if origin is Annotated:
            meta.extend(annotation.__metadata__)
            annotation = annotation.__origin__
            continue
        if origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(annotation) if a is not type(None)]
            if len(args) == 1 and len(args) != len(typing.get_args(annotation)):
                annotation = args[0]           # Optional[X]
                continue
        return annotation, meta


def node_of(annotation: Any, info: FieldInfo | None = None) -> Node:
    """The node of an annotation (``info`` adds the field's own metadata)."""
    tp, found = _unwrap(annotation)
    if info is not None:
        found = found + list(info.metadata)
    meta = tuple(found)
    if any(isinstance(m, Choice) for m in meta):
        return Node("choice", tp, meta, info)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return Node("model", tp, meta, info)
    origin = typing.get_origin(tp)
    if origin is list:
        return Node("list", tp, meta, info, item=typing.get_args(tp)[0])
    if origin is dict or tp is dict:
        return Node("dict", tp, meta, info)
    return Node("leaf", tp, meta, info)


def field_node(info: FieldInfo) -> Node:
    return node_of(info.annotation, info)


@lru_cache(maxsize=None)
def model_fields_by_key(model: type[BaseModel]) -> dict[str, FieldInfo]:
    """The fields of a table keyed as written in TOML (aliases), ``type`` first."""
    fields = {(info.alias or name): info for name, info in model.model_fields.items()}
    return dict(sorted(fields.items(), key=lambda kv: kv[0] != "type"))


def choice_members(node: Node) -> dict[str, type[BaseModel]]:
    return dict(node.marker(Choice).members)


def children(node: Node) -> dict[str, Node]:
    """Keys allowed under a node (the union of every member's keys for a choice)."""
    if node.kind == "model":
        return {k: field_node(i) for k, i in model_fields_by_key(node.tp).items()}
    if node.kind == "choice":
        merged: dict[str, Node] = {}
        for model in choice_members(node).values():
            for key, info in model_fields_by_key(model).items():
                merged.setdefault(key, field_node(info))
        return merged
    if node.kind == "list":
        return children(node_of(node.item))
    return {}


def root() -> Node:
    from foldgen.settings.recipe import RecipeModel
    return Node("model", RecipeModel)


# ------------------------------------------------------------------ error locations
@dataclass
class Located:
    """An error location resolved against the schema."""

    path: str                       # display path: expansion[1].factor
    node: Node | None               # node at the location (None: not in the schema)
    parent: Node | None             # node holding the last key
    member: str | None = None       # tag of the union member the parent was reached through
    choice: Node | None = None      # ... and that union


def join(path: str, key: str) -> str:
    if not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", key):
        key = '"' + key.replace('"', '\\"') + '"'
    return f"{path}.{key}" if path else key


def locate(loc: tuple, start: Node | None = None) -> Located:
    """Resolve a pydantic error location: drop union tags, index arrays, follow aliases."""
    node: Node | None = start or root()
    parent: Node | None = None
    tag: str | None = None          # union member the current node was reached through
    member: str | None = None       # ... and the one the parent was reached through
    via: Node | None = None
    choice: Node | None = None
    path = ""
    for item in loc:
        if node is not None and node.kind == "choice" and item in choice_members(node):
            tag, via = item, node
            node = Node("model", choice_members(node)[item])
            continue
        parent, member, choice, tag, via = node, tag, via, None, None
        if isinstance(item, int):
            path += f"[{item}]"
            node = node_of(node.item) if node is not None and node.kind == "list" else None
        elif node is not None and node.kind == "model" and item in model_fields_by_key(node.tp):
            path = join(path, item)
            node = field_node(model_fields_by_key(node.tp)[item])
        else:
            path = join(path, str(item))
            node = None
    return Located(path, node, parent, member, choice)


# ------------------------------------------------------------------ key paths
def parse_path(path: str) -> list[str | int]:
    """``expansion[0].factor`` → ['expansion', 0, 'factor']; ValueError when malformed."""
    parts: list[str | int] = []
    for segment in path.split("."):
        match = _SEGMENT.match(segment)
        if not match:
            raise ValueError(f"'{segment}' is not a key (letters, digits, _ and [index])")
        parts.append(match.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", match.group(2)))
    return parts


def normalise(parts: list[str | int]) -> str:
    """Schema form of a parsed path: indices become ``[]``."""
    out = ""
    for part in parts:
        out += "[]" if isinstance(part, int) else ("." if out else "") + part
    return out


@lru_cache(maxsize=1)
def schema_key_paths() -> frozenset[str]:
    """Every key path the schema allows, arrays written ``name[]``: ``expansion[].factor``."""
    paths: set[str] = set()

    def visit(node: Node, prefix: str, depth: int) -> None:
        if depth > 8:
            return
        if node.kind == "list" and node_of(node.item).kind in ("model", "choice"):
            prefix += "[]"
            node = node_of(node.item)
        if node.kind == "dict":
            paths.add(prefix + ".zip")
            return
        for key, child in children(node).items():
            path = f"{prefix}.{key}" if prefix else key
            paths.add(path)
            visit(child, path, depth + 1)

    visit(root(), "", 0)
    return frozenset(paths)


def node_at(parts: list[str | int]) -> Node | None:
    """The schema node under a parsed key path (a choice's keys are its members' keys)."""
    node: Node | None = root()
    for part in parts:
        if node is None:
            return None
        if isinstance(part, int):
            node = node_of(node.item) if node.kind == "list" else None
            continue
        node = children(node).get(part)
    return node


def suggest_path(path: str) -> str | None:
    """The closest schema key path to a mistyped one, with the user's indices kept."""
    try:
        parts = parse_path(path)
    except ValueError:
        return None
    known = schema_key_paths()
    # Longest valid prefix, then the closest sibling of the first wrong key.
    for cut in range(len(parts), 0, -1):
        head = parts[:cut]
        parent = node_at(head)
        if parent is not None and cut < len(parts):
            wrong = parts[cut]
            if isinstance(wrong, int):
                return None
            siblings = list(children(parent))
            match = difflib.get_close_matches(wrong, siblings, n=1)
            if match:
                fixed = head + [match[0]] + parts[cut + 1:]
                if normalise(fixed) in known:
                    return display(fixed)
                return display(head + [match[0]])
            return None
    match = difflib.get_close_matches(normalise(parts), sorted(known), n=1)
    return match[0] if match else None


def display(parts: list[str | int]) -> str:
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else ("." if out else "") + part
    return out


def allowed_keys(located: Located) -> list[str]:
    """Keys allowed beside the one an 'unknown key' error is about."""
    parent = located.parent
    if parent is None:
        return []
    return list(children(parent))
