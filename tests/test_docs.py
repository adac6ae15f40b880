"""The committed docs cannot drift from the code that they describe."""
from pathlib import Path

from foldgen.recipe import keys_reference

ROOT = Path(__file__).resolve().parent.parent


def test_recipe_keys_page_is_generated_from_the_schema():
    committed = (ROOT / "docs" / "recipe-keys.md").read_text()
    assert committed.strip() == keys_reference(markdown=True).strip(), (
        "docs/recipe-keys.md is stale: regenerate it with `make keys`")
