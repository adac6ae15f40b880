"""The smallest recipe that still runs every stage it enables, shared by the CLI, batch and
fault tests: a 0.3 m grid of 0.03 m edges, ×1.2 growth between pinned sides, 60 solver
iterations (unconverged is allowed: these tests are about files and processes, not folds)."""

SHEET = """[surface]
primitive = "grid"
size = [0.3, 0.3]
edge_length = 0.03
[[expansion]]
factor = 1.2
[[constraint]]
select = { groups = ["left", "right"] }
[solver]
allow_unconverged = true
max_iterations = 60
"""

NO_BAKE_NO_RENDER = """[bake]
enabled = false
[render]
enabled = false
"""


def tiny_recipe(name="tiny", *, seed=1, tail=NO_BAKE_NO_RENDER):
    """Recipe text: ``name``, ``seed`` (None: no seed line), the sheet, then ``tail``."""
    head = f'\nname = "{name}"\n' + (f"seed = {seed}\n" if seed is not None else "")
    return head + SHEET + tail
