"""The stages' work for one variant: solve, bake, render.

Each function takes its stage's input (:mod:`foldgen.pipeline.contracts`: the settings it
receives, nothing else of the recipe), writes its outputs under ``tmp`` (a staged folder) and
returns a JSON-ready record. Upstream outputs come from :class:`contracts.Outputs`, which loads
them from the upstream stage folders: the same arrays whether that stage ran in this process or
was re-used from the cache.
"""
from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any
from pathlib import Path

import numpy as np

from foldgen.pipeline.contracts import BakeInput, Outputs, RenderInput, SolveInput, SolveOutput
from foldgen.pipeline.stages import StageTimer, prepare_solve
# the comparison sheet's size and samples (the recipe budget counts with the same)
from foldgen.settings.render import COMPARE_DISTANCE, COMPARE_RESOLUTION
from foldgen.settings.render import comparison_spp as compare_spp

log = logging.getLogger("foldgen")


def solve_stage(inp: SolveInput, tmp: Path, upstream: Outputs, *, progress: bool,
                label: str = "", warm=None) -> dict:
    """Surface → expansion → equilibrium; writes rest.ply, folded.ply, pins.npz, expansion.npz
    (and growth.npz when ``inp.growth``: the base and every stage's equilibrium).

    ``warm``: the ``warm.WarmSource`` of a cached equilibrium to start from
    (:mod:`foldgen.pipeline.warm`); its folded positions are carried onto this rest mesh."""
    from foldgen.analysis.variant import (constrained_edge_length, mean_direction,
                                          measure_material, measure_world,
                                          vertex_area_ratio, vertex_mean)
    from foldgen.solver.solve import solve
    from foldgen.surface.topology import vertex_normals

    timer = StageTimer()
    prep = prepare_solve(inp, timer)
    surface, expansion, edges = prep.surface, prep.expansion, prep.edges
    for line in prep.report:
        log.info("surface: %s", line)
    for line in getattr(expansion, "report", []):
        log.debug("expansion: %s", line)
    log.info("%s: solving %d vertices, %d faces", label, surface.n_vertices, surface.n_faces)
    initial, warm_record = None, None
    if warm is not None:
        from foldgen.pipeline.warm import start_positions

        initial, info = timer.run("warm_transfer", start_positions, warm, surface,
                                  float(np.median(expansion.vertex_wavelength)))
        warm_record = {"from": warm.key, **info}
        log.info("%s: warm start from solve %s (%s)", label, warm.key, info["transfer"])
    result = timer.run("solve", solve, surface.vertices, surface.faces, prep.edge_rest_length,
                       progress=_progress_bar(label) if progress else None,
                       initial_position=initial, keep_stages=inp.growth,
                       **prep.solve_kwargs())
    folded = result.vertex_position
    if result.mesh is not None:
        # remesh.between_stages: the outputs and metrics read the mesh the solve ended on
        from foldgen.pipeline.adapt import adopt_remeshed

        prep = adopt_remeshed(prep, result)
        surface, expansion, edges = prep.surface, prep.expansion, prep.edges

    lam = float(np.median(expansion.vertex_wavelength))
    direction = mean_direction(expansion.vertex_direction, expansion.vertex_anisotropy)
    m = timer.run("metrics", measure_material, surface.vertices, surface.faces, folded,
                  direction, lam, prep.edge_rest_length, corner_uv=surface.corner_uv,
                  vertex_direction=expansion.vertex_direction,
                  vertex_anisotropy=expansion.vertex_anisotropy,
                  vertex_regularity=expansion.vertex_regularity,
                  edge_held_length=constrained_edge_length(surface.faces, folded,
                                                           prep.constraints))
    m["requested_wavelength"] = lam
    m.update(timer.run("metrics_world", measure_world, surface.vertices, surface.faces, folded,
                       direction, lam, corner_uv=surface.corner_uv))
    m["residual"] = float(result.residual)
    m["iterations"] = int(result.iterations)

    normals = vertex_normals(surface.vertices, surface.faces)
    height = np.einsum("ij,ij->i", folded - surface.vertices, normals)
    growth = vertex_mean(surface.n_vertices, edges, expansion.edge_growth)
    attrs = {"expansion_factor": expansion.vertex_factor, "edge_growth_mean": growth}
    strain = vertex_area_ratio(surface.faces, folded, result.edge_rest_length)
    fixed = None if prep.constraints is None else np.asarray(prep.constraints.fixed_mask, bool)
    out = SolveOutput(surface=surface, folded=folded, vertex_factor=expansion.vertex_factor,
                      height=height, fixed=fixed)
    timer.run("write", out.save, tmp, rest_attributes=attrs,
              folded_attributes=dict(attrs, height=height, area_strain=strain))
    np.savez_compressed(tmp / "expansion.npz", edges=edges, edge_growth=expansion.edge_growth,
                        edge_rest_length=result.edge_rest_length)
    if inp.growth:
        out.save_growth(tmp, result.stage_positions)
    return {
        "warm_start": warm_record,
        "surface": {"vertices": surface.n_vertices, "faces": surface.n_faces,
                    "report": prep.report},
        "remesh": prep.remesh_stats,
        "solver": {"method": solver_method(result, inp.solver),
                   # what self_contact = "auto" decided, and why (solver/contact_policy.py)
                   "self_contact": getattr(result, "self_contact", None),
                   "iterations": int(result.iterations), "residual": float(result.residual),
                   "stages": int(result.stages), "converged": bool(result.converged),
                   "timings": {k: round(float(v), 4) for k, v in result.timings.items()},
                   "history": solver_history(result)},
        "timings": timer.seconds,
        "metrics": m,
    }


def solver_method(result, settings) -> str:
    """The equilibrium method that ran: ``result.method`` when the solver reports it, else
    the ``[solver]`` settings' ``method``."""
    method = getattr(result, "method", None)
    return str(settings.method if method is None else method)


HISTORY_KEYS = ("stage", "level", "phase", "iterations", "residual", "converged", "seconds")


def solver_history(result) -> list:
    """One compact JSON-ready entry per ``result.history`` element: stage, level, phase,
    iterations, residual, converged, seconds (None where the entry lacks one), and
    ``method`` and ``backend`` where the entry has them (the residual curves are left out)."""
    out = []
    for entry in getattr(result, "history", None) or []:
        row = {k: _plain(entry.get(k)) for k in HISTORY_KEYS}
        if entry.get("method") is not None:
            row["method"] = str(entry["method"])
        if entry.get("backend") is not None:
            row["backend"] = str(entry["backend"])
        out.append(row)
    return out


def _plain(value):
    """numpy scalars as Python ones; floats rounded like the solver timings."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return round(value, 6) if np.isfinite(value) else None
    return value


def bake_stage(inp: BakeInput, tmp: Path, upstream: Outputs, *, progress: bool,
               label: str = "") -> dict:
    """LOD, UVs, maps and exports (foldgen.bake) when ``[bake] enabled``."""
    if not inp.bake.enabled:
        return {"bake": None}
    from foldgen.bake import bake

    solved = upstream["solve"]
    surface = solved.surface
    # The solve stage writes folded.ply (with its attributes) for the variant folder.
    result = bake(solved.folded, surface.faces, base_vertices=surface.vertices,
                  base_corner_uv=surface.corner_uv, fixed_mask=solved.fixed, out_dir=tmp,
                  settings=inp.bake, skip_formats=("ply",), variants=inp.variants)
    record: dict[str, Any] = {"bake": result.manifest(tmp),
              "timings": {f"bake_{k}": round(float(v), 4) for k, v in result.timings.items()},
              "mitsuba_variant": result.variant}
    if inp.bake.growth_animation:
        timer = StageTimer()
        record["bake"]["growth"] = timer.run("bake_growth", write_growth, tmp, solved,
                                             inp.bake.formats)
        record["timings"].update(timer.seconds)
    return record


#: Seconds from one growth keyframe (the base, then each solver stage) to the next.
GROWTH_STEP_SECONDS = 1.0


def write_growth(folder: Path, solved: SolveOutput, formats) -> dict | None:
    """The growth of the high-res surface as ``growth.glb`` (morph targets, animation
    "growth") and, with "usd" in ``formats``, ``growth.usda`` (time samples): one keyframe per
    entry of ``solved.growth``, :data:`GROWTH_STEP_SECONDS` apart. Returns the record (files,
    keyframes, seconds), None where the solve kept no stages."""
    from foldgen.io.gltf import write_glb
    from foldgen.surface.topology import vertex_normals

    if solved.growth is None:
        log.warning("bake.growth_animation: the solve kept no stage equilibria; no growth files")
        return None
    faces = solved.surface.faces
    frames = [np.asarray(f, np.float64) for f in solved.growth]
    times = [GROWTH_STEP_SECONDS * k for k in range(len(frames))]
    names = ["base"] + [f"stage_{k}" for k in range(1, len(frames))]
    normals = [vertex_normals(f, faces) for f in frames]
    write_glb(folder / "growth.glb", frames[0], faces, normals=normals[0], name="growth",
              generator="foldgen bake (growth)", morph_targets=frames[1:],
              morph_normals=normals[1:], morph_names=names[1:], morph_times=times,
              extras={"foldgen": {"growth_keyframes": names, "seconds": times}})
    files = ["growth.glb"]
    if "usd" in formats:
        from foldgen.bake.usd import write_growth_usd

        write_growth_usd(folder / "growth.usda", faces, frames, times, names=names)
        files.append("growth.usda")
    return {"files": files, "keyframes": names, "seconds": times}


def render_stage(inp: RenderInput, tmp: Path, upstream: Outputs, *, progress: bool,
                 label: str = "") -> dict:
    """Previews, a turntable of the folded surface and the comparison sheet (with the bake)."""
    settings = inp.render
    if not settings.enabled:
        return {"render": None}
    from foldgen.render.preview import render_field_preview, render_preview
    from foldgen.render.variants import choose_variant

    solved = upstream["solve"]
    surface = solved.surface
    folder = tmp / "previews"
    folder.mkdir(parents=True, exist_ok=True)
    mi_variant = choose_variant(tuple(settings.variants))
    timer = StageTimer()
    if solved.vertex_factor is not None:
        timer.run("preview_expansion", render_field_preview, surface.vertices, surface.faces,
                  solved.vertex_factor, folder / "expansion.png", resolution=(384, 384), spp=16,
                  variant=mi_variant, denoise=settings.denoise)
    folded = timer.run("preview_folded", render_preview, solved.folded, surface.faces,
                       folder / "folded.png", resolution=(512, 512), spp=16, variant=mi_variant,
                       denoise=settings.denoise)
    info = {"previews": ["previews/expansion.png", "previews/folded.png"],
            "previews_denoised": folded["denoised"]}
    look: dict[str, Any] = dict(
        resolution=tuple(settings.resolution), spp=settings.spp, elevation=settings.elevation,
        fov=settings.fov, scene=settings.scene, material=settings.material, variant=mi_variant,
        denoise=settings.denoise)
    metrics = {}
    if settings.turntable_frames > 0:
        from foldgen.render.turntable import render_turntable

        turn = timer.run("turntable", render_turntable, solved.folded, surface.faces,
                         tmp / "renders" / "turntable", frames=settings.turntable_frames,
                         progress=progress, **look)
        info["turntable"] = _relative(turn, tmp)
    if settings.growth_frames > 0:
        if solved.growth is None:
            log.warning("render.growth_frames: the solve kept no stage equilibria; no growth "
                        "turntable")
        else:
            from foldgen.render.turntable import render_growth_turntable

            grow = timer.run("growth_turntable", render_growth_turntable, solved.growth,
                             surface.faces, tmp / "renders" / "growth",
                             frames=settings.growth_frames, progress=progress, **look)
            info["growth"] = _relative(grow, tmp)
    lod = upstream["bake"]
    if settings.compare and lod is not None:
        from foldgen.render.compare import render_comparison

        comp = timer.run("compare", render_comparison, (surface.vertices, surface.faces),
                         (solved.folded, surface.faces), lod.as_compare_lod(),
                         tmp / "renders" / "compare.png",
                         resolution=COMPARE_RESOLUTION, spp=compare_spp(settings),
                         scene=look["scene"], material=look["material"],
                         elevation=look["elevation"], fov=look["fov"], variant=mi_variant,
                         denoise=settings.denoise, distance=COMPARE_DISTANCE,
                         difference_spp=settings.difference_spp)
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


STAGE_FUNCTIONS: dict[str, Callable[..., dict]] = {"solve": solve_stage, "bake": bake_stage,
                                                  "render": render_stage}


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
