"""Refine the base surface where folds will be, before the solve (paper §4.2), and carry a
surface through the solver's remeshing between stages (``remesh.between_stages``).

The expansion says where material is added and the fold wavelength λ says how fine the mesh
must be there (``remesh.edges_per_wavelength`` edges per λ); elsewhere the input resolution is
kept. The refined surface carries its UVs, vertex groups and attributes, and the expansion is
then evaluated again on it, so every new edge integrates its own growth exactly.

Between stages the solver remeshes where the folds bend (foldgen/pipeline/stage_remesh.py);
:func:`stage_remesh_of` hands it the surface's groups, attributes, UVs and the expansion's
per-vertex fields to carry, and :func:`adopt_remeshed` turns what the solve ended on back into
the prepared solve of that mesh (surface, expansion, rest lengths, constraints), so the metrics
and outputs read the folded positions on their own mesh.
"""
from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

log = logging.getLogger("foldgen")


def adapt_surface(surface, expansion, section: dict):
    """A copy of ``surface`` refined for the folds, and the remesher's statistics.

    Parameters
    ----------
    surface : foldgen.surface.mesh.Surface
    expansion : foldgen.expansion.build.ExpansionResult
        Evaluated on ``surface``.
    section : dict
        The ``[remesh]`` recipe table.

    Returns
    -------
    surface : Surface
        The input surface itself when nothing needed refining.
    stats : dict
    """
    from foldgen.remesh import RemeshParams, RemeshState, remesh_pass, sizing_field
    from foldgen.remesh.sizing import vertex_growth_from_edges
    from foldgen.surface.mesh import Surface

    params = RemeshParams.from_settings(section)
    edges = surface.edges
    base_length = np.linalg.norm(surface.vertices[edges[:, 1]] - surface.vertices[edges[:, 0]], axis=1)
    growth = vertex_growth_from_edges(edges, expansion.edge_growth, surface.n_vertices)
    sizing = sizing_field(surface.vertices, surface.faces,
                          vertex_wavelength=expansion.vertex_wavelength, vertex_growth=growth,
                          edges_per_wavelength=params.edges_per_wavelength,
                          growth_step=params.growth_step, normal_angle=params.normal_angle,
                          min_length=params.min_length)
    vertex_data = {f"group:{k}": v for k, v in surface.vertex_groups.items()}
    vertex_data.update({f"attr:{k}": v for k, v in surface.vertex_attributes.items()})
    state = RemeshState(surface.vertices, surface.faces, base_length, vertex_data=vertex_data,
                        corner_uv=surface.corner_uv)
    new, stats = remesh_pass(state, sizing, params, strict=params.strict, vertex_growth=growth)
    stats = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in dict(stats).items()
             if not isinstance(v, np.ndarray) or v.size < 16}
    if len(new.faces) == surface.n_faces and np.array_equal(new.faces, surface.faces):
        return surface, stats
    groups = {k[6:]: np.asarray(v, bool) for k, v in new.vertex_data.items() if k.startswith("group:")}
    attrs = {k[5:]: v for k, v in new.vertex_data.items() if k.startswith("attr:")}
    refined = Surface(new.vertex_position, new.faces, corner_uv=new.corner_uv,
                      vertex_groups=groups, vertex_attributes=attrs, name=surface.name)
    log.info("remesh: %d → %d faces for λ/%d where folds will be", surface.n_faces,
             refined.n_faces, params.edges_per_wavelength)
    return refined, stats


# The expansion's per-vertex fields carried through a remesh between stages (vertex_direction
# is axial: d ≡ −d; vertex_side is int8, copied from an end).
_EXPANSION_FIELDS = ("vertex_direction", "vertex_anisotropy", "vertex_wavelength",
                     "vertex_regularity", "vertex_side", "vertex_factor")


def stage_remesh_of(surface, expansion, section):
    """What the solver's remeshing between stages carries for ``surface``, or None when
    ``[remesh] between_stages`` is off.

    Parameters
    ----------
    surface : Surface
        The surface the solve runs on (after the pre-solve refinement).
    expansion : ExpansionResult
        Evaluated on ``surface``.
    section : RemeshSettings or dict
        The ``[remesh]`` table.

    Returns
    -------
    foldgen.solver.stage_remesh.StageRemesh or None
    """
    from foldgen.remesh import RemeshParams
    from foldgen.pipeline.stage_remesh import StageRemesh

    params = RemeshParams.from_settings(section)
    if not params.between_stages:
        return None
    n = surface.n_vertices
    data = {f"group:{k}": np.asarray(v, bool) for k, v in surface.vertex_groups.items()}
    data.update({f"attr:{k}": v for k, v in surface.vertex_attributes.items()})
    for name in _EXPANSION_FIELDS:
        data[f"exp:{name}"] = np.asarray(getattr(expansion, name))
    data["exp:vertex_stretch"] = np.asarray(expansion.vertex_stretch).reshape(n, 9)
    return StageRemesh(params, vertex_data=data, vertex_axial=("exp:vertex_direction",),
                       corner_uv=surface.corner_uv)


def adopt_remeshed(prep, result):
    """The prepared solve of the mesh a solve ended on (``result.mesh``), or ``prep`` itself
    when the solve kept its input mesh.

    Parameters
    ----------
    prep : foldgen.pipeline.stages.PreparedSolve
    result : foldgen.solver.schedule.SolveResult

    Returns
    -------
    PreparedSolve
        ``surface`` (base positions, faces, UVs, groups, attributes carried), ``expansion``
        (per-vertex fields carried, ``edge_growth`` = target / base length), ``edges``,
        ``edge_rest_length`` (the carried target lengths), ``constraints`` (rebuilt on the new
        mesh); ``remesh_stats`` gains ``between_stages`` (the passes' records).
    """
    from foldgen.surface.mesh import Surface
    from foldgen.surface.topology import mesh_edges

    mesh = getattr(result, "mesh", None)
    stats = dict(prep.remesh_stats or {})
    records = getattr(result, "stage_remesh", None)
    if records:
        stats["between_stages"] = [{k: (round(v, 4) if isinstance(v, float) else v)
                                    for k, v in r.items()} for r in records]
    if mesh is None:
        return replace(prep, remesh_stats=stats or prep.remesh_stats)
    d = mesh.vertex_data
    n = len(mesh.vertices)
    surface = Surface(mesh.vertices, mesh.faces, corner_uv=mesh.corner_uv,
                      vertex_groups={k[6:]: np.asarray(v, bool) for k, v in d.items()
                                     if k.startswith("group:")},
                      vertex_attributes={k[5:]: v for k, v in d.items() if k.startswith("attr:")},
                      name=prep.surface.name)
    fields = {name: np.asarray(d[f"exp:{name}"]) for name in _EXPANSION_FIELDS}
    fields["vertex_side"] = fields["vertex_side"].astype(prep.expansion.vertex_side.dtype)
    expansion = replace(prep.expansion, **fields,
                        vertex_stretch=np.asarray(d["exp:vertex_stretch"]).reshape(n, 3, 3),
                        edge_growth=mesh.edge_target_length / mesh.edge_base_length)
    edges, _ = mesh_edges(surface.faces)
    log.info("remesh between stages: %d → %d faces", prep.surface.n_faces, surface.n_faces)
    return replace(prep, surface=surface, expansion=expansion, edges=edges,
                   edge_rest_length=np.array(mesh.edge_target_length, np.float64),
                   constraints=mesh.constraints, remesh_stats=stats)
