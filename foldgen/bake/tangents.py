"""Re-export: the tangent frames moved to :mod:`foldgen.surface.tangents` (#14), below the bake,
the render and the analysis that all use them."""
from foldgen.surface.tangents import (decode_normals, encode_in_frames,  # noqa: F401
                                      pixel_frames, vertex_tangents)

__all__ = ["decode_normals", "encode_in_frames", "pixel_frames", "vertex_tangents"]
