"""Output folders that never look complete when they are not, and the variant manifest.

A variant is built in a hidden temporary folder beside its final place and renamed into place
only when every stage succeeded, so an interrupted or failed run leaves no half-written folder
that looks finished (the temporary folder is removed on failure). A temporary belongs to the
holder of the folder's lock (:mod:`foldgen.pipeline.locks`); a stale one from a killed run is
removed only by a later holder of that lock, or by ``foldgen clean`` when nobody holds it.
"""
from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import tempfile
from importlib import metadata
from pathlib import Path

import numpy as np

log = logging.getLogger("foldgen")

MANIFEST = "manifest.json"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
_PACKAGES = ("numpy", "scipy", "numba", "trimesh", "pydantic", "mitsuba", "drjit",
             "fast-simplification", "xatlas", "openexr", "pillow")


def stale_temporaries(final: Path) -> list[Path]:
    """Temporaries (``.<name>.tmp-*``) and half-replaced old folders (``.<name>.old-*``) of
    ``final`` left beside it, whoever made them."""
    final = Path(final)
    return sorted(p for pattern in (f".{final.name}.tmp-*", f".{final.name}.old-*")
                  for p in final.parent.glob(pattern))


def remove_stale(final: Path) -> list[Path]:
    """Remove the leftovers of ``final``'s dead writers; the caller holds ``final``'s lock
    exclusively, so no live writer can own one, except on a file system whose locks do not
    work: a temporary whose owner file names a live process of this host is kept."""
    from foldgen.pipeline.locks import OWNER, describe, owner_alive, read_owner

    removed = []
    for stale in stale_temporaries(final):
        owner = read_owner(stale / OWNER)
        if owner_alive(owner):
            log.warning("%s: kept, its owner %s is alive (locks not working here?)",
                        stale, describe(owner))
            continue
        _rmtree(stale)
        removed.append(stale)
    return removed


def _rmtree(path: Path) -> None:
    shutil.rmtree(path, ignore_errors=True)


@contextlib.contextmanager
def staged_folder(final: Path, *, replace: bool = False, locked: bool = False):
    """Yield a temporary folder that becomes ``final`` when the block succeeds.

    Parameters
    ----------
    final : Path
        Where the folder should end up.
    replace : bool
        Replace an existing ``final`` (``--force``); otherwise an existing one is an error.
    locked : bool
        The caller holds ``final``'s lock exclusively: dead writers' leftovers beside it are
        removed first. Without it nothing but this call's own temporary is ever removed.
    """
    from foldgen.pipeline.locks import OWNER, owner_record

    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    if locked:
        remove_stale(final)
    tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=final.parent))
    # mkdtemp makes it owner-only; once renamed it is an ordinary output folder that other
    # people (a review page, Dask workers of another user) read, so give it the usual mode.
    os.chmod(tmp, 0o777 & ~_umask())
    try:
        (tmp / OWNER).write_text(json.dumps(owner_record()))   # who writes it (foldgen clean)
        yield tmp
        (tmp / OWNER).unlink(missing_ok=True)
    except BaseException:
        _rmtree(tmp)
        raise
    if final.exists():
        if not replace:
            _rmtree(tmp)
            raise FileExistsError(f"{final} appeared while this run was writing it")
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old-", dir=final.parent))
        os.replace(final, old / "x")
        os.replace(tmp, final)
        _rmtree(old)
    else:
        os.replace(tmp, final)


def package_versions() -> dict:
    """Versions of foldgen's dependencies, for the manifest (reproducibility)."""
    out: dict[str, str | None] = {}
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
