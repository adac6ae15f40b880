"""The energy a stage minimises with ``method = "lbfgs"`` (docs/solver.md, "Equilibrium as a
sequence of energies").

The total force of a stage splits into a conservative part, −∇E_cons, and a part that is not
the gradient of anything:

    E_cons(x) = W_membrane + E_bending (settle phase) + E_foundation + E_self-contact
                + E_cushion − Σ ρ A0_i g·x_i
    F_nc(x)   = A_i [−c_κ μ (κ_i − κ0_i − κ*_i) + (k_p S(κ*_i) + k_pi,i)(μ/ν_i) C_a,i] N_i
                + A_i q

(the fold pressure and the curvature force follow the filtered curvature κ*; the load q acts
on the current area). Between two refreshes of the fold filter the minimiser works on the
frozen energy

    E_k(x) = E_cons(x) + ½ Σ_c (x − x_k)_cᵀ H_S (x − x_k)_c − F_nc(x_k)·x

whose force at x_k is exactly the stage's total force, −∇E_k(x_k) = −∇E_cons(x_k) + F_nc(x_k),
so a fixed point of the refreshes (x_{k+1} = x_k) is an equilibrium of the full model. H_S =
Lᵀ diag(k_b/A) L (the settle bending's Hessian, frozen at the phase start) stands in for the
stiffness of the lagged curvature force: without it a compressed sheet's mesh-scale modes would
be free inside one frozen energy. It vanishes at x_k and does not move the fixed point. In the
final settle F_nc is the load term only (usually zero) and no H_S is used: E_k = E_cons, the
energy the relaxation provably decreases.
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from foldgen.solver.settle import SettleBending

if TYPE_CHECKING:
    from foldgen.solver.problem import StageProblem
    from foldgen.solver.rest import RestModel


class StageEnergy:
    """The frozen energies E_k of one relaxation of a stage (module docstring).

    Parameters
    ----------
    problem : problem.StageProblem
        The stage (model, level, constraints, colliders, contact layers, settle bending).
    lagged : bool
        Whether the stage has a non-conservative part to freeze (fold phase, settle rounds).
        False in the final settle: then only the load on the current area is frozen.
    proximal : float
        β of H_S (k_b = β μ ν²); 0 for none.
    """

    def __init__(self, problem: StageProblem, x: np.ndarray, *, lagged: bool, proximal: float
                 ) -> None:
        self.problem = problem
        self.model = problem.model
        self.level = problem.level
        self.lagged = bool(lagged)
        self.fixed = ~problem.free
        self.force_scale = problem.force_scale
        if problem.level.self_contact is not None:
            # one energy is minimised: a sleeping contact layer (contact_dormant) wakes now,
            # not between two line-search points
            problem.level.self_contact.wake()
        m = self.model
        if m.project != 0.0:
            raise ValueError("method 'lbfgs' needs the unprojected membrane force")
        self.prox = None
        self.center: np.ndarray | None = None
        if proximal > 0.0 and self.lagged:
            geom = m.geometry(x)
            self.prox = SettleBending(x, m.rest.faces, geom.area.copy(), geom.normal.copy(),
                                      np.zeros(len(x)), proximal * m.mu * m.vertex_nu ** 2)
        self.lag = np.zeros_like(x)
        self.refreshes = 0
        self.factorisations = 0
        self.refresh(x)
        self._factor(x)

    # -- the frozen energy ------------------------------------------------------------------
    def refresh(self, x: np.ndarray) -> None:
        """Fresh fold filter at ``x``; freezes F_nc(x) and moves H_S's centre to ``x``."""
        m, s = self.model, self.level
        geom = m.geometry(x)
        area, normal = geom.area, geom.normal
        lag = area[:, None] * m.load
        if self.lagged:
            t = time.perf_counter()
            s.kstar = s.filter.apply(geom.kappa - m.rest.vertex_kappa0)
            drive = m.fold_drive(s.kstar, geom.compression)
            s.filter_seconds += time.perf_counter() - t
            nrm = area * (-m.curv_coef * (geom.kappa - m.rest.vertex_kappa0 - s.kstar)
                          + (m.press_coef * drive + m.bias_coef) * geom.compression)
            lag = lag + nrm[:, None] * normal
        self.lag = np.ascontiguousarray(lag)
        if self.prox is not None:
            self.center = x.copy()
            self.prox.reference = self.prox.laplacian @ self.center
        self.refreshes += 1

    def evaluate(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """(E_k(x), −∇E_k(x) projected by the constraints and the collider contacts)."""
        m, s, p = self.model, self.level, self.problem
        geom = m.geometry(x)
        e = geom.energy
        f = geom.membrane.copy()
        g = m.rest.vertex_rest_area[:, None] * m.gravity
        f += g + self.lag
        e -= float(np.sum(g * x)) + float(np.sum(self.lag * x))
        for term in (p.bending, self.prox, s.foundation):
            if term is not None:
                e += term.energy(x)
                f += term.force(x)
        for layer in (s.self_contact, s.cushion):
            if layer is not None:
                e += layer.energy_and_force(x, f)[0]     # one pass over the pairs
        return e, self.project(f)

    def project(self, f: np.ndarray) -> np.ndarray:
        """Remove what the constraints forbid and the push into held collider contacts."""
        p, s = self.problem, self.level
        if p.contact is not None:
            idx, normal = p.contact
            fn = np.einsum("nc,nc->n", f[idx], normal)
            f[idx] -= np.minimum(fn, 0.0)[:, None] * normal
        if s.constraints is not None:
            f = np.asarray(s.constraints.project_velocity(f), dtype=np.float64)
        return f

    # -- preconditioner ---------------------------------------------------------------------
    def _factor(self, x):
        """P = the Gauss–Newton Hessian of E_k at ``x`` (3n×3n), factorised: the membrane's
        exact Hessian with its compressive stress clipped (membrane_hessian), the bending's
        Lᵀ diag(k/A) L per coordinate, the foundation's A k n nᵀ, and the contact layers'
        stiffness per vertex. Refactorised every REFACTOR_EVERY iterations by the minimiser.
        (A scalar (λ + 2μ) K0 + bending, the same for x, y and z, was tried first and removed:
        it reads the membrane's in-plane stiffness into the out-of-plane directions, where
        only tension and bending resist. Neither won clearly — coarse scrunchie settle 1,069
        iterations with it against 1,515 with this one, bending square 11 against 5 —
        docs/solver.md.)"""
        m, s, p = self.model, self.level, self.problem
        n = len(x)
        mat = membrane_hessian(x, m.rest, m.lam, m.mu)
        eye3 = sp.identity(3, format="csr")
        for term in (p.bending, self.prox):
            if term is not None:
                lap = term.laplacian
                mat = mat + sp.kron(lap.T @ sp.diags(term.weight) @ lap, eye3, format="csr")
        if s.foundation is not None:
            nn = s.foundation.diag[:, None, None] * np.einsum(
                "ni,nj->nij", s.foundation.normal, s.foundation.normal)
            mat = mat + _blocks(nn)
        diag = np.zeros(n)
        for term in (s.self_contact, s.cushion):
            if term is not None:
                diag += term.diag
        if s.self_contact is not None and s.self_contact.barrier:
            # the barrier's stiffness at the last evaluation (contact_barrier.py)
            diag += s.self_contact.barrier_diag
        d0 = mat.diagonal()
        iso = np.repeat(diag, 3) + 1e-6 * float(np.mean(d0))   # no singular rigid motions
        mat = mat + sp.diags(iso)
        fixed3 = np.repeat(self.fixed, 3)
        if fixed3.any():
            keep = sp.diags((~fixed3).astype(np.float64))
            mat = keep @ mat @ keep + sp.diags(fixed3.astype(np.float64))
        self._lu = splu(sp.csc_matrix(mat), permc_spec="MMD_AT_PLUS_A")
        self.factorisations += 1

    def refactor(self, x: np.ndarray) -> None:
        self._factor(x)

    def precondition(self, r: npt.ArrayLike) -> np.ndarray:
        """P⁻¹ r for r (n,3)."""
        r = np.asarray(r, dtype=np.float64)
        return self._lu.solve(r.reshape(-1)).reshape(r.shape)


def _blocks(blocks):
    """Block-diagonal csr (3n,3n) from (n,3,3) blocks."""
    n = len(blocks)
    rows = np.repeat(3 * np.arange(n), 9) + np.tile(np.repeat(np.arange(3), 3), n)
    cols = np.repeat(3 * np.arange(n), 9) + np.tile(np.tile(np.arange(3), 3), n)
    return sp.csr_matrix((blocks.reshape(-1), (rows, cols)), shape=(3 * n, 3 * n))


def membrane_hessian(x: np.ndarray, rest: RestModel, lam: float, mu: float, clip: bool = True
                     ) -> sp.csr_matrix:
    """Hessian (3n,3n) csr of the membrane energy W at ``x`` (n,3); row 3i+c is vertex i,
    coordinate c.

    With F = Σ_a x_a g_aᵀ (3×2; g_a the rest shape gradient of corner a), E = ½(FᵀF − I) and
    S = λ tr(E) I + 2μ E, the block of corners a, b of a triangle of rest area a0 is

        a0 [ (g_aᵀ S g_b) I₃ + λ (F g_a)(F g_b)ᵀ + μ (g_a·g_b) F Fᵀ + μ (F g_b)(F g_a)ᵀ ]

    (the first term is the geometric stiffness of the stress, the others the material
    stiffness, positive semi-definite). ``clip``: S replaced by its positive part, so the
    Hessian is positive semi-definite (Gauss–Newton: a compressed triangle's negative
    geometric stiffness, which makes the energy non-convex where the sheet can buckle, is
    left to the line search); False gives the exact Hessian (finite-difference tested).
    """
    faces, grad, a0 = rest.faces, rest.tri_shape_gradient, rest.tri_rest_area
    xt = np.asarray(x, np.float64)[faces]                       # (m,3 corners,3)
    F = np.einsum("mai,maj->mij", xt, grad)                     # (m,3,2)
    E = 0.5 * (np.einsum("mia,mib->mab", F, F) - np.eye(2))
    S = lam * np.trace(E, axis1=1, axis2=2)[:, None, None] * np.eye(2) + 2.0 * mu * E
    if clip:
        w, v = np.linalg.eigh(S)
        S = np.einsum("mij,mj,mkj->mik", v, np.maximum(w, 0.0), v)
    Fg = np.einsum("mij,maj->mai", F, grad)                     # (m,3,3): F g_a
    gg = np.einsum("maj,mbj->mab", grad, grad)
    gSg = np.einsum("maj,mjk,mbk->mab", grad, S, grad)
    FFt = np.einsum("mik,mjk->mij", F, F)
    eye = np.eye(3)
    H = (gSg[:, :, :, None, None] * eye
         + lam * np.einsum("mai,mbj->mabij", Fg, Fg)
         + mu * gg[:, :, :, None, None] * FFt[:, None, None]
         + mu * np.einsum("mbi,maj->mabij", Fg, Fg)) * a0[:, None, None, None, None]
    fa = np.asarray(faces, np.int64)
    rows = (3 * fa[:, :, None, None, None] + np.arange(3)[None, None, None, :, None])
    cols = (3 * fa[:, None, :, None, None] + np.arange(3)[None, None, None, None, :])
    rows = np.broadcast_to(rows, H.shape).ravel()
    cols = np.broadcast_to(cols, H.shape).ravel()
    n3 = 3 * len(rest.base_vertices)
    return sp.csr_matrix((H.ravel(), (rows, cols)), shape=(n3, n3))

