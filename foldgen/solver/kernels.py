"""Fused numba kernels of the fold solver (float64, serial).

One pass over the faces accumulates everything a force evaluation needs — membrane force
(eq. 4.3), current vertex areas and area-weighted normals, the cotangent Laplacian of the
positions (Desbrun et al. 1999) and the rest / current one-ring areas for C_a (eq. 4.6); a pass
over the vertices then finishes normals, curvature and compression. Measured here (2 cores)
this is several times faster than the vectorised numpy backend in ``forces.py``, which is kept
as the readable, backend-independent definition and is checked against these kernels in tests.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, fastmath=False)
def geometry_and_membrane(x: np.ndarray, faces: np.ndarray, grad: np.ndarray, a0: np.ndarray,
                          lam: float, mu: float, bnbr: np.ndarray, fm: np.ndarray,
                          nrm: np.ndarray, varea: np.ndarray, kappa: np.ndarray, ca: np.ndarray,
                          lap: np.ndarray, fa: np.ndarray, fa0: np.ndarray, wsum: np.ndarray
                          ) -> float:
    """Membrane force, normals, areas, mean curvature and areal compression.

    Outputs are written into the given buffers: ``fm`` (n,3) unprojected membrane force
    −∂W/∂x, ``nrm`` (n,3) unit area-weighted normals, ``varea`` (n,) mixed Voronoi current area,
    ``kappa`` (n,) mean curvature along ``nrm``, ``ca`` (n,) areal compression; ``lap``, ``fa``
    and ``fa0`` are scratch; ``wsum`` (n,) gets Σ_j |w_ij|, the current cotangent weights'
    magnitude (the normal stiffness of the curvature force, for the step size). Returns the
    membrane energy W.
    """
    n = x.shape[0]
    m = faces.shape[0]
    for i in range(n):
        for c in range(3):
            fm[i, c] = 0.0
            nrm[i, c] = 0.0
            lap[i, c] = 0.0
        varea[i] = 0.0
        wsum[i] = 0.0
        fa[i] = 0.0
        fa0[i] = 0.0
    energy = 0.0
    F = np.empty((3, 2))  # one scratch matrix for the whole loop
    for f in range(m):
        i0 = faces[f, 0]
        i1 = faces[f, 1]
        i2 = faces[f, 2]
        area0 = a0[f]
        energy += _membrane_face(x, F, grad, f, i0, i1, i2, area0, lam, mu, fm)
        # Current geometry.
        ux = x[i1, 0] - x[i0, 0]
        uy = x[i1, 1] - x[i0, 1]
        uz = x[i1, 2] - x[i0, 2]
        vx = x[i2, 0] - x[i0, 0]
        vy = x[i2, 1] - x[i0, 1]
        vz = x[i2, 2] - x[i0, 2]
        cx = uy * vz - uz * vy
        cy = uz * vx - ux * vz
        cz = ux * vy - uy * vx
        dbl = math.sqrt(cx * cx + cy * cy + cz * cz)
        area = 0.5 * dbl
        for k in range(3):
            i = faces[f, k]
            nrm[i, 0] += cx
            nrm[i, 1] += cy
            nrm[i, 2] += cz
            fa[i] += area
            fa0[i] += area0
        if dbl > 0.0:
            # Corner k opposite edge (a, b): cot_k = (xa-xk).(xb-xk) / |cross|; the squared
            # length of the edge opposite corner k is |xa - xb|².
            d0 = ux * vx + uy * vy + uz * vz
            l0 = (vx - ux) ** 2 + (vy - uy) ** 2 + (vz - uz) ** 2
            wx = x[i2, 0] - x[i1, 0]
            wy = x[i2, 1] - x[i1, 1]
            wz = x[i2, 2] - x[i1, 2]
            d1 = -(ux * wx + uy * wy + uz * wz)
            l1 = vx * vx + vy * vy + vz * vz
            d2 = vx * wx + vy * wy + vz * wz
            l2 = ux * ux + uy * uy + uz * uz
            cot0 = d0 / dbl
            cot1 = d1 / dbl
            cot2 = d2 / dbl
            # corner 0 weights edge (1,2), corner 1 edge (2,0), corner 2 edge (0,1)
            for c in range(3):
                e12 = 0.5 * cot0 * (x[i1, c] - x[i2, c])
                e20 = 0.5 * cot1 * (x[i2, c] - x[i0, c])
                e01 = 0.5 * cot2 * (x[i0, c] - x[i1, c])
                lap[i1, c] += e12 - e01
                lap[i2, c] += e20 - e12
                lap[i0, c] += e01 - e20
            a0w = 0.5 * abs(cot0)
            a1w = 0.5 * abs(cot1)
            a2w = 0.5 * abs(cot2)
            wsum[i0] += a1w + a2w
            wsum[i1] += a2w + a0w
            wsum[i2] += a0w + a1w
            # Mixed Voronoi areas (Meyer et al. 2003): the cotangent sum is a Voronoi-area
            # integral, and a barycentric area would bias κ by the vertex valence.
            if cot0 < 0.0:
                varea[i0] += 0.5 * area
                varea[i1] += 0.25 * area
                varea[i2] += 0.25 * area
            elif cot1 < 0.0:
                varea[i0] += 0.25 * area
                varea[i1] += 0.5 * area
                varea[i2] += 0.25 * area
            elif cot2 < 0.0:
                varea[i0] += 0.25 * area
                varea[i1] += 0.25 * area
                varea[i2] += 0.5 * area
            else:
                varea[i0] += 0.125 * (l1 * cot1 + l2 * cot2)
                varea[i1] += 0.125 * (l2 * cot2 + l0 * cot0)
                varea[i2] += 0.125 * (l0 * cot0 + l1 * cot1)


    for i in range(n):
        nn = math.sqrt(nrm[i, 0] ** 2 + nrm[i, 1] ** 2 + nrm[i, 2] ** 2)
        if nn > 0.0:
            for c in range(3):
                nrm[i, c] /= nn
        if fa0[i] > 0.0:
            ca[i] = (fa0[i] - fa[i]) / fa0[i]
        else:
            ca[i] = 0.0
        p = bnbr[i, 0]
        q = bnbr[i, 1]
        if p >= 0 and q >= 0:
            # Boundary vertex: the cotangent sum is dominated by the in-plane pull of the
            # open fan, whose projection on a tilted normal is not a curvature (left as is, it
            # drove spurious folds along free and pinned edges in a prototype). Use half the
            # normal curvature of the boundary polyline instead: one-sided, restoring, and the
            # free-edge estimate of H (no bending moment across the edge).
            lp = 0.0
            lq = 0.0
            for c in range(3):
                lp += (x[p, c] - x[i, c]) ** 2
                lq += (x[q, c] - x[i, c]) ** 2
            lp = math.sqrt(lp)
            lq = math.sqrt(lq)
            s = 0.0
            if lp > 0.0 and lq > 0.0:
                for c in range(3):
                    s += ((x[p, c] - x[i, c]) / lp + (x[q, c] - x[i, c]) / lq) * nrm[i, c]
                kappa[i] = -s / (lp + lq)
            else:
                kappa[i] = 0.0
        elif varea[i] > 0.0:
            s = 0.0
            for c in range(3):
                s += lap[i, c] * nrm[i, c]
            kappa[i] = s / (2.0 * varea[i])
        else:
            kappa[i] = 0.0
    return energy


@njit(cache=True, fastmath=False)
def membrane_only(x: np.ndarray, faces: np.ndarray, grad: np.ndarray, a0: np.ndarray,
                  lam: float, mu: float, fm: np.ndarray) -> float:
    """The membrane force −∂W/∂x into ``fm`` (n,3) and W, nothing else.

    The same operations in the same order as :func:`geometry_and_membrane`'s membrane part,
    so ``fm`` is the same bit for bit; for the evaluations that need no geometry (the settle's
    last round between filter refreshes: StageProblem.force), at about half the cost.
    """
    n = x.shape[0]
    m = faces.shape[0]
    for i in range(n):
        for c in range(3):
            fm[i, c] = 0.0
    energy = 0.0
    F = np.empty((3, 2))
    for f in range(m):
        energy += _membrane_face(x, F, grad, f, faces[f, 0], faces[f, 1], faces[f, 2], a0[f],
                                 lam, mu, fm)
    return energy


@njit(cache=True, fastmath=False, inline="always")
def _membrane_face(x: np.ndarray, F: np.ndarray, grad: np.ndarray, f: int, i0: int, i1: int,
                   i2: int, area0: float, lam: float, mu: float, fm: np.ndarray) -> float:
    """Face ``f`` (corners i0, i1, i2)'s St Venant–Kirchhoff force added into ``fm`` (n,3);
    returns its energy. ``F`` (3,2) is scratch for its deformation gradient."""
    # Deformation gradient F = sum_j x_j grad_j^T (3x2).
    for c in range(3):
        F[c, 0] = (x[i0, c] * grad[f, 0, 0] + x[i1, c] * grad[f, 1, 0]
                   + x[i2, c] * grad[f, 2, 0])
        F[c, 1] = (x[i0, c] * grad[f, 0, 1] + x[i1, c] * grad[f, 1, 1]
                   + x[i2, c] * grad[f, 2, 1])
    c00 = F[0, 0] * F[0, 0] + F[1, 0] * F[1, 0] + F[2, 0] * F[2, 0]
    c01 = F[0, 0] * F[0, 1] + F[1, 0] * F[1, 1] + F[2, 0] * F[2, 1]
    c11 = F[0, 1] * F[0, 1] + F[1, 1] * F[1, 1] + F[2, 1] * F[2, 1]
    e00 = 0.5 * (c00 - 1.0)
    e01 = 0.5 * c01
    e11 = 0.5 * (c11 - 1.0)
    tr = e00 + e11
    s00 = lam * tr + 2.0 * mu * e00
    s01 = 2.0 * mu * e01
    s11 = lam * tr + 2.0 * mu * e11
    for c in range(3):
        p0 = F[c, 0] * s00 + F[c, 1] * s01
        p1 = F[c, 0] * s01 + F[c, 1] * s11
        fm[i0, c] -= area0 * (p0 * grad[f, 0, 0] + p1 * grad[f, 0, 1])
        fm[i1, c] -= area0 * (p0 * grad[f, 1, 0] + p1 * grad[f, 1, 1])
        fm[i2, c] -= area0 * (p0 * grad[f, 2, 0] + p1 * grad[f, 2, 1])
    return area0 * (0.5 * lam * tr * tr + mu * (e00 * e00 + 2.0 * e01 * e01 + e11 * e11))


@njit(cache=True, fastmath=False)
def assemble_total(fm: np.ndarray, nrm: np.ndarray, varea: np.ndarray, kappa: np.ndarray,
                   kappa0: np.ndarray, kstar: np.ndarray, drive: np.ndarray, ca: np.ndarray,
                   curv_coef: float, press_coef: np.ndarray, bias_coef: np.ndarray,
                   rest_area: np.ndarray, gravity: np.ndarray, load: np.ndarray, project: float,
                   out: np.ndarray) -> None:
    """Total force: tangent-projected membrane + normal curvature/pressure + loads.

    The curvature force restores κ − κ0 − κ* (the part outside the fold band, see
    forces.py); ``drive`` is S(κ*) per vertex; ``press_coef`` and ``bias_coef`` are per vertex (they carry
    μ/ν_i); ``gravity`` is density·g per rest area, ``load`` per current area.
    """
    n = fm.shape[0]
    for i in range(n):
        dot = fm[i, 0] * nrm[i, 0] + fm[i, 1] * nrm[i, 1] + fm[i, 2] * nrm[i, 2]
        normal = varea[i] * (-curv_coef * (kappa[i] - kappa0[i] - kstar[i])
                             + (press_coef[i] * drive[i] + bias_coef[i]) * ca[i])
        for c in range(3):
            out[i, c] = (fm[i, c] + (normal - project * dot) * nrm[i, c]
                         + gravity[c] * rest_area[i] + load[c] * varea[i])


@njit(cache=True, fastmath=False)
def fire_power(force: np.ndarray, vel: np.ndarray, inv_mass: np.ndarray
               ) -> tuple[float, float, float]:
    """Returns (F·v, |v|², |a|²) with a = F/m."""
    p = 0.0
    vv = 0.0
    aa = 0.0
    for i in range(force.shape[0]):
        for c in range(3):
            p += force[i, c] * vel[i, c]
            vv += vel[i, c] * vel[i, c]
            a = force[i, c] * inv_mass[i]
            aa += a * a
    return p, vv, aa


@njit(cache=True, fastmath=False)
def fire_update(x: np.ndarray, vel: np.ndarray, force: np.ndarray, inv_mass: np.ndarray,
                dt: float, alpha: float, scale: float) -> None:
    """FIRE mixing then semi-implicit Euler: v = (1−α)v + α·scale·a + dt·a; x += dt·v.

    ``scale`` = |v|/|a| from :func:`fire_power`, so the mixing keeps the speed and turns the
    velocity towards the (preconditioned) force a = F/m.
    """
    for i in range(x.shape[0]):
        for c in range(3):
            a = force[i, c] * inv_mass[i]
            v = (1.0 - alpha) * vel[i, c] + alpha * scale * a + dt * a
            vel[i, c] = v
            x[i, c] += dt * v


@njit(cache=True, fastmath=False)
def max_norm_rows(force: np.ndarray, mask: np.ndarray) -> float:
    """Largest row norm over rows where ``mask`` is False; NaN if any such row is NaN (a
    comparison with NaN is false, so a NaN force would otherwise pass for a small one)."""
    best = 0.0
    for i in range(force.shape[0]):
        if mask[i]:
            continue
        s = force[i, 0] ** 2 + force[i, 1] ** 2 + force[i, 2] ** 2
        if s != s:
            return math.nan
        if s > best:
            best = s
    return math.sqrt(best)



@njit(cache=True, fastmath=False, inline="always")
def _csr_row_times(ptr: np.ndarray, idx: np.ndarray, val: np.ndarray, src: np.ndarray,
                   i: int) -> tuple[float, float, float]:
    """Row ``i`` of a CSR matrix times ``src`` (n,3), summed in CSR order from 0.0."""
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for jj in range(ptr[i], ptr[i + 1]):
        j = idx[jj]
        a = val[jj]
        a0 += a * src[j, 0]
        a1 += a * src[j, 1]
        a2 += a * src[j, 2]
    return a0, a1, a2


@njit(cache=True, fastmath=False)
def settle_bending_force(l_ptr: np.ndarray, l_idx: np.ndarray, l_val: np.ndarray,
                         t_ptr: np.ndarray, t_idx: np.ndarray, t_val: np.ndarray,
                         x: np.ndarray, reference: np.ndarray, weight: np.ndarray,
                         wd: np.ndarray, out: np.ndarray) -> None:
    """The settle bending force −Lᵀ (w ∘ (L x − r)) (settle.SettleBending.force), into ``out``.

    ``l_*`` are the CSR arrays (indptr, indices, data) of L (n,n) and ``t_*`` those of Lᵀ; ``x``
    and ``reference`` (n,3), ``weight`` (n,), ``wd`` (n,3) scratch, ``out`` (n,3). Each row is
    summed in CSR order from 0.0, as scipy's ``csr_matvecs`` does, so the result is that of
    ``-(Lt @ (w[:, None] * (L @ x - r)))`` bit for bit; one pass per product instead of
    scipy's four temporaries.
    """
    n = x.shape[0]
    for i in range(n):
        a0, a1, a2 = _csr_row_times(l_ptr, l_idx, l_val, x, i)
        w = weight[i]
        wd[i, 0] = w * (a0 - reference[i, 0])
        wd[i, 1] = w * (a1 - reference[i, 1])
        wd[i, 2] = w * (a2 - reference[i, 2])
    for i in range(n):
        a0, a1, a2 = _csr_row_times(t_ptr, t_idx, t_val, wd, i)
        out[i, 0] = -a0
        out[i, 1] = -a1
        out[i, 2] = -a2


@njit(cache=True, fastmath=False)
def cap_steps(x: np.ndarray, x_prev: np.ndarray, vel: np.ndarray, cap: np.ndarray) -> int:
    """Shorten, in place, every step x − x_prev (n,3) longer than ``cap`` (n,) to that length,
    and scale that vertex's velocity ``vel`` (n,3) by the same factor; returns how many.

    The squared length is summed as (d₀² + d₂²) + d₁², the order numpy's einsum("nc,nc->n")
    gives here (the numpy form this replaced, problem.StageProblem.after_step), so the same
    vertices are capped by the same factors bit for bit.
    """
    count = 0
    for i in range(x.shape[0]):
        d0 = x[i, 0] - x_prev[i, 0]
        d1 = x[i, 1] - x_prev[i, 1]
        d2 = x[i, 2] - x_prev[i, 2]
        step = math.sqrt((d0 * d0 + d2 * d2) + d1 * d1)
        if step > cap[i]:
            shrink = cap[i] / step
            x[i, 0] = x_prev[i, 0] + d0 * shrink
            x[i, 1] = x_prev[i, 1] + d1 * shrink
            x[i, 2] = x_prev[i, 2] + d2 * shrink
            vel[i, 0] *= shrink
            vel[i, 1] *= shrink
            vel[i, 2] *= shrink
            count += 1
    return count


@njit(cache=True, fastmath=False)
def face_stiffness(grads: np.ndarray, tensor: np.ndarray, area: np.ndarray) -> np.ndarray:
    """Per face the FEM element matrix A_f ∇φ_aᵀ D_f ∇φ_b, (m,3,3), from the corner gradients
    ``grads`` (m,3,3), the face tensors ``tensor`` (m,3,3) and the areas ``area`` (m,).

    The products are summed as numpy's ``einsum("mac,mcd,mbd->mab")`` sums them (c, then d,
    each term (g·D)·g), the form this replaced in diffusion._stiffness, bit for bit and ~10×
    faster (0.27 s against 0.024 s on 400k faces).
    """
    m = grads.shape[0]
    out = np.empty((m, 3, 3))
    for f in range(m):
        for a in range(3):
            for b in range(3):
                s = 0.0
                for c in range(3):
                    for d in range(3):
                        s += grads[f, a, c] * tensor[f, c, d] * grads[f, b, d]
                out[f, a, b] = area[f] * s
    return out


@njit(cache=True, fastmath=False)
def scatter_add_rows(out: np.ndarray, index: np.ndarray, values: np.ndarray) -> None:
    """``out[index[j]] += values[j]`` for j in order, in place: ``np.add.at(out, index, values)``
    bit for bit (the same additions in the same order), ~10× faster.

    ``out`` (n,k) float64, ``index`` (m,) int, ``values`` (m,k) float64. Used by the setup's
    curvature and normals (forces.mean_curvature, hierarchy.unsubdivide), where np.add.at was
    0.47 s of the 200k tarp's setup.
    """
    k = out.shape[1]
    for j in range(index.shape[0]):
        i = index[j]
        for c in range(k):
            out[i, c] += values[j, c]


@njit(cache=True, fastmath=False)
def mixed_corner_area(p: np.ndarray) -> np.ndarray:
    """Mixed Voronoi area per face corner (Meyer et al. 2003), (m,3), of the triangles ``p``
    (m,3,3): ``forces.mixed_vertex_area`` bit for bit, in one pass (0.27 s → 0.01 s at 400k
    faces, twice per RestModel).

    The same operations in the same order: np.cross's component formulas, the norm summed
    ((c₀² + c₁²) + c₂²) as its reduce does, and each dot product as (u₀v₀ + u₂v₂) + u₁v₁, the
    order numpy's einsum("mc,mc->m") gives here (as in :func:`cap_steps`).
    """
    m = p.shape[0]
    out = np.zeros((m, 3))
    cot = np.empty(3)
    len2 = np.empty(3)
    for f in range(m):
        u0 = p[f, 1, 0] - p[f, 0, 0]
        u1 = p[f, 1, 1] - p[f, 0, 1]
        u2 = p[f, 1, 2] - p[f, 0, 2]
        w0 = p[f, 2, 0] - p[f, 0, 0]
        w1 = p[f, 2, 1] - p[f, 0, 1]
        w2 = p[f, 2, 2] - p[f, 0, 2]
        c0 = u1 * w2 - u2 * w1
        c1 = u2 * w0 - u0 * w2
        c2 = u0 * w1 - u1 * w0
        dbl = math.sqrt((c0 * c0 + c1 * c1) + c2 * c2)
        if not dbl > 0:
            continue
        obtuse = -1
        for k in range(3):
            k1 = (k + 1) % 3
            k2 = (k + 2) % 3
            b0 = p[f, k1, 0] - p[f, k, 0]
            b1 = p[f, k1, 1] - p[f, k, 1]
            b2 = p[f, k1, 2] - p[f, k, 2]
            e0 = p[f, k2, 0] - p[f, k, 0]
            e1 = p[f, k2, 1] - p[f, k, 1]
            e2 = p[f, k2, 2] - p[f, k, 2]
            cot[k] = ((b0 * e0 + b2 * e2) + b1 * e1) / dbl
            d0 = p[f, k1, 0] - p[f, k2, 0]
            d1 = p[f, k1, 1] - p[f, k2, 1]
            d2 = p[f, k1, 2] - p[f, k2, 2]
            len2[k] = (d0 * d0 + d2 * d2) + d1 * d1
            if cot[k] < 0:
                obtuse = k
        area = 0.5 * dbl
        for k in range(3):
            if obtuse >= 0:
                out[f, k] = 0.5 * area if cot[k] < 0 else 0.25 * area
            else:
                k1 = (k + 1) % 3
                k2 = (k + 2) % 3
                out[f, k] = 0.125 * (len2[k1] * cot[k1] + len2[k2] * cot[k2])
    return out


@njit(cache=True, fastmath=False)
def face_gradients(x: np.ndarray, faces: np.ndarray, normal: np.ndarray,
                   area: np.ndarray) -> np.ndarray:
    """Gradients of the linear basis functions per face, (m,3,3): ∇φ_k = n × e_k / (2A), e_k
    the edge opposite corner k, from positions ``x`` (n,3), ``faces`` (m,3), unit normals
    ``normal`` (m,3) and areas ``area`` (m,).

    diffusion._stiffness's numpy loop bit for bit (np.cross's component formulas, then the
    division by 2A), in one pass without its (m,3) temporaries.
    """
    m = faces.shape[0]
    out = np.empty((m, 3, 3))
    for f in range(m):
        n0 = normal[f, 0]
        n1 = normal[f, 1]
        n2 = normal[f, 2]
        den = 2.0 * area[f]
        for k in range(3):
            a = faces[f, (k + 2) % 3]
            b = faces[f, (k + 1) % 3]
            e0 = x[a, 0] - x[b, 0]
            e1 = x[a, 1] - x[b, 1]
            e2 = x[a, 2] - x[b, 2]
            out[f, k, 0] = (n1 * e2 - n2 * e1) / den
            out[f, k, 1] = (n2 * e0 - n0 * e2) / den
            out[f, k, 2] = (n0 * e1 - n1 * e0) / den
    return out
