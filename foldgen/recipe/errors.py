"""Recipe problems in plain words: one line per problem, every problem at once.

Pydantic reports errors as (location, type, context); this module turns each into a line

    <key.path> = <value>: <what is wrong>; expected <what>
    unknown key '<key.path>' (value <value>); did you mean '<closest>'?
    missing key '<key.path>': <what the key is>

using the schema walk for display paths (union tags dropped, array indices kept), allowed keys
and descriptions. The message of :class:`foldgen.errors.RecipeError` is ``recipe <file>:``
followed by these lines.
"""
from __future__ import annotations

import difflib
import math
import typing
from collections.abc import Mapping
from typing import Any, Iterable, Literal

from pydantic import BaseModel, ValidationError

from foldgen.errors import RecipeError
from foldgen.settings.types import RECIPE_ERROR, kind_of
from foldgen.recipe.walk import Located, Node, children, join, locate, node_of


def show(value: Any, limit: int = 80) -> str:
    """A value as it would be written in TOML, shortened to ``limit`` characters."""
    text = _toml(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, (int, str)):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{join('', str(k))} = {_toml(v)}" for k, v in value.items()) + "}"
    if isinstance(value, BaseModel):
        return _toml(value.model_dump(by_alias=True, exclude_none=True))
    raw = getattr(value, "raw", None)       # a path reference of the loader
    return repr(raw) if isinstance(raw, str) else repr(value)


def _bound(ctx: dict) -> str:
    for key, sign in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if key in ctx:
            value = ctx[key]
            return f"{sign} {value:g}" if isinstance(value, (int, float)) else f"{sign} {value}"
    return ""


def _literal_options(node: Node | None) -> list[str]:
    if node is None or typing.get_origin(node.tp) is not Literal:
        return []
    return [str(a) for a in typing.get_args(node.tp)]


def _phrase(error: Mapping[str, Any], node: Node | None) -> str:
    """What is wrong and what was expected, for pydantic's own error types."""
    kind, ctx, value = error["type"], error.get("ctx") or {}, error["input"]
    wrong = f"wrong type ({kind_of(value)})"
    if kind in ("float_type", "float_parsing"):
        return f"{wrong}; expected a number"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"{wrong}; expected an integer"
    if kind in ("bool_type", "bool_parsing"):
        return f"{wrong}; expected true or false"
    if kind in ("string_type", "str_type"):
        return f"{wrong}; expected a string (in quotes)"
    if kind == "finite_number":
        return "not a finite number; expected a finite number"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        small = kind.startswith("greater")
        what = "an integer" if node is not None and node.tp is int else "a number"
        return f"too {'small' if small else 'large'}; expected {what} {_bound(ctx)}"
    if kind == "literal_error":
        options = _literal_options(node)
        text = f"not an allowed value; expected one of {ctx.get('expected', options)}"
        hint = difflib.get_close_matches(value, options, n=1) if isinstance(value, str) else []
        return text + (f"; did you mean '{hint[0]}'?" if hint else "")
    if kind == "list_type":
        if node is not None and node.kind == "list" and node_is_tables(node):
            return f"{wrong}; expected an array of tables ([[...]] entries)"
        return f"{wrong}; expected a list [...]"
    if kind == "too_short":
        return (f"has {ctx.get('actual_length')} items; expected at least "
                f"{ctx.get('min_length')}")
    if kind == "too_long":
        return f"has {ctx.get('actual_length')} items; expected at most {ctx.get('max_length')}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return f"{wrong}; expected a table"
    return f"invalid ({error.get('msg', kind).lower()}); expected a value of the documented type"


def node_is_tables(node: Node) -> bool:
    return node_of(node.item).kind in ("model", "choice")


def error_line(error: Mapping[str, Any], located: Located) -> str:
    """The report line of one pydantic error."""
    kind, ctx, value = error["type"], error.get("ctx") or {}, error["input"]
    path = located.path
    if kind == RECIPE_ERROR:
        if "key" in ctx:
            path, value = join(path, ctx["key"]), ctx.get("value")
        if ctx.get("missing"):
            return f"  missing key '{path}': {ctx['msg']}"
        return f"  {path} = {show(value)}: {ctx['msg']}"
    if kind == "missing":
        info = located.node.info if located.node is not None else None
        what = (info.description if info is not None and info.description else "required")
        return f"  missing key '{path}': {what}"
    if kind == "extra_forbidden":
        return _unknown_key_line(path, value, located)
    return f"  {path} = {show(value)}: {_phrase(error, located.node)}"


def _unknown_key_line(path: str, value: Any, located: Located) -> str:
    key = path.rsplit(".", 1)[-1].strip('"')
    parent_path = path[: -len(path.rsplit(".", 1)[-1])].rstrip(".") if "." in path else ""
    parent = located.parent
    allowed = list(children(parent)) if parent is not None else []
    line = f"  unknown key '{path}' (value {show(value)})"
    if located.member is not None and located.choice is not None and parent is not None:
        if key in children(located.choice):
            return (f"{line}: not used by type '{located.member}'; that type takes "
                    + ", ".join(allowed))
    match = difflib.get_close_matches(key, allowed, n=1)
    if match:
        line += f"; did you mean '{join(parent_path, match[0])}'?"
    return line


def validation_lines(exc: ValidationError, start: Node | None = None) -> list[str]:
    """One line per error of a validation, in the order pydantic found them."""
    lines = []
    for error in exc.errors(include_url=False):
        line = error_line(error, locate(tuple(error["loc"]), start))
        if line not in lines:
            lines.append(line)
    return lines


def raise_problems(display: str, lines: Iterable[str]) -> None:
    """Raise one RecipeError listing every problem (no-op when there is none)."""
    lines = list(lines)
    if lines:
        error = RecipeError(f"recipe {display}:\n" + "\n".join(lines))
        error.problems = lines
        error.recipe = display
        raise error
