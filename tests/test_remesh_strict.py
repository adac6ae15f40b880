"""``FOLDGEN_STRICT``: strict remeshing for a whole process, read in one place."""
import numpy as np
import pytest

from foldgen.errors import FoldgenError
from foldgen.remesh import RemeshParams, RemeshState, remesh, remesh_pass, strict_from_env
from foldgen.surface.primitives import grid
from foldgen.surface.topology import mesh_edges


def test_the_suite_runs_strict():
    # tests/conftest.py: on for every test unless the environment says otherwise.
    assert strict_from_env()


@pytest.mark.parametrize("value, expected", [("1", True), ("TRUE", True), (" yes ", True),
                                             ("on", True), ("", False), ("0", False),
                                             ("False", False), ("no", False), ("off", False)])
def test_switch_values(monkeypatch, value, expected):
    monkeypatch.setenv("FOLDGEN_STRICT", value)
    assert strict_from_env() is expected


def test_unset_is_off_and_a_typo_is_an_error(monkeypatch):
    monkeypatch.delenv("FOLDGEN_STRICT")
    assert strict_from_env() is False
    monkeypatch.setenv("FOLDGEN_STRICT", "strict")
    with pytest.raises(FoldgenError) as info:
        strict_from_env()
    assert str(info.value) == ("environment variable FOLDGEN_STRICT='strict' is not a switch; "
                               "expected one of 1, true, yes, on (on) or 0, false, no, off or "
                               "unset (off)")


@pytest.mark.parametrize("env, expected", [("1", True), ("0", False)])
def test_the_variable_overrides_strict_false(monkeypatch, env, expected):
    checked = []
    real = remesh.assert_invariants
    monkeypatch.setattr(remesh, "assert_invariants",
                        lambda new, old, where: checked.append(where) or real(new, old, where=where))
    monkeypatch.setenv("FOLDGEN_STRICT", env)
    surface = grid(0.25)
    e, _ = mesh_edges(surface.faces)
    v = surface.vertices
    state = RemeshState(v, surface.faces, np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1))
    out, stats = remesh_pass(state, np.full(state.n_vertices, 0.1),
                             RemeshParams(strict=False), strict=False)
    assert stats["splits"] > 0
    assert bool(checked) is expected
