"""Recipes: strict TOML, `extends`, `--set` overrides, variants and the generated key reference.

>>> recipe = load_recipe("recipes/tarp.toml", ["folds.wavelength=0.03"])   # doctest: +SKIP
>>> [v.id for v in expand_variants(recipe)]                                # doctest: +SKIP
"""
from foldgen.recipe.docs import keys_reference, schema_key_paths
from foldgen.recipe.load import Recipe, load_recipe
from foldgen.recipe.variants import Variant, expand_variants, variant_id

__all__ = ["load_recipe", "Recipe", "expand_variants", "Variant", "variant_id", "keys_reference",
           "schema_key_paths"]
