"""Re-export: the recipe's value types moved to :mod:`foldgen.settings.types` (#14)."""
from foldgen.settings.types import *  # noqa: F401,F403
from foldgen.settings.types import (RECIPE_ERROR, Choice, Doc, PathKey, PathStr,  # noqa: F401
                                    auto_or, auto_or_bool, is_number, kind_of, problem,
                                    recipe_error, vector)
