"""Sizing field: the target edge length h at each vertex (paper §4.2, issue 4 item 2).

h = min(max_length, λ / N where folds will be, h_growth, h_curvature), graded so that it
changes by at most ``grading`` per unit of distance (neighbouring sizes stay compatible, and
the refined zone extends a little beyond the fold zone instead of ending in a cliff):
- folds: where the growth factor exceeds 1 + ``fold_threshold`` the surface will fold with
  wavelength λ; N = ``edges_per_wavelength`` edges per λ resolve the folds across their ridges
  (h is isotropic, so it holds whatever the fold direction). Elsewhere no fine mesh is needed;
- growth gradient: where ln(growth) changes fast, edges no longer than growth_step / |∇ ln g|
  keep each edge's change of growth below ``growth_step`` (an accurate rest state);
- curvature: edges no longer than θ / (normal turn per metre) keep the angle between vertex
  normals along an edge below θ = ``normal_angle``.
"""
from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from foldgen.errors import FieldError
from foldgen.remesh.state import build_topology

# Growth above 1 + this counts as a fold zone.
FOLD_THRESHOLD = 0.02
# Largest rise of h per metre of distance (dimensionless slope).
GRADING = 0.5


@njit(cache=True)
def _grade(h, edges, length, slope, max_sweeps):
    for _ in range(max_sweeps):
        changed = False
        for sweep in range(2):
            E = edges.shape[0]
            for i in range(E):
                e = i if sweep == 0 else E - 1 - i
                a, b = edges[e, 0], edges[e, 1]
                lim = slope * length[e]
                if h[a] > h[b] + lim:
                    h[a] = h[b] + lim
                    changed = True
                elif h[b] > h[a] + lim:
                    h[b] = h[a] + lim
                    changed = True
        if not changed:
            break
    return h


def grade_sizing(vertex_size: npt.ArrayLike, vertex_position: npt.ArrayLike, faces: np.ndarray,
                 grading: float = GRADING, edge_length: npt.ArrayLike | None = None
                 ) -> np.ndarray:
    """Lower h where it rises faster than ``grading`` per metre along edges, (n,).

    ``edge_length`` (E,) in canonical order replaces the 3D edge lengths as distances.
    """
    x = np.asarray(vertex_position, np.float64)
    topo = build_topology(faces, len(x))
    edges = topo.edges.astype(np.int64)
    if edge_length is None:
        edge_length = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
    return _grade(np.array(vertex_size, np.float64, copy=True), edges,
                  np.asarray(edge_length, np.float64), float(grading), 100)


def vertex_growth_from_edges(edges: np.ndarray, edge_growth: np.ndarray, n_vertices: int
                             ) -> np.ndarray:
    """Largest growth factor of the edges at each vertex, (n,) (1 for isolated vertices)."""
    g = np.ones(n_vertices)
    np.maximum.at(g, edges[:, 0], edge_growth)
    np.maximum.at(g, edges[:, 1], edge_growth)
    return g


def _vertex_rate(edges, diff, length, n):
    rate = np.zeros(n)
    r = diff / np.maximum(length, 1e-300)
    np.maximum.at(rate, edges[:, 0], r)
    np.maximum.at(rate, edges[:, 1], r)
    return rate


def sizing_field(vertex_position: npt.ArrayLike, faces: np.ndarray, *,
                 vertex_wavelength: npt.ArrayLike | float | None = None,
                 vertex_growth: npt.ArrayLike | None = None, edges_per_wavelength: int = 8,
                 growth_step: float = 0.1, normal_angle: float = 20.0,
                 max_length: float | None = None, min_length: float | None = None,
                 fold_threshold: float = FOLD_THRESHOLD, grading: float = GRADING,
                 edge_rest_length: npt.ArrayLike | None = None) -> np.ndarray:
    """Target edge length per vertex.

    Parameters
    ----------
    vertex_position : (n, 3) float64
        Current surface (curvature and distances).
    faces : (m, 3) int32
    vertex_wavelength : (n,) float or float, optional
        Fold wavelength λ (metres); no fold term without it.
    vertex_growth : (n,) float, optional
        Growth factor (e.g. :func:`vertex_growth_from_edges` of the expansion's edge growth,
        or the largest principal stretch); folds where it exceeds 1 + ``fold_threshold``.
        Without it every vertex counts as folding (when λ is given).
    edges_per_wavelength : int
        N (recipe ``remesh.edges_per_wavelength``).
    growth_step : float
        Largest change of ln(growth) along one edge.
    normal_angle : float
        Degrees; largest angle between the normals of an edge's ends.
    max_length : float, optional
        Size where nothing asks for less (default: the mean current edge length, so the mesh
        is never coarsened beyond its input away from the folds).
    min_length : float, optional
        Floor of h (default: λ_min / (4 N), or max_length / 16 without λ).
    grading : float
        Largest rise of h per metre.
    edge_rest_length : (E,) float, optional
        Rest lengths in canonical order; distances are then the larger of rest and 3D.

    Returns
    -------
    (n,) float64
    """
    x = np.asarray(vertex_position, np.float64)
    n = len(x)
    topo = build_topology(faces, n)
    edges = topo.edges.astype(np.int64)
    length = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
    if edge_rest_length is not None:
        length = np.maximum(length, np.asarray(edge_rest_length, np.float64))
    if max_length is None:
        max_length = float(length.mean())
    h = np.full(n, float(max_length))
    lam = None
    if vertex_wavelength is not None:
        lam = np.broadcast_to(np.asarray(vertex_wavelength, np.float64), (n,))
        if not (np.isfinite(lam).all() and (lam > 0).all()):
            raise FieldError(f"remesh sizing: wavelength must be finite and > 0; received "
                             f"min {lam.min()!r}")
        fold = np.ones(n, bool)
        if vertex_growth is not None:
            fold = np.asarray(vertex_growth, np.float64) > 1.0 + fold_threshold
        h = np.where(fold, np.minimum(h, lam / edges_per_wavelength), h)
    if vertex_growth is not None:
        g = np.asarray(vertex_growth, np.float64)
        if not (np.isfinite(g).all() and (g > 0).all()):
            raise FieldError("remesh sizing: growth must be finite and > 0")
        lg = np.log(g)
        rate = _vertex_rate(edges, np.abs(lg[edges[:, 0]] - lg[edges[:, 1]]), length, n)
        with np.errstate(divide="ignore"):
            h = np.minimum(h, np.where(rate > 0, growth_step / rate, np.inf))
    from foldgen.surface.topology import vertex_normals

    nrm = vertex_normals(x, faces)
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", nrm[edges[:, 0]], nrm[edges[:, 1]]), -1, 1))
    rate = _vertex_rate(edges, turn, length, n)
    with np.errstate(divide="ignore"):
        h = np.minimum(h, np.where(rate > 0, math.radians(normal_angle) / rate, np.inf))
    if min_length is None:
        min_length = (float(lam.min()) / (4 * edges_per_wavelength) if lam is not None
                      else float(max_length) / 16)
    h = np.maximum(h, min_length)
    return _grade(h.copy(), edges, length, float(grading), 100)
