"""Fold measurements over meshes, shared by tests, manifests and benchmarks.

Everything starts from the *height field*: the displacement of each vertex along the base
surface's normal, resampled on a regular square-pixel grid over the base's 2D parameterisation
(its own plane for a flat base, otherwise UVs scaled to world units;
:mod:`foldgen.analysis.heightfield`). The fold measures are read from that grid's power
spectrum (:class:`~foldgen.analysis.spectrum.FoldSpectrum`):

- dominant wavelength: peak of the 1D spectrum of profiles across the ridges (averaged over all
  parallel profiles) when the direction is known, else of the radially averaged 2D spectrum;
- ridge direction: principal orientation of the spectral energy in the dominant band, turned by
  90 degrees (ridges run across the wave vector);
- regularity: the distance along the ridges over which the heights stay correlated, read from
  the width of the dominant band's spectral peak along the ridge direction (the 1/e lag of its
  autocorrelation for a Gaussian peak), divided by the wavelength.

Before the spectrum, a cubic polynomial is removed (a drape's sag is far larger than its folds),
the grid is tapered by a Hann window and zero-padded twofold. Wavelengths longer than half the
domain are not searched (``max_wavelength``), and below about a third of it the detrend starts
to eat the signal: a pattern that long reads as ``nan`` or as one of its harmonics. Measured on
synthetic sinusoids with 5 to 40 periods across the domain, noise and sag included, wavelengths
are within 0.5 % and ridge angles within 0.1 degree (tests/test_metrics.py). Measures are
``nan`` where the heights are flat.

Also here: area gain against the rest lengths' area, the relative force residual, the count of
self-intersecting triangle pairs (:mod:`foldgen.analysis.intersect`), the dominant axis of a
direction field, and :func:`fold_metrics`, the manifest's summary (with the ridge coherence of
:mod:`foldgen.analysis.coherence`). ``foldgen.metrics`` re-exports this module.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from foldgen.analysis.coherence import coherence_metrics, ridge_coherence
from foldgen.analysis.heightfield import (FLAT_AREA_RATIO, MAX_GRID_PIXELS,  # noqa: F401
                                          SAMPLES_PER_EDGE, HeightField, _as_faces,
                                          _as_vertices, height_field, uv_chart_maps)
from foldgen.analysis.intersect import intersecting_pairs, self_intersections
from foldgen.analysis.spectrum import FoldSpectrum
from foldgen.errors import MeshError
from foldgen.surface.topology import face_normals_and_areas, mesh_edges

__all__ = [
    "HeightField", "FoldSpectrum", "height_field", "dominant_wavelength", "ridge_direction",
    "regularity", "angle_difference", "area_gain", "expected_area_gain",
    "attainable_area_gain", "held_edge_length", "residual", "self_intersections",
    "intersecting_pairs", "fold_metrics", "dominant_axis", "uv_growth_direction",
    "MIN_DIRECTION_COHERENCE",
]


def dominant_wavelength(base_vertices: npt.ArrayLike, faces: npt.ArrayLike,
                        folded_vertices: npt.ArrayLike,
                        direction: float | npt.ArrayLike | None = None, *,
                        max_wavelength: float | None = None, **kw: Any) -> float:
    """Dominant fold wavelength in world units.

    Parameters
    ----------
    base_vertices, folded_vertices : (n, 3) float arrays
    faces : (m, 3) int array
    direction : float, (2,) or (3,) array, optional
        The direction heights oscillate along (across the ridges: the expansion direction), as
        an angle in degrees from the grid's x axis, a 2D grid vector or a 3D vector (projected).
        With it, the peak of the mean spectrum of profiles along it: folds turned by θ from it
        read as λ / cos θ. Without it, the peak of the radially averaged 2D spectrum.
    max_wavelength : float, optional
        Longest wavelength searched (default half the domain's width).
    **kw
        Passed to :func:`height_field` (``base_normals``, ``resolution``, ``uv``).

    Returns
    -------
    float
        ``nan`` when the heights are flat or the spectrum has no peak in range.
    """
    spectrum = FoldSpectrum(height_field(base_vertices, faces, folded_vertices, **kw),
                            max_wavelength=max_wavelength)
    return spectrum.dominant_wavelength(direction)


def ridge_direction(base_vertices: npt.ArrayLike, faces: npt.ArrayLike,
                    folded_vertices: npt.ArrayLike, **kw: Any) -> float:
    """Angle of the fold ridges (lines of constant height), degrees in [0, 180) from the grid's
    x axis (world x for a base in z = const); ``nan`` when flat. ``**kw`` as :func:`height_field`.
    """
    field = height_field(base_vertices, faces, folded_vertices, **kw)
    return FoldSpectrum(field).ridge_direction()[0]


def regularity(base_vertices: npt.ArrayLike, faces: npt.ArrayLike, folded_vertices: npt.ArrayLike,
               **kw: Any) -> float:
    """Ridge coherence length along the ridge direction divided by the dominant wavelength.

    Measured on random-phase wave sums: about 0.27 for isotropic blobs, about 0.225 / σ for
    ridges whose orientation spreads by σ radians (Gaussian); straight ridges saturate at the
    window's resolution, about 0.4 of the domain's width over λ (``FoldSpectrum.
    coherence_length`` says when). ``**kw`` as :func:`height_field`.
    """
    return FoldSpectrum(height_field(base_vertices, faces, folded_vertices, **kw)).regularity()


def angle_difference(a: float | np.ndarray, b: float | np.ndarray) -> float | np.ndarray:
    """Smallest difference of two undirected angles (degrees, modulo 180), in [0, 90]."""
    d = np.abs((np.asarray(a, dtype=np.float64) - b + 90.0) % 180.0 - 90.0)
    return float(d) if d.ndim == 0 else d


def area_gain(base_vertices: npt.ArrayLike, folded_vertices: npt.ArrayLike, faces: npt.ArrayLike
              ) -> float:
    """Folded area / base area (float).

    Note the argument order ``(base, folded, faces)``: unlike every other function here, which
    takes ``(base, faces, folded)``, the faces come last. It is kept for its callers.

    Parameters
    ----------
    base_vertices : (n, 3) float array
    folded_vertices : (n, 3) float array
    faces : (m, 3) int array

    Returns
    -------
    float
    """
    base = _as_vertices("base_vertices", base_vertices)
    folded = _as_vertices("folded_vertices", folded_vertices, len(base))
    f = _as_faces(faces, len(base))
    folded_area = face_normals_and_areas(folded, f)[1].sum()
    return float(folded_area / face_normals_and_areas(base, f)[1].sum())


def expected_area_gain(base_vertices: npt.ArrayLike, faces: npt.ArrayLike,
                       edge_rest_length: npt.ArrayLike) -> float:
    """Area of the rest triangles (Heron, from rest lengths) / base area.

    Parameters
    ----------
    base_vertices : (n, 3) float array
    faces : (m, 3) int array
    edge_rest_length : (E,) float array
        In :func:`foldgen.surface.topology.mesh_edges` order. Rest triangles that violate the
        triangle inequality count as zero area.
    """
    base = _as_vertices("base_vertices", base_vertices)
    f = _as_faces(faces, len(base))
    edges, face_edges = mesh_edges(f)
    rest = np.asarray(edge_rest_length, dtype=np.float64)
    if rest.shape != (len(edges),):
        raise MeshError(f"edge_rest_length: expected shape ({len(edges)},) (one per canonical "
                        f"edge), got {rest.shape}")
    side = -np.sort(-rest[face_edges], axis=1)                  # a >= b >= c
    a, b, c = side[:, 0], side[:, 1], side[:, 2]
    # Kahan's ordering of Heron's formula stays accurate for needle triangles.
    prod = (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c))
    tri_rest_area = 0.25 * np.sqrt(np.maximum(prod, 0.0))
    return float(tri_rest_area.sum() / face_normals_and_areas(base, f)[1].sum())


def held_edge_length(faces: npt.ArrayLike, folded_vertices: npt.ArrayLike,
                     vertex_fixed: npt.ArrayLike | None = None,
                     rigid_groups: list | None = None) -> np.ndarray:
    """Length of each edge whose length the constraints set; NaN where the solve is free.

    An edge between two pinned vertices cannot take its grown rest length: the pins hold its
    ends where they are. Nor can an edge inside one rigid body. Their lengths are read from the
    folded positions (where the constraints put them).

    Parameters
    ----------
    faces : (m, 3) int array
    folded_vertices : (n, 3) float array
    vertex_fixed : (n,) bool array, optional
        Vertices that cannot move (``Constraints.fixed_mask``).
    rigid_groups : list of (k,) int arrays, optional
        Vertices of each rigid body (``Constraints.rigid_groups``).

    Returns
    -------
    (E,) float64
        In :func:`foldgen.surface.topology.mesh_edges` order.
    """
    x = np.asarray(folded_vertices, dtype=np.float64)
    edges, _ = mesh_edges(_as_faces(faces, len(x)))
    held = np.zeros(len(edges), dtype=bool)
    if vertex_fixed is not None:
        fixed = np.asarray(vertex_fixed, dtype=bool)
        held |= fixed[edges[:, 0]] & fixed[edges[:, 1]]
    if rigid_groups:
        body = np.full(len(x), -1, dtype=np.int64)
        for k, group in enumerate(rigid_groups):
            body[np.asarray(group, dtype=np.int64)] = k
        held |= (body[edges[:, 0]] >= 0) & (body[edges[:, 0]] == body[edges[:, 1]])
    out = np.full(len(edges), np.nan)
    out[held] = np.linalg.norm(x[edges[held, 0]] - x[edges[held, 1]], axis=1)
    return out


def attainable_area_gain(base_vertices: npt.ArrayLike, faces: npt.ArrayLike,
                         edge_rest_length: npt.ArrayLike,
                         edge_held_length: npt.ArrayLike) -> float:
    """:func:`expected_area_gain` with the constrained edges at the lengths they are held to.

    Growth painted up to a pinned border asks its pinned edges to grow, which they cannot, and
    no solve can make that area up: on the quick gingerbread outline pinned all round (704
    vertices) the rest lengths ask for ×1.331 and the pins allow ×1.319; on the 1,681-vertex
    sheets pinned all round, 1.2 points of their −1.8 % area error. This is the area the rest
    lengths ask for where the solve is free to give it.

    Parameters
    ----------
    base_vertices : (n, 3) float array
    faces : (m, 3) int array
    edge_rest_length, edge_held_length : (E,) float arrays
        The second from :func:`held_edge_length` (NaN where free).
    """
    rest = np.array(edge_rest_length, dtype=np.float64)
    held = np.asarray(edge_held_length, dtype=np.float64)
    if held.shape != rest.shape:
        raise MeshError(f"edge_held_length: expected shape {rest.shape} (one per canonical "
                        f"edge), got {held.shape}")
    take = np.isfinite(held)
    rest[take] = held[take]
    return expected_area_gain(base_vertices, faces, rest)


def residual(force: np.ndarray, free_mask: np.ndarray, stiffness: float, edge_length: float
             ) -> float:
    """Relative force residual: max over free vertices of |force| / (stiffness · edge_length).

    With forces from a spring-like membrane of stiffness k (force per unit length of
    stretch, N/m), an edge of length l strained by ε pulls with about k·l·ε, so the residual
    reads as the strain still out of balance: 1e-3 means forces worth a 0.1 % strain remain.
    The scale is the caller's: pass ``edge_length=1`` for ``max|f| / k`` (a stiffness in N,
    force per unit strain), or any other reference force as ``stiffness`` with length 1.

    Parameters
    ----------
    force : (n, 3) float array
    free_mask : (n,) bool array
        Vertices the solver moves (pinned vertices carry reaction forces and are ignored).
    stiffness, edge_length : float > 0

    Returns
    -------
    float
        0.0 when no vertex is free.
    """
    force = np.asarray(force, dtype=np.float64)
    free = np.asarray(free_mask, dtype=bool)
    if force.ndim != 2 or force.shape[1] != 3 or free.shape != (len(force),):
        raise ValueError(f"residual: expected force (n, 3) and free_mask (n,), got {force.shape} "
                         f"and {free.shape}")
    scale = float(stiffness) * float(edge_length)
    if not scale > 0 or not np.isfinite(scale):
        raise ValueError(f"residual: expected stiffness and edge_length > 0, got {stiffness!r} "
                         f"and {edge_length!r}")
    if not free.any():
        return 0.0
    return float(np.sqrt(np.max(np.einsum("ij,ij->i", force[free], force[free]))) / scale)


# Coherence (l1 − l2)/(l1 + l2) of a structure tensor below which a field of directions has no
# dominant axis (a field that turns: circular growth on an annulus, around a torus).
MIN_DIRECTION_COHERENCE = 0.5


def dominant_axis(vectors: np.ndarray, weights: np.ndarray | None = None,
                  min_coherence: float = MIN_DIRECTION_COHERENCE) -> np.ndarray | None:
    """Sign-free dominant axis of ``vectors`` (k, d) through their structure tensor.

    Returns the unit (d,) top eigenvector of Σ w v vᵀ, or None when there are no non-zero
    vectors or the tensor's coherence is below ``min_coherence`` (its top eigenvector would
    be arbitrary).
    """
    v = np.asarray(vectors, dtype=np.float64)
    w = np.ones(len(v)) if weights is None else np.asarray(weights, dtype=np.float64)
    tensor = np.einsum("k,ki,kj->ij", w, v, v)
    vals, vecs = np.linalg.eigh(tensor)
    if not vals[-1] > 0 or (vals[-1] - vals[-2]) / (vals[-1] + vals[-2]) < min_coherence:
        return None
    return vecs[:, -1]


def uv_growth_direction(base_vertices: npt.ArrayLike, faces: npt.ArrayLike, uv: np.ndarray,
                        vertex_direction: npt.ArrayLike,
                        vertex_weight: npt.ArrayLike | None = None,
                        min_coherence: float = MIN_DIRECTION_COHERENCE) -> np.ndarray | None:
    """The growth axis of a curved base in its height-field grid (scaled UV) coordinates.

    A 3D mean of the growth directions means nothing on a curved base (around a torus it is
    ~0); mapped into the UV chart face by face, a circumferential growth is one axis.

    Parameters
    ----------
    base_vertices : (n, 3) float array
    faces : (m, 3) int array
    uv : (n, 2) or (m, 3, 2) float array
    vertex_direction : (n, 3) float array
        Growth direction per vertex (zero where isotropic).
    vertex_weight : (n,) float array, optional
        Anisotropy weight per vertex (1 unidirectional ... 0 isotropic).
    min_coherence : float
        See :func:`dominant_axis`.

    Returns
    -------
    (2,) float64 unit grid direction (sign-free), or None
    """
    base = np.asarray(base_vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    d = np.asarray(vertex_direction, dtype=np.float64)
    w = np.ones(len(base)) if vertex_weight is None else np.asarray(vertex_weight, np.float64)
    _, scale, ok, pinv, area = uv_chart_maps(uv, base, f)
    face_d = (d[f] * w[f][..., None]).sum(axis=1)[ok]
    g = scale * np.einsum("kij,kj->ki", pinv, face_d)          # in grid units
    norm = np.linalg.norm(g, axis=1)
    keep = norm > 1e-12
    if not keep.any():
        return None
    return dominant_axis(g[keep] / norm[keep, None],
                         area[ok][keep] * np.linalg.norm(face_d[keep], axis=1), min_coherence)


def fold_metrics(base_vertices: npt.ArrayLike, faces: npt.ArrayLike,
                 folded_vertices: npt.ArrayLike, *,
                 expected_direction: float | npt.ArrayLike | None = None,
                 requested_wavelength: float | None = None,
                 edge_rest_length: npt.ArrayLike | None = None, count_intersections: bool = True,
                 requested_regularity: float | None = None, **kw: Any) -> dict[str, Any]:
    """JSON-ready summary of the fold measures for manifests.

    Parameters
    ----------
    base_vertices, folded_vertices : (n, 3) float arrays
    faces : (m, 3) int array
    expected_direction : float, (2,) or (3,) array, optional
        The direction heights should oscillate along (the expansion direction, across the
        ridges), as :func:`dominant_wavelength` takes it; the expected ridge angle is this
        direction turned by 90 degrees. With it, ``wavelength`` is read along it.
    requested_wavelength : float, optional
    edge_rest_length : (E,) float array, optional
    count_intersections : bool
    requested_regularity : float, optional
        Λ (m), for ``ridge_coherence_over_regularity``.
    **kw
        Passed to :func:`height_field` (``base_normals``, ``resolution``, ``uv``, ``frame``).

    Returns
    -------
    dict
        ``wavelength`` (profile along ``expected_direction`` if given, else radial),
        ``wavelength_radial``, ``wavelength_method``, ``requested_wavelength``,
        ``wavelength_error`` (signed, relative), ``ridge_direction_deg``,
        ``expected_ridge_direction_deg``, ``ridge_direction_error_deg`` (in [0, 90]),
        ``ridge_anisotropy``, ``regularity``, ``coherence_length``, ``regularity_saturated``
        (the spectral estimate, kept), ``ridge_coherence_length`` (m, the 1/e length of the
        correlation of profiles along the growth direction at increasing separation along
        the ridges, :mod:`foldgen.analysis.coherence`; with ``ridge_coherence_saturated``
        True it is the measuring window ``ridge_coherence_window``, a lower bound),
        ``ridge_coherence_at_window`` (the correlation at the window),
        ``ridge_coherence_method``, ``requested_regularity``,
        ``ridge_coherence_over_regularity`` (length / Λ), ``height_rms``, ``area_gain``,
        ``expected_area_gain``, ``self_intersections``, ``grid_shape``, ``grid_spacing``,
        ``parameterisation``, ``frame``. Unmeasurable values are None.
    """
    field = height_field(base_vertices, faces, folded_vertices, **kw)
    spectrum = FoldSpectrum(field)
    lam_radial = spectrum.dominant_wavelength()
    lam = (lam_radial if expected_direction is None
           else spectrum.dominant_wavelength(expected_direction))
    ridge, aniso = spectrum.ridge_direction()
    coherence, saturated = spectrum.coherence_length()
    ridge_coh = ridge_coherence(field, expected_direction,
                                wavelength=lam if np.isfinite(lam) else None, spectrum=spectrum)
    out = {
        "wavelength": _json(lam),
        "wavelength_radial": _json(lam_radial),
        "wavelength_method": "profile" if expected_direction is not None else "radial",
        "requested_wavelength": _json(requested_wavelength),
        "wavelength_error": None,
        "ridge_direction_deg": _json(ridge),
        "expected_ridge_direction_deg": None,
        "ridge_direction_error_deg": None,
        "ridge_anisotropy": _json(aniso),
        "regularity": _json(coherence / lam_radial if np.isfinite(lam_radial) else math.nan),
        "coherence_length": _json(coherence),
        "regularity_saturated": bool(saturated),
        **coherence_metrics(ridge_coh, requested_regularity),
        "height_rms": spectrum.height_rms,
        "area_gain": area_gain(base_vertices, folded_vertices, faces),
        "expected_area_gain": None,
        "self_intersections": (self_intersections(folded_vertices, faces)
                               if count_intersections else None),
        "grid_shape": list(field.shape),
        "grid_spacing": field.spacing,
        "parameterisation": field.parameterisation,
        "frame": kw.get("frame", "base"),
    }
    if requested_wavelength is not None and np.isfinite(lam):
        out["wavelength_error"] = float(lam / requested_wavelength - 1.0)
    if expected_direction is not None:
        d = spectrum.grid_direction(expected_direction)
        expected_ridge = (math.degrees(math.atan2(d[1], d[0])) + 90.0) % 180.0
        out["expected_ridge_direction_deg"] = expected_ridge
        if np.isfinite(ridge):
            out["ridge_direction_error_deg"] = angle_difference(ridge, expected_ridge)
    if edge_rest_length is not None:
        out["expected_area_gain"] = expected_area_gain(base_vertices, faces, edge_rest_length)
    return out


def _json(x):
    return None if x is None or not np.isfinite(x) else float(x)
