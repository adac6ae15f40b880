"""USD export of a bake (``bake.formats`` has "usd"): needs usd-core, ``pip install 'foldgen[usd]'``.

``lod.usda`` holds, under the default prim ``/foldgen``:

* ``/foldgen/lod``: UsdGeom Mesh, the LOD as the GLB has it (split at UV seams), triangles,
  ``subdivisionScheme = "none"`` (a USD mesh is Catmull-Clark unless told otherwise), vertex
  ``normals``, ``primvars:st`` (USD's st has its origin at the bottom-left, as the bake), and the
  MikkTSpace tangents as ``primvars:foldgen:tangent`` / ``primvars:foldgen:bitangentSign``;
* ``/foldgen/folded``: the folded high-res surface, a second Mesh;
* ``/foldgen/materials/folded``: UsdPreviewSurface, bound to the LOD. ``normal`` reads
  ``maps/normal.png`` through a UsdUVTexture with ``sourceColorSpace = "raw"``, scale 2, bias -1
  (UsdPreviewSurface's tangent-space normal, +Y = OpenGL); ``displacement`` reads
  ``maps/displacement.png`` (raw) with scale S and bias -S/2: metres along the normal =
  (value - 0.5) * S, the PNG's midlevel 0.5 and scale S.

Stage metadata: ``upAxis = "Z"``, ``metersPerUnit = 1``: foldgen's own axes and units, stored as
computed. :func:`write_growth_usd` writes ``growth.usda`` (``bake.growth_animation``): the
high-res surface with its ``points`` (and ``extent``) time-sampled at the growth stages'
equilibria, which USD interpolates linearly in between (docs/lookdev.md, "Growth animation").
:func:`write_variants_usd` writes a batch's ``variants.usda``: one prim with a
VariantSet ``variant`` whose every variant references that variant's ``lod.usda``.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from foldgen.errors import RecipeError

INSTALL_HINT = "pip install 'foldgen[usd]' (or pip install usd-core)"


def require_usd() -> None:
    """Import pxr or raise a RecipeError that says how to install it."""
    try:
        from pxr import Usd  # noqa: F401
    except ImportError as exc:
        raise RecipeError(f"bake.formats has \"usd\", which needs usd-core; install it with {INSTALL_HINT}") from exc


def _mesh(stage, path, points, faces, normals=None, uv=None):
    from pxr import Sdf, UsdGeom, Vt

    mesh = UsdGeom.Mesh.Define(stage, path)
    pts = np.asarray(points, dtype=np.float32)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
    f = np.asarray(faces, dtype=np.int32)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(f), 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(f.ravel()))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    mesh.CreateDoubleSidedAttr(True)
    mesh.CreateExtentAttr([tuple(map(float, pts.min(axis=0))), tuple(map(float, pts.max(axis=0)))])
    if normals is not None:
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(normals, dtype=np.float32)))
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    if uv is not None:
        st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                      UsdGeom.Tokens.vertex)
        st.Set(Vt.Vec2fArray.FromNumpy(np.asarray(uv, dtype=np.float32)))
    return mesh


def write_usd(path: str | Path, result: Any, root: str | Path, *,
              folded: tuple[np.ndarray, np.ndarray] | None = None) -> Path:
    """Write ``result`` (a BakeResult) as a USD stage at ``path`` (.usda text or .usdc binary).

    Texture paths are relative to ``root`` (the bake folder, where ``path`` lies).
    """
    require_usd()
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade, Vt

    path = Path(path)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    top = UsdGeom.Xform.Define(stage, "/foldgen")
    stage.SetDefaultPrim(top.GetPrim())
    stage.SetMetadata("comment", "written by foldgen: metres, +Z up (foldgen's x, y, z)")

    pos = result.lod_vertices[result.split_vertex_index]
    nrm = result.split_normals if result.split_normals is not None else result.lod_normals[result.split_vertex_index]
    lod = _mesh(stage, "/foldgen/lod", pos, result.split_faces, nrm, result.split_uv)
    api = UsdGeom.PrimvarsAPI(lod)
    api.CreatePrimvar("foldgen:tangent", Sdf.ValueTypeNames.Float3Array, UsdGeom.Tokens.vertex).Set(
        Vt.Vec3fArray.FromNumpy(np.asarray(result.split_tangents[:, :3], dtype=np.float32)))
    api.CreatePrimvar("foldgen:bitangentSign", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex).Set(
        Vt.FloatArray.FromNumpy(np.asarray(result.split_tangents[:, 3], dtype=np.float32)))
    if folded is not None:
        _mesh(stage, "/foldgen/folded", folded[0], folded[1])

    disp = result.settings.get("displacement", {}).get("png", {})
    scale = float(disp.get("scale", 2.0 * result.max_distance))
    rel = {k: str(Path(result.paths[k]).relative_to(root)) for k in ("normal_png", "displacement_png")}
    UsdGeom.Scope.Define(stage, "/foldgen/materials")
    material = UsdShade.Material.Define(stage, "/foldgen/materials/folded")
    shader = UsdShade.Shader.Define(stage, "/foldgen/materials/folded/surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.8, 0.8, 0.8))
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.8)
    shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(0.0)
    reader = UsdShade.Shader.Define(stage, "/foldgen/materials/folded/st")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
    st_out = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)

    def texture(name, file, scale4, bias4):
        tex = UsdShade.Shader.Define(stage, f"/foldgen/materials/folded/{name}")
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(f"./{file}"))
        tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("raw")
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st_out)
        tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("clamp")
        tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("clamp")
        tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*scale4))
        tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*bias4))
        return tex

    normal = texture("normal_texture", rel["normal_png"], (2, 2, 2, 1), (-1, -1, -1, 0))
    shader.CreateInput("normal", Sdf.ValueTypeNames.Normal3f).ConnectToSource(
        normal.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    height = texture("displacement_texture", rel["displacement_png"], (scale,) * 4, (-0.5 * scale,) * 4)
    shader.CreateInput("displacement", Sdf.ValueTypeNames.Float).ConnectToSource(
        height.CreateOutput("r", Sdf.ValueTypeNames.Float))
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    material.CreateDisplacementOutput().ConnectToSource(shader.ConnectableAPI(), "displacement")
    mat_prim = material.GetPrim()
    mat_prim.SetCustomDataByKey("foldgen:displacement_midlevel", 0.5)
    mat_prim.SetCustomDataByKey("foldgen:displacement_scale", scale)
    mat_prim.SetCustomDataByKey("foldgen:normal_map", "tangent space, MikkTSpace, OpenGL (+Y up)")
    UsdShade.MaterialBindingAPI.Apply(lod.GetPrim()).Bind(material)
    stage.GetRootLayer().Save()
    return path


def write_growth_usd(path: str | Path, faces: np.ndarray, frames: Sequence[np.ndarray],
                     times: npt.ArrayLike, *, names: Sequence[str] | None = None,
                     fps: float = 24.0) -> Path:
    """The growth of a surface as a USD stage: ``/foldgen/growth``, a Mesh with time samples.

    Parameters
    ----------
    path : str or Path
        ``.usda`` (text) or ``.usdc``.
    faces : (m, 3) int
    frames : sequence of (n, 3) float
        Positions of the same vertices, in time order (the base, then each stage's equilibrium).
    times : (len(frames),) float
        Seconds, increasing; sample k is at time code ``times[k] * fps``.
    names : sequence of str, optional
        One per frame, kept as the prim's ``customData["foldgen:growth_frames"]``.
    fps : float
        ``timeCodesPerSecond`` (and ``framesPerSecond``) of the stage.

    Returns
    -------
    Path
    """
    require_usd()
    from pxr import Usd, UsdGeom, Vt

    frames = [np.asarray(f, dtype=np.float32) for f in frames]
    t = np.asarray(times, dtype=np.float64)
    n = len(frames[0]) if frames else 0
    if not frames or any(f.shape != (n, 3) for f in frames):
        raise RecipeError(f"write_growth_usd {path}: frames must be one or more (n, 3) position "
                          f"sets of the same vertices; got shapes {[f.shape for f in frames]}")
    if t.shape != (len(frames),) or not np.all(np.diff(t) > 0):
        raise RecipeError(f"write_growth_usd {path}: times must be {len(frames)} increasing "
                          f"seconds, one per frame; got {t.tolist()}")
    path = Path(path)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(float(fps))
    stage.SetFramesPerSecond(float(fps))
    codes = [float(c) for c in t * fps]
    stage.SetStartTimeCode(codes[0])
    stage.SetEndTimeCode(codes[-1])
    top = UsdGeom.Xform.Define(stage, "/foldgen")
    stage.SetDefaultPrim(top.GetPrim())
    stage.SetMetadata("comment", "written by foldgen: the growth stages' equilibria as time "
                                 "samples; metres, +Z up")
    mesh = _mesh(stage, "/foldgen/growth", frames[-1], faces)
    points, extent = mesh.GetPointsAttr(), mesh.GetExtentAttr()
    # The default (untimed) values are the final shape, for tools that ignore time samples.
    for code, pts in zip(codes, frames):
        points.Set(Vt.Vec3fArray.FromNumpy(pts), Usd.TimeCode(code))
        extent.Set([tuple(map(float, pts.min(axis=0))), tuple(map(float, pts.max(axis=0)))],
                   Usd.TimeCode(code))
    if names is not None:
        # customData holds a VtArray, not a Python list
        mesh.GetPrim().SetCustomDataByKey("foldgen:growth_frames",
                                          Vt.StringArray([str(x) for x in names]))
    stage.GetRootLayer().Save()
    return path


def write_variants_usd(path: str | Path, variants: Mapping[str, str | Path]) -> Path:
    """A batch's ``variants.usda``: ``/foldgen`` with a VariantSet ``variant`` over ``variants``.

    Parameters
    ----------
    path : str or Path
    variants : dict of str -> str or Path
        Variant name -> its ``lod.usda`` (written relative to ``path``'s folder when possible).
        The first is selected.
    """
    require_usd()
    import os
    import re

    from pxr import Sdf, Usd, UsdGeom

    path = Path(path)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    prim = UsdGeom.Xform.Define(stage, "/foldgen").GetPrim()
    stage.SetDefaultPrim(prim)
    vset = prim.GetVariantSets().AddVariantSet("variant")
    names = {}
    for name, file in variants.items():
        safe = re.sub(r"[^A-Za-z0-9_]", "_", str(name))
        safe = safe if safe and not safe[0].isdigit() else f"v_{safe}"
        names[safe] = name
        vset.AddVariant(safe)
        vset.SetVariantSelection(safe)
        rel = os.path.relpath(Path(file).resolve(), path.parent.resolve())
        with vset.GetVariantEditContext():
            prim.GetReferences().AddReference(Sdf.Reference(f"./{Path(rel).as_posix()}"))
    if names:
        vset.SetVariantSelection(next(iter(names)))
    prim.SetCustomDataByKey("foldgen:variant_names", {k: str(v) for k, v in names.items()})
    stage.GetRootLayer().Save()
    return path


def write_batch_usd(recipe_root: str | Path) -> Path | None:
    """``<recipe_root>/variants.usda`` over every variant folder that has a ``lod.usda``.

    Variant names are the folder names (the variant ids); each variant's parameters go into its
    ``customData`` as ``foldgen:variant_params``. Returns the path, or None where no variant
    wrote USD (then usd-core is not needed).
    """
    import json

    root = Path(recipe_root)
    found = sorted(p for p in root.glob("*/lod.usda") if not p.parent.name.startswith("."))
    if not found:
        return None
    out = write_variants_usd(root / "variants.usda", {p.parent.name: p for p in found})
    from pxr import Usd

    stage = Usd.Stage.Open(str(out))
    prim = stage.GetPrimAtPath("/foldgen")
    params = {}
    for p in found:
        try:
            params[p.parent.name] = json.dumps(json.loads((p.parent / "manifest.json").read_text())
                                               .get("variant_params", {}), sort_keys=True)
        except (OSError, ValueError):
            params[p.parent.name] = "{}"
    prim.SetCustomDataByKey("foldgen:variant_params", params)
    stage.GetRootLayer().Save()
    return out
