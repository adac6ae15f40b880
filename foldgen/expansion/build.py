"""Expansion layers on a surface → per-edge growth and per-vertex fold parameters.

:func:`evaluate_expansion` is the expansion stage's one entry point (docs/architecture.md,
"Expansion result"). Each layer (docs/recipe-keys.md, ``[[expansion]]``) gives a stretch operator
per point, ``F_i`` with effective factors ``1 + w (s - 1)``, ``w = magnitude · mask``; layers
compose in order, ``F = F_k ··· F_1``. The operator is evaluated at K points along every
canonical edge (``integrate``) for the edges' growth and at the vertices for the fold direction,
anisotropy and preview factor. A selection ``mask`` is 0/1 per vertex, interpolated linearly
along edges, so edges leaving a selected region get half the growth at their far end.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ValidationError

from foldgen.errors import FieldError
from foldgen.expansion import tensor
from foldgen.expansion.directions import (face_uv_jacobians, make_direction,
                                          orthonormal_uv_frame, vertex_uv_jacobians)
from foldgen.expansion.fields import make_field
from foldgen.settings.errors import problem_lines
from foldgen.settings.expansion import ExpansionLayer, FoldSettings
from foldgen.expansion.integrate import integrate_edge_growth, sample_edges
from foldgen.surface.topology import vertex_normals as _vertex_normals

if TYPE_CHECKING:
    from foldgen.surface.mesh import Surface

SIDES = {"out": 1, "in": -1, "random": 0}
SELECTION_KEYS = ("group", "groups", "boundary", "box", "sphere", "halfspace", "image")


@dataclass(frozen=True, eq=False)
class ExpansionResult:
    """What the expansion stage hands to the solver.

    Attributes
    ----------
    edge_growth : (E,) float64
        Factor multiplying each canonical edge's base length (``mesh_edges`` order).
    vertex_stretch : (n, 3, 3) float64
        Composed stretch operator F at each vertex (acts on tangent vectors).
    vertex_direction : (n, 3) float64
        Unit tangent of largest growth (fold heights oscillate along it); the UV frame's u
        direction where the growth is isotropic.
    vertex_anisotropy : (n,) float64
        ``1 - s_min / s_max`` (0 for isotropic growth).
    vertex_wavelength, vertex_regularity : (n,) float64
        λ and Λ in metres.
    vertex_side : (n,) int8
        +1 (out, along the normal), -1 (in), 0 (random).
    vertex_factor : (n,) float64
        Largest tangent stretch ``s_max`` (for previews).
    side_bias : float
        ``folds.side_bias``, passed through for the solver.
    report : list of str
        Human-readable notes (fallback directions, sampling, spot placement, ...).
    """

    edge_growth: np.ndarray
    vertex_stretch: np.ndarray
    vertex_direction: np.ndarray
    vertex_anisotropy: np.ndarray
    vertex_wavelength: np.ndarray
    vertex_regularity: np.ndarray
    vertex_side: np.ndarray
    vertex_factor: np.ndarray
    side_bias: float = 0.02
    report: list = field(default_factory=list)


def _without_none(value):
    # TOML has no null: a None is an unset key (a flat dump may carry every key as None).
    if isinstance(value, dict):
        return {k: _without_none(v) for k, v in value.items() if v is not None}
    return value


def _complete(spec, model, where):
    """``spec`` (the settings ``model`` itself, or a table of its keys as a recipe gives them)
    as a dict with every top-level key, defaults filled, unset ones None; a table is checked
    by the recipe's own model (foldgen/settings/expansion.py), errors naming ``where``."""
    if not isinstance(spec, BaseModel):
        try:
            spec = model(**_without_none(dict(spec or {})))
        except ValidationError as exc:
            raise FieldError("; ".join(problem_lines(exc, where))) from None
    dump = spec.model_dump(mode="json", by_alias=True, exclude_none=True)
    return {**dict.fromkeys(type(spec).model_fields), **dump}


def _is_selection(spec):
    return (isinstance(spec, dict) and "type" not in spec
            and any(spec.get(k) not in (None, False) for k in SELECTION_KEYS))


def _select(surface, spec, where, base_dir):
    """Vertex selection via foldgen.surface.selections (imported late: a test seam)."""
    from foldgen.surface.selections import select_vertices

    # A schema dump carries every selection key, unset ones as None; the selector wants one.
    spec = {k: v for k, v in spec.items() if v is not None}
    return select_vertices(surface, spec, where=where, base_dir=base_dir)


class _Points:
    """Where a layer is evaluated: positions, uv, normals, Jacobians, footprints."""

    def __init__(self, positions, uv, normals, dpdu, dpdv, footprint, vertex_weights):
        self.positions, self.uv, self.normals = positions, uv, normals
        self.dpdu, self.dpdv, self.footprint = dpdu, dpdv, footprint
        self.vertex_weights = vertex_weights  # per-vertex values (n,) -> values here

    def field(self, f):
        return f.evaluate(self.positions, self.uv, self.footprint)


def _layer_operator(layer, index, magnitude, mask, direction, points):
    """F_i at the given points and the number of direction fallbacks where w != 0."""
    where = f"expansion[{index}]"
    try:
        w = points.field(magnitude)
    except FieldError as exc:
        raise FieldError(f"{where}.magnitude: {exc}") from exc
    if isinstance(mask, np.ndarray):
        w = w * points.vertex_weights(mask)
    elif mask is not None:
        try:
            w = w * points.field(mask)
        except FieldError as exc:
            raise FieldError(f"{where}.mask: {exc}") from exc
    try:
        d, fallback = direction.evaluate(points.positions, points.normals, points.uv,
                                           points.dpdu, points.dpdv)
    except FieldError as exc:
        raise FieldError(f"{where}.direction: {exc}") from exc
    kind = layer["type"]
    if kind == "isotropic":
        s = 1.0 + w * (float(layer["factor"]) - 1.0)
        factors = [s]
        F = tensor.isotropic_operator(s, points.normals)
    elif kind == "unidirectional":
        s = 1.0 + w * (float(layer["factor"]) - 1.0)
        factors = [s]
        F = tensor.unidirectional_operator(s, d)
    else:
        s1, s2 = (float(x) for x in layer["factors"])
        factors = [1.0 + w * (s1 - 1.0), 1.0 + w * (s2 - 1.0)]
        F = tensor.ellipse_operator(factors[0], factors[1], d, float(layer["angle"]),
                                    points.normals)
    label = where + (f" ({layer['name']})" if layer["name"] else "")
    bad = int(np.count_nonzero(~np.isfinite(F).all(axis=(1, 2)))) + int(
        np.count_nonzero(~np.isfinite(w)))
    if bad:
        raise FieldError(f"{label}: {bad} point(s) with NaN or infinite magnitude, mask or "
                         "stretch; expected finite values (check image maps and field keys)")
    low = min(float(np.min(s)) for s in factors)
    if low <= 0:
        count = sum(int(np.count_nonzero(s <= 0)) for s in factors)
        raise FieldError(f"{label}: effective factor 1 + w (s - 1) reaches {low:.4g} at {count} "
                         "point(s); expected > 0 (lower the magnitude or raise the factor)")
    # Only fallbacks where the layer acts are worth reporting.
    return F, int(np.count_nonzero(fallback & (w != 0)))


def _apply_layer(layer, i, surface, seed, base_dir, at_edges, at_vertices, edge_F, vertex_F,
                 report):
    """Compose layer i onto the edge-sample and vertex operators; returns both."""
    where = f"expansion[{i}]"

    def field_of(key):
        try:
            return make_field(layer[key], seed=seed, surface=surface, base_dir=base_dir)
        except FieldError as exc:
            raise FieldError(f"{where}.{key}: {exc}") from exc

    magnitude = field_of("magnitude")
    mask = None
    if layer["mask"] is not None:
        if _is_selection(layer["mask"]):
            mask = np.asarray(_select(surface, layer["mask"], f"{where}.mask", base_dir),
                              dtype=np.float64)
        else:
            mask = field_of("mask")
    try:
        direction = make_direction(layer["direction"], magnitude=magnitude, base_dir=base_dir)
    except FieldError as exc:
        raise FieldError(f"{where}.direction: {exc}") from exc
    for f in (magnitude, mask):
        for note in getattr(f, "notes", []):
            report.append(f"{where}: {note}")
    F, fallback_e = _layer_operator(layer, i, magnitude, mask, direction, at_edges)
    edge_F = np.matmul(F, edge_F)
    F, fallback_v = _layer_operator(layer, i, magnitude, mask, direction, at_vertices)
    vertex_F = np.matmul(F, vertex_F)
    if layer["type"] != "isotropic" and (fallback_e or fallback_v):
        report.append(f"{where}: direction {direction.kind} degenerate at {fallback_v} "
                      f"vertices and {fallback_e} edge samples; used the UV frame's u "
                      "direction there")
    return edge_F, vertex_F


def evaluate_expansion(surface: Surface, layers: Sequence[Any], folds: Any, *, seed: int,
                       normals: npt.ArrayLike | None = None,
                       base_dir: str | Path | None = None) -> ExpansionResult:
    """Evaluate expansion layers and fold parameters on a surface.

    Parameters
    ----------
    surface : Surface
        Uses ``vertices``, ``faces``, ``corner_uv``, ``vertex_uv`` (and ``vertex_groups``
        through selections).
    layers : list of dict
        ``[[expansion]]`` tables (keys type, factor, factors, angle, direction, magnitude, mask,
        samples, name); missing keys take their documented defaults.
    folds : dict
        ``[folds]`` table (wavelength, regularity, side, side_bias).
    seed : int
        The recipe's seed.
    normals : (n, 3) float, optional
        Oriented unit vertex normals; default area-weighted normals of the faces.
    base_dir : path, optional
        Folder that relative image paths are relative to.

    Returns
    -------
    ExpansionResult

    Raises
    ------
    FieldError
        Bad layer keys, NaN / infinite values (naming the layer), non-positive factors,
        non-positive wavelength.
    """
    vertices = np.asarray(surface.vertices, dtype=np.float64)
    faces = np.asarray(surface.faces, dtype=np.int64)
    corner_uv = None if surface.corner_uv is None else np.asarray(surface.corner_uv, np.float64)
    vertex_uv = None if surface.vertex_uv is None else np.asarray(surface.vertex_uv, np.float64)
    n = len(vertices)
    vn = _vertex_normals(vertices, faces) if normals is None else np.asarray(normals, np.float64)
    if vn.shape != (n, 3):
        raise FieldError(f"normals must have shape ({n}, 3), got {vn.shape}")
    layers = [_complete(layer, ExpansionLayer, f"expansion[{i}]")
              for i, layer in enumerate(layers)]
    folds = _complete(folds, FoldSettings, "folds")
    report = []

    k = max([int(layer["samples"]) for layer in layers], default=1)
    if len({int(layer["samples"]) for layer in layers}) > 1:
        report.append(f"expansion: layers ask for different samples per edge; all use {k}")
    face_dpdu, face_dpdv = face_uv_jacobians(vertices, faces, corner_uv)
    samples = sample_edges(vertices, faces, corner_uv, vn, face_dpdu, face_dpdv, k)
    vertex_dpdu, vertex_dpdv = vertex_uv_jacobians(vertices, faces, corner_uv)
    at_edges = _Points(samples.positions, samples.uv, samples.normals, samples.dpdu, samples.dpdv,
                       samples.footprint, samples.interpolate_vertex_values)
    at_vertices = _Points(vertices, vertex_uv, vn, vertex_dpdu, vertex_dpdv, None,
                          lambda values: np.asarray(values, dtype=np.float64))

    edge_F = np.broadcast_to(np.eye(3), (len(samples.positions), 3, 3)).copy()
    vertex_F = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    if corner_uv is None and layers:
        report.append("expansion: the surface has no UVs; the UV frame (uv_angle, fallbacks) is "
                      "the world axis least aligned with each normal")
    for i, layer in enumerate(layers):
        where = f"expansion[{i}]"
        try:
            edge_F, vertex_F = _apply_layer(layer, i, surface, seed, base_dir, at_edges,
                                            at_vertices, edge_F, vertex_F, report)
        except FieldError as exc:
            if str(exc).startswith(where):
                raise
            raise FieldError(f"{where}: {exc}") from exc

    # Without layers the growth is exactly 1 (normalising diagonal edges would round it).
    edge_growth = integrate_edge_growth(samples, edge_F) if layers else np.ones(len(samples.edges))
    t_u, _, _ = orthonormal_uv_frame(vertex_dpdu, vertex_dpdv, vn)
    s_max, s_min, d_max, isotropic = tensor.principal_stretches(vertex_F, vn, fallback=t_u)
    grown_isotropic = isotropic & (np.abs(s_max - 1.0) > 1e-12)
    if np.any(grown_isotropic) and not np.all(isotropic):
        report.append(f"expansion: growth is isotropic at {int(np.count_nonzero(grown_isotropic))}"
                      f" grown vertices of {n}; their fold direction is the UV frame's u direction")
    anisotropy = np.where(s_max > 0, 1.0 - s_min / np.where(s_max > 0, s_max, 1.0), 0.0)
    anisotropy = np.where(isotropic, 0.0, anisotropy)

    wavelength = _fold_field(folds, "wavelength", seed, surface, base_dir, at_vertices, positive=True)
    regularity = _fold_field(folds, "regularity", seed, surface, base_dir, at_vertices,
                             positive=False)
    if folds["side"] not in SIDES:
        raise FieldError(f"folds.side: expected one of {', '.join(SIDES)}, got {folds['side']!r}")
    side = np.full(n, SIDES[folds["side"]], dtype=np.int8)
    for name, arr in (("edge_growth", edge_growth), ("vertex_direction", d_max)):
        if not np.all(np.isfinite(arr)):
            raise FieldError(f"expansion: {name} has {int(np.count_nonzero(~np.isfinite(arr)))} "
                             "NaN or infinite value(s)")
    report.append(f"expansion: {len(layers)} layer(s), {len(samples.edges)} edges x {k} samples; "
                  f"edge growth {edge_growth.min():.4g}..{edge_growth.max():.4g}")
    return ExpansionResult(edge_growth=edge_growth, vertex_stretch=vertex_F,
                           vertex_direction=d_max, vertex_anisotropy=anisotropy,
                           vertex_wavelength=wavelength, vertex_regularity=regularity,
                           vertex_side=side, vertex_factor=s_max,
                           side_bias=float(folds["side_bias"]), report=report)


def _fold_field(folds, key, seed, surface, base_dir, points, positive):
    try:
        f = make_field(folds[key], seed=seed, surface=surface, base_dir=base_dir)
    except FieldError as exc:
        raise FieldError(f"folds.{key}: {exc}") from exc
    values = points.field(f)
    bad = ~np.isfinite(values) | ((values <= 0) if positive else (values < 0))
    if np.any(bad):
        expected = "> 0" if positive else ">= 0"
        raise FieldError(f"folds.{key}: {int(np.count_nonzero(bad))} vertices get a value that is "
                         f"NaN, infinite or not {expected} (min {np.nanmin(values):.4g})")
    return values
