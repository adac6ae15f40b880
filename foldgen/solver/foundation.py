"""Elastic (Winkler) foundation: the substrate a cortex or a paint layer sits on.

Each vertex is held near its base position along the base normal by the energy

    E_f = ½ Σ_i A_i k_i ((x_i − x_base,i)·n_i)²,      k_i = k_f μ / ν_i²

with A_i the barycentric vertex area of the base surface, n_i its unit vertex normal and
ν = λ/2π. It is the discretisation of ½ ∫ k_f μ/ν² (d·n)² dA, so its force per unit area,
−k_f μ/ν² (d·n) n, does not depend on the mesh resolution. The scale ν is the one the folds
live on: with k_f = 1 the foundation costs as much per unit area as a membrane tension μ does
on a fold of wavenumber 1/ν (μ k² = μ/ν²). A uniform inflation (growth that could be taken up
by moving the whole surface along its normal, as an isotropically grown sphere does) is
resisted at every vertex, while folds of amplitude ~ν stay cheap for k_f ≲ 1: the surface
keeps its mean position, so growth has to fold. Tangential motion is free.
The force is the exact gradient: conservative, so it acts in the settle phase too.
"""
from __future__ import annotations

from typing import cast

import numpy as np
import numpy.typing as npt

from foldgen.surface.topology import face_normals_and_areas, vertex_normals


def vertex_base_area(vertices: np.ndarray, faces: npt.ArrayLike) -> np.ndarray:
    """Barycentric vertex areas (n,) of the surface (a third of each adjacent face)."""
    _, tri_area = face_normals_and_areas(vertices, faces)
    f = np.asarray(faces, dtype=np.int64)
    n = len(vertices)
    return cast(np.ndarray, sum(np.bincount(f[:, k], weights=tri_area / 3.0, minlength=n)
                                for k in range(3)))


class Foundation:
    """Winkler foundation about the base surface ``vertices`` (n,3), ``faces`` (m,3).

    Parameters
    ----------
    vertices : (n,3) float64
        Base positions (where the foundation holds the surface).
    faces : (m,3) int
    stiffness : float
        k_f, relative (module docstring); 0 gives no force.
    stretch_stiffness : float
        μ.
    vertex_wavelength : (n,) float64 or float
        λ per vertex.
    """

    def __init__(self, vertices: npt.ArrayLike, faces: npt.ArrayLike, stiffness: float,
                 stretch_stiffness: float, vertex_wavelength: npt.ArrayLike) -> None:
        self.base = np.array(vertices, dtype=np.float64, copy=True)
        n = len(self.base)
        self.normal = vertex_normals(self.base, faces)
        nu = np.broadcast_to(np.asarray(vertex_wavelength, np.float64), (n,)) / (2 * np.pi)
        # A_i k_i: the normal stiffness of each vertex (also the diagonal for the FIRE masses).
        self.diag = (float(stiffness) * float(stretch_stiffness)
                     * vertex_base_area(self.base, faces) / nu ** 2)

    def offset(self, x: npt.ArrayLike) -> np.ndarray:
        """(x − x_base)·n_base per vertex, (n,)."""
        return np.einsum("nc,nc->n", np.asarray(x, np.float64) - self.base, self.normal)

    def energy(self, x: npt.ArrayLike) -> float:
        return 0.5 * float(np.dot(self.diag, self.offset(x) ** 2))

    def force(self, x: npt.ArrayLike) -> np.ndarray:
        """−∂E_f/∂x, (n,3)."""
        return -(self.diag * self.offset(x))[:, None] * self.normal


def foundation_force(x: npt.ArrayLike, vertices: npt.ArrayLike, faces: npt.ArrayLike,
                     stiffness: float, stretch_stiffness: float, vertex_wavelength: npt.ArrayLike
                     ) -> np.ndarray:
    """One-shot :meth:`Foundation.force` of positions ``x`` (n,3) about base ``vertices``."""
    return Foundation(vertices, faces, stiffness, stretch_stiffness,
                      vertex_wavelength).force(x)
