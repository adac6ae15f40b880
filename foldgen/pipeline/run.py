"""Run a recipe: every variant through surface → expansion → solve → outputs.

Each variant is written into ``<out>/<recipe>/<variant-id>/`` through a staged temporary folder,
so a failure (bad mesh, diverging solve, interrupt) leaves nothing that looks finished.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import foldgen
from foldgen.pipeline import outputs
from foldgen.pipeline.stages import (StageTimer, build_colliders, build_constraints,
                                     build_expansion, build_surface, forces_of, solver_params)

log = logging.getLogger("foldgen")


@dataclass
class VariantResult:
    """What one variant produced."""

    recipe: str
    variant_id: str
    folder: Path
    status: str                       # "done" or "cached"
    params: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    seconds: float = 0.0

    def summary_line(self) -> str:
        bits = [f"{self.recipe}/{self.variant_id}", self.status]
        if self.params:
            bits.append(" ".join(f"{k}={v}" for k, v in self.params.items()))
        m = self.metrics
        if m.get("wavelength") is not None:
            req = m.get("requested_wavelength")
            bits.append(f"λ={m['wavelength']:.4f} m" + (f" (asked {req:.4f})" if req else ""))
        if m.get("area_gain") is not None:
            bits.append(f"area×{m['area_gain']:.3f}")
        if self.seconds:
            bits.append(f"{self.seconds:.1f} s")
        bits.append(str(self.folder))
        return "  ".join(bits)


def run_recipe(recipe, out_root: Path, *, force: bool = False, progress: bool = True):
    """Run every variant of ``recipe`` (a foldgen.recipe.Recipe); return their results."""
    from foldgen.recipe import expand_variants

    variants = expand_variants(recipe)
    results = []
    for variant in variants:
        results.append(run_variant(variant, Path(out_root), force=force, progress=progress))
    return results


def run_variant(variant, out_root: Path, *, force: bool = False, progress: bool = True):
    """Run one variant end to end; skip it when its finished folder already exists."""
    recipe = variant.recipe
    folder = Path(out_root) / recipe.name / variant.id
    if (folder / outputs.MANIFEST).exists() and not force:
        log.info("%s/%s: already done (use --force to re-run)", recipe.name, variant.id)
        import json

        manifest = json.loads((folder / outputs.MANIFEST).read_text())
        return VariantResult(recipe.name, variant.id, folder, "cached", variant.params,
                             manifest.get("metrics", {}))
    start = time.perf_counter()
    with outputs.staged_folder(folder, replace=force) as tmp:
        metrics = _produce(variant, tmp, progress=progress)
    return VariantResult(recipe.name, variant.id, folder, "done", variant.params, metrics,
                         time.perf_counter() - start)


def _produce(variant, tmp: Path, *, progress: bool) -> dict:
    """Every stage of one variant, written under ``tmp``; returns the metrics."""
    from foldgen import metrics as fold_metrics
    from foldgen.solver.solve import solve
    from foldgen.surface.io import save_mesh
    from foldgen.surface.topology import mesh_edges

    recipe = variant.recipe
    data = recipe.data
    timer = StageTimer()
    surface, report = timer.run("surface", build_surface, data["surface"])
    for line in report:
        log.info("surface: %s", line)
    expansion = timer.run("expansion", build_expansion, surface, data)
    for line in getattr(expansion, "report", []):
        log.info("expansion: %s", line)

    edges, _ = mesh_edges(surface.faces)
    base_length = np.linalg.norm(surface.vertices[edges[:, 1]] - surface.vertices[edges[:, 0]], axis=1)
    edge_rest_length = base_length * expansion.edge_growth

    constraints = timer.run("constraints", build_constraints, surface, data)
    colliders = timer.run("colliders", build_colliders, data)
    params = solver_params(data)
    log.info("%s/%s: solving %d vertices, %d faces", recipe.name, variant.id,
             surface.n_vertices, surface.n_faces)
    result = timer.run(
        "solve", solve, surface.vertices, surface.faces, edge_rest_length,
        vertex_direction=expansion.vertex_direction,
        vertex_wavelength=expansion.vertex_wavelength,
        vertex_regularity=expansion.vertex_regularity,
        vertex_side=expansion.vertex_side,
        vertex_anisotropy=expansion.vertex_anisotropy,
        params=params, constraints=constraints, colliders=colliders,
        forces=forces_of(data), seed=int(data.get("seed", 0)),
        progress=_progress_bar(f"{recipe.name}/{variant.id}") if progress else None)
    folded = result.vertex_position

    lam = float(np.median(expansion.vertex_wavelength))
    direction = _mean_direction(expansion.vertex_direction)
    m = timer.run("metrics", fold_metrics.fold_metrics, surface.vertices, surface.faces, folded,
                  expected_direction=direction, requested_wavelength=lam,
                  edge_rest_length=edge_rest_length)
    m["requested_wavelength"] = lam
    m["residual"] = float(result.residual)
    m["iterations"] = int(result.iterations)

    vertex_growth = _vertex_mean(surface.n_vertices, edges, expansion.edge_growth)
    attrs = {"expansion_factor": expansion.vertex_factor, "edge_growth_mean": vertex_growth}
    timer.run("write", save_mesh, tmp / "rest.ply", surface, vertex_attributes=attrs)
    folded_surface = surface.with_vertices(folded)
    height = np.einsum("ij,ij->i", folded - surface.vertices, _normals(surface))
    attrs_folded = dict(attrs, height=height)
    timer.run("write", save_mesh, tmp / "folded.ply", folded_surface, vertex_attributes=attrs_folded)
    np.savez_compressed(tmp / "expansion.npz", edges=edges, edge_growth=expansion.edge_growth,
                        edge_rest_length=result.edge_rest_length)

    render_info = timer.run("preview", _previews, surface, folded, expansion.vertex_factor,
                            height, tmp / "previews", data)

    manifest = {
        "foldgen": foldgen.__version__,
        "recipe": recipe.name,
        "recipe_file": str(recipe.path),
        "variant_id": variant.id,
        "variant_params": variant.params,
        "resolved_recipe": data,
        "packages": outputs.package_versions(),
        "mitsuba_variant": render_info.get("variant"),
        "surface": {"vertices": surface.n_vertices, "faces": surface.n_faces, "report": report},
        "solver": {"iterations": int(result.iterations), "residual": float(result.residual),
                   "stages": getattr(result, "stages", None),
                   "timings": getattr(result, "timings", None)},
        "timings": timer.seconds,
        "metrics": m,
    }
    manifest["files"] = outputs.list_files(tmp) + [outputs.MANIFEST]
    outputs.write_json(tmp / outputs.MANIFEST, manifest)
    return m


def _previews(surface, folded, factor, height, folder: Path, data: dict) -> dict:
    """Quick Mitsuba previews: the expansion field on the rest surface, and the folded surface."""
    from foldgen.render.preview import render_field_preview, render_preview
    from foldgen.render.variants import choose_variant

    render = data.get("render") or {}
    if not render.get("enabled", True):
        return {}
    folder.mkdir(parents=True, exist_ok=True)
    prefs = tuple(render.get("variants") or ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb"))
    variant = choose_variant(prefs)
    render_field_preview(surface.vertices, surface.faces, factor, folder / "expansion.png",
                         resolution=(384, 384), spp=16, variant=variant)
    info = render_preview(folded, surface.faces, folder / "folded.png", resolution=(512, 512),
                          spp=16, variant=variant)
    return info


def _progress_bar(label):
    """A solver progress callback drawing a tqdm bar of the residual's way to the tolerance."""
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


def _normals(surface):
    from foldgen.surface.topology import vertex_normals

    return vertex_normals(surface.vertices, surface.faces)


def _vertex_mean(n, edges, values):
    acc = np.bincount(edges.ravel(), weights=np.repeat(values, 2), minlength=n)
    cnt = np.bincount(edges.ravel(), minlength=n)
    return acc / np.maximum(cnt, 1)


def _mean_direction(vertex_direction):
    """Dominant growth direction as an axis (sign-free mean through the structure tensor)."""
    d = np.asarray(vertex_direction, float)
    if not np.any(d):
        return None
    tensor = d.T @ d
    w, v = np.linalg.eigh(tensor)
    return v[:, -1]
