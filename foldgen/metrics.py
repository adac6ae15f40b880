"""Fold measurements: the public names of :mod:`foldgen.analysis.metrics` under their old home.

The code lives in :mod:`foldgen.analysis` (height field, spectrum, metrics, coherence, world
frame, intersections, bake fidelity, per-variant measurement); this module keeps
``from foldgen import metrics`` and ``foldgen.metrics.<name>`` working, the same objects.
"""
from foldgen.analysis.heightfield import (FLAT_AREA_RATIO, MAX_GRID_PIXELS,  # noqa: F401
                                          SAMPLES_PER_EDGE, HeightField, _as_faces,
                                          _as_vertices, height_field)
from foldgen.analysis.intersect import intersecting_pairs, self_intersections
from foldgen.analysis.metrics import (MIN_DIRECTION_COHERENCE, _json,  # noqa: F401
                                      angle_difference, area_gain, dominant_axis,
                                      dominant_wavelength, expected_area_gain, fold_metrics,
                                      regularity, residual, ridge_direction,
                                      uv_growth_direction)
from foldgen.analysis.spectrum import (FoldSpectrum, _central_width, _detrend,  # noqa: F401
                                       _window)

__all__ = [
    "HeightField", "FoldSpectrum", "height_field", "dominant_wavelength", "ridge_direction",
    "regularity", "angle_difference", "area_gain", "expected_area_gain", "residual",
    "self_intersections", "intersecting_pairs", "fold_metrics",
]
