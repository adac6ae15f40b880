"""What the file readers say about a file they cannot read: never the file's own bytes.

A path in a recipe may name any file (``/etc/passwd`` as a "texture"), and parsers quote what
they choke on (numpy's ``could not convert string to float: 'root:x:0:0'``, a PNG library's
chunk names), so their messages are kept only when they cannot carry the file's content.
"""
from __future__ import annotations

import re
from pathlib import Path

__all__ = ["parser_reason", "texture_where"]

_QUOTES = re.compile(r"['\"`]|\\x")


def parser_reason(exc: Exception) -> str:
    """The exception's type, with its message when that is short plain ASCII without quotes.

    Parameters
    ----------
    exc : Exception
        What the parser raised.

    Returns
    -------
    str
        ``"ValueError: ..."`` or just ``"ValueError"``.
    """
    text = str(exc)
    if len(text) <= 120 and text.isascii() and not _QUOTES.search(text):
        return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return type(exc).__name__


def texture_where(path: str | Path, key: str | None = None) -> str:
    """How a message names an image: ``key = 'path'`` (a recipe key path) or ``texture path``."""
    return f"{key} = {str(path)!r}" if key else f"texture {path}"
