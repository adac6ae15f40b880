"""Old home of the self-intersection search: :mod:`foldgen.analysis.intersect` re-exported."""
from foldgen.analysis.intersect import (_triangles_intersect,  # noqa: F401
                                        intersecting_pairs, self_intersections)

__all__ = ["intersecting_pairs", "self_intersections"]
