"""Old home of the bake fidelity measures: :mod:`foldgen.analysis.fidelity` re-exported, with
the GLB reader (:func:`foldgen.io.glb_read.read_glb`) and the closest-point distances
(:func:`foldgen.analysis.closest.closest_point_distances`)."""
from foldgen.analysis.closest import closest_point_distances
from foldgen.analysis.fidelity import (_displaced_soup, _sample,  # noqa: F401
                                       _surface_samples, barycentric_grid,
                                       displacement_fidelity, normal_fidelity,
                                       surface_fidelity)
from foldgen.io.glb_read import read_glb

__all__ = ["read_glb", "barycentric_grid", "displacement_fidelity", "normal_fidelity",
           "closest_point_distances", "surface_fidelity"]
