"""The base of every settings table: strict, frozen, closed to unknown keys.

Cross-key rules (``exactly one of``, ``a < b``) are reported together with the per-key errors,
so one validation shows every problem of a table.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel, ConfigDict, ValidationError, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from foldgen.settings.types import RECIPE_ERROR


def _reinit(error: Mapping[str, Any]) -> InitErrorDetails:
    """Turn a reported error back into one that can be raised again, unchanged."""
    if error["type"] == RECIPE_ERROR:
        kind = PydanticCustomError(RECIPE_ERROR, "{msg}", error["ctx"])
        return InitErrorDetails(type=kind, loc=error["loc"], input=error["input"])
    details = InitErrorDetails(type=error["type"], loc=error["loc"], input=error["input"])
    if "ctx" in error:
        details["ctx"] = error["ctx"]
    return details


class Table(BaseModel):
    """A recipe table: strict, frozen, closed to unknown keys."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False,
                              validate_default=True)

    @classmethod
    def prepare_table(cls, data: dict) -> dict:
        """Fill keys whose default depends on other keys (raw TOML values in, out)."""
        return data

    @classmethod
    def table_problems(cls, data: dict) -> list[InitErrorDetails]:
        """Rules across keys, checked on the raw table (values may still be of a wrong type)."""
        return []

    @model_validator(mode="wrap")
    @classmethod
    def _validate_table(cls, data: Any, handler):
        if not isinstance(data, dict):
            return handler(data)
        data = cls.prepare_table(dict(data))
        extra = cls.table_problems(data)
        if not extra:
            return handler(data)
        errors: list[InitErrorDetails] = []
        try:
            handler(data)
        except ValidationError as exc:
            errors = [_reinit(e) for e in exc.errors()]
        raise ValidationError.from_exception_data(cls.__name__, errors + extra)


