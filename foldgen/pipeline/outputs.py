"""Output folders that never look complete when they are not, and the variant manifest.

A variant is built in a hidden temporary folder beside its final place and renamed into place
only when every stage succeeded, so an interrupted or failed run leaves no half-written folder
that looks finished (the temporary folder is removed on failure; a stale one from a killed run
is ignored and cleaned by the next run).
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from importlib import metadata
from pathlib import Path

import numpy as np

MANIFEST = "manifest.json"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
_PACKAGES = ("numpy", "scipy", "numba", "trimesh", "pydantic", "mitsuba", "drjit",
             "fast-simplification", "xatlas", "openexr", "pillow")


@contextlib.contextmanager
def staged_folder(final: Path, *, replace: bool = False):
    """Yield a temporary folder that becomes ``final`` when the block succeeds.

    Parameters
    ----------
    final : Path
        Where the folder should end up.
    replace : bool
        Replace an existing ``final`` (``--force``); otherwise an existing one is an error.
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    for stale in final.parent.glob(f".{final.name}.tmp-*"):
        # A killed run's leftovers; the pid in the name is gone or it is ours from before.
        shutil.rmtree(stale, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=final.parent))
    # mkdtemp makes it owner-only; once renamed it is an ordinary output folder that other
    # people (a review page, Dask workers of another user) read, so give it the usual mode.
    os.chmod(tmp, 0o777 & ~_umask())
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if final.exists():
        if not replace:
            shutil.rmtree(tmp, ignore_errors=True)
            raise FileExistsError(f"{final} appeared while this run was writing it")
        old = final.parent / f".{final.name}.old-{os.getpid()}"
        os.replace(final, old)
        os.replace(tmp, final)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, final)


def package_versions() -> dict:
    """Versions of foldgen's dependencies, for the manifest (reproducibility)."""
    out = {}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def write_json(path: Path, data: dict) -> None:
    """Write JSON atomically (temp file in the same folder, then rename)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp is owner-only; a manifest is for everyone
    with os.fdopen(fd, "w") as fh:
        json.dump(_jsonable(data), fh, indent=2, sort_keys=False)
        fh.write("\n")
    os.replace(tmp, path)


def list_files(folder: Path) -> list[str]:
    """Every file under ``folder`` as a sorted POSIX relative path."""
    folder = Path(folder)
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())
