"""Re-export of :mod:`foldgen.mitsuba.mesh` and of the mesh check (moved in #14).

``check_mesh_arrays`` is :func:`foldgen.io.arrays.check_mesh`: vertices (n, 3) float64 and
faces (m, 3) int32, the project convention (it returned int64 faces before #14).
"""
from __future__ import annotations

from foldgen.io.arrays import check_mesh as check_mesh_arrays  # noqa: F401  (re-export: moved in #14)
from foldgen.mitsuba.mesh import VERTEX_COLOR_ATTRIBUTE, to_mitsuba_mesh  # noqa: F401  (re-export: moved in #14)

__all__ = ["VERTEX_COLOR_ATTRIBUTE", "check_mesh_arrays", "to_mitsuba_mesh"]
