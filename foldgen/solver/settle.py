"""Bending energy of the settle phase (docs/solver.md, departure 5).

The fold pressure of the paper (4.5) is not conservative and never vanishes while C_a > 0, and
the curvature force (4.4) is a normal force proportional to κ − κ0 − κ* — a surface tension
balanced by the filtered curvature, not the gradient of an energy. Where compression cannot be
relieved by folding (a strip along a pinned rim, a free rim along the growth, a fold defect)
the two never balance and the strip crumples at mesh scale. The settle phase replaces both by
a conservative thin-sheet model once the folds exist: the membrane energy plus

    E_b = ½ k_b Σ_i |(L x)_i − r_i|² / A_i,        k_b = β μ ν_i²

with L the cotangent Laplacian (L x = 2 A κ N + tangential part) and A_i the mixed vertex
areas, both frozen at the start of the settle phase (so E_b is quadratic in x and its force
exactly conservative), and r_i the same vector with its normal part replaced by the fold
curvature 2 A_i (κ0_i + κ*_i): the folds the filter passes cost nothing, anything else (mesh-
scale crumples) costs ∝ |k|⁴, which a compressed membrane (∝ |k|²) cannot beat at mesh scale.
Scale: a membrane compressed by ε buckles a mode of wavenumber k when μ ε k² > k_b k⁴, i.e.
when (kν)² < ε/β; with β = 0.1 the mesh scale of 8 edges per λ ((kν)² ≈ 16) stays stable up
to any compression, and the fold band ((kν)² = 1) is not penalised at all.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp


MAX_COT = 1.0 / np.tan(np.radians(5.0))
# Vertex areas are floored at this fraction of the mean (a crushed vertex fan).
MIN_AREA_FRACTION = 0.05


def cotangent_laplacian(x: npt.ArrayLike, faces: npt.ArrayLike) -> sp.csr_matrix:
    """L (n,n) csr with (L x)_i = Σ_j ½(cot α_ij + cot β_ij)(x_i − x_j) at positions ``x``."""
    x = np.asarray(x, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    n = len(x)
    rows, cols, vals = [], [], []
    cross = np.cross(x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]])
    dbl = np.linalg.norm(cross, axis=1)
    safe = np.where(dbl > 0, dbl, 1.0)
    for k in range(3):
        i, a, b = faces[:, k], faces[:, (k + 1) % 3], faces[:, (k + 2) % 3]
        cot = np.where(dbl > 0, np.einsum("mc,mc->m", x[a] - x[i], x[b] - x[i]) / safe, 0.0)
        # A crumpled triangle (angles near 0 or 180°) would weigh its edges ~1/angle: clipped
        # at the cotangent of 5°, or the frozen energy of a crumpled start is so stiff that the
        # settle never converges (reduced scrunchie: residual 1e11 at the settle start).
        cot = np.clip(cot, -MAX_COT, MAX_COT)
        w = 0.5 * cot                           # weight of edge (a, b)
        rows += [a, b, a, b]
        cols += [b, a, a, b]
        vals += [-w, -w, w, w]
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(n, n))


class SettleBending:
    """The quadratic bending energy above, frozen at positions ``x0`` (n,3).

    Parameters
    ----------
    x0 : (n,3) float64
    faces : (m,3) int
    vertex_area : (n,) float64
        Mixed Voronoi areas at ``x0``.
    vertex_normal : (n,3) float64
        Unit normals at ``x0``.
    vertex_kappa_ref : (n,) float64
        Curvature the fold shape keeps, κ0 + κ*.
    vertex_stiffness : (n,) float64
        k_b per vertex (β μ ν²).
    """

    def __init__(self, x0: np.ndarray, faces: np.ndarray, vertex_area: np.ndarray,
                 vertex_normal: np.ndarray, vertex_kappa_ref: np.ndarray,
                 vertex_stiffness: np.ndarray | float) -> None:
        self.laplacian = cotangent_laplacian(x0, faces)
        area = np.maximum(np.asarray(vertex_area, np.float64),
                          MIN_AREA_FRACTION * np.mean(vertex_area))
        lx = self.laplacian @ np.asarray(x0, np.float64)
        nrm = np.asarray(vertex_normal, np.float64)
        normal_part = np.einsum("nc,nc->n", lx, nrm) - 2.0 * area * vertex_kappa_ref
        self.reference = lx - normal_part[:, None] * nrm
        self.weight = np.asarray(vertex_stiffness, np.float64) / area
        self._lt = self.laplacian.T.tocsr()
        self._wd: np.ndarray | None = None      # scratch of force() (n,3)
        # Diagonal of the Hessian k Lᵀ A⁻¹ L, per vertex (for the FIRE masses).
        self.diag = np.asarray(self.laplacian.multiply(self.laplacian).T @ self.weight).ravel()

    def energy(self, x: np.ndarray) -> float:
        d = self.laplacian @ x - self.reference
        return 0.5 * float(np.sum(self.weight * np.einsum("nc,nc->n", d, d)))

    def force(self, x: np.ndarray) -> np.ndarray:
        """−∂E_b/∂x, (n,3): −Lᵀ (w ∘ (L x − r)), a new array.

        A numba kernel (kernels.settle_bending_force) with the same sums in the same order as
        scipy's two sparse products, bit for bit; scipy's form with its four (n,3)
        temporaries took 5.9 ms a call at 50k vertices (docs/benchmarks.md, s23).
        """
        from foldgen.solver import kernels

        x = np.ascontiguousarray(x, dtype=np.float64)
        n = self.laplacian.shape[0]
        if x.shape != (n, 3):
            raise ValueError(f"settle bending: positions must be ({n}, 3); received {x.shape}")
        if self._wd is None:
            self._wd = np.empty((n, 3))
        out = np.empty((n, 3))
        lap, lt = self.laplacian, self._lt
        kernels.settle_bending_force(lap.indptr, lap.indices, lap.data, lt.indptr, lt.indices,
                                     lt.data, x, self.reference, self.weight, self._wd, out)
        return out

    def force_scipy(self, x: np.ndarray) -> np.ndarray:
        """:meth:`force` as two scipy sparse products (the definition; tests compare)."""
        d = self.laplacian @ x - self.reference
        return -(self._lt @ (self.weight[:, None] * d))
