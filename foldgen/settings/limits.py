"""Resource limits checked before anything runs: the `[limits]` table."""
from __future__ import annotations


from pydantic import Field

from foldgen.settings.table import Table


class LimitSettings(Table):
    """`[limits]`: resource limits checked before anything runs (`foldgen validate` too)."""

    max_vertices: float = Field(1e6, ge=1, le=5e6, description="vertices of the solved "
                                "surface: base surface after file subdivision and fold "
                                "refinement (estimated from area / edge², λ / "
                                "remesh.edges_per_wavelength); about 8 KB of peak memory each; "
                                "at most the primitives' own guard, 5e6")
    max_texels: float = Field(67108864, ge=1, description="bake texels: "
                              "bake.resolution² × number of LODs (8192² by default)")
    max_render_samples: float = Field(1e10, ge=1, description="render samples: width × height "
                                      "× spp × turntable frames")
    max_variants: float = Field(1024, ge=1, description="variants of the [variants] product")
    max_image_pixels: float = Field(67108864, ge=1, le=268435456, description="width × height "
                                    "of each input image (read from its header before "
                                    "decoding)")


