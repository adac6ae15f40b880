"""Measurement: every number foldgen reports about a folded surface or a bake.

Modules, in the order a measure is built:

- :mod:`~foldgen.analysis.heightfield`: the displacement along the base normal, resampled on a
  square-pixel grid over the base's plane or UVs (:func:`height_field`, :class:`HeightField`);
- :mod:`~foldgen.analysis.spectrum`: its windowed power spectrum (:class:`FoldSpectrum`):
  dominant wavelength, ridge direction, spectral regularity;
- :mod:`~foldgen.analysis.coherence`: the ridge coherence length, from correlations along the
  ridges (:func:`ridge_coherence`);
- :mod:`~foldgen.analysis.metrics`: one-shot measures over meshes (:func:`dominant_wavelength`,
  :func:`area_gain`, :func:`residual`, ...) and :func:`fold_metrics`, the manifest's summary;
- :mod:`~foldgen.analysis.world`: the wavelength in the world (folded) frame, and the UV-free
  wavenumber estimator for curved bases;
- :mod:`~foldgen.analysis.bands`: the wavelength of a curved surface without UVs, the peak of
  its Laplace–Beltrami band spectrum;
- :mod:`~foldgen.analysis.intersect`: self-intersecting triangle pairs (all, and those a solve
  created);
- :mod:`~foldgen.analysis.closest`: closest points on triangle meshes;
- :mod:`~foldgen.analysis.variant`: what a variant's manifest reports (:func:`measure_material`,
  :func:`measure_world`, ...), called by the pipeline's solve stage;
- :mod:`~foldgen.analysis.fidelity`: how well a bake's LOD and maps reproduce the high-res
  surface. Not imported here: it casts rays with Mitsuba (``foldgen.mitsuba.cast``); import it
  as ``foldgen.analysis.fidelity``.

Imports go one way: this package reads ``foldgen.surface`` and ``foldgen.errors`` (and, in
``fidelity`` only, the Mitsuba ray caster, the GLB reader, texture sampling and the bake's
tangent frames); the pipeline imports it to measure, never the other way round. The old
module names (``foldgen.metrics``, ``foldgen.analysis_world``, ``foldgen.analysis_coherence``,
``foldgen._heightfield``, ``foldgen._intersect``, ``foldgen.bake.fidelity``) re-export these.

The names below are loaded on first use (``foldgen.analysis.fold_metrics`` imports only what it
needs), so importing the package, or one module of it, stays as light as that module.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# name -> the module of this package that defines it
_HOME = {
    "HeightField": "heightfield", "height_field": "heightfield",
    "FoldSpectrum": "spectrum",
    "RidgeCoherence": "coherence", "ridge_coherence": "coherence",
    "coherence_metrics": "coherence",
    "dominant_wavelength": "metrics", "ridge_direction": "metrics", "regularity": "metrics",
    "angle_difference": "metrics", "area_gain": "metrics", "expected_area_gain": "metrics",
    "attainable_area_gain": "metrics", "held_edge_length": "metrics",
    "residual": "metrics", "dominant_axis": "metrics", "uv_growth_direction": "metrics",
    "fold_metrics": "metrics",
    "self_intersections": "intersect", "intersecting_pairs": "intersect",
    "created_intersecting_pairs": "intersect",
    "closest_points_on_triangles": "closest", "closest_point_distances": "closest",
    "project_onto_base": "closest",
    "world_wavelength": "world", "crest_spacing": "world", "wavenumber_wavelength": "world",
    "smoothed_world_positions": "world", "world_metric": "world",
    "frame_positions": "world",
    "band_energy": "bands", "band_wavelength": "bands",
    "WORLD_KEYS": "variant", "is_planar": "variant", "measure_material": "variant",
    "measure_world": "variant", "mean_direction": "variant", "vertex_area_ratio": "variant",
    "constrained_edge_length": "variant",
    "vertex_mean": "variant",
}

__all__ = list(_HOME)

if TYPE_CHECKING:
    from foldgen.analysis.bands import band_energy, band_wavelength
    from foldgen.analysis.closest import (closest_point_distances, closest_points_on_triangles,
                                          project_onto_base)
    from foldgen.analysis.coherence import RidgeCoherence, coherence_metrics, ridge_coherence
    from foldgen.analysis.heightfield import HeightField, height_field
    from foldgen.analysis.intersect import (created_intersecting_pairs, intersecting_pairs,
                                            self_intersections)
    from foldgen.analysis.metrics import (angle_difference, area_gain,
                                          attainable_area_gain, dominant_axis,
                                          dominant_wavelength, expected_area_gain, fold_metrics,
                                          held_edge_length, regularity, residual,
                                          ridge_direction, uv_growth_direction)
    from foldgen.analysis.spectrum import FoldSpectrum
    from foldgen.analysis.variant import (WORLD_KEYS, constrained_edge_length, is_planar,
                                          mean_direction,
                                          measure_material, measure_world, vertex_area_ratio,
                                          vertex_mean)
    from foldgen.analysis.world import (crest_spacing, smoothed_world_positions,
                                        wavenumber_wavelength, world_metric, world_wavelength,
                                        frame_positions)


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'foldgen.analysis' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"foldgen.analysis.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))
