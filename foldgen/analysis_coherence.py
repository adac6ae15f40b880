"""Old home of the ridge coherence length: :mod:`foldgen.analysis.coherence` re-exported."""
from foldgen.analysis.coherence import (INV_E, MIN_OVERLAP, RidgeCoherence,  # noqa: F401
                                        _band_passed, _correlation_fixed, _correlation_local,
                                        _interior, _lagged, _trim, coherence_metrics,
                                        ridge_coherence)

__all__ = ["RidgeCoherence", "ridge_coherence", "coherence_metrics"]
