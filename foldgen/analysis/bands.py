"""Fold wavelength of a curved surface without UVs: the peak of a Laplace–Beltrami band spectrum.

A flat sheet's wavelength is the peak of the Fourier spectrum of its heights
(:class:`~foldgen.analysis.spectrum.FoldSpectrum`). A curved mesh without UVs (the teapot,
Suzanne) has no grid to take an FFT on, but it has the analogue: the eigenfunctions of its
Laplace–Beltrami operator L = M⁻¹K (cotangent stiffness K, lumped areas M) are its Fourier
modes, eigenvalue μ = k². Computing hundreds of eigenpairs costs minutes at 20k vertices
(measured: 679 pairs of a 5.8k-vertex teapot took 14.5 s with ``eigsh`` in shift-invert), so
the spectrum is read through band-pass filters instead, each a few sparse solves:

    B_t = (I + tL)⁻¹ − (I + tL)⁻² ,  B_t(μ) = tμ / (1 + tμ)²,  4 B_t(μ) = cosh⁻²(½ ln tμ)

peaks at μ = 1/t with value 1/4. The band energy at wavenumber k_c (t = 1/k_c²) is
E(k_c) = ‖(4B_t)^{p/2} h‖²_M, i.e. Σ over modes of their power times
cosh^{−2p}(ln k/k_c) ≈ exp(−p ln²(k/k_c)): a log-symmetric window, so one sinusoid of
wavenumber k₀ gives a peak of E at exactly k₀ for any p. ``p = 8`` resolves
±25 % in k at half height and leaves 3·10⁻⁴ of a mode three times longer (a spot's bulge
is not mistaken for folds). Only sparse factorisations of M + tK are used: on a mesh with
sliver triangles (tiny lumped areas, huge eigenvalues) the filters damp those modes instead
of dividing by the tiny areas, which is what broke the wavenumber ratio estimator
:func:`~foldgen.analysis.world.wavenumber_wavelength` on the teapot (10 sliver vertices held
46 % of its ∫(Δh)², and it read 0.017 m where the folds are 0.16 m apart).

The wavelength is the highest interior local maximum of E over log-spaced k_c in
[k_asked/3, 3·k_asked], refined by a parabola in log–log (``None`` when there is none: a
monotone spectrum, e.g. a blister with no folds).
"""
from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy import sparse
from scipy.sparse.linalg import splu

from foldgen.surface.topology import boundary_vertex_mask, vertex_normals

__all__ = ["band_energy", "band_wavelength"]

#: Filter order p: E(k_c) weighs a mode of wavenumber k by cosh^(−2p)(ln k/k_c).
ORDER = 8
#: Band centres per octave of wavenumber, and the search window around the asked k.
CENTRES_PER_OCTAVE = 8
WINDOW = 3.0


def band_energy(vertices: npt.ArrayLike, faces: npt.ArrayLike, values: npt.ArrayLike,
                wavenumbers: npt.ArrayLike, *, order: int = ORDER,
                mask: npt.ArrayLike | None = None, spacing: float | None = None) -> np.ndarray:
    """Energy of ``values`` in log-symmetric bands of the Laplace–Beltrami spectrum.

    Parameters
    ----------
    vertices : (n, 3) float array
        The metric the spectrum is taken in (the base surface for the material frame).
    faces : (m, 3) int array
    values : (n,) float array
        A scalar per vertex (the height along the base normal).
    wavenumbers : (b,) float array
        Band centres k_c (rad per unit length), > 0.
    order : int
        Filter order p (even numbers apply whole filter pairs; odd is allowed).
    mask : (n,) bool array, optional
        Vertices whose filtered values are summed (default: all).
    spacing : float, optional
        Mesh spacing h for the dispersion correction (default: the median edge length; 0
        turns it off). The cotangent Laplacian of a sinusoid of wavenumber k sampled every h
        has the eigenvalue (4/h²) sin²(kh/2), not k² (8 % low at 6.4 edges per wavelength,
        which read λ 4 % long); each band is centred on that discrete eigenvalue.

    Returns
    -------
    energy : (b,) float64
        E(k_c) = Σ_i M_ii ((4 B_t)^{p/2} values)_i² over ``mask``, t = 1/μ_c with
        μ_c = (4/h²) sin²(k_c h/2) (k_c² without the correction).
    """
    from foldgen.analysis.world import _cotan_laplacian

    x = np.asarray(vertices, float)
    f = np.asarray(faces)
    h = np.asarray(values, float)
    k = np.asarray(wavenumbers, float)
    if h.shape != (len(x),):
        raise ValueError(f"values: expected shape ({len(x)},), got {h.shape}")
    if not np.all(k > 0):
        raise ValueError("wavenumbers: expected every band centre > 0")
    stiffness, area = _cotan_laplacian(x, f)
    if spacing is None:
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        spacing = float(np.median(np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)))
    if spacing > 0:
        # beyond kh = π the grid cannot hold the wave; the eigenvalue saturates there
        mu = (4.0 / spacing ** 2) * np.sin(np.minimum(k * spacing / 2.0, math.pi / 2)) ** 2
    else:
        mu = k * k
    weight = area if mask is None else np.where(np.asarray(mask, bool), area, 0.0)
    mass = sparse.diags(area)
    out = np.empty(len(k))
    half = order / 2.0
    for i, mu_c in enumerate(mu):
        # SuperLU in symmetric mode with a minimum-degree order on AᵀA+A: 0.26 s against 0.44 s
        # for the default (31k-vertex sphere). Jacobi-preconditioned CG was tried: on the
        # teapot's slivers it needed > 2,000 iterations (10× slower than SuperLU there).
        lu = splu((mass + stiffness / mu_c).tocsc(), permc_spec="MMD_AT_PLUS_A",
                  options={"SymmetricMode": True})
        y = h.copy()
        # (4B)^{p/2} = (4 (P − P²))^{p/2}, P = (M + tK)⁻¹ M; a half power left over (odd p) is
        # taken as P^{1/2}-free: E then uses one extra B applied to y itself, ⟨y, 4B y⟩_M
        for _ in range(int(half)):
            p1 = lu.solve(area * y)
            y = 4.0 * (p1 - lu.solve(area * p1))
        if half != int(half):
            p1 = lu.solve(area * y)
            out[i] = float(np.sum(weight * y * 4.0 * (p1 - lu.solve(area * p1))))
        else:
            out[i] = float(np.sum(weight * y * y))
    return out


def band_wavelength(base_vertices: npt.ArrayLike, faces: npt.ArrayLike,
                    folded_vertices: npt.ArrayLike, wavelength: float, *,
                    frame: str = "base", free_mask: npt.ArrayLike | None = None,
                    order: int = ORDER) -> float | None:
    """Dominant fold wavelength of a folded surface over any base, from its band spectrum.

    Parameters
    ----------
    base_vertices, folded_vertices : (n, 3) float arrays
    faces : (m, 3) int array
    wavelength : float
        The requested λ: it sets the search window [λ/3, 3λ].
    frame : "base" or "world"
        "base": the spectrum in the base metric (material frame); "world": in the metric of
        the base carried by the sheet's smoothed in-plane motion
        (:func:`~foldgen.analysis.world.world_metric`, what a viewer sees).
    free_mask : (n,) bool array, optional
        Vertices that may move; the energy is summed over free, non-boundary vertices.
    order : int
        Filter order (see :data:`ORDER`).

    Returns
    -------
    float or None
        The wavelength 2π/k at the spectral peak; None when the heights are zero, the world
        metric folds over, or E has no interior maximum in the window.
    """
    from foldgen.analysis.world import frame_positions

    base = np.asarray(base_vertices, float)
    f = np.asarray(faces)
    folded = np.asarray(folded_vertices, float)
    h = np.einsum("ij,ij->i", folded - base, vertex_normals(base, f))
    if not np.any(np.abs(h) > 0):
        return None
    x = frame_positions(base, f, folded, frame, wavelength)
    if x is None:
        return None
    mask = ~boundary_vertex_mask(f, len(base))
    if free_mask is not None:
        mask &= np.asarray(free_mask, bool)
    if mask.sum() < 8:
        return None
    k0 = 2.0 * math.pi / float(wavelength)
    octaves = math.log2(WINDOW * WINDOW)
    n = int(round(octaves * CENTRES_PER_OCTAVE)) + 1
    k = k0 / WINDOW * 2.0 ** (np.arange(n) / CENTRES_PER_OCTAVE)
    e = band_energy(x, f, h, k, order=order, mask=mask)
    return _peak_wavelength(k, e)


def _peak_wavelength(k, e):
    le = np.log(np.maximum(e, 1e-300))
    interior = [i for i in range(1, len(k) - 1) if le[i] > le[i - 1] and le[i] >= le[i + 1]]
    if not interior:
        return None
    i = max(interior, key=lambda j: le[j])
    lk = np.log(k[i - 1:i + 2])
    a, b, _ = np.polyfit(lk - lk[1], le[i - 1:i + 2], 2)
    shift = -b / (2 * a) if a < 0 else 0.0
    shift = float(np.clip(shift, lk[0] - lk[1], lk[2] - lk[1]))
    return float(2.0 * math.pi / math.exp(lk[1] + shift))
