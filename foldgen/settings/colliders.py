"""Collider specs: the `[[collider]]` tables, one model per collider type."""
from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, BeforeValidator, Discriminator, Field, Tag
from pydantic_core import InitErrorDetails

from foldgen.settings.fields import Vec3, Vec3NonZero, Vec3Positive, unknown_tag
from foldgen.settings.table import Table
from foldgen.settings.types import (Choice, Doc, PathStr, kind_of, number_at, problem,
                                    recipe_error)


class ColliderBase(Table):
    margin: float = Field(0.002, ge=0, description="thickness kept between surface and "
                                                   "collider")
    friction: float = Field(0.0, ge=0, le=1, description="tangential damping of contacts")


class PlaneCollider(ColliderBase):
    """`[[collider]]` `type = "plane"`: an infinite plane."""

    type: Literal["plane"] = Field("plane", description="collider kind")
    point: Vec3 = Field([0.0, 0.0, 0.0], description="a point on the plane")
    normal: Vec3NonZero = Field([0.0, 0.0, 1.0], description="the free side")


class SphereCollider(ColliderBase):
    """`[[collider]]` `type = "sphere"`."""

    type: Literal["sphere"] = Field("sphere", description="collider kind")
    center: Vec3 = Field([0.0, 0.0, 0.0], description="centre")
    radius: float = Field(gt=0, description="sphere radius")


class BoxCollider(ColliderBase):
    """`[[collider]]` `type = "box"`: an axis-aligned box."""

    type: Literal["box"] = Field("box", description="collider kind")
    center: Vec3 = Field([0.0, 0.0, 0.0], description="centre")
    size: Vec3Positive = Field(description="box full extents [x, y, z]")


class CapsuleCollider(ColliderBase):
    """`[[collider]]` `type = "capsule"`: a segment swept by a sphere."""

    type: Literal["capsule"] = Field("capsule", description="collider kind")
    start: Vec3 = Field(description="segment start")
    end: Vec3 = Field(description="segment end")
    radius: float = Field(gt=0, description="capsule radius (distance from the segment)")


class TorusCollider(ColliderBase):
    """`[[collider]]` `type = "torus"`."""

    type: Literal["torus"] = Field("torus", description="collider kind")
    center: Vec3 = Field([0.0, 0.0, 0.0], description="centre")
    major_radius: float = Field(gt=0, description="centre circle radius")
    minor_radius: float = Field(gt=0, description="tube radius (< major_radius)")
    axis: Vec3NonZero = Field([0.0, 0.0, 1.0], description="torus axis")

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        major, minor = number_at(data, "major_radius", None), number_at(data, "minor_radius", None)
        if major and minor and 0 < major <= minor:
            return [problem(("minor_radius",), minor, f"is not below major_radius {major!r}; "
                            "expected 0 < minor_radius < major_radius")]
        return []


class MeshCollider(ColliderBase):
    """`[[collider]]` `type = "mesh"`: a closed triangle mesh."""

    type: Literal["mesh"] = Field("mesh", description="collider kind")
    file: PathStr = Field(description="closed triangle mesh, relative to the recipe")


COLLIDER_TYPES = {"plane": PlaneCollider, "sphere": SphereCollider, "box": BoxCollider,
                  "capsule": CapsuleCollider, "torus": TorusCollider, "mesh": MeshCollider}


def _collider_check(value: Any) -> Any:
    if isinstance(value, BaseModel):
        return value
    if not isinstance(value, dict):
        raise recipe_error(f"wrong type ({kind_of(value)}); expected a table ([[collider]])")
    if "type" not in value:
        raise recipe_error("collider kind: one of " + ", ".join(f'"{t}"' for t in COLLIDER_TYPES),
                           key="type", missing=True)
    if value["type"] not in COLLIDER_TYPES:
        raise unknown_tag(value["type"], COLLIDER_TYPES, "collider type")
    return value


_COLLIDER_MEMBERS = tuple(COLLIDER_TYPES.items())
Collider = Annotated[Union[tuple(Annotated[m, Tag(t)] for t, m in _COLLIDER_MEMBERS)],
                     Discriminator(lambda v: v.get("type") if isinstance(v, dict) else v.type),
                     BeforeValidator(_collider_check), Choice(_COLLIDER_MEMBERS, "collider"),
                     Doc("collider table")]


