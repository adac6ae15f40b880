"""One variant end to end: stages, staged output folders, manifest."""
from foldgen.pipeline.run import VariantResult, run_recipe, run_variant

__all__ = ["VariantResult", "run_recipe", "run_variant"]
