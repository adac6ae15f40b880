"""Assets for the interop tests: the tarp and the scrunchie, run by this venv's foldgen.

The recipes run in a subprocess (the `foldgen` next to this Python), so Mitsuba never shares
a process with Blender's bundled libraries. Each recipe runs once per session.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

# Reduced where that keeps the folds: the tarp at the resolution of tests/test_bake_recipes.py's
# fast case; the scrunchie as the recipe is (its gathers need it), maps at 1024².
RECIPES = {
    "tarp": ["surface.edge_length=0.02", "folds.wavelength=0.16", "bake.lod_faces=500",
             "bake.resolution=1024"],
    "scrunchie": ["bake.lod_faces=2000", "bake.resolution=1024"],
}
COMMON = ['bake.formats=["ply","obj","glb","usd"]', "render.enabled=false",
          'bake.normal_maps=["opengl","directx"]']


@pytest.fixture(scope="session")
def interop_root(tmp_path_factory):
    return tmp_path_factory.mktemp("interop")


_cache = {}


def run_recipe(name, out):
    if name not in _cache:
        exe = Path(sys.executable).with_name("foldgen")
        args = [str(exe), "run", str(ROOT / "recipes" / f"{name}.toml"), "-o", str(out)]
        for item in RECIPES[name] + COMMON:
            args += ["--set", item]
        done = subprocess.run(args, capture_output=True, text=True, timeout=1800)
        assert done.returncode == 0, done.stderr[-3000:]
        folders = [p.parent for p in (out / name).glob("*/manifest.json")]
        assert len(folders) == 1, folders
        _cache[name] = folders[0]
    return _cache[name]


@pytest.fixture(scope="session", params=sorted(RECIPES))
def assets(request, interop_root):
    return request.param, run_recipe(request.param, interop_root)
