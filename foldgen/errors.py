"""Errors that the command line turns into a clear message and exit status 2.

Every user-facing failure (bad recipe, bad mesh, missing file, diverging solve) raises a
subclass of :class:`FoldgenError`; anything else is a bug and keeps its traceback.
"""
from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from pathlib import Path


class FoldgenError(Exception):
    """A failure caused by the user's input; the CLI prints it and exits with status 2."""

    exit_status = 2
    # Set on the copy with_context makes, so an error gets the recipe and variant prefix once.
    _foldgen_context = False


class RecipeError(FoldgenError):
    """A recipe is invalid: unknown keys, wrong types, out-of-range values, missing files."""

    # Set by foldgen.recipe.errors.raise_problems (declared only: absent until set).
    problems: list[str]
    recipe: str


class MeshError(FoldgenError):
    """An input mesh is refused (non-manifold, NaN coordinates, ...)."""


class FieldError(FoldgenError):
    """An expansion field or texture cannot be evaluated (NaN in a map, bad image, ...)."""


class SolverError(FoldgenError):
    """The equilibrium search failed: divergence, NaN, or no convergence within the budget."""


class RenderError(FoldgenError):
    """A scene file is missing or broken, or no Mitsuba variant could be loaded."""


# What a file-system failure means for the user, and what was expected instead. Only these
# errnos are the user's environment (a full disk, a read-only or foreign folder, a file where a
# folder should be); any other OSError is a bug and keeps its traceback.
_OS_ERRNOS = {
    "ENOSPC": ("no space left on the device", "free space on the device (or another -o folder)"),
    "EDQUOT": ("disk quota exceeded", "free space within the quota (or another -o folder)"),
    "EROFS": ("read-only file system", "a writable output folder (-o)"),
    "EACCES": ("permission denied", "an output folder you can write (-o) and input files "
               "you can read"),
    "EPERM": ("operation not permitted", "an output folder you can write (-o)"),
    "ENOTDIR": ("a part of the path is a file, not a folder", "folders all along the path"),
    "EEXIST": ("a file is in the way", "a folder (or nothing) at that path"),
    "ENAMETOOLONG": ("file name too long", "shorter names"),
}


def os_error(exc: OSError, where: str | Path | None = None) -> FoldgenError | None:
    """The FoldgenError for an OSError caused by the user's environment, or None (a bug).

    The message names the path and what was expected, e.g. ``cannot write out/x/batch.json:
    no space left on the device; expected free space on the device (or another -o folder)``;
    ``where`` (a folder) stands in for the path when the error carries none (a failed write).
    """
    import errno as _errno

    for name, (what, expected) in _OS_ERRNOS.items():
        if getattr(_errno, name, None) == exc.errno:
            break
    else:
        return None
    verb = "access" if name == "EACCES" else "write"
    if exc.filename is not None:
        target = f"{verb} {exc.filename}"
    else:
        target = f"write in {where}" if where is not None else verb
    error = FoldgenError(f"cannot {target}: {what}; expected {expected}")
    error.__cause__ = exc
    return error


def with_context(exc: FoldgenError, prefix: str, files: Mapping[str, str | Path] | None = None,
                 base_dir: str | Path | None = None) -> FoldgenError:
    """A copy of ``exc`` (same class) whose message starts with ``prefix`` (``x.toml [variant
    abc]``) and, where it mentions one of ``files`` (key path → absolute path), with that key
    (``surface.file = 'm.obj'``, the path relative to ``base_dir`` where it lies inside it)."""
    import os

    message = str(exc)
    if getattr(exc, "_foldgen_context", False):
        return exc
    named = ""
    for key, path in sorted((files or {}).items(), key=lambda kv: -len(str(kv[1]))):
        if str(path) in message and f"{key} =" not in message:
            shown = str(path)
            if base_dir is not None:
                rel = os.path.relpath(path, base_dir)
                shown = rel if not rel.startswith("..") else shown
            named = f"{key} = {shown!r}: "
            break
    new = type(exc)(f"{prefix}: {named}{message}")
    new.__dict__.update(exc.__dict__)        # e.g. a RecipeError's problems
    new._foldgen_context = True
    new.__cause__ = exc
    return new


@contextlib.contextmanager
def run_context(display: str, variant_id: str | None = None,
                files: Mapping[str, str | Path] | None = None,
                base_dir: str | Path | None = None, where: str | Path | None = None
                ) -> Iterator[None]:
    """Re-raise FoldgenErrors (and the OSErrors of :func:`os_error`, ``where`` the folder
    being written) raised inside the block with the recipe file and variant id in front:
    ``recipes/x.toml [variant abc123]: ...``."""
    prefix = display + (f" [variant {variant_id}]" if variant_id else "")
    try:
        yield
    except FoldgenError as exc:
        if str(getattr(exc, "recipe", "")).startswith(display):
            raise                           # a recipe error: it names the file already
        raise with_context(exc, prefix, files, base_dir) from exc
    except OSError as exc:
        mapped = os_error(exc, where)
        if mapped is None:
            raise
        raise with_context(mapped, prefix, files, base_dir) from exc
