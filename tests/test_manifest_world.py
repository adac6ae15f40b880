"""The manifest's world-frame λ, ridge coherence and solver method/history (issue #12).

One tiny run (tests/tiny_recipe.py: a 0.3 m grid of 0.03 m edges, 60 solver iterations)
through the real CLI; the rest are the produce-stage helpers and the per-variant measurement
(foldgen.analysis.variant) on their own.
"""
from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from tiny_recipe import tiny_recipe

from foldgen.analysis import variant
from foldgen.cli import main
from foldgen.pipeline import produce


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    base = tmp_path_factory.mktemp("manifest-world")
    recipe = base / "tiny.toml"
    recipe.write_text(tiny_recipe())
    assert main(["-q", "run", str(recipe), "-o", str(base / "out")]) == 0
    (path,) = (base / "out" / "tiny").glob("*/manifest.json")
    return json.loads(path.read_text())


def test_manifest_reports_lambda_in_both_frames(manifest):
    m = manifest["metrics"]
    assert m["frame"] == "base"                               # ``wavelength``: material frame
    for key in variant.WORLD_KEYS + ("wavelength_world_reason",):
        assert key in m, key
    if m["wavelength_world"] is not None:
        assert m["wavelength_world_reason"] is None
        assert m["wavelength_world_error"] == pytest.approx(
            m["wavelength_world"] / m["requested_wavelength"] - 1.0)
    if m["crest_count_world"]:
        assert m["crest_spacing_world_p10"] <= m["crest_spacing_world_p50"] \
            <= m["crest_spacing_world_p90"]
    assert "metrics_world" in manifest["timings"]


def test_manifest_reports_the_ridge_coherence_beside_the_old_regularity(manifest):
    m = manifest["metrics"]
    for key in ("regularity", "coherence_length", "regularity_saturated",        # kept
                "ridge_coherence_length", "ridge_coherence_saturated", "ridge_coherence_window",
                "ridge_coherence_at_window", "ridge_coherence_method",
                "requested_regularity", "ridge_coherence_over_regularity"):
        assert key in m, key
    assert m["requested_regularity"] == pytest.approx(0.05)     # folds.regularity default
    if m["ridge_coherence_length"] is not None:
        assert m["ridge_coherence_over_regularity"] == pytest.approx(
            m["ridge_coherence_length"] / 0.05)
        assert isinstance(m["ridge_coherence_saturated"], bool)


def test_manifest_solver_method_and_history(manifest):
    solver = manifest["solver"]
    assert solver["method"] == "fire"                          # the recipe sets none
    # self_contact "auto" (the default) records its decision and the reason
    assert isinstance(solver["self_contact"]["self_contact"], bool)
    assert solver["self_contact"]["reason"].startswith("auto: ")
    history = solver["history"]
    assert history and isinstance(history, list)
    for entry in history:
        assert set(produce.HISTORY_KEYS) <= set(entry)
        assert "curve" not in entry
        assert entry["phase"] in ("fold", "settle")
        assert isinstance(entry["converged"], bool)
        assert entry["iterations"] >= 0 and entry["seconds"] >= 0


# --------------------------------------------------------------------------- helpers
def _entry(**extra):
    return dict({"stage": 0, "level": 0, "vertices": 10, "phase": "fold",
                 "pressure_scale": 1.0, "iterations": np.int64(12),
                 "residual": np.float64(3e-4), "converged": np.bool_(True), "stalled": False,
                 "best_iteration": 11, "seconds": 0.123456789, "curve": [(0, 1.0)],
                 "repaired_triangles": 0}, **extra)


def test_solver_method_prefers_the_result_then_the_settings():
    from foldgen.settings import SolverSettings

    settings = SolverSettings(method="explicit")
    assert produce.solver_method(SimpleNamespace(method="lbfgs"), settings) == "lbfgs"
    assert produce.solver_method(SimpleNamespace(), settings) == "explicit"
    assert produce.solver_method(SimpleNamespace(method=None), SolverSettings()) == "fire"


def test_solver_history_is_compact_json_and_keeps_a_method_when_present():
    result = SimpleNamespace(history=[_entry(), _entry(stage=1, phase="settle",
                                                       method="lbfgs")])
    out = produce.solver_history(result)
    json.dumps(out, allow_nan=False)
    assert out[0] == {"stage": 0, "level": 0, "phase": "fold", "iterations": 12,
                      "residual": 3e-4, "converged": True, "seconds": 0.123457}
    assert type(out[0]["iterations"]) is int and type(out[0]["converged"]) is bool
    assert out[1]["method"] == "lbfgs" and out[1]["phase"] == "settle"
    assert produce.solver_history(SimpleNamespace(history=[{"stage": 2}])) == [
        {"stage": 2, "level": None, "phase": None, "iterations": None, "residual": None,
         "converged": None, "seconds": None}]
    assert produce.solver_history(SimpleNamespace()) == []
    nan = produce.solver_history(SimpleNamespace(history=[_entry(residual=math.nan)]))
    assert nan[0]["residual"] is None


def _sheet(n=40, size=1.0):
    x, y = np.meshgrid(np.linspace(-size / 2, size / 2, n + 1),
                       np.linspace(-size / 2, size / 2, n + 1))
    v = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n)))
    a = j * (n + 1) + i
    f = np.concatenate([np.stack([a, a + 1, a + n + 2], 1),
                        np.stack([a, a + n + 2, a + n + 1], 1)])
    return v, f


def test_world_wavelength_of_a_flat_base_reads_the_slid_crests():
    v, f = _sheet(80)
    lam = 0.1
    folded = v.copy()
    folded[:, 2] = 0.01 * np.cos(2 * np.pi * v[:, 0] / lam)
    folded[:, 0] *= 1.2                       # the sheet stretched 20 % in its plane
    out = variant.measure_world(v, f, folded, np.array([1.0, 0.0, 0.0]), lam)
    json.dumps(out, allow_nan=False)
    assert out["wavelength_world"] == pytest.approx(1.2 * lam, rel=0.03)
    assert out["wavelength_world_error"] == pytest.approx(0.2, abs=0.03)
    assert out["crest_spacing_world_p50"] == pytest.approx(1.2 * lam, rel=0.03)
    assert out["crest_count_world"] > 0 and out["wavelength_world_reason"] is None
    radial = variant.measure_world(v, f, folded, None, lam)     # no direction: no crests
    assert radial["wavelength_world"] == pytest.approx(1.2 * lam, rel=0.05)
    assert radial["crest_spacing_world_p50"] is None and radial["crest_count_world"] == 0


def test_world_wavelength_of_a_curved_base_is_null_with_its_reason():
    v, f = _sheet(20)
    v[:, 2] = 0.5 * v[:, 0] ** 2                        # a curved base
    out = variant.measure_world(v, f, v + 0.01, np.array([1.0, 0.0, 0.0]), 0.1)
    assert all(out[k] is None for k in variant.WORLD_KEYS if k != "crest_count_world")
    assert "curved base" in out["wavelength_world_reason"]
