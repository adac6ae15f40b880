"""Re-export: the scalar-field, direction and selection specs moved to
:mod:`foldgen.settings.fields` (#14)."""
from foldgen.settings.fields import *  # noqa: F401,F403
from foldgen.settings.table import Table, _reinit  # noqa: F401
