"""Content-addressed stage outputs, so a stage whose inputs did not change is never redone.

Each stage's key is a hash of exactly what the stage receives (its input type in
:mod:`foldgen.pipeline.contracts`, input files by content) and of the key of the stage before
it. Its outputs live in ``<out>/<recipe>/.stages/<stage>/<key>/``,
written through a staged folder under the stage key's lock (:mod:`foldgen.pipeline.locks`); a
variant folder is then assembled from copies of them. Changing a render key therefore changes
the variant id and the render key, but not the solve key: the new variant re-renders and
re-uses the solve.

The cache is not trusted blindly: ``stage.json`` records every file's size, ``mtime_ns`` and
sha256; a stage is re-used only when every recorded file is there with its size and mtime
(:func:`check_stage`; ``foldgen verify`` compares the full hashes), otherwise it is re-run.
Cache files are made read-only, and a variant gets writable *copies* (reflinks where the file
system shares blocks), never links: editing a delivered map cannot change the cache.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
from pathlib import Path

import foldgen
from foldgen.errors import FoldgenError
from foldgen.pipeline.contracts import STAGE_ORDER  # noqa: F401  (re-export)

DONE = "stage.json"


def stage_dir(recipe_root: Path, stage: str, key: str) -> Path:
    return Path(recipe_root) / ".stages" / stage / key


class StageProblem(FoldgenError):
    """A cached stage that cannot be re-used; the message says why."""


def cached_stage(recipe_root: Path, stage: str, key: str) -> dict | None:
    """The stage's record when its outputs are complete and unchanged (cheap check), else None."""
    record, _ = check_stage(recipe_root, stage, key)
    return record


def check_stage(recipe_root: Path, stage: str, key: str, *, full: bool = False):
    """``(record, None)`` for a re-usable stage, ``(None, None)`` when there is none, and
    ``(None, problem)`` when there is one that fails verification (``problem``: what is wrong).

    The cheap check (on every re-use) compares each recorded file's size and ``mtime_ns`` (and
    the sha256 of a file whose mtime alone differs); ``full`` compares every sha256 and
    reports files that are not in the record.
    """
    folder = stage_dir(recipe_root, stage, key)
    problems = stage_problems(folder, key, full=full)
    if problems is None:
        return None, None
    if problems:
        return None, "; ".join(problems)
    return json.loads((folder / DONE).read_text()), None


def stage_problems(folder: Path, key: str | None = None, *, full: bool = False):
    """What is wrong with one stage folder (a list, empty when nothing), None when it has no
    ``stage.json`` at all (not a finished stage)."""
    folder = Path(folder)
    done = folder / DONE
    if not done.is_file():
        return None
    try:
        record = json.loads(done.read_text())
    except (OSError, ValueError) as exc:
        return [f"{DONE} unreadable ({type(exc).__name__}: {exc})"]
    files = record.get("files") if isinstance(record, dict) else None
    if not isinstance(files, dict):
        return [f"{DONE} lists no files (written by an older foldgen, or damaged)"]
    problems = []
    if key is not None and record.get("key") != key:
        problems.append(f"{DONE} is for key {record.get('key')!r}, not {key!r}")
    for rel, want in sorted(files.items()):
        path = folder / rel
        try:
            st = path.stat()
        except OSError:
            problems.append(f"{rel}: missing")
            continue
        if not path.is_file() or st.st_size != want.get("size"):
            problems.append(f"{rel}: size {st.st_size}, recorded {want.get('size')}")
        elif full and sha256(path) != want.get("sha256"):
            problems.append(f"{rel}: content differs from its recorded sha256")
        elif not full and st.st_mtime_ns != want.get("mtime_ns") \
                and sha256(path) != want.get("sha256"):
            # Another mtime alone (a copy that did not keep it) costs a hash, not a re-run.
            problems.append(f"{rel}: modified after the stage was written")
    if full:
        for rel in file_list(folder):
            if rel not in files and rel != DONE:
                problems.append(f"{rel}: not written by the stage")
    return problems


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def file_list(folder: Path) -> list[str]:
    """Every file under ``folder`` (sorted POSIX relative paths), owner files left out."""
    from foldgen.pipeline.locks import OWNER

    folder = Path(folder)
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")
                  if p.is_file() and p.name != OWNER)


def seal(folder: Path) -> dict:
    """Make every file of a finished stage read-only and return its file records
    (``{path: {size, mtime_ns, sha256}}``), ``stage.json`` left out."""
    records = {}
    for rel in file_list(folder):
        if rel == DONE:
            continue
        path = Path(folder) / rel
        os.chmod(path, stat.S_IMODE(path.stat().st_mode) & ~0o222)
        st = path.stat()
        records[rel] = {"size": st.st_size, "mtime_ns": st.st_mtime_ns, "sha256": sha256(path)}
    return records


def deliver_tree(source: Path, target: Path, files: dict) -> dict:
    """Copy the recorded ``files`` of stage folder ``source`` into ``target``, writable, with the
    usual permissions; returns ``{path: sha256}`` of what was delivered.

    Copies, not hard links: a link shares the file, so editing a delivered map edited the cache
    (and every later variant); a read-only link can still be ``chmod``-ed back. A copy is a
    reflink (no data copied) where the file system supports it (btrfs, XFS with reflinks),
    else a plain copy (cost measured in docs/architecture.md).
    """
    mode = 0o666 & ~_umask()
    out = {}
    for rel, want in sorted(files.items()):
        src, dest = Path(source) / rel, Path(target) / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        _copy(src, dest)
        os.chmod(dest, mode)
        if dest.stat().st_size != want["size"]:
            raise StageProblem(f"{src}: changed while it was copied")
        out[rel] = want["sha256"]
    return out


_FICLONE = 0x40049409          # linux/fs.h: share the source's blocks (copy on write)


def _copy(src: Path, dest: Path) -> None:
    with open(src, "rb") as fin, open(dest, "wb") as fout:
        try:
            import fcntl

            fcntl.ioctl(fout.fileno(), _FICLONE, fin.fileno())
        except (ImportError, OSError):
            shutil.copyfileobj(fin, fout, 1 << 20)
    shutil.copystat(src, dest)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
