"""The committed docs cannot drift from the code that they describe."""
from pathlib import Path

from foldgen.recipe import keys_reference

ROOT = Path(__file__).resolve().parent.parent


def test_recipe_keys_page_is_generated_from_the_schema():
    committed = (ROOT / "docs" / "recipe-keys.md").read_text()
    assert committed.strip() == keys_reference(markdown=True).strip(), (
        "docs/recipe-keys.md is stale: regenerate it with `make keys`")


def _resolves(name: str) -> bool:
    """``foldgen.a.b.c``: the longest importable module prefix, then attributes."""
    import importlib

    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for part in parts[i:]:
                obj = getattr(obj, part)
        except AttributeError:
            return False
        return True
    return False


def test_every_name_and_path_the_readme_and_docs_use_still_works():
    """Moving code (issue #14) must not break what the docs tell people to import or open:
    backticked ``foldgen.x.y`` names and ``from foldgen.x import y`` lines resolve, and
    backticked repository paths exist."""
    import re

    dotted = re.compile(r"`(foldgen(?:\.[A-Za-z_]\w*)+)(?:\(\))?`")
    imports = re.compile(r"^\s*from (foldgen(?:\.\w+)*) import ([\w, ]+)$", re.M)
    paths = re.compile(r"`((?:foldgen|tests|benchmarks|scripts|recipes|docs)/[\w/.\-]+"
                       r"\.(?:py|md|toml|png))`")
    checked, broken = 0, []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = doc.read_text()
        names = [m.group(1) for m in dotted.finditer(text)]
        for m in imports.finditer(text):
            names += [f"{m.group(1)}.{n}" for n in re.split(r"[,\s]+", m.group(2)) if n]
        for name in names:
            checked += 1
            if not _resolves(name):
                broken.append(f"{doc.name}: {name}")
        for m in paths.finditer(text):
            checked += 1
            if not (ROOT / m.group(1)).exists():
                broken.append(f"{doc.name}: {m.group(1)} (no such file)")
    assert broken == [], "\n".join(broken)
    assert checked > 50, checked        # the patterns still find the docs' names
