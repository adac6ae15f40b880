"""Per-variant measurement: what a variant's manifest reports about its folded surface.

The solve stage (:mod:`foldgen.pipeline.produce`) calls these on the base surface, the folded
positions and the expansion fields, and writes the dicts into ``manifest.json``'s ``metrics``:

- :func:`measure_material`: the fold measures of :func:`foldgen.analysis.metrics.fold_metrics`
  in the material frame (a curved base through its UVs, along the growth axis mapped into the
  UV chart), falling back to the direction-free measures and then to area and intersections
  when a spectrum cannot be read (``metrics_error`` says why);
- :func:`measure_world`: the world-frame wavelength and crest spacing of a flat base
  (:func:`foldgen.analysis.world.world_wavelength`), keys :data:`WORLD_KEYS`; on a curved base
  the band spectrum's peak in the world metric (and, with UVs, in the material one);
- :func:`mean_direction`: the one growth axis the measures are read along (None when the growth
  turns or is isotropic);
- :func:`vertex_area_ratio` and :func:`vertex_mean`: the per-vertex attributes written into the
  PLY files (area strain, mean edge growth).

A measurement that cannot be made is recorded as such (None values and a reason), never raised:
the variant's solve succeeded.
"""
from __future__ import annotations

import logging
from typing import Any

import numpy as np
import numpy.typing as npt

from foldgen.analysis.metrics import (area_gain, attainable_area_gain, dominant_axis,
                                      expected_area_gain, fold_metrics, held_edge_length,
                                      uv_growth_direction)
from foldgen.analysis.bands import band_wavelength
from foldgen.analysis.intersect import (created_intersecting_pairs, intersecting_pairs,
                                        new_curve_pairs)
from foldgen.analysis.world import world_wavelength
from foldgen.errors import FoldgenError
from foldgen.surface.topology import face_normals_and_areas, mesh_edges

__all__ = ["WORLD_KEYS", "is_planar", "measure_material", "measure_world", "mean_direction",
           "constrained_edge_length", "vertex_area_ratio", "vertex_mean"]

log = logging.getLogger("foldgen")

#: The world-frame entries :func:`measure_world` always returns (with
#: ``wavelength_world_reason``).
WORLD_KEYS = ("wavelength_world", "wavelength_world_error", "crest_spacing_world_p10",
              "crest_spacing_world_p50", "crest_spacing_world_p90", "crest_count_world")


def is_planar(vertices: npt.ArrayLike, rtol: float = 1e-6) -> bool:
    """Whether points lie in one plane.

    Parameters
    ----------
    vertices : (n, 3) float array
    rtol : float
        Largest smallest-to-largest singular value ratio of the centred points still planar.

    Returns
    -------
    bool
    """
    vertices = np.asarray(vertices)
    centred = vertices - vertices.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    return bool(sv[-1] <= rtol * max(sv[0], 1e-300))


def measure_material(base_vertices: np.ndarray, faces: np.ndarray, folded_vertices: np.ndarray,
                     direction: np.ndarray | None, wavelength: float,
                     edge_rest_length: np.ndarray, *, corner_uv: np.ndarray | None = None,
                     vertex_direction: np.ndarray | None = None,
                     vertex_anisotropy: np.ndarray | None = None,
                     vertex_regularity: np.ndarray | None = None,
                     edge_held_length: np.ndarray | None = None) -> dict:
    """The manifest's fold metrics, in the material frame.

    A flat base is measured in its own plane along ``direction``. A curved base is measured
    through its UVs, along the growth axis mapped into the UV chart
    (:func:`foldgen.analysis.metrics.uv_growth_direction`) when ``vertex_direction`` is given.
    A growth direction with no meaning in the measuring plane (circumferential on a torus,
    whose mean is ~0) still leaves the direction-free measures: they are tried next. When no
    spectrum can be read either, only the area gains and the self-intersection count remain.

    Parameters
    ----------
    base_vertices, folded_vertices : (n, 3) float arrays
    faces : (m, 3) int array
    direction : (3,) float array or None
        Growth axis of a flat base (:func:`mean_direction`); ignored on a curved base with
        ``vertex_direction``.
    wavelength : float
        The requested fold wavelength (``requested_wavelength``).
    edge_rest_length : (E,) float array
        Rest lengths in :func:`foldgen.surface.topology.mesh_edges` order.
    corner_uv : (m, 3, 2) or (n, 2) float array, optional
        UVs of the base, used when it is curved (a curved base without them is not measured).
    vertex_direction : (n, 3) float array, optional
        Growth direction per vertex (the expansion's).
    vertex_anisotropy : (n,) float array, optional
        Weight of each vertex's direction (1 unidirectional ... 0 isotropic).
    vertex_regularity : (n,) float array, optional
        Requested Λ per vertex; its median is ``requested_regularity``.
    edge_held_length : (E,) float array, optional
        Lengths the constraints hold edges to, NaN where free
        (:func:`foldgen.analysis.metrics.held_edge_length`): adds ``attainable_area_gain``
        (None without it, or when no edge is held).

    Returns
    -------
    dict
        JSON-ready: the entries of :func:`foldgen.analysis.metrics.fold_metrics`, plus
        ``metrics_error`` when the measure along ``direction`` failed; or, when no spectrum
        could be read, only ``area_gain``, ``expected_area_gain``, ``self_intersections`` and
        ``metrics_error``. Always with ``attainable_area_gain`` (the rest area with held
        edges at their held lengths), ``self_intersections_created`` (pairs crossing in the
        folded surface that did not cross at rest), ``self_intersections_new_curves`` (of all
        crossing pairs, those on crossing curves with no pair that crossed at rest:
        :func:`foldgen.analysis.intersect.new_curve_pairs`), ``self_intersection_curves_created``
        (how many such curves) and ``self_intersections_base`` (pairs crossing at rest; None
        when the folded surface has none, so nothing was subtracted).
    """
    planar = is_planar(base_vertices)
    uv = None if planar else corner_uv
    regularity = (float(np.median(vertex_regularity)) if vertex_regularity is not None
                  else None)
    error = None
    if uv is not None and vertex_direction is not None:
        try:
            direction = uv_growth_direction(base_vertices, faces, uv, vertex_direction,
                                            vertex_anisotropy)
        except (FoldgenError, ValueError) as exc:
            log.warning("metrics: no growth axis in the UV chart: %s", exc)
            direction = None
    # a curved surface without UVs has no height-field chart: straight to the band spectrum
    tries = (() if uv is None and not planar else
             (direction, None) if direction is not None else (None,))
    for d in tries:
        try:
            out = fold_metrics(base_vertices, faces, folded_vertices, expected_direction=d,
                               requested_wavelength=wavelength,
                               requested_regularity=regularity,
                               edge_rest_length=edge_rest_length, uv=uv,
                               count_intersections=False)
            if error is not None:
                out["metrics_error"] = error
            out["attainable_area_gain"] = _attainable(base_vertices, faces, edge_rest_length,
                                                      edge_held_length)
            return _with_created_pairs(out, base_vertices, folded_vertices, faces)
        except (FoldgenError, ValueError) as exc:
            # A spectrum that cannot be read (no fold band, a degenerate grid direction) is a
            # measurement that failed, not a variant that failed.
            log.warning("metrics: fold measurements%s skipped: %s",
                        " along the growth direction" if d is not None else "", exc)
            error = str(exc)
    out = {"area_gain": area_gain(base_vertices, folded_vertices, faces),
           "expected_area_gain": expected_area_gain(base_vertices, faces, edge_rest_length),
           "attainable_area_gain": _attainable(base_vertices, faces, edge_rest_length,
                                               edge_held_length),
           "metrics_error": error}
    if uv is None and not planar:
        # a curved mesh without UVs has no height-field chart: its Laplace–Beltrami band
        # spectrum gives the wavelength (analysis.bands; 1–8 s at 8k–31k vertices)
        lam = band_wavelength(base_vertices, faces, folded_vertices, wavelength)
        out.update(wavelength=lam, wavelength_method="band_spectrum",
                   requested_wavelength=wavelength,
                   wavelength_error=None if lam is None else lam / wavelength - 1.0)
        if lam is not None:
            out["metrics_error"] = None
    return _with_created_pairs(out, base_vertices, folded_vertices, faces)


def constrained_edge_length(faces: np.ndarray, folded_vertices: np.ndarray,
                            constraints: Any) -> np.ndarray | None:
    """:func:`foldgen.analysis.metrics.held_edge_length` of a solve's constraints (anything
    with ``fixed_mask`` and ``rigid_groups``, e.g. ``foldgen.solver.constraints.Constraints``);
    None without constraints.

    Parameters
    ----------
    faces : (m, 3) int array
    folded_vertices : (n, 3) float array
    constraints : Constraints or None

    Returns
    -------
    (E,) float64 or None
    """
    if constraints is None:
        return None
    return held_edge_length(faces, folded_vertices, getattr(constraints, "fixed_mask", None),
                            getattr(constraints, "rigid_groups", None))


def _attainable(base_vertices, faces, edge_rest_length, edge_held_length):
    if edge_held_length is None or not np.isfinite(edge_held_length).any():
        return None
    return attainable_area_gain(base_vertices, faces, edge_rest_length, edge_held_length)


def _with_created_pairs(out, base_vertices, folded_vertices, faces):
    # ``self_intersections`` counts every crossing a viewer sees; an input mesh that crosses
    # itself at rest (the teapot's lid, Suzanne's eyes) has crossings no solve made, so the
    # rest count and the pairs the solve created are reported beside it, and of those the
    # pairs on crossing curves of the solve's own (a curve the input had at rest slides onto
    # neighbouring faces as the surface moves: its new pairs are not the solve's). One search
    # of the folded surface gives them all; with none there, the rest is not searched.
    moved = intersecting_pairs(folded_vertices, faces)
    rest = intersecting_pairs(base_vertices, faces) if len(moved) else moved
    created, base = created_intersecting_pairs(base_vertices, folded_vertices, faces,
                                               moved=moved, rest=rest)
    new, curves = new_curve_pairs(moved, rest, faces)
    out.update(self_intersections=int(len(moved)),
               self_intersections_base=base if len(moved) else None,
               self_intersections_created=int(len(created)),
               self_intersections_new_curves=int(len(new)),
               self_intersection_curves_created=int(curves))
    return out


def measure_world(base_vertices: np.ndarray, faces: np.ndarray, folded_vertices: np.ndarray,
                  direction: np.ndarray | None, wavelength: float, *,
                  corner_uv: np.ndarray | None = None) -> dict:
    """World-frame λ beside the material-frame ``wavelength`` of :func:`measure_material`.

    Flat bases: the spectral peak along the growth direction of the heights placed at the
    folded vertices' projections on the base plane (radial without a direction), and the
    local crest spacing along it (p10/p50/p90, up-crossings of the mean height; None without
    a direction). Curved bases: the peak of the band spectrum in the world metric
    (:func:`foldgen.analysis.bands.band_wavelength`); with UVs also ``wavelength_bands``, the
    band spectrum's peak in the material frame, beside the UV chart's ``wavelength`` of
    :func:`measure_material`.

    Parameters
    ----------
    base_vertices, folded_vertices : (n, 3) float arrays
    faces : (m, 3) int array
    direction : (3,) float array or None
        Growth axis (:func:`mean_direction`).
    wavelength : float
        The requested wavelength, for ``wavelength_world_error``.
    corner_uv : array, optional
        The base's UVs (whether a curved base has a chart).

    Returns
    -------
    dict
        JSON-ready: every key of :data:`WORLD_KEYS` (None where not measured,
        ``crest_count_world`` 0), ``wavelength_world_reason`` (None when measured) and, on a
        curved base with UVs, ``wavelength_bands``.
    """
    out = dict.fromkeys(WORLD_KEYS)
    out["crest_count_world"] = 0
    if not is_planar(base_vertices):
        # A curved base, with or without UVs: its world frame is the band spectrum in the
        # metric the sheet's smoothed motion carries. With UVs the material λ came from the
        # UV chart's height field, which on an atlas of pieces (the paint-strokes nut) read
        # 0.097 m where the band spectrum reads 0.067 (λ 0.07 asked, session s25), so the
        # band spectrum's material reading is given beside it, one estimator in both frames.
        lam = band_wavelength(base_vertices, faces, folded_vertices, wavelength,
                              frame="world")
        out.update(wavelength_world=lam, wavelength_world_error=(
            None if lam is None else lam / wavelength - 1.0))
        out["wavelength_world_reason"] = (
            None if lam is not None else "curved base: no fold band in the world-frame band "
            "spectrum, or the smoothed motion folds over")
        if corner_uv is not None:
            out["wavelength_bands"] = band_wavelength(base_vertices, faces, folded_vertices,
                                                      wavelength, frame="base")
        return out
    try:
        w = world_wavelength(base_vertices, faces, folded_vertices, direction)
    except (FoldgenError, ValueError) as exc:
        log.warning("metrics: world-frame wavelength skipped: %s", exc)
        out["wavelength_world_reason"] = str(exc)
        return out
    lam = w["wavelength"]
    out.update(wavelength_world=lam,
               wavelength_world_error=(lam / wavelength - 1.0 if lam is not None and wavelength
                                       else None),
               crest_spacing_world_p10=w["crest_p10"], crest_spacing_world_p50=w["crest_median"],
               crest_spacing_world_p90=w["crest_p90"], crest_count_world=int(w["crest_count"]))
    out["wavelength_world_reason"] = (None if lam is not None else
                                      "no spectral peak in the world-frame heights")
    return out


def mean_direction(vertex_direction: np.ndarray, anisotropy: np.ndarray | None
                   ) -> np.ndarray | None:
    """Dominant growth axis of a direction field, sign-free (through the structure tensor).

    None when isotropic or when the growth turns (on an annulus, a wavelength read along an
    arbitrary axis gave 0.34 m for 0.06 m).

    Parameters
    ----------
    vertex_direction : (n, 3) float array
        Growth direction per vertex (zero where isotropic).
    anisotropy : (n,) float array or None
        Weight of each direction (1 unidirectional ... 0 isotropic); None weighs all alike.

    Returns
    -------
    (3,) float64 unit vector or None
        None when every direction is zero, the largest weight is at most 0.05, or the field
        has no dominant axis (:func:`foldgen.analysis.metrics.dominant_axis`).
    """
    d = np.asarray(vertex_direction, float)
    w = np.asarray(anisotropy, float) if anisotropy is not None else np.ones(len(d))
    if not np.any(d) or w.max() <= 0.05:
        return None
    return dominant_axis(d, w)


def vertex_area_ratio(faces: np.ndarray, positions: np.ndarray, edge_rest_length: np.ndarray
                      ) -> np.ndarray:
    """Per-vertex current / rest one-ring area ratio (1 = unstrained area).

    Parameters
    ----------
    faces : (m, 3) int array
    positions : (n, 3) float array
        Current (folded) positions.
    edge_rest_length : (E,) float array
        Rest lengths in :func:`foldgen.surface.topology.mesh_edges` order; rest triangles
        that violate the triangle inequality count as zero area (Heron).

    Returns
    -------
    (n,) float64 array
    """
    _, face_edges = mesh_edges(faces)
    l = edge_rest_length[face_edges]  # noqa: E741
    s = 0.5 * l.sum(1)
    rest = np.sqrt(np.clip(s * (s - l[:, 0]) * (s - l[:, 1]) * (s - l[:, 2]), 0, None))
    cur = face_normals_and_areas(positions, faces)[1]
    n = len(positions)
    acc_c = np.zeros(n)
    acc_r = np.zeros(n)
    for k in range(3):
        np.add.at(acc_c, faces[:, k], cur)
        np.add.at(acc_r, faces[:, k], rest)
    return acc_c / np.maximum(acc_r, 1e-300)


def vertex_mean(n: int, edges: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Mean of per-edge values over the edges at each vertex.

    Parameters
    ----------
    n : int
        Number of vertices.
    edges : (E, 2) int array
    values : (E,) float array

    Returns
    -------
    (n,) float64 array
        0 at vertices on no edge.
    """
    acc = np.bincount(edges.ravel(), weights=np.repeat(values, 2), minlength=n)
    cnt = np.bincount(edges.ravel(), minlength=n)
    return acc / np.maximum(cnt, 1)
