"""The measurement package's layout (issue #14): one home, old names kept, imports one way."""
from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import foldgen.analysis as A

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "foldgen" / "analysis"

# old module -> names that must be the very same objects as in their new module
OLD_HOMES = {
    "foldgen.metrics": {
        "metrics": ("fold_metrics", "dominant_wavelength", "ridge_direction", "regularity",
                    "angle_difference", "area_gain", "expected_area_gain", "residual",
                    "dominant_axis", "uv_growth_direction", "MIN_DIRECTION_COHERENCE"),
        "intersect": ("self_intersections", "intersecting_pairs"),
        "heightfield": ("height_field", "HeightField", "MAX_GRID_PIXELS", "SAMPLES_PER_EDGE",
                        "FLAT_AREA_RATIO", "_as_vertices", "_as_faces"),
        "spectrum": ("FoldSpectrum", "_detrend")},
    "foldgen._heightfield": {
        "heightfield": ("HeightField", "height_field", "uv_chart_maps", "MAX_GRID_PIXELS")},
    "foldgen._intersect": {"intersect": ("intersecting_pairs", "self_intersections")},
    "foldgen.analysis_coherence": {
        "coherence": ("RidgeCoherence", "ridge_coherence", "coherence_metrics", "INV_E",
                      "MIN_OVERLAP")},
    "foldgen.analysis_world": {
        "world": ("world_wavelength", "crest_spacing", "wavenumber_wavelength",
                  "smoothed_world_positions"),
        "closest": ("project_onto_base",)},
}

# What a module of foldgen/analysis may import from foldgen (fidelity casts rays with Mitsuba
# and decodes the bake's maps in the bake's own tangent frames; nothing else reaches a stage
# package).
ALLOWED = ("foldgen.analysis", "foldgen.surface", "foldgen.errors")
ALLOWED_EXTRA = {"fidelity.py": ("foldgen.mitsuba", "foldgen.io.glb_read", "foldgen.textures")}


@pytest.mark.parametrize("old", sorted(OLD_HOMES))
def test_old_module_names_are_the_same_objects(old):
    a = importlib.import_module(old)
    for module, names in OLD_HOMES[old].items():
        b = importlib.import_module(f"foldgen.analysis.{module}")
        for name in names:
            assert getattr(a, name) is getattr(b, name), f"{old}.{name}"
    for name in a.__all__:
        assert hasattr(a, name), f"{old}.__all__ names {name}"


def test_old_homes_of_closest_points_and_the_glb_reader():
    from foldgen.analysis import closest, fidelity
    from foldgen.bake import fidelity as old
    from foldgen.io.glb_read import read_glb

    assert old.closest_point_distances is closest.closest_point_distances
    assert old.read_glb is read_glb and fidelity.read_glb is read_glb
    for name in ("displacement_fidelity", "normal_fidelity", "surface_fidelity",
                 "barycentric_grid", "_displaced_soup"):
        assert getattr(old, name) is getattr(fidelity, name), name


def test_package_names_resolve_to_their_modules():
    for name in A.__all__:
        value = getattr(A, name)
        home = importlib.import_module(f"foldgen.analysis.{A._HOME[name]}")
        assert getattr(home, name) is value, name
    assert set(A.__all__) <= set(dir(A))
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        A.nonsense  # noqa: B018


def test_per_variant_measures_are_public_and_documented():
    from foldgen.analysis import variant

    for name in variant.__all__:
        obj = getattr(variant, name)
        if callable(obj):
            assert obj.__doc__ and "Parameters" in obj.__doc__ and "Returns" in obj.__doc__, name


def _foldgen_imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        yield from (n for n in names if n == "foldgen" or n.startswith("foldgen."))


@pytest.mark.parametrize("path", sorted(PACKAGE.glob("*.py")), ids=lambda p: p.name)
def test_analysis_imports_only_downward(path):
    allowed = ALLOWED + ALLOWED_EXTRA.get(path.name, ())
    for module in _foldgen_imports(path):
        assert any(module == a or module.startswith(a + ".") for a in allowed), (
            f"{path.name} imports {module}")


def test_glb_reader_imports_only_file_format_modules():
    for module in _foldgen_imports(ROOT / "foldgen" / "io" / "glb_read.py"):
        assert module.startswith("foldgen.io."), module


def _packages_loaded_by(statement):
    code = (f"import sys; {statement}; "
            "print(sorted({m.split('.')[1] for m in sys.modules if m.startswith('foldgen.')}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout
    return set(ast.literal_eval(out.strip().splitlines()[-1]))


def test_importing_the_measures_loads_no_stage_package():
    """Beyond what ``import foldgen`` itself sets up (the LLVM library for drjit)."""
    extra = (_packages_loaded_by("import foldgen.analysis.variant, foldgen.metrics")
             - _packages_loaded_by("import foldgen"))
    for stage in ("bake", "render", "pipeline", "solver", "remesh", "expansion", "recipe",
                  "batch", "mitsuba"):
        assert stage not in extra, stage


def test_closest_point_kernel_broadcasts_and_survives_degenerate_triangles():
    from foldgen.analysis.closest import closest_points_on_triangles

    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    p = np.array([[0.2, 0.2, 0.5], [2, 0, 0], [-1, -1, 0], [0.6, 0.6, 0]])
    want = np.array([[0.2, 0.2, 0], [1, 0, 0], [0, 0, 0], [0.5, 0.5, 0]])
    np.testing.assert_allclose(closest_points_on_triangles(p, a, b, c), want, atol=1e-15)
    # (n, 1, 3) points against (n, k, 3) corners: k triangles per point
    tri = np.stack([a, b, c])[None, None].repeat(4, axis=0).repeat(2, axis=1)
    got = closest_points_on_triangles(p[:, None], tri[..., 0, :], tri[..., 1, :], tri[..., 2, :])
    assert got.shape == (4, 2, 3)
    np.testing.assert_allclose(got[:, 1], want, atol=1e-15)
    # a triangle collapsed to a segment, and to a point: a point of it, finite
    seg = closest_points_on_triangles(np.array([0.5, 1.0, 0]), a, b, 0.5 * (a + b))
    np.testing.assert_allclose(seg, [0.5, 0, 0], atol=1e-15)
    dot = closest_points_on_triangles(np.array([1.0, 1.0, 1.0]), a, a, a)
    np.testing.assert_array_equal(dot, a)
