"""Settings validation errors as lines in the recipe's words, for stage cores.

The recipe loader has its own, richer report (foldgen/recipe/errors.py: every stray key with a
"did you mean"); a core handed a table directly (the Python API) uses these shorter lines.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import ValidationError


def problem_lines(exc: ValidationError, head: str) -> list[str]:
    """One line per error: ``head.key.path: message (received value)``.

    The union tags pydantic puts in error locations (model names, ``number``, validator
    names) are left out, so the path reads as the recipe's key path.
    """
    return [_line(error, head) for error in exc.errors()]


def _line(error: Mapping[str, Any], head: str) -> str:
    where = ".".join(str(part) for part in error["loc"]
                     if not str(part)[:1].isupper() and part != "number"
                     and not str(part).startswith("function-")
                     and part not in _TAGS)
    message = error["msg"]
    if error["type"] == "extra_forbidden":
        message = "unknown key; expected one of the keys `foldgen keys` lists for this table"
    elif error["type"] == "missing":
        message = "missing required key"
    if where:
        head = f"{head} {where}" if head == "scalar field" else f"{head}.{where}"
    if error["type"] == "missing":
        return f"{head}: {message}"
    return f"{head}: {message} (received {error['input']!r})"


# Tags of tagged unions (scalar field and collider kinds) as pydantic puts them in locations.
_TAGS = {"uniform", "gradient", "bands", "spots", "noise", "radial", "image", "stroke",
         "plane", "sphere", "box", "capsule", "torus", "mesh"}
