"""Force model of the fold solver (paper §4.3, eqs. 4.1–4.6).

Per vertex i, with current vertex area A_i, unit normal N_i, rest area A0_i and ν_i = λ_i/2π:

    F_i = F_membrane,i                                      −∂W/∂x_i, unprojected (below)
        + A_i [ −c_κ k_κ μ (κ_i − κ0_i − κ*_i)                curvature restoring (4.4)
                + (k_p S(κ*_i) + k_pi,i) (μ/ν_i) C_a,i ] N_i   fold pressure (4.5, 4.6)
        + ρ A0_i g + A_i q                                   gravity, load per unit area

Departure from §4.3: the paper projects the membrane force into the tangent plane,
P_i(F_membrane); here it is the full −∂W/∂x unless ``ForceModel(tangent_projection=True)``
asks for the paper's form. Measured on the 6.5k-vertex tarp, the projected model never
settled (docs/solver.md, "Departures from the paper", 2).

Departure from (4.4): the curvature force restores only the part of κ − κ0 that the fold
filter rejects (κ* is the band-passed κ − κ0). With the paper's full κ − κ0 the same force
has to be weak, or the folds keep a compression C_a ≈ (k_κ/k_p) ν κ and miss their area;
weak, it leaves mesh-scale normal modes nearly free, and the early pressure, at C_a ≈ 1/3,
crumples the sheet (docs/solver.md, "Departures from the paper", 1). Restoring the
rejected part can be stiff — it smooths everything but the fold band — and lets the pressure
take up all the slack: at equilibrium C_a → 0 and the fold shape is band-limited at λ.

The membrane force is −∂W/∂x of W = Σ a0 (λ/2 tr(E)² + μ tr(E²)), E = ½(FᵀF − I), which is
exactly the paper's eq. 4.3 with its ½-less strain (σ_paper = 2S). The normal terms are force
densities times the vertex area, so refining the mesh does not change them; μ/ν_i is the
normal force per area of a membrane under tension μ·C_a bent at the fold curvature 1/ν, which
makes k_p and k_κ dimensionless and independent of λ. S(κ*) = tanh(κ*/w_i) with
w_i = SIGMOID_WIDTH/ν_i, narrowed to RELATIVE_WIDTH·rms(κ*) while the mean compression is
large (NARROW_FROM..NARROW_FULL): sharp at 0 as the paper asks, and saturated when the
pattern is still tiny, so that a flat compressed sheet (an equilibrium of the membrane alone)
starts folding at full pressure (measured: 1,790 instead of 3,847 iterations on the λ = 0.05
tarp). See docs/solver.md.

Two backends: ``numba`` (kernels.py, fused) and ``numpy`` (vectorised, below).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from foldgen.errors import SolverError

# k_κ = 1 in a recipe means c_κ·μ per unit curvature: a normal stiffness of a few μ per vertex
# for mesh-scale bumps, as stiff as the membrane is in-plane.
CURVATURE_SCALE = 1.0
# Width of the sigmoid S in units of the dimensionless curvature ν κ*: folds of 1.5× growth
# reach ν κ ≈ 1.3, far in the saturated part, as the paper asks (only the side matters).
SIGMOID_WIDTH = 0.1
# ... and never wider than this fraction of the pattern's rms (see the module docstring).
RELATIVE_WIDTH = 0.5
# ... but only while the surface is still strongly compressed: the narrow width ramps in
# between these mean compressions. Near equilibrium (C_a → 0) the fixed width gives a smooth
# drive; a narrow one there chatters where κ* is small (a sheet sagging under gravity
# never settled with it: residual 0.06 after 3,000 iterations against 97 to 1e-3 without).
NARROW_FROM, NARROW_FULL = 0.05, 0.1


@dataclass(frozen=True)
class Loads:
    """Constant loads: ``gravity`` (3,) m/s² on areal density ``density`` kg/m² (per rest
    area), ``load`` (3,) N/m² per current area."""

    gravity: tuple = (0.0, 0.0, 0.0)
    density: float = 0.2
    load: tuple = (0.0, 0.0, 0.0)

    @classmethod
    def from_any(cls, value: Loads | Mapping[str, Any] | None) -> Loads:
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, dict):
            unknown = set(value) - {"gravity", "density", "load"}
            if unknown:
                raise SolverError(f"forces: unknown keys {sorted(unknown)}; expected "
                                  "gravity, density, load")
            return cls(**cast(dict[str, Any], {k: (tuple(float(c) for c in v) if k != "density"
                                                   else float(v)) for k, v in value.items()}))
        raise SolverError(f"forces must be a Loads, a dict or None; received {type(value)!r}")


# ---------------------------------------------------------------------------------- numpy
def membrane_force(x: np.ndarray, faces: np.ndarray, grad: np.ndarray, a0: np.ndarray,
                   lam: float, mu: float) -> tuple[np.ndarray, float]:
    """Unprojected membrane force −∂W/∂x (n,3) and energy W (vectorised numpy)."""
    xf = x[faces]                                            # (m,3,3)
    F = np.einsum("mjc,mja->mca", xf, grad)                  # (m,3,2)
    E = 0.5 * (np.einsum("mca,mcb->mab", F, F) - np.eye(2))
    tr = E[:, 0, 0] + E[:, 1, 1]
    S = 2.0 * mu * E
    S[:, 0, 0] += lam * tr
    S[:, 1, 1] += lam * tr
    P = np.einsum("mca,mab->mcb", F, S)
    fc = -a0[:, None, None] * np.einsum("mcb,mjb->mjc", P, grad)
    out = np.zeros_like(x)
    for k in range(3):
        np.add.at(out, faces[:, k], fc[:, k])
    energy = float(np.sum(a0 * (0.5 * lam * tr**2 + mu * np.einsum("mab,mab->m", E, E))))
    return out, energy


def mixed_vertex_area(corner_points: np.ndarray) -> np.ndarray:
    """Mixed Voronoi area per face corner (Meyer et al. 2003), (m,3).

    ``corner_points`` (m,3,d): triangle corners in 2D or 3D. Computed by
    ``kernels.mixed_corner_area``, which is :func:`mixed_vertex_area_numpy` (the definition)
    bit for bit and ~25× faster (tests/test_speed_setup.py).
    """
    from foldgen.solver import kernels

    return kernels.mixed_corner_area(_corners_3d(corner_points))


def _corners_3d(corner_points: np.ndarray) -> np.ndarray:
    """(m,3,3) float64 C-contiguous corners; 2D ones (m,3,2) get z = 0."""
    p = np.asarray(corner_points, dtype=np.float64)
    if p.ndim != 3 or p.shape[1] != 3 or p.shape[2] not in (2, 3):
        raise ValueError(f"corner points must have shape (m, 3, 2) or (m, 3, 3); "
                         f"received {p.shape}")
    if p.shape[2] == 2:
        p = np.concatenate([p, np.zeros(p.shape[:2] + (1,))], axis=2)
    return np.ascontiguousarray(p)


def mixed_vertex_area_numpy(corner_points: np.ndarray) -> np.ndarray:
    """:func:`mixed_vertex_area` in numpy: the readable definition the kernel is tested
    against, (m,3) from ``corner_points`` (m,3,d)."""
    p = _corners_3d(corner_points)
    dbl = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    safe = np.where(dbl > 0, dbl, 1.0)
    cot = np.empty(p.shape[:2])
    len2 = np.empty(p.shape[:2])
    for k in range(3):
        a, b, c = p[:, k], p[:, (k + 1) % 3], p[:, (k + 2) % 3]
        cot[:, k] = np.einsum("mc,mc->m", b - a, c - a) / safe
        len2[:, k] = np.einsum("mc,mc->m", b - c, b - c)
    area = 0.5 * dbl
    out = np.empty(p.shape[:2])
    obtuse = cot < 0
    any_obtuse = obtuse.any(axis=1)
    for k in range(3):
        k1, k2 = (k + 1) % 3, (k + 2) % 3
        voronoi = 0.125 * (len2[:, k1] * cot[:, k1] + len2[:, k2] * cot[:, k2])
        out[:, k] = np.where(any_obtuse, np.where(obtuse[:, k], 0.5 * area, 0.25 * area), voronoi)
    return np.where(dbl[:, None] > 0, out, 0.0)


def mean_curvature(x: np.ndarray, faces: np.ndarray, boundary_neighbour: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean curvature κ along the area-weighted normal (cotangent formula, Desbrun 1999).

    Sign: κ = +1/r on a sphere with outward normals; κ > 0 on a crest towards N. The cotangent
    sum is divided by twice the mixed Voronoi area. Boundary vertices use half the normal
    curvature of the boundary polyline (see kernels.py).

    Returns
    -------
    kappa (n,), normal (n,3), vertex_area (n,) (mixed Voronoi area of the current surface).
    """
    x = np.asarray(x, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    n = len(x)
    cross = np.cross(x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]])
    dbl = np.linalg.norm(cross, axis=1)
    normal = np.zeros((n, 3))
    area = np.zeros(n)
    lap = np.zeros((n, 3))
    safe = np.where(dbl > 0, dbl, 1.0)
    corner_area = mixed_vertex_area(x[faces])
    from foldgen.solver import kernels

    for k in range(3):
        # kernels.scatter_add_rows is np.add.at bit for bit (same order), ~10× faster
        kernels.scatter_add_rows(normal, faces[:, k], cross)
        area += np.bincount(faces[:, k], weights=corner_area[:, k], minlength=n)
        ik, ia, ib = faces[:, k], faces[:, (k + 1) % 3], faces[:, (k + 2) % 3]
        dot = np.einsum("mc,mc->m", x[ia] - x[ik], x[ib] - x[ik])
        w = np.where(dbl > 0, 0.5 * dot / safe, 0.0)
        d = w[:, None] * (x[ia] - x[ib])
        kernels.scatter_add_rows(lap, ia, d)
        kernels.scatter_add_rows(lap, ib, -d)
    nn = np.linalg.norm(normal, axis=1)
    normal = np.where(nn[:, None] > 0, normal / np.where(nn > 0, nn, 1.0)[:, None], 0.0)
    kappa = np.where(area > 0, np.einsum("nc,nc->n", lap, normal)
                     / (2.0 * np.where(area > 0, area, 1.0)), 0.0)
    b = np.flatnonzero((boundary_neighbour[:, 0] >= 0) & (boundary_neighbour[:, 1] >= 0))
    if len(b):
        dp = x[boundary_neighbour[b, 0]] - x[b]
        dq = x[boundary_neighbour[b, 1]] - x[b]
        lp = np.linalg.norm(dp, axis=1)
        lq = np.linalg.norm(dq, axis=1)
        ok = (lp > 0) & (lq > 0)
        t = dp / np.where(ok, lp, 1.0)[:, None] + dq / np.where(ok, lq, 1.0)[:, None]
        kappa[b] = np.where(ok, -np.einsum("bc,bc->b", t, normal[b]) / np.where(ok, lp + lq, 1.0),
                            0.0)
    return kappa, normal, area


def areal_compression(x: np.ndarray, faces: np.ndarray, tri_rest_area: np.ndarray
                      ) -> np.ndarray:
    """C_a (n,) = Σ_ring (a0 − a) / Σ_ring a0 over each vertex's incident triangles (4.6)."""
    x = np.asarray(x, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    n = len(x)
    a = 0.5 * np.linalg.norm(np.cross(x[faces[:, 1]] - x[faces[:, 0]],
                                      x[faces[:, 2]] - x[faces[:, 0]]), axis=1)
    sa = np.zeros(n)
    sa0 = np.zeros(n)
    for k in range(3):
        sa += np.bincount(faces[:, k], weights=a, minlength=n)
        sa0 += np.bincount(faces[:, k], weights=tri_rest_area, minlength=n)
    return np.where(sa0 > 0, (sa0 - sa) / np.where(sa0 > 0, sa0, 1.0), 0.0)


# ------------------------------------------------------------------------------ the model
@dataclass
class Geometry:
    """Everything one force evaluation measures on the current positions."""

    membrane: np.ndarray     # (n,3) unprojected membrane force
    normal: np.ndarray       # (n,3)
    area: np.ndarray         # (n,)
    kappa: np.ndarray        # (n,)
    compression: np.ndarray  # (n,) C_a
    energy: float            # membrane energy
    weight_sum: np.ndarray | None = None  # (n,) Σ_j |cot weights| (numba backend only)


class ForceModel:
    """Forces of one rest model, with precomputed per-vertex coefficients.

    Parameters
    ----------
    rest : RestModel
    stretch_stiffness, incompressibility : float
        μ and λ of Hooke's law (4.2), Lamé parameters of the membrane (N/m).
    curvature_stiffness, pressure : float
        k_κ and k_p, relative (see module docstring).
    vertex_wavelength : (n,) float64
        λ per vertex (m); ν = λ/2π sets the pressure scale and the sigmoid width.
    vertex_bias : (n,) float64
        k_pi per vertex, relative (side·side_bias, or a seeded random value).
    loads : Loads or None
    backend : "numba" or "numpy"
    tangent_projection : bool
        Project the membrane force into the tangent plane as the paper does. Off by default:
        measured on the 1 m tarp (λ = 0.1, 6.5k vertices) the projected model never settled
        (residual 0.5–2 after 3,000 FIRE iterations, local flutter where the fold pattern has
        defects), the full membrane force converged to 1e-3 in 660 (docs/solver.md).
    """

    def __init__(self, rest: Any, *, stretch_stiffness: float, incompressibility: float,
                 curvature_stiffness: float, pressure: float,
                 vertex_wavelength: npt.ArrayLike, vertex_bias: npt.ArrayLike,
                 loads: Loads | Mapping[str, Any] | None = None, backend: str = "numba",
                 tangent_projection: bool = False) -> None:
        if backend not in ("numba", "numpy"):
            raise SolverError(f"solver.backend must be 'numba' or 'numpy'; received {backend!r}")
        self.rest = rest
        self.backend = backend
        self.mu = float(stretch_stiffness)
        self.lam = float(incompressibility)
        n = len(rest.base_vertices)
        wl = np.broadcast_to(np.asarray(vertex_wavelength, dtype=np.float64), (n,))
        if not (np.isfinite(wl).all() and (wl > 0).all()):
            raise SolverError("vertex_wavelength must be finite and > 0 at every vertex")
        nu = wl / (2.0 * np.pi)
        self.vertex_nu = nu
        self._curv_full = CURVATURE_SCALE * float(curvature_stiffness) * self.mu
        self.curv_coef = self._curv_full
        self._press_full = float(pressure) * self.mu / nu
        self._bias_full = np.broadcast_to(np.asarray(vertex_bias, dtype=np.float64),
                                          (n,)) * self.mu / nu
        self.set_drive_scale(1.0)
        self.inv_width = nu / SIGMOID_WIDTH
        self.project = 1.0 if tangent_projection else 0.0
        loads = Loads.from_any(loads)
        self.gravity = np.asarray(loads.gravity, dtype=np.float64) * loads.density
        self.load = np.asarray(loads.load, dtype=np.float64)
        self._buf = [np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.zeros(n),
                     np.zeros(n), np.zeros((n, 3)), np.zeros(n), np.zeros(n), np.zeros(n)]

    def set_drive_scale(self, scale: float, curvature_scale: float = 1.0) -> None:
        """Multiply the fold pressure k_p and the side bias k_pi by ``scale`` and the
        curvature force k_κ by ``curvature_scale`` (the settle phase anneals them to 0,
        docs/solver.md); the membrane and the loads are unchanged."""
        scale, curvature_scale = float(scale), float(curvature_scale)
        if not (scale >= 0.0 and curvature_scale >= 0.0):
            raise SolverError(f"drive scales must be >= 0; received {scale!r}, "
                              f"{curvature_scale!r}")
        self.drive_scale = scale
        self.press_coef = self._press_full * scale
        self.bias_coef = self._bias_full * scale
        self.curv_coef = self._curv_full * curvature_scale
        # Pressure, side bias and curvature force all off (the settle phase's last round):
        # the total force does not read κ* or S(κ*), so nobody needs to filter for them.
        self.drive_free = scale == 0.0 and curvature_scale == 0.0

    def geometry(self, x: np.ndarray) -> Geometry:
        """Membrane force and current geometry at positions ``x`` (n,3).

        The returned arrays are reused by the next call with the numba backend.
        """
        r = self.rest
        if self.backend == "numba":
            from foldgen.solver import kernels

            fm, nrm, area, kappa, ca, lap, fa, fa0, wsum = self._buf
            energy = kernels.geometry_and_membrane(
                x, r.faces, r.tri_shape_gradient, r.tri_rest_area, self.lam, self.mu,
                r.vertex_boundary_neighbour, fm, nrm, area, kappa, ca, lap, fa, fa0, wsum)
            return Geometry(fm, nrm, area, kappa, ca, float(energy), wsum)
        fm, energy = membrane_force(x, r.faces, r.tri_shape_gradient, r.tri_rest_area,
                                    self.lam, self.mu)
        kappa, nrm, area = mean_curvature(x, r.faces, r.vertex_boundary_neighbour)
        ca = areal_compression(x, r.faces, r.tri_rest_area)
        return Geometry(fm, nrm, area, kappa, ca, energy)

    def membrane_total(self, x: np.ndarray, out: np.ndarray) -> bool:
        """Write the total force at ``x`` (n,3) into ``out`` (n,3) and return True when it is
        the membrane force alone — pressure, side bias and curvature force off
        (:attr:`drive_free`), no gravity, load or tangent projection, numba backend —, else
        return False and leave ``out`` alone.

        The same force as :meth:`total` of :meth:`geometry` bit for bit (its other terms are
        zeros then), without the geometry it does not need: half the cost of an evaluation.
        """
        if (self.backend != "numba" or not self.drive_free or self.project != 0.0
                or np.any(self.gravity) or np.any(self.load)):
            return False
        from foldgen.solver import kernels

        r = self.rest
        kernels.membrane_only(x, r.faces, r.tri_shape_gradient, r.tri_rest_area, self.lam,
                              self.mu, out)
        return True

    def fold_drive(self, kstar: np.ndarray, compression: np.ndarray | None = None) -> np.ndarray:
        """S(κ*) (n,) in [−1, 1]: the side each vertex is pushed to (module docstring).

        ``compression`` (n,) is C_a; its rest-area-weighted mean decides how narrow S is.
        """
        kstar = np.asarray(kstar, dtype=np.float64)
        inv_width = self.inv_width
        if compression is not None:
            w = self.rest.vertex_rest_area
            mean = float(np.dot(w, compression) / w.sum())
            ramp = min(max((mean - NARROW_FROM) / (NARROW_FULL - NARROW_FROM), 0.0), 1.0)
            rms = float(np.sqrt(np.mean(kstar**2)))
            if ramp > 0.0 and rms > 0.0:
                inv_width = np.maximum(inv_width, ramp / (RELATIVE_WIDTH * rms))
        return np.tanh(kstar * inv_width)

    def total(self, geom: Geometry, kstar: np.ndarray, drive: np.ndarray | None = None,
              out: np.ndarray | None = None) -> np.ndarray:
        """Total force (n,3) from a :class:`Geometry`, the filtered curvature κ* (n,) and the
        fold drive S(κ*) (n,) (computed from κ* when not given)."""
        if drive is None:
            drive = self.fold_drive(kstar)
        r = self.rest
        if out is None:
            out = np.empty_like(geom.membrane)
        if self.backend == "numba":
            from foldgen.solver import kernels

            kernels.assemble_total(geom.membrane, geom.normal, geom.area, geom.kappa,
                                   r.vertex_kappa0, kstar, drive, geom.compression,
                                   self.curv_coef,
                                   self.press_coef, self.bias_coef, r.vertex_rest_area,
                                   self.gravity, self.load, self.project, out)
            return out
        fm, nrm = geom.membrane, geom.normal
        dot = np.einsum("nc,nc->n", fm, nrm)
        normal = geom.area * (-self.curv_coef * (geom.kappa - r.vertex_kappa0 - kstar)
                              + (self.press_coef * drive + self.bias_coef) * geom.compression)
        out[:] = (fm + (normal - self.project * dot)[:, None] * nrm + r.vertex_rest_area[:, None] * self.gravity
                  + geom.area[:, None] * self.load)
        return out


def vertex_side_bias(vertex_side: npt.ArrayLike, side_bias: float, seed: int | None
                     ) -> np.ndarray:
    """k_pi per vertex (relative): ``side_bias·side`` where a side is preferred (±1), else
    ``side_bias·u`` with u uniform in [−1, 1] from ``numpy.random.default_rng(seed)``."""
    side = np.asarray(vertex_side, dtype=np.float64)
    rng = np.random.default_rng(seed)
    u = rng.uniform(-1.0, 1.0, size=side.shape)
    return float(side_bias) * np.where(side != 0, np.sign(side), u)
