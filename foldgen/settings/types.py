"""Value types of the recipe schema that plain pydantic types cannot say well.

Vectors, points, "auto"-or-number settings and file paths are validated here by small functions
that raise :func:`recipe_error`, so every message is already in the recipe's own words
("has 2 numbers; expected a list of 3 numbers [x, y, z]") instead of pydantic's.

Markers placed in ``Annotated`` metadata carry what the loader and the docs need to know:
:class:`Doc` (type text for the key reference), :class:`PathKey` (the value is a file path,
resolved relative to the recipe that contains it) and :class:`Choice` (a union of tables
selected by a tag, usually ``type``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any, TypeGuard

from pydantic import PlainValidator
from pydantic_core import InitErrorDetails, PydanticCustomError

# Error type of every message written by the schema itself (not translated from pydantic).
RECIPE_ERROR = "recipe"


@dataclass(frozen=True)
class Doc:
    """Documentation of a field's type (and optionally its default) for the key reference."""

    type: str
    default: str | None = None


@dataclass(frozen=True)
class PathKey:
    """The field holds a file path; values in ``builtins`` are names, not paths."""

    builtins: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class Choice:
    """A union of tables: ``members`` maps each tag to its model; ``label`` names the family."""

    members: tuple[tuple[str, type], ...]
    label: str
    tag_key: str = "type"

    def member(self, tag: str) -> Any:
        return dict(self.members).get(tag)


def is_number(value: Any) -> TypeGuard[float]:
    """True for finite ints and floats (TOML booleans are not numbers)."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def number_at(data: dict, key: str, default: float | None) -> float | None:
    """``data[key]`` (or ``default``) when it is a number, else None: cross-key rules read raw
    tables whose values may still be of a wrong type (those are reported per key)."""
    value = data.get(key, default)
    return value if is_number(value) else None


def kind_of(value: Any) -> str:
    """The kind of a TOML value in words, for 'wrong type (...)' messages."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number" if math.isfinite(value) else "a non-finite number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__


def recipe_error(message: str, *, key: str | None = None, missing: bool = False,
                 value: Any = None) -> PydanticCustomError:
    """An error whose message is already phrased '<what is wrong>; expected <what>'.

    ``key`` names a sub-key of the value being validated (the error is about ``path.key``);
    ``missing`` makes it a 'missing key' report.
    """
    context: dict[str, Any] = {"msg": message, "missing": missing}
    if key is not None:
        context["key"] = key
        context["value"] = value
    return PydanticCustomError(RECIPE_ERROR, "{msg}", context)


def problem(loc: tuple, value: Any, message: str, *, missing: bool = False) -> InitErrorDetails:
    """One error at ``loc`` (relative to the table being validated) for a combined report."""
    return InitErrorDetails(type=recipe_error(message, missing=missing), loc=loc, input=value)


def _check_vector(value: Any, n: int, *, positive: bool, nonzero: bool, what: str) -> list:
    expected = f"expected {what}"
    if not isinstance(value, list):
        raise recipe_error(f"wrong type ({kind_of(value)}); {expected}")
    if len(value) != n:
        raise recipe_error(f"has {len(value)} numbers; {expected}")
    for i, item in enumerate(value):
        if not is_number(item):
            raise recipe_error(f"item {i} is {kind_of(item)}, not a finite number; {expected}")
    if positive and any(item <= 0 for item in value):
        raise recipe_error(f"has a value <= 0; {expected} (all > 0)")
    if nonzero and all(item == 0 for item in value):
        raise recipe_error(f"is the zero vector; {expected} of non-zero length")
    return [float(item) for item in value]


def vector(n: int, *, positive: bool = False, nonzero: bool = False, what: str | None = None,
           doc: str | None = None) -> Any:
    """An annotated type for a list of ``n`` finite numbers (stored as floats)."""
    names = {2: "[a, b]", 3: "[x, y, z]"}
    what = what or f"a list of {n} numbers {names.get(n, '')}".strip()
    if doc is None:
        doc = "[" + ", ".join(["float"] * n) + "]" + (" > 0" if positive else "")
        doc += " (non-zero)" if nonzero else ""

    def check(value: Any) -> list:
        return _check_vector(value, n, positive=positive, nonzero=nonzero, what=what)

    return Annotated[Any, PlainValidator(check), Doc(doc)]


def _check_point(value: Any) -> list:
    if not isinstance(value, list) or len(value) not in (2, 3):
        got = f"has {len(value)} numbers" if isinstance(value, list) else (
            f"wrong type ({kind_of(value)})")
        raise recipe_error(f"{got}; expected a point [u, v] (uv) or [x, y, z] (world)")
    return _check_vector(value, len(value), positive=False, nonzero=False,
                         what="a point [u, v] (uv) or [x, y, z] (world)")


Point = Annotated[Any, PlainValidator(_check_point), Doc("[u, v] or [x, y, z]")]


def _check_points(value: Any) -> list:
    expected = "expected a list of points [[u, v], ...] or [[x, y, z], ...]"
    if not isinstance(value, list) or not value:
        got = "is empty" if isinstance(value, list) else f"wrong type ({kind_of(value)})"
        raise recipe_error(f"{got}; {expected}")
    points = []
    for i, item in enumerate(value):
        try:
            points.append(_check_point(item))
        except PydanticCustomError as exc:
            raise recipe_error(f"point {i} {(exc.context or {})['msg']}") from None
    if len({len(p) for p in points}) != 1:
        raise recipe_error(f"mixes 2D and 3D points; {expected} (all of one length)")
    return points


Points = Annotated[Any, PlainValidator(_check_points), Doc("list of [u, v] or [x, y, z]")]


# Largest render width or height (Mitsuba's film is allocated whole: 16384² RGBA floats = 4 GB).
MAX_RESOLUTION = 16384


def _check_resolution(value: Any) -> list:
    expected = f"expected [width, height] in pixels (integers 1..{MAX_RESOLUTION})"
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in value)):
        raise recipe_error(f"not two integers > 0; {expected}")
    if max(value) > MAX_RESOLUTION:
        raise recipe_error(f"too large; {expected}")
    return list(value)


Resolution = Annotated[Any, PlainValidator(_check_resolution),
                       Doc(f"[int, int] 1..{MAX_RESOLUTION}")]


def auto_or(number_type: type, *, minimum: float, inclusive: bool, doc: str) -> Any:
    """An annotated type accepting the string "auto" or a number above ``minimum``."""
    bound = (">= " if inclusive else "> ") + f"{minimum:g}"
    word = "an integer" if number_type is int else "a number"
    expected = f'expected "auto" or {word} {bound}'

    def check(value: Any) -> Any:
        if value == "auto":
            return value
        ok_type = (isinstance(value, int) and not isinstance(value, bool)) if number_type is int \
            else is_number(value)
        if not ok_type:
            what = "not \"auto\"" if isinstance(value, str) else f"wrong type ({kind_of(value)})"
            raise recipe_error(f"{what}; {expected}")
        if value < minimum or (value == minimum and not inclusive):
            raise recipe_error(f"out of range; {expected}")
        return number_type(value)

    return Annotated[Any, PlainValidator(check), Doc(doc)]


def _check_lod_faces(value: Any) -> Any:
    expected = "expected an integer >= 4 or a non-empty list of them"

    def ok(v):
        return isinstance(v, int) and not isinstance(v, bool) and v >= 4

    if ok(value):
        return value
    if isinstance(value, list) and value and all(ok(v) for v in value):
        return list(value)
    return _raise(f"not a face count; {expected}")


def _raise(message: str):
    raise recipe_error(message)


LodFaces = Annotated[Any, PlainValidator(_check_lod_faces), Doc("int >= 4 or list of int")]


def _check_bands_axis(value: Any) -> Any:
    if value in ("u", "v"):
        return value
    what = '"u", "v" or a 3D vector [x, y, z] (with space = "world")'
    if isinstance(value, list):
        return _check_vector(value, 3, positive=False, nonzero=True, what=what)
    raise recipe_error(f"not an axis; expected {what}")


BandsAxis = Annotated[Any, PlainValidator(_check_bands_axis), Doc('"u" | "v" | [x, y, z]')]

PathStr = Annotated[str, PathKey(), Doc("path")]


def auto_or_bool(doc: str) -> Any:
    """An annotated type accepting the string "auto" or a bool."""
    def check(value: Any) -> Any:
        if value == "auto" or isinstance(value, bool):
            return value
        what = "not \"auto\"" if isinstance(value, str) else f"wrong type ({kind_of(value)})"
        raise recipe_error(f'{what}; expected "auto", true or false')

    return Annotated[Any, PlainValidator(check), Doc(doc)]
