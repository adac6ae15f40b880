"""Settings of the base surface: the `[surface]` table."""
from __future__ import annotations

from typing import Literal

from pydantic import Field
from pydantic_core import InitErrorDetails

from foldgen.settings.fields import Vec3Positive
from foldgen.settings.table import Table
from foldgen.settings.types import PathStr, number_at, problem, vector


PRIMITIVES = ("grid", "disk", "annulus", "cylinder", "torus", "sphere", "capsule", "box")


class SurfaceSettings(Table):
    """`[surface]`: the base surface, a primitive or a mesh file (exactly one)."""

    primitive: Literal[PRIMITIVES] | None = Field(None, description="built-in surface "
                                                                    "(exclusive with file)")
    file: PathStr | None = Field(None, description="OBJ, PLY, STL, GLB/GLTF mesh, relative to "
                                                   "the recipe (exclusive with primitive)")
    edge_length: float = Field(0.02, gt=0, le=1000, description="target edge length: a primitive's "
                                   "triangulation; a mesh file is subdivided 1-to-4 until no "
                                   "edge is longer")
    size: vector(2, positive=True) = Field([1.0, 1.0], description="grid: extent in x and y "
                                                                   "(z = 0, centred)")
    radius: float = Field(0.5, ge=1e-6, description="disk, cylinder, sphere, capsule radius; "
                                                 "annulus outer radius")
    inner_radius: float = Field(0.25, ge=1e-6, description="annulus inner radius (< radius)")
    height: float = Field(1.0, ge=1e-6, description="cylinder / capsule length of the straight "
                                                 "part (along z, centred)")
    capped: bool = Field(False, description="cylinder: close both ends with disks")
    major_radius: float = Field(0.5, ge=1e-6, description="torus: centre circle radius (around z)")
    minor_radius: float = Field(0.15, ge=1e-6, description="torus: tube radius (< major_radius)")
    box_size: Vec3Positive = Field([1.0, 1.0, 1.0], description="box extents")
    subdivision: Literal["midpoint", "loop"] = Field(
        "midpoint", description="file: how each 1-to-4 subdivision places the new points: "
        "\"midpoint\" keeps the input's facets; \"loop\" moves them toward the smooth "
        "surface of the input taken as a control cage (a low-poly model meant to be seen "
        "subdivided; foldgen/surface/refine.py)")
    scale: float = Field(1.0, gt=0, description="file: uniform scale applied after loading")
    repair: bool = Field(True, description="file: repair what can be repaired, with a report "
                                           "line; false refuses a broken mesh instead")
    repair_nonmanifold: bool = Field(False, description="file: drop the faces beyond two on an "
                                     "edge and split bow-tie vertices, with report lines; false "
                                     "refuses a non-manifold mesh")

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        errors = []
        if "primitive" in data and "file" in data:
            errors.append(problem(("file",), data["file"], "given together with primitive "
                                  f"= {data['primitive']!r}; expected exactly one of "
                                  "'primitive' and 'file'"))
        elif "primitive" not in data and "file" not in data:
            errors.append(problem(("primitive",), data, "the base surface needs "
                                  "primitive = \"grid\" (or another primitive) or "
                                  "file = \"mesh.obj\"", missing=True))
        kind = data.get("primitive")
        outer, inner = number_at(data, "radius", 0.5), number_at(data, "inner_radius", 0.25)
        if kind == "annulus" and outer and inner and inner >= outer:
            errors.append(problem(("inner_radius",), inner, f"is not below radius {outer!r}; "
                                  "expected 0 < inner_radius < radius"))
        major, minor = number_at(data, "major_radius", 0.5), number_at(data, "minor_radius", 0.15)
        if kind == "torus" and major and minor and minor >= major:
            errors.append(problem(("minor_radius",), minor, f"is not below major_radius "
                                  f"{major!r}; expected 0 < minor_radius < major_radius"))
        return errors


