"""Static types: mypy is clean on foldgen/, and the core packages' public functions are annotated.

mypy runs as `make test` installs it (the test extra, pinned in requirements.lock), in a
subprocess from the repository root so that pyproject.toml's [tool.mypy] applies; its
incremental cache (.mypy_cache) makes a rerun after a small change take seconds instead of
~20 s. The annotation count is scripts/annotations.py's (ast only, nothing imported).
"""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_SPEC = importlib.util.spec_from_file_location("foldgen_annotation_survey",
                                               ROOT / "scripts" / "annotations.py")
annotation_survey = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(annotation_survey)


@pytest.mark.skipif(importlib.util.find_spec("mypy") is None,
                    reason="mypy is not installed (it is in the test extra: "
                           "pip install -c requirements.lock -e '.[test]')")
def test_mypy_is_clean_on_foldgen():
    proc = subprocess.run([sys.executable, "-m", "mypy", "foldgen"], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, (f"mypy foldgen exited {proc.returncode}; expected 0 "
                                  f"(no errors):\n{proc.stdout}{proc.stderr}")


def test_every_public_function_of_the_core_packages_is_annotated():
    found = annotation_survey.survey()
    missing = [f"{rel}:{line}: {name} ({have}/{want} annotations)"
               for part in annotation_survey.CORE
               for rel, name, line, have, want in found.get(part, []) if have < want]
    assert not missing, ("public functions of the core packages without full annotations; "
                         "expected none:\n" + "\n".join(missing))
