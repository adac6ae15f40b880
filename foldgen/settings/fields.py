"""Schema of the reusable recipe values: scalar fields, direction specs and selections.

Every table derives from :class:`Table`: unknown keys are refused, values are frozen, numbers are
strict (a string "0.5" is not a number) and cross-key rules (``exactly one of``, ``a < b``) are
reported together with the per-key errors, so one run shows every problem.
"""
from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Annotated, Any, Literal, Union

from pydantic import (BaseModel, BeforeValidator, ConfigDict, Discriminator, Field, Tag,
                      ValidationError, model_validator)
from pydantic_core import InitErrorDetails, PydanticCustomError

from foldgen.settings.table import Table, _reinit  # noqa: F401  (re-export)
from foldgen.settings.types import (RECIPE_ERROR, BandsAxis, Choice, Doc, PathStr, Point, Points,
                                  is_number, kind_of, problem, recipe_error, vector)

Vec3 = vector(3)
Vec3NonZero = vector(3, nonzero=True)
Vec3Positive = vector(3, positive=True)
Space = Literal["uv", "world"]
Falloff = Literal["linear", "smooth", "gaussian"]


def _infer_space(data: dict, key: str, *, nested: bool = False) -> dict:
    """Default ``space`` from the dimension of the point(s) under ``key``: 2 → uv, 3 → world."""
    point = data.get(key)
    if nested and isinstance(point, list) and point:
        point = point[0]
    if "space" not in data and isinstance(point, list) and len(point) in (2, 3):
        data["space"] = "uv" if len(point) == 2 else "world"
    return data


def _space_problems(data: dict, keys: tuple[str, ...], *, nested: bool = False) -> list:
    space = data.get("space")
    if space not in ("uv", "world"):
        return []
    want = 2 if space == "uv" else 3
    found = []
    for key in keys:
        value = data.get(key)
        points = value if nested and isinstance(value, list) else [value]
        for point in points:
            if isinstance(point, list) and len(point) in (2, 3) and len(point) != want:
                shape = "[u, v]" if want == 2 else "[x, y, z]"
                other = "world" if space == "uv" else "uv"
                found.append(problem((key,), value, f"has {len(point)}-D points but space is "
                                     f"'{space}'; expected {shape} (or space = \"{other}\")"))
                break
    return found


class FieldBase(Table):
    scale_by: float = Field(1.0, ge=-1e6, le=1e6, description="the field's value is "
                                                              "multiplied by this")
    add: float = Field(0.0, ge=-1e6, le=1e6, description="then this is added: "
                                                         "value·scale_by + add")


class UniformField(FieldBase):
    """Scalar field `type = "uniform"`: a constant."""

    type: Literal["uniform"] = Field("uniform", description="field kind")
    value: float = Field(1.0, ge=-1e6, le=1e6, description="the constant value")


class GradientField(FieldBase):
    """Scalar field `type = "gradient"`: a linear ramp, clamped beyond its ends."""

    type: Literal["gradient"] = Field("gradient", description="field kind")
    start: Point = Field(description="point where the ramp has value `from` ([u, v] or [x, y, z])")
    end: Point = Field(description="point where the ramp has value `to` (same length as start)")
    space: Space = Field("uv", description="uv or world coordinates (default: from start's length)")
    from_: float = Field(0.0, ge=-1e6, le=1e6, alias="from", description="value at start")
    to: float = Field(1.0, ge=-1e6, le=1e6, description="value at end")

    @classmethod
    def prepare_table(cls, data: dict) -> dict:
        return _infer_space(data, "start")

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        found = _space_problems(data, ("start", "end"))
        start, end = data.get("start"), data.get("end")
        if not found and isinstance(start, list) and isinstance(end, list):
            if len(start) != len(end):
                found.append(problem(("end",), end, f"has {len(end)} numbers but start has "
                                     f"{len(start)}; expected a point of the same length"))
            elif start == end:
                found.append(problem(("end",), end, "equals start; expected a different point"))
        return found


class BandsField(FieldBase):
    """Scalar field `type = "bands"`: parallel bands, 1 inside and 0 between."""

    type: Literal["bands"] = Field("bands", description="field kind")
    axis: BandsAxis = Field(description='"u" or "v" (uv), or a world vector [x, y, z]; bands '
                                        "repeat along it")
    period: float = Field(gt=0, description="distance from one band to the next")
    width: float = Field(gt=0, description="band width (< period)")
    offset: float = Field(0.0, description="shift of the first band along the axis")
    softness: float = Field(0.0, ge=0, description="width of the smooth edge of each band")
    space: Space = Field("uv", description='"uv" for axis u/v, "world" for a vector axis '
                                           "(default: from the axis)")

    @classmethod
    def prepare_table(cls, data: dict) -> dict:
        if "space" not in data:
            axis = data.get("axis")
            data["space"] = "world" if isinstance(axis, list) else "uv"
        return data

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        found = []
        period, width, axis, space = (data.get(k) for k in ("period", "width", "axis", "space"))
        if is_number(period) and is_number(width) and period > 0 and width >= period:
            found.append(problem(("width",), width, f"is not smaller than period {period!r}; "
                                 "expected 0 < width < period"))
        if axis in ("u", "v") and space == "world":
            found.append(problem(("space",), space, f"axis '{axis}' is a uv axis; "
                                 "expected space = \"uv\" (or a vector axis)"))
        if isinstance(axis, list) and space == "uv":
            found.append(problem(("space",), space, "a vector axis is a world direction; "
                                 "expected space = \"world\" (or axis \"u\"/\"v\")"))
        return found


class SpotsField(FieldBase):
    """Scalar field `type = "spots"`: smooth bumps at seeded random centres (max 1)."""

    type: Literal["spots"] = Field("spots", description="field kind")
    count: int = Field(gt=0, le=100000, description="number of spots")
    radius: float = Field(gt=0, description="spot radius")
    radius_jitter: float = Field(0.0, ge=0, le=1, description="relative random variation of radius")
    softness: float = Field(0.5, ge=0, le=1, description="fraction of the radius that fades out")
    space: Space = Field("uv", description="uv or world coordinates")
    seed_offset: int = Field(0, ge=0, description="added to the recipe seed for this field "
                                                   "(numpy seeds are >= 0)")
    min_distance: float = Field(0.0, ge=0, le=1e6, description="minimum distance between centres "
                                                       "(Poisson-disk-like when > 0)")


class NoiseField(FieldBase):
    """Scalar field `type = "noise"`: seeded fractal noise mapped to [low, high]."""

    type: Literal["noise"] = Field("noise", description="field kind")
    scale: float = Field(ge=1e-6, description="feature size")
    octaves: int = Field(4, ge=1, le=12, description="number of octaves")
    persistence: float = Field(0.5, ge=0, le=1, description="amplitude ratio between octaves")
    space: Space = Field("world", description="uv or world coordinates")
    seed_offset: int = Field(0, ge=0, description="added to the recipe seed for this field "
                                                   "(numpy seeds are >= 0)")
    low: float = Field(0.0, ge=-1e6, le=1e6, description="value at the noise minimum")
    high: float = Field(1.0, ge=-1e6, le=1e6, description="value at the noise maximum")


class RadialField(FieldBase):
    """Scalar field `type = "radial"`: `inner` at the centre falling to `outer` at `radius`."""

    type: Literal["radial"] = Field("radial", description="field kind")
    center: Point = Field(description="centre [u, v] or [x, y, z]")
    radius: float = Field(gt=0, description="distance at which the value reaches `outer`")
    falloff: Falloff = Field("smooth", description="profile between centre and radius")
    space: Space = Field("uv", description="uv or world coordinates (default: from center's "
                                           "length)")
    inner: float = Field(1.0, ge=-1e6, le=1e6, description="value at the centre")
    outer: float = Field(0.0, ge=-1e6, le=1e6, description="value at and beyond radius")

    @classmethod
    def prepare_table(cls, data: dict) -> dict:
        return _infer_space(data, "center")

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        return _space_problems(data, ("center",))


class ImageField(FieldBase):
    """Scalar field `type = "image"`: a texture sampled bilinearly through the UVs."""

    type: Literal["image"] = Field("image", description="field kind")
    file: PathStr = Field(description="PNG (8/16-bit) or EXR, relative to the recipe")
    channel: Literal["r", "g", "b", "a", "luminance"] = Field("r", description="channel read")
    wrap: Literal["repeat", "clamp"] = Field("repeat", description="behaviour outside [0, 1]²")
    low: float = Field(0.0, ge=-1e6, le=1e6, description="value for texel 0")
    high: float = Field(1.0, ge=-1e6, le=1e6, description="value for texel 1")


class StrokeField(FieldBase):
    """Scalar field `type = "stroke"`: a brush stroke along a polyline."""

    type: Literal["stroke"] = Field("stroke", description="field kind")
    points: Points = Field(description="polyline points, [u, v] or [x, y, z]")
    space: Space = Field("uv", description="uv or world coordinates (default: from the points)")
    radius: float = Field(gt=0, description="brush radius")
    strength: float = Field(1.0, ge=-1e6, le=1e6, description="value on the stroke")
    falloff: Falloff = Field("smooth", description="profile away from the stroke")

    @classmethod
    def prepare_table(cls, data: dict) -> dict:
        return _infer_space(data, "points", nested=True)

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        return _space_problems(data, ("points",), nested=True)


FIELD_TYPES: dict[str, type[FieldBase]] = {
    "uniform": UniformField, "gradient": GradientField, "bands": BandsField,
    "spots": SpotsField, "noise": NoiseField, "radial": RadialField, "image": ImageField,
    "stroke": StrokeField,
}


def unknown_tag(tag: Any, options: Iterable[str], what: str) -> PydanticCustomError:
    names = ", ".join(f'"{o}"' for o in options)
    hint = difflib.get_close_matches(tag, list(options), n=1) if isinstance(tag, str) else []
    extra = f"; did you mean '{hint[0]}'?" if hint else ""
    return recipe_error(f"unknown {what}; expected one of {names}{extra}", key="type", value=tag)


def _field_coercer(gt: float | None, ge: float | None, allow_selection: bool):
    bound = f"> {gt:g}" if gt is not None else (f">= {ge:g}" if ge is not None else "")
    expected = "a number or a scalar field table with 'type'"
    if allow_selection:
        expected += " or a selection table"

    def in_range(value):
        return ((gt is None or value > gt) and (ge is None or value >= ge))

    def coerce(value: Any) -> Any:
        if isinstance(value, BaseModel):
            return value
        if is_number(value):
            if not in_range(value):
                raise recipe_error(f"out of range; expected a number {bound}")
            return float(value)          # kept as written: a float is a uniform field
        if not isinstance(value, dict):
            raise recipe_error(f"wrong type ({kind_of(value)}); expected {expected}")
        if "type" not in value:
            if allow_selection:
                return value
            raise recipe_error("a scalar field table needs its kind: one of "
                               + ", ".join(f'"{t}"' for t in FIELD_TYPES), key="type",
                               missing=True)
        if value["type"] not in FIELD_TYPES:
            raise unknown_tag(value["type"], FIELD_TYPES, "scalar field type")
        number = value.get("value")
        if value["type"] == "uniform" and is_number(number) and not in_range(number):
            raise recipe_error(f"out of range; expected a number {bound}", key="value",
                               value=number)
        return value

    return coerce


def _tag(value: Any) -> str | None:
    if is_number(value):
        return "number"
    if isinstance(value, dict):
        return value.get("type", "selection")
    return getattr(value, "type", "selection")


def scalar_field(*, gt: float | None = None, ge: float | None = None) -> Any:
    """Annotated type: a float (uniform field) or a scalar field table selected by `type`."""
    members = tuple((tag, model) for tag, model in FIELD_TYPES.items())
    union = Union[(Annotated[float, Tag("number")],)
                  + tuple(Annotated[m, Tag(t)] for t, m in members)]
    bound = f" > {gt:g}" if gt is not None else (f" >= {ge:g}" if ge is not None else "")
    return Annotated[union, Discriminator(_tag), BeforeValidator(_field_coercer(gt, ge, False)),
                     Choice(members, "scalar field"), Doc(f"float{bound} or scalar field")]


# ---------------------------------------------------------------- directions
DIRECTION_KEYS = ("uv_angle", "vector", "around", "along", "radial", "map", "follow_stroke")


class Direction(Table):
    """Direction spec: exactly one of its keys (plus `center` for around/radial)."""

    uv_angle: float | None = Field(None, description="degrees in the UV frame: 0 is +u, 90 is +v")
    vector: Vec3NonZero | None = Field(None, description="world vector projected to the tangent "
                                                         "plane")
    around: Vec3NonZero | None = Field(None, description="circular: axis × (p − center), "
                                                         "tangent-projected")
    along: Vec3NonZero | None = Field(None, description="the axis projected to the tangent plane")
    radial: Vec3NonZero | None = Field(None, description="p − center with its axis component "
                                                         "removed, tangent-projected")
    center: Vec3 | None = Field(None, description="centre for around/radial (default origin)")
    map: PathStr | None = Field(None, description="RGB direction map: (r, g) → (2r−1, 2g−1) in "
                                                  "the UV frame")
    follow_stroke: bool | None = Field(None, description="along the nearest segment of the "
                                                         "layer's stroke magnitude")

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        found = [k for k in DIRECTION_KEYS if k in data]
        options = ", ".join(DIRECTION_KEYS)
        errors = []
        if len(found) != 1:
            what = "has no direction key" if not found else (
                f"has {len(found)} direction keys ({', '.join(found)})")
            errors.append(problem((), data, f"{what}; expected exactly one of {options}"))
        if "center" in data and not {"around", "radial"} & set(found):
            errors.append(problem(("center",), data["center"], "is only used with 'around' or "
                                  "'radial'; expected no center here"))
        if data.get("follow_stroke") is False:
            errors.append(problem(("follow_stroke",), False, "false means nothing; expected "
                                  "follow_stroke = true, or another direction key"))
        return errors


# ---------------------------------------------------------------- selections
class BoxRegion(Table):
    min: Vec3 = Field(description="lower corner [x, y, z]")
    max: Vec3 = Field(description="upper corner [x, y, z]")

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        low, high = data.get("min"), data.get("max")
        if (isinstance(low, list) and isinstance(high, list) and len(low) == len(high) == 3
                and all(is_number(v) for v in low + high)
                and any(a >= b for a, b in zip(low, high))):
            return [problem(("max",), high, f"is not above min {low!r} in every axis; "
                            "expected min < max")]
        return []


class SphereRegion(Table):
    center: Vec3 = Field(description="centre [x, y, z]")
    radius: float = Field(gt=0, description="radius")


class HalfSpaceRegion(Table):
    point: Vec3 = Field(description="a point on the plane")
    normal: Vec3NonZero = Field(description="the side the normal points to is selected")


class ImageRegion(Table):
    file: PathStr = Field(description="mask image (PNG or EXR) read through the UVs")
    channel: Literal["r", "g", "b", "a", "luminance"] = Field("r", description="channel read")
    threshold: float = Field(0.5, ge=0, le=1, description="texels above it are selected")


SELECTION_KEYS = ("group", "groups", "boundary", "box", "sphere", "halfspace", "image")


class Selection(Table):
    """Selection: exactly one of its region keys, optionally inverted."""

    group: str | None = Field(None, description="a vertex group (primitive sides included)")
    groups: Annotated[list[str], Field(min_length=1)] | None = Field(
        None, description="union of vertex groups")
    boundary: bool | None = Field(None, description="true: all boundary vertices")
    box: BoxRegion | None = Field(None, description="vertices inside an axis-aligned box")
    sphere: SphereRegion | None = Field(None, description="vertices inside a sphere")
    halfspace: HalfSpaceRegion | None = Field(None, description="vertices on one side of a plane")
    image: ImageRegion | None = Field(None, description="vertices whose UV texel passes a "
                                                        "threshold")
    invert: bool = Field(False, description="select the complement")

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        found = [k for k in SELECTION_KEYS if k in data]
        errors = []
        if len(found) != 1:
            what = "has no selection key" if not found else (
                f"has {len(found)} selection keys ({', '.join(found)})")
            errors.append(problem((), data, f"{what}; expected exactly one of "
                                  + ", ".join(SELECTION_KEYS)))
        if data.get("boundary") is False:
            errors.append(problem(("boundary",), False, "false selects nothing; expected "
                                  "boundary = true (use invert to select the interior)"))
        return errors


def mask_field() -> Any:
    """Annotated type of a layer mask: a scalar field, a float, or a selection table."""
    members = tuple(FIELD_TYPES.items()) + (("selection", Selection),)
    union = Union[(Annotated[float, Tag("number")],)
                  + tuple(Annotated[m, Tag(t)] for t, m in members)]
    return Annotated[union, Discriminator(_tag), BeforeValidator(_field_coercer(None, None, True)),
                     Choice(members, "scalar field or selection"),
                     Doc("scalar field, float or selection")]
