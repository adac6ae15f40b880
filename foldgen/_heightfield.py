"""Old home of the height field: :mod:`foldgen.analysis.heightfield` re-exported.

The grid constants are read where the grid is built, in :mod:`foldgen.analysis.heightfield`:
patch them there, not here.
"""
from foldgen.analysis.heightfield import (FLAT_AREA_RATIO, MAX_GRID_PIXELS,  # noqa: F401
                                          SAMPLES_PER_EDGE, HeightField, _as_faces,
                                          _as_vertices, _check_injective, _grid_spacing,
                                          _plane_axes, _rasterise, _scaled_uv, height_field,
                                          uv_chart_maps)

__all__ = ["HeightField", "height_field", "MAX_GRID_PIXELS", "SAMPLES_PER_EDGE",
           "FLAT_AREA_RATIO"]
