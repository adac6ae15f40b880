"""Content-addressed stage outputs, so a stage whose inputs did not change is never redone.

Each stage's key is a hash of the recipe sections it reads (input files by content) and of the
key of the stage before it. Its outputs live in ``<out>/<recipe>/.stages/<stage>/<key>/``,
written through a staged folder; a variant folder is then assembled from hard links to them.
Changing a render key therefore changes the variant id and the render key, but not the solve
key: the new variant re-renders and re-uses the solve.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import foldgen

# Recipe sections each stage reads (top-level keys of the resolved recipe).
STAGE_SECTIONS = {
    "solve": ("seed", "surface", "expansion", "folds", "constraint", "forces", "collider",
              "solver", "remesh"),
    "bake": ("bake",),
    "render": ("render",),
}
STAGE_ORDER = ("solve", "bake", "render")
DONE = "stage.json"


def stage_keys(content: dict) -> dict:
    """Key of every stage for one resolved recipe (``content``: files replaced by hashes)."""
    keys, upstream = {}, foldgen.__version__
    for stage in STAGE_ORDER:
        part = {k: content.get(k) for k in STAGE_SECTIONS[stage]}
        blob = json.dumps({"upstream": upstream, "stage": stage, "data": part},
                          sort_keys=True, separators=(",", ":"), default=str)
        upstream = hashlib.sha256(blob.encode()).hexdigest()[:16]
        keys[stage] = upstream
    return keys


def stage_dir(recipe_root: Path, stage: str, key: str) -> Path:
    return Path(recipe_root) / ".stages" / stage / key


def cached_stage(recipe_root: Path, stage: str, key: str) -> dict | None:
    """The stage's record when its outputs are complete, else None."""
    done = stage_dir(recipe_root, stage, key) / DONE
    if not done.is_file():
        return None
    return json.loads(done.read_text())


def link_tree(source: Path, target: Path) -> None:
    """Hard-link every file of ``source`` into ``target`` (copy where links are refused)."""
    for path in Path(source).rglob("*"):
        if not path.is_file() or path.name == DONE:
            continue
        dest = Path(target) / path.relative_to(source)
        dest.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.link(path, dest)
        except OSError:
            shutil.copy2(path, dest)
