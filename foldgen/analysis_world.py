"""Old home of the world-frame wavelength: :mod:`foldgen.analysis.world` re-exported, with
:func:`project_onto_base` (now in :mod:`foldgen.analysis.closest`)."""
from foldgen.analysis.closest import project_onto_base
from foldgen.analysis.world import (_cotan_laplacian, crest_spacing,  # noqa: F401
                                    smoothed_world_positions, wavenumber_wavelength,
                                    world_wavelength)

__all__ = ["world_wavelength", "crest_spacing", "wavenumber_wavelength",
           "smoothed_world_positions", "project_onto_base"]
