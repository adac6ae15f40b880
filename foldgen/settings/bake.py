"""Settings of the bake stage: the `[bake]` table."""
from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field
from pydantic_core import InitErrorDetails

from foldgen.settings.table import Table
from foldgen.settings.types import LodFaces, auto_or, problem


class BakeSettings(Table):
    """`[bake]`: LOD and texture maps."""

    enabled: bool = Field(True, description="run the bake stage")
    lod: Literal["simplified", "base"] = Field("simplified", description="simplified folded "
                                                                         "surface, or the base")
    lod_faces: LodFaces = Field(5000, description="LOD triangle count (a list makes several LODs)")
    resolution: int = Field(2048, ge=16, le=16384, description="map size in texels (each map "
                                                                "is resolution² texels; see "
                                                                "limits.max_texels)")
    padding: int = Field(8, ge=0, le=64, description="texels of edge padding around charts")
    max_distance: auto_or(float, minimum=0, inclusive=False, doc='"auto" or float > 0') = Field(
        "auto", description="ray length limit from the LOD to the high-res surface")
    formats: Annotated[list[Literal["ply", "obj", "glb", "usd"]], Field(min_length=1)] = Field(
        ["ply", "glb"], description="geometry files written (usd: lod.usda, needs the usd extra)")
    obj_up_axis: Literal["y", "z"] = Field("y", description="up axis of the OBJ files (glTF is "
                                                             "always +Y up, PLY and USD +Z up)")
    normal_maps: Annotated[list[Literal["opengl", "directx"]], Field(min_length=1)] = Field(
        ["opengl"], description="normal-map PNG conventions (OpenGL is always written; directx "
                                "adds maps/normal_directx.png, green flipped)")
    growth_animation: bool = Field(False, description="write the growth of the high-res "
                                   "surface, the base then each solver stage's equilibrium: "
                                   "growth.glb (morph targets and a linear animation) and, with "
                                   "\"usd\" in formats, growth.usda (time samples)")

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        formats = data.get("formats")
        if isinstance(formats, list) and all(isinstance(f, str) for f in formats) and (
                len(set(formats)) != len(formats)):
            return [problem(("formats",), formats, "lists a format twice; expected each once")]
        return []


