"""The install-time warm-up (issue #15, "first run"): `foldgen warmup` compiles the demo's
kernels into the on-disk caches, and never fails an install."""
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from foldgen import cli
from foldgen.pipeline import warmup
from foldgen.recipe import load_recipe
from foldgen.render.preview import _sampler_for

ROOT = Path(__file__).resolve().parent.parent


def test_a_failed_warmup_is_reported_and_exits_0_unless_strict(monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise RuntimeError("no Mitsuba variant loads")

    monkeypatch.setattr(warmup, "warm_up", broken)
    assert cli.main(["warmup"]) == 0
    err = capsys.readouterr().err
    assert "warm-up failed (RuntimeError: no Mitsuba variant loads)" in err
    assert "`foldgen demo` will compile" in err
    assert cli.main(["warmup", "--strict"]) == 1
    assert warmup.main(["--strict"]) == 1


def test_a_successful_warmup_reports_its_time_and_cache(monkeypatch, capsys):
    monkeypatch.setattr(warmup, "warm_up", lambda: {"seconds": 1.25, "stages": {},
                                                    "numba_cache": "/x/__pycache__"})
    assert cli.main(["warmup", "--strict"]) == 0
    assert "done in 1.2 s (numba cache: /x/__pycache__)" in capsys.readouterr().out


def test_the_warmup_takes_the_demos_code_paths_at_a_smaller_size():
    """numba specialises on types and Dr.Jit keys its kernels on the traced code (the sampler
    and the film size among it): every key that picks a code path or one of those
    sizes must be the demo's; only the surface, the LOD and the frame count may shrink."""
    demo = load_recipe(warmup.demo_recipe()).model.model_dump()
    toy = load_recipe(warmup.demo_recipe(), list(warmup.WARMUP_SET)).model.model_dump()
    changed = {f"{table}.{key}" for table in demo if isinstance(demo[table], dict)
               for key in demo[table] if demo[table][key] != toy[table][key]}
    assert changed == {"surface.edge_length", "folds.wavelength", "folds.regularity",
                       "render.turntable_frames", "bake.lod_faces"}
    for table in ("expansion", "constraint", "collider", "seed"):
        assert demo.get(table) == toy.get(table), table
    assert _sampler_for(toy["render"]["spp"]) == _sampler_for(demo["render"]["spp"])
    assert toy["render"]["compare"] and toy["bake"]["enabled"] and toy["render"]["enabled"]
    assert toy["surface"]["edge_length"] == 2 * demo["surface"]["edge_length"]


def test_make_runs_the_warmup_in_the_install_step_and_goes_on_if_it_fails():
    text = (ROOT / "Makefile").read_text()
    stamp = re.search(r"^\$\(STAMP\):.*\n((?:\t.*\n)+)", text, re.M)
    assert stamp, "no $(STAMP) rule in the Makefile"
    lines = stamp.group(1).splitlines()
    warm = [i for i, line in enumerate(lines) if "foldgen warmup" in line]
    touch = [i for i, line in enumerate(lines) if "touch $(STAMP)" in line]
    assert warm and touch and warm[0] < touch[0], lines
    # After pip installed foldgen, and unable to stop the stamp from being written.
    assert any("-e '.[test]'" in line for line in lines[:warm[0]]), lines
    assert re.search(r"\|\|\s*(true|echo)", lines[warm[0]]), lines[warm[0]]


CHILD = r"""
import json, sys
from numba.core import event

compiled = []

class Compiles(event.Listener):
    def on_start(self, ev):
        py = ev.data["dispatcher"].py_func
        compiled.append(f"{py.__module__}.{py.__qualname__}")
    def on_end(self, ev):
        # numba's Listener requires both hooks; a compilation is counted when it starts
        return None

event.register("numba:compile", Compiles())
from foldgen import cli
status = cli.main(sys.argv[2:])
open(sys.argv[1], "w").write(json.dumps(compiled))
sys.exit(status)
"""


@pytest.mark.slow
def test_after_the_warmup_the_demo_compiles_no_numba_kernel(tmp_path):
    """On an empty numba cache: the warm-up compiles, then the demo loads every kernel."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    counts = {}
    for name, argv in (("warmup", ["-q", "warmup", "--strict"]),
                       ("demo", ["-q", "demo", "-o", str(tmp_path / "out")])):
        record = tmp_path / f"{name}.json"
        subprocess.run([sys.executable, "-c", CHILD, str(record), *argv], env=env, cwd=ROOT,
                       check=True, timeout=1800)
        counts[name] = json.loads(record.read_text())
    assert len(counts["warmup"]) > 20, counts["warmup"]     # it did compile the kernels
    assert counts["demo"] == [], counts["demo"]
