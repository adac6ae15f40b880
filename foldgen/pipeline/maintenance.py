"""``foldgen verify`` and ``foldgen clean``: check an output folder, remove what dead runs left.

* :func:`verify` re-hashes every stage folder against its ``stage.json`` and every variant
  folder against its manifest's checksums, and says what is wrong.
* :func:`remove_dead_temporaries` (also run at the start of every variant) removes the
  temporaries and lock files whose owner is dead: a folder's lock that can be taken at once has
  no live owner (:mod:`foldgen.pipeline.locks`); one that is held is left to its owner.
* :func:`clean` does that for every recipe of an output folder and, with ``stages=True``, also
  removes stage folders that no finished variant uses (and that no run holds).
"""
from __future__ import annotations

import json
import logging
import shutil
import sys
from pathlib import Path

from foldgen.errors import FoldgenError
from foldgen.pipeline import cache, locks, outputs

log = logging.getLogger("foldgen")


def _final_name(temp: Path) -> str:
    name = temp.name[1:]
    for marker in (".tmp-", ".old-"):
        if marker in name:
            return name.rsplit(marker, 1)[0]
    return name


def _temporaries(recipe_root: Path) -> list[Path]:
    root = Path(recipe_root)
    found = []
    for parent in [root, *sorted((root / ".stages").glob("*"))]:
        if parent.is_dir() and not parent.is_symlink():
            found += [p for pattern in (".*.tmp-*", ".*.old-*") for p in parent.glob(pattern)]
    return sorted(set(found))


def _lock_files(recipe_root: Path) -> list[Path]:
    root = Path(recipe_root)
    return sorted(list(root.glob(".*.lock")) + list(root.glob(".stages/*/.*.lock")))


def remove_dead_temporaries(recipe_root: Path, report=None) -> list[Path]:
    """Remove temporaries (and lock files) of ``recipe_root`` whose owner is dead; never waits.

    ``report(path, removed, why)`` is called for each temporary found.
    """
    removed = []
    done = set()
    for temp in _temporaries(recipe_root):
        final = temp.parent / _final_name(temp)
        if final in done:
            continue
        lock = locks.FolderLock(temp.parent / f".{final.name}.lock")
        if not lock.acquire(blocking=False):
            if report:
                report(temp, False, f"its owner is running: "
                       f"{locks.describe(locks.read_owner(lock.path))}")
            continue
        try:
            before = set(outputs.stale_temporaries(final))
            gone = outputs.remove_stale(final)
            for path in sorted(before):
                if report:
                    owner = locks.read_owner(path / locks.OWNER)
                    report(path, path in gone,
                           f"owner dead: {locks.describe(owner)}" if path in gone
                           else f"its owner is alive: {locks.describe(owner)}")
            removed += gone
            done.add(final)
        finally:
            lock.release(remove=True)
    for path in _lock_files(recipe_root):
        lock = locks.FolderLock(path)
        if lock.acquire(blocking=False):
            lock.release(remove=True)
    return removed


def recipe_roots(out_root: Path, names=()) -> list[Path]:
    out_root = Path(out_root)
    if names:
        return [out_root / n for n in names]
    if not out_root.is_dir():
        return []
    return sorted(p for p in out_root.iterdir()
                  if p.is_dir() and not p.name.startswith(".") and not p.is_symlink())


def _variant_folders(recipe_root: Path) -> list[Path]:
    return sorted(p for p in Path(recipe_root).iterdir()
                  if p.is_dir() and not p.name.startswith(".") and p.name != "logs"
                  and not p.is_symlink())


def _stage_folders(recipe_root: Path) -> list[tuple[str, str, Path]]:
    out = []
    for stage in cache.STAGE_ORDER:
        base = Path(recipe_root) / ".stages" / stage
        if base.is_dir():
            out += [(stage, p.name, p) for p in sorted(base.iterdir())
                    if p.is_dir() and not p.name.startswith(".")]
    return out


def verify(out_root: Path, names=()) -> tuple[list[str], dict]:
    """Full check of every stage and variant folder; returns (problems, counts)."""
    problems, counts = [], {"stages": 0, "variants": 0}
    for root in recipe_roots(out_root, names):
        if not root.is_dir():
            problems.append(f"{root}: no such recipe output")
            continue
        for stage, key, folder in _stage_folders(root):
            counts["stages"] += 1
            found = cache.stage_problems(folder, key, full=True)
            if found is None:
                problems.append(f"{folder}: no {cache.DONE} (not a finished stage)")
            problems += [f"{folder}: {p}" for p in found or []]
        for folder in _variant_folders(root):
            counts["variants"] += 1
            problems += [f"{folder}: {p}" for p in variant_problems(folder)]
    return problems, counts


def variant_problems(folder: Path) -> list[str]:
    """What is wrong with one variant folder, compared with its manifest."""
    path = Path(folder) / outputs.MANIFEST
    try:
        manifest = json.loads(path.read_text())
        files = list(manifest["files"])
    except FileNotFoundError:
        return [f"no {outputs.MANIFEST} (not a finished variant)"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return [f"{outputs.MANIFEST} unreadable ({type(exc).__name__}: {exc})"]
    checksums = manifest.get("checksums") or {}
    problems = []
    for rel in files:
        if rel == outputs.MANIFEST:
            continue
        target = Path(folder) / rel
        if not target.is_file():
            problems.append(f"{rel}: missing")
        elif rel in checksums and cache.sha256(target) != checksums[rel]:
            problems.append(f"{rel}: content differs from the delivered file")
    return problems


def clean(out_root: Path, *, stages: bool = False, report=None) -> list[Path]:
    """Remove dead runs' temporaries (and, with ``stages``, unreferenced stage folders)."""
    removed = []
    for root in recipe_roots(out_root):
        removed += remove_dead_temporaries(root, report)
        if stages:
            removed += _remove_unreferenced(root, report)
    return removed


def _remove_unreferenced(root: Path, report=None) -> list[Path]:
    used = set()
    for folder in _variant_folders(root):
        try:
            keys = json.loads((folder / outputs.MANIFEST).read_text()).get("stage_keys") or {}
        except (OSError, ValueError):
            continue
        used |= {(stage, key) for stage, key in keys.items()}
    removed = []
    for stage, key, folder in _stage_folders(root):
        if (stage, key) in used:
            continue
        lock = locks.FolderLock(locks.stage_lock_path(root, stage, key))
        if not lock.acquire(blocking=False):
            if report:
                report(folder, False, "in use by a running variant")
            continue
        try:
            shutil.rmtree(folder)
            removed.append(folder)
            if report:
                report(folder, True, "no finished variant uses it")
        finally:
            lock.release(remove=True)
    return removed


def cmd_verify(args) -> int:
    """``foldgen verify [-o out] [recipe ...]``: exit 2 when anything is wrong."""
    if not Path(args.out).is_dir():
        raise FoldgenError(f"-o {args.out}: no such output folder")
    names = [_recipe_name(r) for r in args.recipes]
    problems, counts = verify(Path(args.out), names)
    for line in problems:
        print(line)
    summary = f"{counts['stages']} stage folders, {counts['variants']} variant folders checked"
    if problems:
        print(f"foldgen verify: {len(problems)} problem{'s' if len(problems) != 1 else ''} "
              f"({summary})", file=sys.stderr)
        return 2
    print(f"ok: {summary}")
    return 0


def cmd_clean(args) -> int:
    """``foldgen clean [-o out] [--stages]``."""
    def report(path, removed, why):
        print(f"{'removed' if removed else 'kept'} {path} ({why})")

    removed = clean(Path(args.out), stages=args.stages, report=report)
    print(f"{len(removed)} removed")
    return 0


def _recipe_name(arg: str) -> str:
    """A recipe name, or the name inside a recipe file."""
    path = Path(arg)
    if path.suffix == ".toml" and path.is_file():
        from foldgen.recipe import load_recipe

        return load_recipe(path).name
    return str(arg)
