"""Refine the base surface where folds will be, before the solve (paper §4.2).

The expansion says where material is added and the fold wavelength λ says how fine the mesh
must be there (``remesh.edges_per_wavelength`` edges per λ); elsewhere the input resolution is
kept. The refined surface carries its UVs, vertex groups and attributes, and the expansion is
then evaluated again on it, so every new edge integrates its own growth exactly.
"""
from __future__ import annotations

import logging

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
