"""Uniform refinement of an input mesh down to a requested edge length.

Mesh files usually come coarse (a modelled nut, a body); the solver needs edges of about λ/8.
Until adaptive remeshing does this only where folds appear, a file surface is split 1-to-4
until its longest edge is at most the requested length: by midpoint subdivision (positions
unchanged, so the shape is exactly the input's facets), or by Loop's scheme
(``surface.subdivision = "loop"``), which moves the points toward the smooth limit surface of
the input taken as a control cage. A low-poly model such as Blender's Suzanne (968 faces) is
modelled to be seen subdivided; solved on its facets, the growth bends it along the facet
edges (the faceted base's own creases) before any fold at λ forms.
"""
from __future__ import annotations

import dataclasses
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


def loop_positions(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Vertex positions ``(n + E, 3)`` of one Loop subdivision step, in the order
    :func:`subdivide_midpoint` numbers its vertices (the n old vertices, then one per edge of
    :func:`foldgen.surface.topology.mesh_edges`).

    Parameters
    ----------
    vertices : (n,3) float64
    faces : (m,3) int
        A manifold mesh, open or closed.

    Returns
    -------
    (n + E, 3) float64
        Loop's rules (Loop 1987, with Warren's β): an interior edge point is
        ⅜ (a + b) + ⅛ (c + d), c and d the far corners of its two faces; a boundary edge point
        the midpoint; an interior vertex (1 − kβ) v + β Σ neighbours, k its valence; a boundary
        vertex ¾ v + ⅛ (its two boundary neighbours), so open boundaries stay curves of their
        own (a cubic B-spline of the boundary polygon). A vertex on more than two boundary edges
        (a bow-tie the repair did not split), or on one, keeps its position.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    edges, face_edges = mesh_edges(f)
    edges = edges.astype(np.int64)
    ne = len(edges)
    fe = face_edges.astype(np.int64).ravel()
    far = f[:, [2, 0, 1]].ravel()                   # corner opposite face edge (k, k+1)
    count = np.bincount(fe, minlength=ne)
    far_sum = np.zeros((ne, 3))
    np.add.at(far_sum, fe, v[far])
    ends = v[edges[:, 0]] + v[edges[:, 1]]
    interior = count == 2
    odd = 0.5 * ends
    odd[interior] = 0.375 * ends[interior] + 0.125 * far_sum[interior]

    valence = np.bincount(edges.ravel(), minlength=n).astype(np.float64)
    nbr_sum = np.zeros((n, 3))
    np.add.at(nbr_sum, edges[:, 0], v[edges[:, 1]])
    np.add.at(nbr_sum, edges[:, 1], v[edges[:, 0]])
    k = np.maximum(valence, 1.0)
    beta = np.where(k > 3, 3.0 / (8.0 * k), 3.0 / 16.0)
    even = (1.0 - k * beta)[:, None] * v + beta[:, None] * nbr_sum
    bnd = edges[~interior]
    bcount = np.bincount(bnd.ravel(), minlength=n)
    bsum = np.zeros((n, 3))
    np.add.at(bsum, bnd[:, 0], v[bnd[:, 1]])
    np.add.at(bsum, bnd[:, 1], v[bnd[:, 0]])
    on_boundary = bcount == 2
    even[on_boundary] = 0.75 * v[on_boundary] + 0.125 * bsum[on_boundary]
    odd_vertex = (bcount == 1) | (bcount > 2) | (valence == 0)
    even[odd_vertex] = v[odd_vertex]
    return np.vstack([even, odd])


def subdivide_loop(surface: Surface) -> Surface:
    """One Loop subdivision step: :func:`subdivide_midpoint`'s faces, UVs, groups and
    attributes (carried linearly), with the positions of :func:`loop_positions`."""
    out = subdivide_midpoint(surface)
    return dataclasses.replace(out, vertices=loop_positions(surface.vertices, surface.faces))


SUBDIVISIONS = {"midpoint": subdivide_midpoint, "loop": subdivide_loop}


def refine_to_edge_length(surface: Surface, edge_length: float, *, max_levels: int = 8,
                          scheme: str = "midpoint") -> tuple[Surface, int]:
    """Subdivide by ``scheme`` (a key of SUBDIVISIONS) until the longest edge is ≤
    ``edge_length``; returns (surface, levels)."""
    step = SUBDIVISIONS[scheme]
    levels = 0
    while levels < max_levels:
        edges, _ = mesh_edges(surface.faces)
        longest = np.linalg.norm(surface.vertices[edges[:, 1]] - surface.vertices[edges[:, 0]], axis=1).max()
        if longest <= edge_length:
            break
        surface = step(surface)
        levels += 1
    return surface, levels
