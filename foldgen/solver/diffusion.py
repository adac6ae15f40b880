"""Anisotropic band-pass filter of the curvature excess κ − κ0 (paper §4.4, eq. 4.7).

The paper evolves ∂u/∂t = u_xx g(u + ν² u_xx) (Deriche & Faugeras 1995) until it is stationary;
its stationary signals are the harmonics of pulsation 1/ν (u + ν² u_xx = 0) and zero. This module
uses the linear operator with the same stationary harmonics instead,

    ∂u/∂t = −T (1 + ν² Δ)² u − ν_r² (−∂_rr) u        (r: along the ridges, across d)

and takes one implicit step of it from u(0) = κ − κ0, i.e. the resolvent

    (1 + T (1 − ν² |k|²)² + ν_r² k_r²) û* = û

in Fourier terms: a harmonic of wavenumber 1/ν passes with gain 1 if it oscillates along the
growth direction d (k_r = 0), every other wavenumber is damped, the more the further it is from
1/ν (a band-pass of relative width ~1/√T); the ν_r term damps variation along the ridges and
keeps them coherent over about Λ. The band itself is isotropic (Δ, not ∂_dd): a band along d
only would pass any variation along the ridges, down to the mesh scale, and with a small Λ
the tarp then crumpled into mesh-scale noise and never settled (measured: residual 0.7 after
20,000 iterations); with the isotropic band a small Λ gives the paper's near-random pattern
at λ (Fig. 7) and the mesh scale is always damped by the quartic term. Why linear: it is a fixed
sparse SPD system (built on the base surface, so it never changes during a solve), solved by
warm-started conjugate gradients in a few iterations, and its gain is known exactly, which the
tests check; the nonlinear g of (4.7) only changes how fast the other bands die out, not which
band survives. The system is factorised once (:func:`factorise_spd`: sparse LU in SuperLU's
symmetric mode, minimum degree on A + Aᵀ): measured on this machine for the 50k-vertex tarp,
0.55 s to factorise and 18 ms per filter application, against 240 ms for a warm-started
Jacobi-preconditioned CG to rtol 1e-4.

Mapping of the paper's parameters: ν = λ/2π across the ridges (the paper's rule), ν_r = Λ/2π
along them (variations of the fold pattern along a ridge shorter than Λ are halved or more).
Where the growth is isotropic (anisotropy 0, or no direction) there is no ridge term: the
whole ring |k| = 1/ν passes (blisters, brain-like patterns); the ridge term is weighted by the
anisotropy in between.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from foldgen.errors import SolverError
from foldgen.solver import kernels

# T of the resolvent: gain 1/(1 + T(1 − ν²k²)²). With 10, wavelengths 25 % off λ keep < 0.5.
BAND_STRENGTH = 10.0
# A seeded solve (BandPassFilter.seed): CG to this relative residual, else the LU after this
# many iterations.
SEED_RTOL = 1e-8
SEED_MAX_ITERATIONS = 2000


class FilterPieces(NamedTuple):
    """The FEM pieces of one filter that the Λ drive reuses: per face the unit normal (m,3),
    the direction (m,3), the anisotropy (m,), the area (m,) and ν² (m,); the lumped mass (n,)
    and P = M − K_band (n,n)."""

    normal: np.ndarray
    direction: np.ndarray
    anisotropy: np.ndarray
    area: np.ndarray
    mass: np.ndarray
    nu2: np.ndarray
    band: sp.csr_matrix
    assembly: Any = None        # the filter's _Assembly (gradients, indices) to reuse


def factorise_spd(matrix: sp.spmatrix) -> spla.SuperLU:
    """Sparse LU of a symmetric positive definite (n,n) matrix, for repeated solves.

    SuperLU in its symmetric mode: one minimum-degree ordering of A + Aᵀ applied to rows and
    columns alike, pivots on the diagonal (no pivoting is needed for an SPD matrix). Its default
    (threshold pivoting) or an ordering of AᵀA ignores the symmetry: AᵀA has the sparsity of
    A², whose ordering fills more. Measured on the 50k-vertex tarp's filter (653,629 entries):
    8.7M entries in L + U against 13.6M (MMD on AᵀA), 32.6M (MMD on A + Aᵀ with threshold
    pivoting) and 16.2M (COLAMD); factorised in 0.55 s against 1.0 s, solved in 18 ms against
    29 ms; on the 10k tarp 2.9 against 4.3 ms per solve. The solutions agree to 2e-14.
    """
    return spla.splu(sp.csc_matrix(matrix), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options={"SymmetricMode": True})


def _face_tensors(vertices, faces, vertex_direction, vertex_anisotropy):
    """Per face: unit normal (m,3), in-plane direction (m,3) and anisotropy (m,)."""
    v = vertices[faces]
    cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    dbl = np.linalg.norm(cross, axis=1)
    if (dbl <= 0).any():
        raise SolverError(f"the base surface has {(dbl <= 0).sum()} degenerate triangles; "
                          "the fold filter needs non-zero areas")
    n = cross / dbl[:, None]
    d = vertex_direction[faces]                                    # (m,3,3)
    # Directions are line fields (d ~ −d): align the corners to the first before averaging.
    sign = np.where(np.einsum("mc,mkc->mk", d[:, 0], d) < 0, -1.0, 1.0)
    dsum = np.einsum("mk,mkc->mc", sign, d)
    dsum -= np.einsum("mc,mc->m", dsum, n)[:, None] * n
    dn = np.linalg.norm(dsum, axis=1)
    ok = dn > 1e-12
    dirf = np.where(ok[:, None], dsum / np.where(ok, dn, 1.0)[:, None], 0.0)
    aniso = np.where(ok, vertex_anisotropy[faces].mean(axis=1), 0.0)
    return n, dirf, aniso, 0.5 * dbl


class _Assembly:
    """What every FEM matrix of one mesh shares: the basis gradients (m,3,3) and the COO
    row/column indices (9m,) of the element entries, computed once per filter (its band and
    ridge matrices, and the Λ drive's two) instead of once per matrix."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, normal: np.ndarray,
                 area: np.ndarray) -> None:
        faces = np.ascontiguousarray(faces, dtype=np.int64)
        self.key = (vertices, faces.shape, normal, area)
        self.area = np.ascontiguousarray(area, dtype=np.float64)
        self.grads = kernels.face_gradients(np.ascontiguousarray(vertices, dtype=np.float64),
                                            faces, np.ascontiguousarray(normal, np.float64),
                                            self.area)
        # int32 indices when they fit: scipy converts to them anyway (the same matrix)
        index = np.int32 if len(vertices) < 2**31 - 1 else np.int64
        self.rows = np.repeat(faces, 3, axis=1).ravel().astype(index)
        self.cols = np.tile(faces, (1, 3)).ravel().astype(index)
        self.n = len(vertices)

    def matches(self, vertices, faces, normal, area) -> bool:
        v, shape, nrm, a = self.key
        return v is vertices and shape == np.shape(faces) and nrm is normal and a is area


def _stiffness(vertices, faces, normal, area, tensor_fn, assembly: _Assembly | None = None):
    """FEM matrix K_ij = Σ_f A_f ∇φ_iᵀ D_f ∇φ_j with D_f = tensor_fn() (m,3,3); ``assembly``
    (of the same vertices, faces, normals and areas) reuses its gradients and indices."""
    if assembly is None or not assembly.matches(vertices, faces, normal, area):
        assembly = _Assembly(vertices, faces, normal, area)
    D = np.ascontiguousarray(tensor_fn(), dtype=np.float64)
    local = kernels.face_stiffness(assembly.grads, D, assembly.area)
    nv = assembly.n
    return sp.csr_matrix((local.ravel(), (assembly.rows, assembly.cols)), shape=(nv, nv))


class BandPassFilter:
    """Precomputed band-pass of κ − κ0 on a base surface.

    Parameters
    ----------
    vertices : (n,3) float64
        Base surface (the filter's metric; wavelengths are measured on it).
    faces : (m,3) int
    vertex_direction : (n,3) float64
        Unit tangent of largest growth (fold heights oscillate along it); zero = isotropic.
    vertex_wavelength, vertex_regularity : (n,) float64
        λ and Λ in metres.
    vertex_anisotropy : (n,) float64 or None
        1 for unidirectional growth, 0 for isotropic (default: 1 where a direction is given).
    strength : float
        T of the resolvent.
    drive_seed : int, optional
        Seed of the Λ drive (:class:`RegularityDrive`); default the class's ``drive_seed``
        (None: no drive).
    """

    def __init__(self, vertices: npt.ArrayLike, faces: npt.ArrayLike,
                 vertex_direction: npt.ArrayLike, vertex_wavelength: npt.ArrayLike,
                 vertex_regularity: npt.ArrayLike, vertex_anisotropy: npt.ArrayLike | None = None,
                 strength: float = BAND_STRENGTH, drive_seed: int | None = None) -> None:
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        nv = len(vertices)
        d = np.asarray(vertex_direction, dtype=np.float64).reshape(nv, 3)
        wl = np.broadcast_to(np.asarray(vertex_wavelength, dtype=np.float64), (nv,))
        reg = np.broadcast_to(np.asarray(vertex_regularity, dtype=np.float64), (nv,))
        if vertex_anisotropy is None:
            aniso = (np.linalg.norm(d, axis=1) > 0).astype(np.float64)
        else:
            aniso = np.clip(np.broadcast_to(np.asarray(vertex_anisotropy, np.float64), (nv,)),
                            0.0, 1.0)
        normal, dirf, aniso_f, area = _face_tensors(vertices, faces, d, aniso)
        nu2 = ((wl / (2 * np.pi))[faces].mean(axis=1)) ** 2
        nur2 = ((reg / (2 * np.pi))[faces].mean(axis=1)) ** 2
        tangent = np.eye(3)[None] - np.einsum("ma,mb->mab", normal, normal)
        q = np.einsum("ma,mb->mab", dirf, dirf)

        def band():
            return nu2[:, None, None] * tangent

        def ridge():
            return (nur2 * aniso_f)[:, None, None] * (tangent - q)

        mass = np.zeros(nv)
        for k in range(3):
            mass += np.bincount(faces[:, k], weights=area / 3.0, minlength=nv)
        M = sp.diags(mass)
        assembly = _Assembly(vertices, faces, normal, area)
        P = (M - _stiffness(vertices, faces, normal, area, band, assembly)).tocsr()
        A = M + strength * (P @ sp.diags(1.0 / mass) @ P) + _stiffness(
            vertices, faces, normal, area, ridge, assembly)
        self.matrix = A.tocsr()
        self.mass = mass
        self.strength = float(strength)
        self._lu: spla.SuperLU | None = None      # factorised at the first LU solve
        self._guess: np.ndarray | None = None     # seed(): the next solve's CG start
        seed = self.drive_seed if drive_seed is None else drive_seed
        if seed is not None and (aniso_f.max() > 0 or ISOTROPIC_DRIVE > 0):
            self.drive = RegularityDrive(
                vertices, faces, FilterPieces(normal, dirf, aniso_f, area, mass, nu2, P,
                                              assembly),
                reg, aniso, int(seed), strength)

    # The Λ drive (RegularityDrive) when the filter is seeded: ``with_drive(seed)`` or
    # ``drive_seed=``; None keeps the filter linear, A u* = M u exactly.
    drive_seed: int | None = None
    drive: Any = None

    @classmethod
    def with_drive(cls, seed: int) -> type[BandPassFilter]:
        """This filter class with the Λ drive of ``seed`` on (what the solver builds)."""
        return type(cls.__name__, (cls,), {"drive_seed": int(seed), "__doc__": cls.__doc__})

    @property
    def lu(self) -> spla.SuperLU:
        """The factorisation of A (:func:`factorise_spd`), made at the first call: a filter
        solved only from a seed (:meth:`seed`) is never factorised."""
        if self._lu is None:
            self._lu = factorise_spd(self.matrix.astype(np.float32) if self.single
                                     else self.matrix)
        return self._lu

    # Factorise and solve in float32 (level.COARSE_FILTER_SINGLE sets it on a coarse level's
    # filter, whose κ* only steers the fold pattern): 10.9 against 12.2 ms a solve on the 50k
    # tarp's filter, 1.9e-5 of the float64 solution (2.0e-6 at 12.7k).
    single = False

    def seed(self, guess: npt.ArrayLike) -> None:
        """Solve the next :meth:`apply`, if the filter is not factorised yet, by conjugate
        gradients from ``guess`` (n,) (the plain filter's output, before the Λ drive's
        blend), to a residual of SEED_RTOL × |M u|; the LU if CG has not met it in
        SEED_MAX_ITERATIONS. For a filter solved once from a good start (schedule.py's
        COARSE_SETTLE: the fine level's bending reference, from the coarse κ* prolonged)."""
        self._guess = np.array(guess, dtype=np.float64).reshape(len(self.mass))

    def apply(self, u: npt.ArrayLike) -> np.ndarray:
        """Filtered signal u* (n,): A u* = M u, then the Λ drive's blend where it is on."""
        u = np.asarray(u, dtype=np.float64)
        if not np.isfinite(u).all():
            raise SolverError("the fold filter received a non-finite curvature "
                              f"({int((~np.isfinite(u)).sum())} vertices)")
        guess, self._guess = self._guess, None
        out = None
        if guess is not None and self._lu is None:
            out = conjugate_gradients(self.matrix, self.mass * u, guess, SEED_RTOL,
                                      SEED_MAX_ITERATIONS)
        if out is None:
            if self.single:
                out = self.lu.solve((self.mass * u).astype(np.float32)).astype(np.float64)
            else:
                out = self.lu.solve(self.mass * u)
        return out if self.drive is None else self.drive.blend(out)


def conjugate_gradients(matrix: sp.csr_matrix, b: np.ndarray, x0: np.ndarray, rtol: float,
                        max_iterations: int) -> np.ndarray | None:
    """Jacobi-preconditioned CG (scipy's) on the SPD ``matrix`` from ``x0``: the solution (n,)
    once |b − A x| ≤ rtol |b|, or None if ``max_iterations`` did not reach it (checked here on
    the result, whatever scipy's own stopping rule)."""
    A = sp.csr_matrix(matrix)
    x, _ = spla.cg(A, b, x0=np.array(x0, dtype=np.float64, copy=True), rtol=rtol, atol=0.0,
                   maxiter=max_iterations, M=sp.diags(1.0 / A.diagonal()))
    ok = float(np.linalg.norm(b - A @ x)) <= rtol * float(np.linalg.norm(b))
    return x if ok else None


# ------------------------------------------------------------------------------ the Λ drive
# Weight of the template in the filter output where the growth is unidirectional (× the
# anisotropy): 1 hands the fold pattern to the template, 0 is the plain filter.
DRIVE_WEIGHT = 0.8
# The weight's factor where the growth is isotropic (anisotropy a = 0), in place of a:
# w = DRIVE_WEIGHT · ISOTROPIC_DRIVE there; anisotropic growth keeps DRIVE_WEIGHT · a
# (a = 1 − s_min/s_max: 0.29 on the annulus' ×1.4). There the template has no ridge axis, so
# it is the band's isotropic pattern, a labyrinth of folds at λ (Λ has no direction to act
# along). Off (0), the drive leaves isotropic growth alone and the relaxation orders it into
# parallel swirling stripes (the brain). Tried at 1 (session s25, docs/benchmarks.md "The
# brain as a labyrinth"): the reduced brain became a labyrinth of gyri (crest coherence
# 4.05 λ → 1.59 λ on the sphere), but the full one (edge 0.012) inflated into a smooth egg at
# seed 0 (mean radius 0.30 → 0.43 m, at 0.7 too) and gave broken gyri at seed 1, so it is
# off until that is understood.
ISOTROPIC_DRIVE = 0.0
# Ridge length of the template's low-pass along the ridges, ℓ = TEMPLATE_RIDGE · Λ: calibrated
# so that the template's own ridge coherence (analysis/coherence.py) is about Λ
# (docs/regularity.md, "The drive").
TEMPLATE_RIDGE = 0.8
# The template's band is this many times narrower in T than the filter's (a random pattern's
# spectral peak wanders within its band: measured ±10 % with T = 10).
TEMPLATE_BAND = 10.0
# Saturate-and-refilter rounds of the template (RegularityDrive).
TEMPLATE_ROUNDS = 1
# Radius of the local mean that measures fold amplitudes, r = ENVELOPE_RADIUS · λ: the mean of
# a fold's square over r ripples by < 10 % (gain 1/(1 + (4π r/λ)²) at twice the wavenumber).
ENVELOPE_RADIUS = 0.5
# Lattice of the template's noise, in units of the smallest λ (white well past 1/λ).
NOISE_SPACING = 0.25
_HASH_PRIMES = (0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9, 0xD6E8FEB86659FD93)


def _splitmix(x: np.ndarray) -> np.ndarray:
    x = x + np.uint64(0x9E3779B97F4A7C15)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


def lattice_noise(points: npt.ArrayLike, spacing: float, seed: int) -> np.ndarray:
    """White noise that does not depend on the mesh, (n,): unit-variance values hashed from
    ``seed`` and the integer corners of a cubic lattice of ``spacing``, trilinearly
    interpolated at ``points`` (n,3). A coarse level, whose vertices are some of the fine
    ones, reads the same values there, so both levels' templates are one pattern."""
    q = np.asarray(points, dtype=np.float64) / float(spacing)
    base = np.floor(q)
    frac = q - base
    corner0 = base.astype(np.int64)
    out = np.zeros(len(q))
    seed_word = np.uint64((int(seed) * _HASH_PRIMES[3]) & 0xFFFFFFFFFFFFFFFF)
    with np.errstate(over="ignore"):
        for corner in np.ndindex(2, 2, 2):
            c = (corner0 + np.asarray(corner)).astype(np.uint64)
            key = (c[:, 0] * np.uint64(_HASH_PRIMES[0]) ^ c[:, 1] * np.uint64(_HASH_PRIMES[1])
                   ^ c[:, 2] * np.uint64(_HASH_PRIMES[2]) ^ seed_word)
            value = (_splitmix(key) >> np.uint64(11)).astype(np.float64) / 2.0 ** 53
            weight = np.prod(np.where(np.asarray(corner, bool), frac, 1.0 - frac), axis=1)
            out += weight * (value - 0.5) * np.sqrt(12.0)
    return out


class RegularityDrive:
    """What makes Λ a control: a frozen fold template of coherence Λ, blended into κ*.

    The filter alone can only damp (docs/regularity.md): the ridge term removes bends, it
    never asks for them, so the coherence is whatever the relaxation froze in from its random
    start (~2λ on the tarp) until Λ is large enough to straighten everything. The drive asks
    for the pattern Λ describes. At construction, seeded white noise (:func:`lattice_noise`)
    is filtered by the same band around 1/ν with a ridge low-pass of length ℓ = TEMPLATE_RIDGE
    Λ,

        (1 + T (1 − ν² |k|²)² + a ℓ² k_r²) τ̂ = noise,

    which gives random folds at λ whose correlation along the ridges falls to 1/e at about Λ
    (isotropic ring noise, the paper's near-random pattern, when Λ ≪ λ; straight ridges when
    Λ is the sheet), then divided by its local rms amplitude (a mean of τ² over
    r = ENVELOPE_RADIUS λ) so that only its phase is kept. Each filter output g becomes

        κ* = g + w (ā τ̂ − g),    ā = sqrt(mean of g² over r),
        w = DRIVE_WEIGHT · a  (a > 0),    DRIVE_WEIGHT · ISOTROPIC_DRIVE  (a = 0)

    where a is the anisotropy: the sheet's pattern mixed with the template at the sheet's own
    local fold amplitude (w = 1: the template alone; with w < 1 the mix is weaker, by 1 − 2w,
    where the sheet is out of phase with the template, until it follows it). The
    pressure's sign S(κ*) and the curvature force's target κ* follow the template, the
    amplitude is the sheet's (so nothing folds where nothing grows), and the settle phase's
    frozen bending keeps it (its reference curvature is κ0 + κ*). Where the growth is
    isotropic (a = 0) the template has no ridge term: it is the band's isotropic pattern, a
    labyrinth at λ, and the weight is DRIVE_WEIGHT · ISOTROPIC_DRIVE (0: left as it was).

    Parameters
    ----------
    vertices : (n,3) float64
    faces : (m,3) int
    pieces : FilterPieces
        Of the filter this drive belongs to.
    vertex_regularity, vertex_anisotropy : (n,) float64
        Λ (m) and a per vertex.
    seed : int
    strength : float
        T of the band.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, pieces: FilterPieces,
                 vertex_regularity: np.ndarray, vertex_anisotropy: np.ndarray, seed: int,
                 strength: float) -> None:
        normal, dirf, aniso_f, area = (pieces.normal, pieces.direction, pieces.anisotropy,
                                       pieces.area)
        mass = pieces.mass
        tangent = np.eye(3)[None] - np.einsum("ma,mb->mab", normal, normal)
        q = np.einsum("ma,mb->mab", dirf, dirf)
        ell2 = (TEMPLATE_RIDGE * np.asarray(vertex_regularity)[faces].mean(axis=1)) ** 2
        M = sp.diags(mass)
        ridge = _stiffness(vertices, faces, normal, area,
                           lambda: (ell2 * aniso_f)[:, None, None] * (tangent - q),
                           pieces.assembly)
        P = pieces.band
        shaping = M + TEMPLATE_BAND * strength * (P @ sp.diags(1.0 / mass) @ P) + ridge
        spacing = NOISE_SPACING * 2 * np.pi * float(np.sqrt(pieces.nu2.min()))
        noise = lattice_noise(vertices, spacing, seed)
        shape = factorise_spd(shaping)
        template = shape.solve(mass * noise)
        # A few rounds of saturate-and-refilter (Swift-Hohenberg-like): a filtered random field
        # has amplitude nodes where whatever is left (tilted, isotropic) shows once it is
        # normalised; saturated and filtered again, the stripes fill them in.
        for _ in range(TEMPLATE_ROUNDS):
            rms = float(np.sqrt(np.dot(mass, template ** 2) / mass.sum()))
            template = shape.solve(mass * np.tanh(template / (0.5 * rms)))
        r2 = (ENVELOPE_RADIUS * 2 * np.pi) ** 2 * pieces.nu2
        smooth = M + _stiffness(vertices, faces, normal, area,
                                lambda: r2[:, None, None] * tangent, pieces.assembly)
        self._mean = factorise_spd(smooth)
        self.mass = mass
        envelope = np.sqrt(np.maximum(self.local_mean(template ** 2), 1e-300))
        self.template = template / envelope
        a = np.asarray(vertex_anisotropy, dtype=np.float64)
        self.weight = DRIVE_WEIGHT * np.where(a > 0, a, ISOTROPIC_DRIVE)

    def local_mean(self, u: np.ndarray) -> np.ndarray:
        """Mean of ``u`` (n,) over about ENVELOPE_RADIUS λ (a mass-weighted resolvent)."""
        return self._mean.solve(self.mass * u)

    def blend(self, g: np.ndarray) -> np.ndarray:
        """κ* (n,) from the plain filter's output ``g`` (n,) (class docstring)."""
        amplitude = np.sqrt(np.maximum(self.local_mean(g * g), 0.0))
        return g + self.weight * (amplitude * self.template - g)


def band_pass_1d(u: npt.ArrayLike, dx: float, nu: float, strength: float = BAND_STRENGTH
                 ) -> np.ndarray:
    """The same resolvent on a periodic 1D signal (finite differences), for reference.

    Parameters
    ----------
    u : (n,) float64
    dx, nu : float
        Sample spacing and ν = λ/2π.
    """
    u = np.asarray(u, dtype=np.float64)
    n = len(u)
    e = np.ones(n)
    lap = sp.diags([e[:-1], -2 * e, e[:-1]], [-1, 0, 1], format="lil")
    lap[0, n - 1] = 1.0
    lap[n - 1, 0] = 1.0
    lap = lap.tocsr() / dx**2
    P = sp.identity(n) + nu**2 * lap
    A = sp.identity(n) + strength * (P @ P)
    return spla.spsolve(A.tocsc(), u)
