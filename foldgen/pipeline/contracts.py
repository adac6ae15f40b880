"""Typed contracts between the pipeline's stages: what each stage receives and what it hands on.

Each stage has an input type (its settings, taken from the recipe's settings models by field
name) and reads nothing else of the recipe, so its cache key is computed from exactly what it
receives (:func:`stage_keys`: the input's canonical JSON, input files by content, chained to the
upstream stage's key), not from a hand-kept list of recipe sections.

Outputs are read back from the stage's folder by ``load`` whether the stage ran in this process
or was re-used from the cache (:class:`Outputs` memoises the load), so a bake from a cached solve
and a bake in the same process see the same arrays, bit for bit; the pins travel with the solve
(``pins.npz``).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path
from typing import Any, cast

import numpy as np

import foldgen
from foldgen.settings import (BakeSettings, Constraint, ExpansionLayer, FoldSettings,
                              ForceSettings, RecipeModel, RemeshSettings, RenderSettings,
                              SolverSettings, SurfaceSettings)

STAGE_ORDER = ("solve", "bake", "render")

# The foldgen sources each stage's output depends on, relative to the package. Their content
# joins the stage's key (:func:`code_digest`), so a cache filled by other code is not served:
# the version string alone stayed 0.1.0 through many solver changes (a self-contact change
# moved the tarp's solve from 1,572 to 1,583 iterations under the same key). Comments count
# too, so an edit re-runs a stage that would have come out the same: correct, only slower.
STAGE_CODE: dict[str, tuple[str, ...]] = {
    "solve": ("__init__.py", "errors.py", "settings", "io", "surface", "textures.py",
              "_heightfield.py", "_intersect.py", "expansion", "remesh", "solver", "analysis",
              "pipeline/stages.py", "pipeline/adapt.py", "pipeline/stage_remesh.py",
              "pipeline/warm.py", "pipeline/produce.py", "pipeline/contracts.py"),
    "bake": ("bake", "mitsuba", "io", "surface", "pipeline/produce.py"),
    "render": ("render", "mitsuba", "io", "bake/raster.py", "pipeline/produce.py"),
}


class _Input:
    """Shared by the input types: built from a recipe by field name, hashed by content."""

    @classmethod
    def of(cls, model: RecipeModel):
        """The stage's input from a validated recipe: each field is the recipe key of its name
        (the render's Mitsuba ``variants`` preference list for the bake's ray caster)."""
        values: dict[str, Any] = {}
        for f in fields(cast(Any, cls)):
            if f.name == "variants":
                values[f.name] = tuple(model.render.variants)
            elif f.name == "growth":
                values[f.name] = wants_growth(model)
            else:
                value = getattr(model, f.name)
                values[f.name] = tuple(value) if isinstance(value, list) else value
        return cls(**values)

    def key_data(self, files: dict[str, Path] | None = None,
                 digest=None) -> dict[str, Any]:
        """JSON-ready content of the input; values at the key paths of ``files`` (recipe key
        path -> absolute path) are replaced by ``"sha256:<digest>"`` of the file."""
        data: dict[str, Any] = {}
        for f in fields(cast(Any, self)):
            value = getattr(self, f.name)
            if f.name == "growth" and not value:
                continue          # absent unless asked: the solve's files are the same then
            if isinstance(value, tuple):
                data[f.name] = [_dump(v) for v in value]
            else:
                data[f.name] = _dump(value)
        if files:
            from foldgen.recipe.keypaths import set_key
            from foldgen.recipe.walk import parse_path

            for where, path in sorted(files.items()):
                parts = parse_path(where)
                if parts and parts[0] in data:
                    data = set_key(data, parts, "sha256:" + digest(path))
        return data


def _dump(value: Any) -> Any:
    return value.model_dump(mode="json", by_alias=True, exclude_none=True) \
        if hasattr(value, "model_dump") else value


def wants_growth(model: RecipeModel) -> bool:
    """Whether a later stage shows the growth (``bake.growth_animation``,
    ``render.growth_frames``), so the solve must keep every stage's equilibrium."""
    return bool((model.bake.enabled and model.bake.growth_animation)
                or (model.render.enabled and model.render.growth_frames > 0))


@dataclass(frozen=True)
class SolveInput(_Input):
    """What the solve stage receives: surface, growth, constraints, loads, solver settings,
    and ``growth`` (keep the stages' equilibria: :func:`wants_growth`)."""

    seed: int
    surface: SurfaceSettings
    expansion: tuple[ExpansionLayer, ...]
    folds: FoldSettings
    constraint: tuple[Constraint, ...]
    forces: ForceSettings
    # settings.colliders.Collider specs (a tagged union built at import: Any for the checker)
    collider: tuple[Any, ...]
    solver: SolverSettings
    remesh: RemeshSettings
    growth: bool = False


@dataclass(frozen=True)
class BakeInput(_Input):
    """What the bake stage receives besides the solve's output."""

    bake: BakeSettings
    variants: tuple[str, ...]          # render.variants: Mitsuba back ends of the ray caster


@dataclass(frozen=True)
class RenderInput(_Input):
    """What the render stage receives besides the solve's and the bake's outputs."""

    render: RenderSettings


INPUT_TYPES: dict[str, type[_Input]] = {"solve": SolveInput, "bake": BakeInput,
                                        "render": RenderInput}


def stage_inputs(model: RecipeModel) -> dict[str, _Input]:
    """Every stage's input for one validated recipe."""
    return {stage: INPUT_TYPES[stage].of(model) for stage in STAGE_ORDER}


def code_digest(stage: str, root: Path | None = None) -> str:
    """sha256 (16 hex digits) of the sources in ``STAGE_CODE[stage]``, paths and bytes, under
    ``root`` (default: the installed foldgen package, read once per process)."""
    if root is None:
        return _installed_digest(stage)
    return _digest(stage, Path(root))


@lru_cache(maxsize=None)
def _installed_digest(stage: str) -> str:
    return _digest(stage, Path(foldgen.__file__).resolve().parent)


def _digest(stage: str, root: Path) -> str:
    digest = hashlib.sha256()
    for entry in STAGE_CODE[stage]:
        path = root / entry
        for source in (sorted(path.rglob("*.py")) if path.is_dir() else [path]):
            digest.update(source.relative_to(root).as_posix().encode() + b"\0")
            digest.update(source.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def stage_keys(inputs: dict[str, _Input], files: dict[str, Path] | None = None, *,
               solve_key: str | None = None) -> dict:
    """Key of every stage: sha256 of its input's content and its code (:func:`code_digest`)
    chained to the upstream key (the first stage's upstream is the foldgen version), first
    16 hex digits.

    ``solve_key`` replaces the solve's own key (a warm-started solve's,
    :func:`foldgen.pipeline.warm.warm_key`), and the bake and render keys chain to it."""
    from foldgen.recipe.variants import file_digest

    keys, upstream = {}, foldgen.__version__
    for stage in STAGE_ORDER:
        blob = json.dumps({"upstream": upstream, "stage": stage, "code": code_digest(stage),
                           "data": inputs[stage].key_data(files, file_digest)},
                          sort_keys=True, separators=(",", ":"), default=str)
        upstream = hashlib.sha256(blob.encode()).hexdigest()[:16]
        if stage == "solve" and solve_key is not None:
            upstream = solve_key
        keys[stage] = upstream
    return keys


def solve_key_data(inp: SolveInput, files: dict[str, Path] | None = None) -> dict:
    """The solve input's key data, files by content (what :func:`stage_keys` hashes)."""
    from foldgen.recipe.variants import file_digest

    return inp.key_data(files, file_digest)


@dataclass(frozen=True, eq=False)
class SolveOutput:
    """What the solve hands on: the rest surface and the folded positions, with the pins.

    Attributes
    ----------
    surface : foldgen.surface.mesh.Surface
        The solved (possibly refined) rest surface, with its vertex attributes.
    folded : (n, 3) float64
        Equilibrium positions.
    vertex_factor : (n,) float or None
        Largest growth factor per vertex (previews).
    height : (n,) float or None
        Fold height along the rest normal.
    fixed : (n,) bool or None
        Pinned vertices (the bake's simplifier keeps them).
    growth : (k, n, 3) float32 or None
        The base, then each stage's equilibrium (``growth.npz``, when the input asked for it).
    """

    surface: Any
    folded: np.ndarray
    vertex_factor: np.ndarray | None
    height: np.ndarray | None
    fixed: np.ndarray | None
    growth: np.ndarray | None = None

    REST, FOLDED, PINS, GROWTH = "rest.ply", "folded.ply", "pins.npz", "growth.npz"

    def save(self, folder: Path, *, rest_attributes: dict | None = None,
             folded_attributes: dict | None = None) -> None:
        """Write rest.ply, folded.ply (positions in float64) and pins.npz into ``folder``."""
        from foldgen.surface.io import save_mesh

        folder = Path(folder)
        save_mesh(folder / self.REST, self.surface, vertex_attributes=rest_attributes)
        save_mesh(folder / self.FOLDED, self.surface.with_vertices(self.folded),
                  vertex_attributes=folded_attributes)
        fixed = np.zeros(0, bool) if self.fixed is None else np.asarray(self.fixed, bool)
        np.savez_compressed(folder / self.PINS, fixed=fixed, has_pins=self.fixed is not None)

    def save_growth(self, folder: Path, frames) -> None:
        """Write ``growth.npz``: ``frames`` (k of (n, 3)) as float32, enough for animation
        (the GLB and USD store float32)."""
        np.savez_compressed(Path(folder) / self.GROWTH,
                            positions=np.asarray(np.stack(frames), dtype=np.float32))

    @classmethod
    def load(cls, folder: Path) -> SolveOutput:
        """Read a solve folder written by :meth:`save` (and :meth:`save_growth`)."""
        from foldgen.surface.io import load_mesh

        folder = Path(folder)
        rest, _ = load_mesh(folder / cls.REST, repair=False)
        folded, _ = load_mesh(folder / cls.FOLDED, repair=False)
        fixed = None
        if (folder / cls.PINS).is_file():
            with np.load(folder / cls.PINS) as pins:
                fixed = pins["fixed"] if bool(pins["has_pins"]) else None
        growth = None
        if (folder / cls.GROWTH).is_file():
            with np.load(folder / cls.GROWTH) as data:
                growth = data["positions"]
        return cls(surface=rest, folded=folded.vertices,
                   vertex_factor=rest.vertex_attributes.get("expansion_factor"),
                   height=folded.vertex_attributes.get("height"), fixed=fixed, growth=growth)


@dataclass(frozen=True, eq=False)
class BakeOutput:
    """What the bake hands on to the render's comparison sheet: the LOD as written to lod.glb
    (split at UV seams, float32 as stored) and its maps. The bake core writes the folder
    itself (maps are streamed to disk); this reads it back."""

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    tangents: np.ndarray
    normals: np.ndarray | None
    normal_map_path: Path
    displacement_map_path: Path

    @classmethod
    def load(cls, folder: Path) -> BakeOutput | None:
        """The LOD of a bake folder; None where the bake wrote no lod.glb (disabled)."""
        from foldgen.io.glb_read import read_glb

        folder = Path(folder)
        if not (folder / "lod.glb").is_file():
            return None
        mesh = read_glb(folder / "lod.glb")
        uv = mesh["TEXCOORD_0"].copy()
        uv[:, 1] = 1.0 - uv[:, 1]      # glTF stores v from the top; the maps use OpenGL's
        return cls(vertices=mesh["POSITION"], faces=mesh["indices"], uv=uv,
                   tangents=mesh["TANGENT"], normals=mesh.get("NORMAL"),
                   normal_map_path=folder / "maps" / "normal.exr",
                   displacement_map_path=folder / "maps" / "displacement.exr")

    def as_compare_lod(self) -> dict:
        """The dict :func:`foldgen.render.compare.render_comparison` takes."""
        return {"vertices": self.vertices, "faces": self.faces, "uv": self.uv,
                "tangents": self.tangents, "normals": self.normals,
                "normal_map_path": self.normal_map_path,
                "displacement_map_path": self.displacement_map_path}


OUTPUT_TYPES: dict[str, Any] = {"solve": SolveOutput, "bake": BakeOutput}


class Outputs:
    """Upstream outputs of one variant, each loaded once from its stage folder: the same
    ``load`` serves a stage that ran in this process and one re-used from the cache."""

    def __init__(self, folders: dict[str, Path]):
        self.folders = dict(folders)
        self._loaded: dict[str, Any] = {}

    def __getitem__(self, stage: str):
        if stage not in self._loaded:
            self._loaded[stage] = OUTPUT_TYPES[stage].load(self.folders[stage])
        return self._loaded[stage]
