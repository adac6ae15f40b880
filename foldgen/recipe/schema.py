"""The recipe schema: pydantic models implementing docs/recipe-keys.md.

Every table is strict (no string-to-number coercion), frozen and closed to unknown keys; every
field carries the description that `foldgen keys` prints. Cross-key rules are checked on the raw
table so they are reported together with the per-key errors (see :class:`fields.Table`).
"""
from __future__ import annotations

import re
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, BeforeValidator, Discriminator, Field, Tag

from foldgen.recipe.fields import (Direction, Selection, Table, Vec3, Vec3NonZero, Vec3Positive,
                                   mask_field, scalar_field, unknown_tag)
from foldgen.recipe.types import (Choice, Doc, LodFaces, PathKey, PathStr, Resolution, auto_or,
                                  auto_or_bool,
                                  is_number, kind_of, problem, recipe_error, vector)

PRIMITIVES = ("grid", "disk", "annulus", "cylinder", "torus", "sphere", "capsule", "box")
SCENES = ("studio", "clay", "backlit")


def _num(data: dict, key: str, default: float) -> float | None:
    value = data.get(key, default)
    return value if is_number(value) else None


class Surface(Table):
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
    scale: float = Field(1.0, gt=0, description="file: uniform scale applied after loading")
    repair: bool = Field(True, description="file: repair what can be repaired, with a report "
                                           "line; false refuses a broken mesh instead")
    repair_nonmanifold: bool = Field(False, description="file: drop the faces beyond two on an "
                                     "edge and split bow-tie vertices, with report lines; false "
                                     "refuses a non-manifold mesh")

    @classmethod
    def table_problems(cls, data):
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
        outer, inner = _num(data, "radius", 0.5), _num(data, "inner_radius", 0.25)
        if kind == "annulus" and outer and inner and inner >= outer:
            errors.append(problem(("inner_radius",), inner, f"is not below radius {outer!r}; "
                                  "expected 0 < inner_radius < radius"))
        major, minor = _num(data, "major_radius", 0.5), _num(data, "minor_radius", 0.15)
        if kind == "torus" and major and minor and minor >= major:
            errors.append(problem(("minor_radius",), minor, f"is not below major_radius "
                                  f"{major!r}; expected 0 < minor_radius < major_radius"))
        return errors


class ExpansionLayer(Table):
    """`[[expansion]]`: one expansion layer; layers compose as F = F_k ··· F_1."""

    type: Literal["unidirectional", "isotropic", "ellipse"] = Field(
        "unidirectional", description="tensor kind")
    factor: float = Field(1.5, gt=0, le=100, description="s (unidirectional, isotropic); < 1 "
                                                          "contracts")
    factors: vector(2, positive=True) | None = Field(
        None, description="ellipse (required): (s1 along direction, s2 across)")
    angle: float = Field(0.0, description="ellipse: extra rotation of the ellipse's axis from "
                                          "direction, degrees")
    direction: Direction = Field({"uv_angle": 0.0}, description="direction spec")
    magnitude: scalar_field() = Field(1.0, description="w: the layer's effective factor is "
                                                       "1 + w·(s − 1)")
    mask: mask_field() | None = Field(None, description="multiplies w (a selection gives 1 "
                                                        "inside, 0 outside)")
    samples: int = Field(5, ge=1, le=64, description="samples per edge when integrating the "
                                                     "growth along the edge")
    name: str = Field("", description="label")

    @classmethod
    def table_problems(cls, data):
        errors = []
        kind = data.get("type", "unidirectional")
        if kind == "ellipse":
            if "factors" not in data:
                errors.append(problem(("factors",), data, "ellipse layers need factors = "
                                      "[s1, s2] (along and across direction)", missing=True))
            if "factor" in data:
                errors.append(problem(("factor",), data["factor"], "ellipse layers use "
                                      "'factors'; expected factors = [s1, s2] instead"))
        elif kind in ("unidirectional", "isotropic"):
            for key in ("factors", "angle"):
                if key in data:
                    errors.append(problem((key,), data[key], f"is only used by type "
                                          f"'ellipse' (this layer is '{kind}'); expected "
                                          f"type = \"ellipse\" or no '{key}'"))
        direction, magnitude = data.get("direction"), data.get("magnitude")
        if isinstance(direction, dict) and direction.get("follow_stroke") is True and not (
                isinstance(magnitude, dict) and magnitude.get("type") == "stroke"):
            errors.append(problem(("direction", "follow_stroke"), True, "needs a stroke "
                                  "magnitude; expected magnitude = {type = \"stroke\", ...}"))
        return errors


class Folds(Table):
    """`[folds]`: fold shape."""

    wavelength: scalar_field(gt=0) = Field(0.05, description="λ, metres")
    regularity: scalar_field(ge=0) = Field(0.05, description="Λ, metres: coherence length scale "
                                                             "along the ridges")
    side: Literal["random", "out", "in"] = Field("random", description="preferred side along "
                                                                       "the oriented normal")
    side_bias: float = Field(0.02, ge=0, description="magnitude of k_pi (relative)")


class Constraint(Table):
    """`[[constraint]]`: a pin or rigid region on a selection."""

    type: Literal["pin", "axis", "plane", "rigid"] = Field(
        "pin", description="pin: fixed; axis: moves only along `axis`; plane: moves only in the "
                           "plane of `normal`; rigid: the region moves as one rigid body")
    select: Selection = Field(description="the constrained vertices (a selection table)")
    axis: Vec3NonZero | None = Field(None, description="direction of motion (required for "
                                                       "type axis)")
    normal: Vec3NonZero | None = Field(None, description="normal of the plane of motion "
                                                         "(required for type plane)")
    name: str = Field("", description="label")

    @classmethod
    def table_problems(cls, data):
        errors = []
        kind = data.get("type", "pin")
        for key, owner in (("axis", "axis"), ("normal", "plane")):
            if kind == owner and key not in data:
                errors.append(problem((key,), data, f"type '{owner}' constraints need "
                                      f"{key} = [x, y, z]", missing=True))
            elif kind != owner and key in data and isinstance(kind, str):
                errors.append(problem((key,), data[key], f"is only used by type '{owner}' "
                                      f"(this constraint is '{kind}'); expected "
                                      f"type = \"{owner}\" or no '{key}'"))
        return errors


class Forces(Table):
    """`[forces]`: gravity and loads."""

    gravity: Vec3 = Field([0.0, 0.0, 0.0], description="acceleration, m/s²")
    density: float = Field(0.2, gt=0, description="areal density kg/m² (gravity force = "
                                                  "density · area · g)")
    load: Vec3 = Field([0.0, 0.0, 0.0], description="constant force per unit area, N/m²")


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
    def table_problems(cls, data):
        major, minor = _num(data, "major_radius", None), _num(data, "minor_radius", None)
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


class Solver(Table):
    """`[solver]`: equilibrium search."""

    stretch_stiffness: float = Field(1.0, gt=0, description="μ of Hooke's law (4.2)")
    incompressibility: float = Field(0.5, ge=0, description="λ of Hooke's law (4.2)")
    curvature_stiffness: float = Field(1.0, ge=0, description="k_κ (4.4), relative")
    pressure: float = Field(1.0, ge=0, description="k_p (4.5), relative")
    stages: auto_or(int, minimum=1, inclusive=True, doc='"auto" or int >= 1') = Field(
        "auto", description="number of partial expansions")
    plasticity: float = Field(0.0, ge=0, le=1, description="ε: l0 ← (1−ε) l0 + ε l at each "
                                                           "stage's equilibrium")
    tolerance: float = Field(1e-3, gt=0, description="relative residual at which a stage is in "
                                                     "equilibrium")
    max_iterations: int = Field(20000, ge=1, description="per stage; reaching it is an error "
                                                         "unless allow_unconverged")
    allow_unconverged: bool = Field(False, description="accept a stage that reached "
                                                       "max_iterations")
    method: Literal["fire", "explicit", "lbfgs"] = Field("fire", description="equilibrium search")
    backend: Literal["numba", "numpy"] = Field("numba", description="force kernels")
    multilevel: auto_or(int, minimum=0, inclusive=True, doc='"auto" or int >= 0') = Field(
        "auto", description="coarse levels solved first on subdivided meshes (0: one mesh)")
    settle: bool = Field(True, description="after the growth, fade the fold pressure out and "
                                           "relax membrane + bending to equilibrium "
                                           "(docs/solver.md)")
    settle_rounds: int = Field(3, ge=0, description="rounds of the pressure fade-out")
    settle_decay: float = Field(0.3, ge=0, lt=1, description="pressure factor per settle round")
    settle_bending: float = Field(0.1, ge=0, description="bending stiffness of the settle phase, "
                                                         "relative to μ ν²")
    foundation: float = Field(0.0, ge=0, description="stiffness of an elastic foundation holding "
                                                     "the surface near its base along the normal "
                                                     "(relative; 0: none)")
    self_contact: auto_or_bool(doc='"auto" or bool') = Field(
        "auto", description="keep the sheet from passing through itself (vertex-triangle and "
                            "edge-edge repulsion, docs/solver.md); \"auto\": on where the growth "
                            "can pack folds (area gain >= 1.25) or a collider or foundation "
                            "presses them")
    collider_cushion: bool = Field(True, description="smooth penalty layer of the contact "
                                                     "thickness over every collider "
                                                     "(docs/solver.md)")
    contact_thickness: float = Field(0.5, gt=0, description="self-contact and cushion "
                                                            "thickness relative to the local "
                                                            "edge length")
    contact_stiffness: float = Field(10.0, gt=0, description="self-contact penalty stiffness "
                                                             "relative to μ")


class Remesh(Table):
    """`[remesh]`: adaptive refinement while folds form."""

    enabled: bool = Field(True, description="remesh between stages")
    edges_per_wavelength: int = Field(8, ge=2, description="target edges per fold wavelength")
    split_ratio: float = Field(1.5, gt=1, description="split edges longer than this × target (above √2 so a checkerboard grid at the target keeps its diagonals)")
    collapse_ratio: float = Field(0.5, gt=0, lt=1, description="collapse edges shorter than "
                                                               "this × target")
    normal_angle: float = Field(20.0, gt=0, lt=180, description="degrees of normal change "
                                                                "that call for refinement")
    min_angle: float = Field(20.0, gt=0, lt=60, description="degrees: smallest triangle angle "
                                                            "aimed for")
    strict: bool = Field(False, description="fail instead of warning when mesh quality "
                                            "invariants are violated")

    @classmethod
    def table_problems(cls, data):
        split, collapse = _num(data, "split_ratio", 1.5), _num(data, "collapse_ratio", 0.5)
        # A split edge's halves must not be collapse candidates, or the two undo each other
        # (RemeshParams refuses it too).
        if split and collapse and split > 1 and 0 < collapse < 1 and not collapse * 2 < split:
            return [problem(("collapse_ratio",), collapse, f"is not below split_ratio / 2 = "
                            f"{split / 2:g}; expected collapse_ratio < split_ratio / 2")]
        return []


class Bake(Table):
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

    @classmethod
    def table_problems(cls, data):
        formats = data.get("formats")
        if isinstance(formats, list) and all(isinstance(f, str) for f in formats) and (
                len(set(formats)) != len(formats)):
            return [problem(("formats",), formats, "lists a format twice; expected each once")]
        return []


class Render(Table):
    """`[render]`: Mitsuba look-dev renders."""

    enabled: bool = Field(True, description="run the render stage")
    variants: Annotated[list[str], Field(min_length=1)] = Field(
        ["cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb"], description="Mitsuba variants, first "
                                                                  "that loads is used")
    scene: Annotated[str, PathKey(builtins=SCENES), Doc('"studio" | "clay" | "backlit" | path')] \
        = Field("studio", description="built-in look-dev scene, or a scene file")
    resolution: Resolution = Field([512, 512], description="[width, height] in pixels")
    spp: int = Field(64, ge=1, le=65536, description="samples per pixel (see "
                                                      "limits.max_render_samples)")
    turntable_frames: int = Field(8, ge=0, le=3600, description="frames of the turntable "
                                                                "(0: none)")
    elevation: float = Field(25.0, ge=-90, le=90, description="camera elevation, degrees")
    fov: float = Field(35.0, ge=1, le=179, description="camera field of view, degrees")
    material: Literal["clay", "cloth", "plastic"] = Field("cloth", description="surface look")
    compare: bool = Field(True, description="render the before/after comparison sheet")


class Limits(Table):
    """`[limits]`: resource limits checked before anything runs (`foldgen validate` too)."""

    max_vertices: float = Field(1e6, ge=1, le=5e6, description="vertices of the solved "
                                "surface: base surface after file subdivision and fold "
                                "refinement (estimated from area / edge², λ / "
                                "remesh.edges_per_wavelength); about 8 KB of peak memory each; "
                                "at most the primitives' own guard, 5e6")
    max_texels: float = Field(67108864, ge=1, description="bake texels: "
                              "bake.resolution² × number of LODs (8192² by default)")
    max_render_samples: float = Field(1e10, ge=1, description="render samples: width × height "
                                      "× spp × turntable frames")
    max_variants: float = Field(1024, ge=1, description="variants of the [variants] product")
    max_image_pixels: float = Field(67108864, ge=1, le=268435456, description="width × height "
                                    "of each input image (read from its header before "
                                    "decoding)")


_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


class RecipeModel(Table):
    """Top level of a recipe."""

    name: Annotated[str, Doc("str", default="file stem")] | None = Field(
        None, description="recipe name, names out/<name>/")
    description: str = Field("", description="free text")
    extends: str | None = Field(None, description="base recipe merged under this one (tables "
                                                  "merge key by key; arrays and lists replace)")
    seed: int = Field(0, ge=0, description="seed of every random choice")
    surface: Surface = Field(description="the base surface ([surface] table)")
    expansion: list[ExpansionLayer] = Field([], description="expansion layers, composed in order")
    folds: Folds = Field({}, description="fold shape")
    constraint: list[Constraint] = Field([], description="pins and rigid regions")
    forces: Forces = Field({}, description="gravity and loads")
    collider: list[Collider] = Field([], description="obstacles")
    solver: Solver = Field({}, description="equilibrium search settings")
    remesh: Remesh = Field({}, description="remeshing settings")
    bake: Bake = Field({}, description="bake settings")
    render: Render = Field({}, description="render settings")
    limits: Limits = Field({}, description="resource limits checked before running")
    variants: dict[str, Any] = Field({}, description="key path → list of values (product), "
                                                     "plus optional zip")

    @classmethod
    def table_problems(cls, data):
        name = data.get("name")
        if isinstance(name, str) and not _NAME.match(name):
            return [problem(("name",), name, "is not usable as a folder name; expected "
                            "letters, digits, '.', '_' or '-' (starting with a letter or digit)")]
        return []
