"""Transfer of the rest state and of carried data through split, flip and collapse (§4.2).

Lengths come from the rest triangles' own geometry, never from current positions: each rest
triangle is a flat triangle built from its three rest lengths (as in foldgen.solver.rest), so
- a split at the midpoint halves the edge, and the new edge to the opposite corner is that
  triangle's median (Stewart's theorem);
- a flip's new diagonal joins the far corners of the two rest triangles laid flat on either side
  of their shared edge;
- a collapse moving a vertex to a point P of the collapsed edge gives every neighbour w of an
  end x the length of the segment P–w in the rest fan of x unfolded flat (law of cosines with
  the sum of rest corner angles at x between x→P and x→w, the shorter way round an interior
  vertex).
On a mesh whose rest metric is its own (flat) 3D metric all three are exact.

Every length formula here is plain arithmetic on arrays, so numba kernels reuse the ``*_nb``
versions on scalars. This module imports nothing of the remesher: :mod:`foldgen.remesh.geometry`
and :mod:`foldgen.remesh.kernels` build on its triangle-angle kernels, and the UV-seam kernel
lives here (it moved from ``geometry``, which re-exports it) so the two modules no longer import
each other.
"""
from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

# Squared lengths below this fraction of the squared scale are clamped (degenerate layouts).
_TINY = 1e-24


def stewart_length(l_aw: np.ndarray | float, l_bw: np.ndarray | float, l_ab: np.ndarray | float,
                   t: np.ndarray | float) -> np.ndarray | float:
    """Distance from P = (1−t)·a + t·b to w in the flat triangle (a, b, w), arrays or scalars."""
    d2 = (1.0 - t) * l_aw * l_aw + t * l_bw * l_bw - t * (1.0 - t) * l_ab * l_ab
    return np.sqrt(np.maximum(d2, _TINY * l_ab * l_ab))


def unfold_length(s: np.ndarray | float, l_xw: np.ndarray | float, theta: np.ndarray | float
                  ) -> np.ndarray | float:
    """|P w| for P at distance ``s`` from x and w at ``l_xw``, the angle at x being ``theta``."""
    d2 = s * s + l_xw * l_xw - 2.0 * s * l_xw * np.cos(np.minimum(theta, np.pi))
    return np.sqrt(np.maximum(d2, _TINY * (s * s + l_xw * l_xw)))


def flip_diagonal(l_ab: np.ndarray, l_bc: np.ndarray, l_ca: np.ndarray, l_ad: np.ndarray,
                  l_db: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """New diagonal of the rest triangles (a, b, c) and (b, a, d) laid flat along a–b.

    Returns
    -------
    length : array
        |c − d| in the flat layout.
    cross : array
        Where c–d crosses the line a–b, as a fraction of a→b; the quad is strictly convex (the
        flip valid in the rest metric) iff 0 < cross < 1.
    """
    inv = 1.0 / (2.0 * l_ab)
    xc = (l_ab * l_ab + l_ca * l_ca - l_bc * l_bc) * inv
    yc = np.sqrt(np.maximum(l_ca * l_ca - xc * xc, 0.0))
    xd = (l_ab * l_ab + l_ad * l_ad - l_db * l_db) * inv
    yd = -np.sqrt(np.maximum(l_ad * l_ad - xd * xd, 0.0))
    length = np.sqrt((xc - xd) ** 2 + (yc - yd) ** 2)
    height = yc - yd
    with np.errstate(invalid="ignore", divide="ignore"):
        cross = np.where(height > 0, (xc + (xd - xc) * yc / np.where(height > 0, height, 1.0))
                         / l_ab, -1.0)
    return length, cross


stewart_length_nb = njit(cache=True)(stewart_length)


@njit(cache=True)
def unfold_length_nb(s: float, l_xw: float, theta: float) -> float:
    th = min(theta, math.pi)
    d2 = s * s + l_xw * l_xw - 2.0 * s * l_xw * math.cos(th)
    return math.sqrt(max(d2, _TINY * (s * s + l_xw * l_xw)))


@njit(cache=True)
def corner_angle_nb(l_adj1: float, l_adj2: float, l_opp: float) -> float:
    """Angle between the sides l_adj1 and l_adj2 of a triangle whose third side is l_opp."""
    c = (l_adj1 * l_adj1 + l_adj2 * l_adj2 - l_opp * l_opp) / (2.0 * l_adj1 * l_adj2)
    return math.acos(min(1.0, max(-1.0, c)))


@njit(cache=True)
def min_angle_nb(l0: float, l1: float, l2: float) -> float:
    """Smallest angle of the triangle with sides l0, l1, l2 (0 if degenerate)."""
    if not (l0 < l1 + l2 and l1 < l2 + l0 and l2 < l0 + l1):
        return 0.0
    return min(corner_angle_nb(l0, l2, l1), min(corner_angle_nb(l0, l1, l2),
                                                corner_angle_nb(l1, l2, l0)))


def _interp_axial(v0, v1, t):
    sign = np.where(np.einsum("ij,ij->i", v0, v1) < 0, -1.0, 1.0)[:, None]
    out = (1.0 - t)[:, None] * v0 + t[:, None] * sign * v1
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return np.where(norm > 0, out / np.where(norm > 0, norm, 1.0), v0)


def interpolate_vertex_data(vertex_data: dict[str, np.ndarray], axial: tuple[str, ...],
                            i0: np.ndarray, i1: np.ndarray, t: npt.ArrayLike
                            ) -> dict[str, np.ndarray]:
    """Values at P = (1−t)·i0 + t·i1 for every carried vertex array.

    Parameters
    ----------
    vertex_data : dict[str, (n, ...)]
    axial : tuple of str
        Keys holding (n, 3) axial unit vectors.
    i0, i1 : (k,) int
    t : (k,) float

    Returns
    -------
    dict[str, (k, ...)]
        float: linear; bool: both ends; int: from ``i0`` (``i1`` where t = 1); axial: sign
        aligned on ``i0``, then renormalised.
    """
    t = np.asarray(t, np.float64)
    out = {}
    for key, values in vertex_data.items():
        v0, v1 = values[i0], values[i1]
        if key in axial:
            out[key] = _interp_axial(v0, v1, t)
        elif values.dtype == bool:
            out[key] = v0 & v1
        elif values.dtype.kind in "iu":
            out[key] = np.where((t >= 1.0).reshape((-1,) + (1,) * (values.ndim - 1)), v1, v0)
        else:
            tt = t.reshape((-1,) + (1,) * (values.ndim - 1))
            out[key] = (1.0 - tt) * v0 + tt * v1
    return out


def edge_flags_differ(vertex_data: dict[str, np.ndarray], edges: np.ndarray) -> np.ndarray:
    """(E,) bool: edges whose ends differ in some boolean vertex array (group, pin, contact).

    A collapse across such an edge would move a group's outline, so it is refused.
    """
    differ = np.zeros(len(edges), bool)
    for values in vertex_data.values():
        if values.dtype == bool:
            d = values[edges[:, 0]] != values[edges[:, 1]]
            differ |= d.reshape(len(edges), -1).any(axis=1)
    return differ


@njit(cache=True)
def seam_vertices(faces: np.ndarray, uv: np.ndarray, n: int, tol: float) -> np.ndarray:
    """(n,) bool: vertices whose corners carry UVs differing by more than ``tol``."""
    first = np.full(n, -1, np.int64)
    seam = np.zeros(n, np.bool_)
    for f in range(faces.shape[0]):
        for k in range(3):
            v = faces[f, k]
            s = first[v]
            if s < 0:
                first[v] = 3 * f + k
            elif (abs(uv[s // 3, s % 3, 0] - uv[f, k, 0]) > tol
                  or abs(uv[s // 3, s % 3, 1] - uv[f, k, 1]) > tol):
                seam[v] = True
    return seam


def vertex_seam_mask(faces: np.ndarray, corner_uv: np.ndarray | None, n: int, tol: float = 1e-12
                     ) -> np.ndarray:
    """(n,) bool: vertices whose corners carry different UVs (on a seam), all False without UVs."""
    if corner_uv is None or len(faces) == 0:
        return np.zeros(n, bool)
    return seam_vertices(np.ascontiguousarray(faces), np.ascontiguousarray(corner_uv), int(n),
                         float(tol))
