"""Uniform refinement of an input mesh down to a requested edge length.

Mesh files usually come coarse (a modelled nut, a body); the solver needs edges of about λ/8.
Until adaptive remeshing does this only where folds appear, a file surface is split 1-to-4
(midpoint subdivision, positions unchanged, so the shape is exactly the input's) until its
longest edge is at most the requested length.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from foldgen.surface.topology import mesh_edges

if TYPE_CHECKING:
    from foldgen.surface.mesh import Surface


def subdivide_midpoint(surface: Surface) -> Surface:
    """One 1-to-4 midpoint subdivision, carrying corner UVs, groups and attributes.

    Parameters
    ----------
    surface : foldgen.surface.mesh.Surface

    Returns
    -------
    Surface
        ``n + E`` vertices and ``4 m`` faces; midpoints belong to a vertex group when both
        ends do, and take the mean of their ends' attributes.
    """
    from foldgen.surface.mesh import Surface

    v = surface.vertices
    f = surface.faces.astype(np.int64)
    edges, face_edges = mesh_edges(f)
    n = len(v)
    mid = n + face_edges.astype(np.int64)          # (m,3): midpoint of edge (k, k+1)
    vertices = np.vstack([v, 0.5 * (v[edges[:, 0]] + v[edges[:, 1]])])
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    ab, bc, ca = mid[:, 0], mid[:, 1], mid[:, 2]
    faces = np.concatenate([
        np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
        np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)]).astype(np.int32)

    corner_uv = None
    if surface.corner_uv is not None:
        uv = surface.corner_uv
        uab, ubc, uca = 0.5 * (uv[:, 0] + uv[:, 1]), 0.5 * (uv[:, 1] + uv[:, 2]), 0.5 * (uv[:, 2] + uv[:, 0])
        corner_uv = np.concatenate([
            np.stack([uv[:, 0], uab, uca], 1), np.stack([uab, uv[:, 1], ubc], 1),
            np.stack([uca, ubc, uv[:, 2]], 1), np.stack([uab, ubc, uca], 1)])
    vertex_uv = None
    if surface.vertex_uv is not None:
        vuv = surface.vertex_uv
        # Seams make the vertex UV of a midpoint ambiguous; take it from one adjacent corner.
        vertex_uv = np.vstack([vuv, 0.5 * (vuv[edges[:, 0]] + vuv[edges[:, 1]])])
        if corner_uv is not None:
            vertex_uv[faces.ravel()] = corner_uv.reshape(-1, 2)
    groups = {k: np.concatenate([g, g[edges[:, 0]] & g[edges[:, 1]]])
              for k, g in surface.vertex_groups.items()}
    attrs = {k: np.concatenate([x, 0.5 * (x[edges[:, 0]] + x[edges[:, 1]])])
             for k, x in surface.vertex_attributes.items()}
    return Surface(vertices=vertices, faces=faces, corner_uv=corner_uv, vertex_uv=vertex_uv,
                   vertex_groups=groups, vertex_attributes=attrs, name=surface.name)


def refine_to_edge_length(surface: Surface, edge_length: float, *, max_levels: int = 8
                          ) -> tuple[Surface, int]:
    """Subdivide until the longest edge is ≤ ``edge_length``; returns (surface, levels)."""
    levels = 0
    while levels < max_levels:
        edges, _ = mesh_edges(surface.faces)
        longest = np.linalg.norm(surface.vertices[edges[:, 1]] - surface.vertices[edges[:, 0]], axis=1).max()
        if longest <= edge_length:
            break
        surface = subdivide_midpoint(surface)
        levels += 1
    return surface, levels
