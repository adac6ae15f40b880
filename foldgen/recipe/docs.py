"""The recipe key reference, generated from the schema so it cannot drift from it.

One section per table (pydantic model), in the order the schema reaches them, each listing the
key paths where it is used and a row per key: ``key | type | default | meaning``. Unions of
tables (scalar fields, masks, colliders) get one section per ``type`` option.
"""
from __future__ import annotations

import typing
from dataclasses import dataclass, field
from collections.abc import Sequence
from typing import Any, Literal

import annotated_types
from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from foldgen.recipe.errors import show
from foldgen.settings.types import Choice, Doc
from foldgen.recipe.walk import (Node, choice_members, field_node, model_fields_by_key, node_of,
                                 root, schema_key_paths)

__all__ = ["keys_reference", "schema_key_paths", "reference_sections"]


@dataclass
class Section:
    model: type[BaseModel]
    used_at: list[str] = field(default_factory=list)
    rows: list[tuple[str, str, str, str]] = field(default_factory=list)

    @property
    def title(self) -> str:
        doc = (self.model.__doc__ or self.model.__name__).strip().splitlines()[0]
        return doc.rstrip(".")


def _bounds(meta: tuple) -> str:
    parts = {}
    for item in meta:
        for name in ("gt", "ge", "lt", "le"):
            if isinstance(item, getattr(annotated_types, name.capitalize())):
                parts[name] = getattr(item, name)
        if isinstance(item, annotated_types.Interval):
            parts.update({k: getattr(item, k) for k in ("gt", "ge", "lt", "le")
                          if getattr(item, k) is not None})
    low = next(((k, parts[k]) for k in ("gt", "ge") if k in parts), None)
    high = next(((k, parts[k]) for k in ("lt", "le") if k in parts), None)
    if low and high:
        return f" {low[1]:g}..{high[1]:g}" + (" (open)" if low[0] == "gt" or high[0] == "lt"
                                              else "")
    if low:
        return f" {'>' if low[0] == 'gt' else '>='} {low[1]:g}"
    if high:
        return f" {'<' if high[0] == 'lt' else '<='} {high[1]:g}"
    return ""


def type_text(node: Node) -> str:
    """The type column of one key."""
    doc = node.marker(Doc)
    if doc is not None:
        return doc.type
    if node.kind == "choice":
        return node.marker(Choice).label
    if node.kind == "model":
        return "table"
    if node.kind == "dict":
        return "table"
    if node.kind == "list":
        item = node_of(node.item)
        if item.kind in ("model", "choice"):
            return "array of tables"
        return f"list of {type_text(item)}"
    tp = node.tp
    if typing.get_origin(tp) is Literal:
        return " | ".join(f'"{a}"' for a in typing.get_args(tp))
    names = {float: "float", int: "int", bool: "bool", str: "str"}
    return names.get(tp, getattr(tp, "__name__", str(tp))) + _bounds(node.meta)


def default_text(node: Node) -> str:
    doc = node.marker(Doc)
    if doc is not None and doc.default is not None:
        return doc.default
    info = node.info
    if info is None:
        return ""
    if info.default is PydanticUndefined and info.default_factory is None:
        return "required"
    value: Any = info.get_default(call_default_factory=True)
    if value is None:
        return "—"
    if isinstance(value, dict) and not value and node.kind == "model":
        return "{}"
    # TOML basic strings read better in the reference than Python's single quotes.
    return show(value, limit=60).replace("'", '"')


def reference_sections() -> list[Section]:
    """Every table of the schema with the key paths where it is used and its rows."""
    sections: dict[type, Section] = {}
    order: list[type] = []

    def visit(model: type[BaseModel], path: str) -> None:
        if model not in sections:
            sections[model] = Section(model)
            order.append(model)
        section = sections[model]
        if path in section.used_at:
            return
        section.used_at.append(path)
        for key, info in model_fields_by_key(model).items():
            child = field_node(info)
            sub = f"{path}.{key}" if path else key
            if child.kind == "list" and node_of(child.item).kind in ("model", "choice"):
                child, sub = node_of(child.item), sub + "[]"
            if child.kind == "model":
                visit(child.tp, sub)
            elif child.kind == "choice":
                for member in choice_members(child).values():
                    visit(member, sub)

    visit(root().tp, "")
    for model in order:
        section = sections[model]
        for key, info in model_fields_by_key(model).items():
            node = field_node(info)
            section.rows.append((key, type_text(node), default_text(node),
                                 info.description or ""))
        if model is root().tp:
            section.rows.append(("variants.<key path>", "list", "—",
                                 "values of that key, one per variant"))
            section.rows.append(("variants.zip", "list of lists of key paths", "[]",
                                 "key paths of [variants] that vary together"))
    return [sections[m] for m in order]


def _plain_table(rows: Sequence[tuple[str, ...]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)


def keys_reference(markdown: bool = True) -> str:
    """The recipe key reference: one section per table, rows ``key | type | default | meaning``."""
    out = ["# Recipe keys" if markdown else "RECIPE KEYS", ""]
    if markdown:
        out += ["Generated from `foldgen/recipe/schema.py` (`foldgen keys`). Lengths in metres, "
                "angles in degrees; every table rejects unknown keys.", ""]
    for section in reference_sections():
        used = ", ".join(f"`{p}`" if markdown else p for p in section.used_at if p) or (
            "`(top level)`" if markdown else "(top level)")
        if markdown:
            out += [f"## {section.title}", "", f"Used at: {used}", "",
                    "| key | type | default | meaning |", "|---|---|---|---|"]
            for key, kind, default, meaning in section.rows:
                cells = [f"`{key}`", kind, f"`{default}`" if default else "", meaning]
                out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        else:
            out += [section.title, "  used at: " + used]
            table = _plain_table([("key", "type", "default", "meaning")] + section.rows)
            out += ["  " + line for line in table.splitlines()]
        out.append("")
    return "\n".join(out)
