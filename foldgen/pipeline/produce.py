"""The stages' work for one variant: solve, bake, render.

Each function writes its outputs under ``tmp`` (a staged folder) and returns a JSON-ready record.
A stage reads what it needs from ``memory`` when the stage before it ran in this process, and
from that stage's folder on disk otherwise (so a cached solve can be baked or rendered anew).
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from foldgen.pipeline.stages import (StageTimer, build_colliders, build_constraints,
                                     build_expansion, build_surface, forces_of, solver_params)

log = logging.getLogger("foldgen")


def solve_stage(variant, tmp: Path, upstream: dict, memory: dict, *, progress: bool) -> dict:
    """Surface → expansion → equilibrium; writes rest.ply, folded.ply, expansion.npz."""
    from foldgen.analysis.variant import (mean_direction, measure_material, measure_world,
                                          vertex_area_ratio, vertex_mean)
    from foldgen.solver.solve import solve
    from foldgen.surface.io import save_mesh
    from foldgen.surface.topology import mesh_edges, vertex_normals

    recipe, data = variant.recipe, variant.recipe.data
    timer = StageTimer()
    surface, report = timer.run("surface", build_surface, data["surface"])
    for line in report:
        log.info("surface: %s", line)
    expansion = timer.run("expansion", build_expansion, surface, recipe.model)
    remesh_stats = None
    remesh = data.get("remesh") or {}
    if remesh.get("enabled", True):
        from foldgen.pipeline.adapt import adapt_surface

        refined, remesh_stats = timer.run("remesh", adapt_surface, surface, expansion, remesh)
        if refined is not surface:
            surface = refined
            expansion = timer.run("expansion", build_expansion, surface, recipe.model)
    for line in getattr(expansion, "report", []):
        log.debug("expansion: %s", line)
    edges, _ = mesh_edges(surface.faces)
    base_length = np.linalg.norm(surface.vertices[edges[:, 1]] - surface.vertices[edges[:, 0]], axis=1)
    edge_rest_length = base_length * expansion.edge_growth
    constraints = timer.run("constraints", build_constraints, surface, data)
    colliders = timer.run("colliders", build_colliders, recipe.model)
    log.info("%s/%s: solving %d vertices, %d faces", recipe.name, variant.id,
             surface.n_vertices, surface.n_faces)
    result = timer.run(
        "solve", solve, surface.vertices, surface.faces, edge_rest_length,
        vertex_direction=expansion.vertex_direction,
        vertex_wavelength=expansion.vertex_wavelength,
        vertex_regularity=expansion.vertex_regularity,
        vertex_side=expansion.vertex_side,
        vertex_anisotropy=expansion.vertex_anisotropy,
        params=solver_params(data), constraints=constraints, colliders=colliders,
        forces=forces_of(data), seed=int(data.get("seed", 0)),
        progress=_progress_bar(f"{recipe.name}/{variant.id}") if progress else None)
    folded = result.vertex_position

    lam = float(np.median(expansion.vertex_wavelength))
    direction = mean_direction(expansion.vertex_direction, expansion.vertex_anisotropy)
    m = timer.run("metrics", measure_material, surface.vertices, surface.faces, folded,
                  direction, lam, edge_rest_length, corner_uv=surface.corner_uv,
                  vertex_direction=expansion.vertex_direction,
                  vertex_anisotropy=expansion.vertex_anisotropy,
                  vertex_regularity=expansion.vertex_regularity)
    m["requested_wavelength"] = lam
    m.update(timer.run("metrics_world", measure_world, surface.vertices, surface.faces, folded,
                       direction, lam))
    m["residual"] = float(result.residual)
    m["iterations"] = int(result.iterations)

    normals = vertex_normals(surface.vertices, surface.faces)
    height = np.einsum("ij,ij->i", folded - surface.vertices, normals)
    growth = vertex_mean(surface.n_vertices, edges, expansion.edge_growth)
    attrs = {"expansion_factor": expansion.vertex_factor, "edge_growth_mean": growth}
    timer.run("write", save_mesh, tmp / "rest.ply", surface, vertex_attributes=attrs)
    strain = vertex_area_ratio(surface.faces, folded, result.edge_rest_length)
    timer.run("write", save_mesh, tmp / "folded.ply", surface.with_vertices(folded),
              vertex_attributes=dict(attrs, height=height, area_strain=strain))
    np.savez_compressed(tmp / "expansion.npz", edges=edges, edge_growth=expansion.edge_growth,
                        edge_rest_length=result.edge_rest_length)
    fixed = None if constraints is None else np.asarray(constraints.fixed_mask, bool)
    memory.update(surface=surface, folded=folded, factor=expansion.vertex_factor,
                  height=height, fixed=fixed)
    return {
        "surface": {"vertices": surface.n_vertices, "faces": surface.n_faces, "report": report},
        "remesh": remesh_stats,
        "solver": {"method": solver_method(result, data),
                   # what self_contact = "auto" decided, and why (solver/contact_policy.py)
                   "self_contact": getattr(result, "self_contact", None),
                   "iterations": int(result.iterations), "residual": float(result.residual),
                   "stages": int(result.stages), "converged": bool(result.converged),
                   "timings": {k: round(float(v), 4) for k, v in result.timings.items()},
                   "history": solver_history(result)},
        "timings": timer.seconds,
        "metrics": m,
    }


def solver_method(result, data) -> str:
    """The equilibrium method that ran: ``result.method`` when the solver reports it, else
    the recipe's ``solver.method``, else ``"fire"`` (the solver's default)."""
    method = getattr(result, "method", None)
    if method is None:
        method = (data.get("solver") or {}).get("method") or "fire"
    return str(method)


HISTORY_KEYS = ("stage", "level", "phase", "iterations", "residual", "converged", "seconds")


def solver_history(result) -> list:
    """One compact JSON-ready entry per ``result.history`` element: stage, level, phase,
    iterations, residual, converged, seconds (None where the entry lacks one), and
    ``method`` where the entry has it (the residual curves are left out)."""
    out = []
    for entry in getattr(result, "history", None) or []:
        row = {k: _plain(entry.get(k)) for k in HISTORY_KEYS}
        if entry.get("method") is not None:
            row["method"] = str(entry["method"])
        out.append(row)
    return out


def _plain(value):
    """numpy scalars as Python ones; floats rounded like the solver timings."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return round(value, 6) if np.isfinite(value) else None
    return value


def _load_solved(upstream: dict, memory: dict) -> dict:
    """The solve stage's surfaces, from memory or from its folder."""
    if "folded" in memory:
        return memory
    from foldgen.surface.io import load_mesh

    rest, _ = load_mesh(upstream["solve"] / "rest.ply", repair=False)
    folded, _ = load_mesh(upstream["solve"] / "folded.ply", repair=False)
    memory.update(surface=rest, folded=folded.vertices,
                  factor=rest.vertex_attributes.get("expansion_factor"),
                  height=folded.vertex_attributes.get("height"), fixed=None)
    return memory


def bake_stage(variant, tmp: Path, upstream: dict, memory: dict, *, progress: bool) -> dict:
    """LOD, UVs, maps and exports (foldgen.bake) when ``[bake] enabled``."""
    section = variant.recipe.data.get("bake") or {}
    if not section.get("enabled", True):
        return {"bake": None}
    from foldgen.bake import bake

    solved = _load_solved(upstream, memory)
    surface = solved["surface"]
    prefs = tuple((variant.recipe.data.get("render") or {}).get("variants")
                  or ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb"))
    result = bake(solved["folded"], surface.faces, base_vertices=surface.vertices,
                  base_corner_uv=surface.corner_uv, lod=section.get("lod", "simplified"),
                  lod_faces=section.get("lod_faces", 5000),
                  resolution=section.get("resolution", 2048), padding=section.get("padding", 8),
                  max_distance=section.get("max_distance", "auto"), fixed_mask=solved.get("fixed"),
                  out_dir=tmp, formats=tuple(f for f in section.get("formats", ("ply", "glb"))
                                             if f != "ply"),
                  variants=prefs, obj_up_axis=section.get("obj_up_axis", "y"),
                  normal_maps=tuple(section.get("normal_maps", ("opengl",))))
    memory["bake"] = result
    return {"bake": result.manifest(tmp),
            "timings": {f"bake_{k}": round(float(v), 4) for k, v in result.timings.items()},
            "mitsuba_variant": result.variant}


def render_stage(variant, tmp: Path, upstream: dict, memory: dict, *, progress: bool) -> dict:
    """Previews, a turntable of the folded surface and the comparison sheet (with the bake)."""
    section = variant.recipe.data.get("render") or {}
    if not section.get("enabled", True):
        return {"render": None}
    from foldgen.render.preview import render_field_preview, render_preview
    from foldgen.render.variants import choose_variant

    solved = _load_solved(upstream, memory)
    surface = solved["surface"]
    folder = tmp / "previews"
    folder.mkdir(parents=True, exist_ok=True)
    prefs = tuple(section.get("variants") or ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb"))
    mi_variant = choose_variant(prefs)
    timer = StageTimer()
    if solved.get("factor") is not None:
        timer.run("preview_expansion", render_field_preview, surface.vertices, surface.faces,
                  solved["factor"], folder / "expansion.png", resolution=(384, 384), spp=16,
                  variant=mi_variant)
    timer.run("preview_folded", render_preview, solved["folded"], surface.faces,
              folder / "folded.png", resolution=(512, 512), spp=16, variant=mi_variant)
    info = {"previews": ["previews/expansion.png", "previews/folded.png"]}
    look = dict(resolution=tuple(section.get("resolution", (512, 512))),
                spp=int(section.get("spp", 64)), elevation=float(section.get("elevation", 25)),
                fov=float(section.get("fov", 35)), scene=section.get("scene", "studio"),
                material=section.get("material", "cloth"), variant=mi_variant)
    metrics = {}
    if int(section.get("turntable_frames", 8)) > 0:
        from foldgen.render.turntable import render_turntable

        turn = timer.run("turntable", render_turntable, solved["folded"], surface.faces,
                         tmp / "renders" / "turntable",
                         frames=int(section.get("turntable_frames", 8)), progress=progress,
                         **look)
        info["turntable"] = _relative(turn, tmp)
    lod = _lod_for_compare(upstream, memory)
    if section.get("compare", True) and lod is not None:
        from foldgen.render.compare import render_comparison

        comp = timer.run("compare", render_comparison, (surface.vertices, surface.faces),
                         (solved["folded"], surface.faces), lod, tmp / "renders" / "compare.png",
                         resolution=(384, 384), spp=max(32, look["spp"]),
                         scene=look["scene"], material=look["material"],
                         elevation=look["elevation"], fov=look["fov"], variant=mi_variant)
        info["compare"] = _relative(comp, tmp)
        diff = comp.get("difference") or {}
        for key in ("lod_normal_map", "lod_bare", "lod_displaced", "noise_floor"):
            if diff.get(key):
                metrics[f"render_difference_{key}"] = diff[key]["rms"]
    return {"render": info, "mitsuba_variant": mi_variant, "timings": timer.seconds,
            "metrics": metrics}


def _relative(value, root: Path):
    """A render record with paths under ``root`` made relative (JSON-ready)."""
    if isinstance(value, dict):
        return {k: _relative(v, root) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_relative(v, root) for v in value]
    if isinstance(value, Path) or (isinstance(value, str) and value.startswith(str(root))):
        try:
            return Path(value).relative_to(root).as_posix()
        except ValueError:
            return str(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def _lod_for_compare(upstream: dict, memory: dict):
    """The baked LOD's split arrays and map paths, from memory or from the bake folder."""
    bake_dir = upstream["bake"]
    result = memory.get("bake")
    if result is not None:
        return {"vertices": result.lod_vertices[result.split_vertex_index],
                "faces": result.split_faces, "uv": result.split_uv,
                "tangents": result.split_tangents,
                "normals": result.lod_normals[result.split_vertex_index],
                # The bake wrote into a staged folder since renamed to bake_dir.
                "normal_map_path": bake_dir / "maps" / "normal.exr",
                "displacement_map_path": bake_dir / "maps" / "displacement.exr"}
    glb = bake_dir / "lod.glb"
    if not glb.is_file():
        return None
    from foldgen.io.glb_read import read_glb

    mesh = read_glb(glb)
    uv = mesh["TEXCOORD_0"].copy()
    uv[:, 1] = 1.0 - uv[:, 1]          # glTF stores v from the top; the maps use OpenGL's
    return {"vertices": mesh["POSITION"], "faces": mesh["indices"], "uv": uv,
            "tangents": mesh["TANGENT"], "normals": mesh.get("NORMAL"),
            "normal_map_path": bake_dir / "maps" / "normal.exr",
            "displacement_map_path": bake_dir / "maps" / "displacement.exr"}


STAGE_FUNCTIONS = {"solve": solve_stage, "bake": bake_stage, "render": render_stage}


def _progress_bar(label):
    """A solver progress callback drawing a tqdm bar of iterations with the residual."""
    from tqdm import tqdm

    state = {"bar": None, "stage": None}

    def update(stage, iteration, residual):
        if state["stage"] != stage:
            if state["bar"] is not None:
                state["bar"].close()
            state["bar"] = tqdm(desc=f"{label} stage {stage}", unit="it", leave=False)
            state["stage"] = stage
        bar = state["bar"]
        bar.update(max(0, iteration - bar.n))
        bar.set_postfix(residual=f"{residual:.2e}", refresh=False)

    return update
