"""One variant end to end: cached stages, staged output folders, manifest."""
from foldgen.pipeline.run import VariantResult, run_recipe, run_variant, variant_folder

__all__ = ["VariantResult", "run_recipe", "run_variant", "variant_folder"]
