"""Edge integration and evaluate_expansion on small stand-in surfaces."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image

from foldgen.errors import FieldError
from foldgen.expansion import build
from foldgen.expansion.build import evaluate_expansion
from foldgen.expansion.directions import face_uv_jacobians
from foldgen.expansion.integrate import gauss_legendre_01, integrate_edge_growth, sample_edges
from foldgen.settings.expansion import ExpansionLayer, FoldSettings
from foldgen.surface.topology import mesh_edges, vertex_normals


def grid_surface(nx, ny, size=(1.0, 1.0)):
    """Stand-in Surface: grid in z = 0 centred at the origin, uv = (x/w + .5, y/h + .5)."""
    s, t = np.linspace(0, 1, nx + 1), np.linspace(0, 1, ny + 1)
    ss, tt = np.meshgrid(s, t, indexing="ij")
    v = np.column_stack([(ss.ravel() - 0.5) * size[0], (tt.ravel() - 0.5) * size[1],
                         np.zeros(ss.size)])
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    f = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])]).astype(np.int32)
    uv = np.column_stack([ss.ravel(), tt.ravel()])
    groups = {"left": np.isclose(ss.ravel(), 0)}
    return SimpleNamespace(vertices=v, faces=f, corner_uv=uv[f], vertex_uv=uv,
                           vertex_groups=groups, vertex_attributes={}, name="grid")


def edge_kinds(surface):
    edges, _ = mesh_edges(surface.faces)
    e = surface.vertices[edges[:, 1]] - surface.vertices[edges[:, 0]]
    along_x = np.abs(e[:, 1]) < 1e-12
    along_y = np.abs(e[:, 0]) < 1e-12
    return edges, e, along_x, along_y


# --- integration -------------------------------------------------------------------------

def test_gauss_legendre_on_unit_interval():
    for k in (1, 2, 3, 5):
        t, w = gauss_legendre_01(k)
        assert abs(w.sum() - 1) < 1e-15
        for deg in range(2 * k):
            assert abs(w @ t**deg - 1.0 / (deg + 1)) < 1e-14


def test_samples_use_the_face_corner_uvs_across_a_seam():
    # Two triangles; the second uses u + 1 at its corners (a seam through vertex ids).
    v = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    f = np.array([[0, 1, 2], [0, 2, 3]])
    cuv = np.array([[[0, 0], [1, 0], [1, 1]], [[10, 0], [11, 1], [10, 1]]], float)
    du, dv = face_uv_jacobians(v, f, cuv)
    s = sample_edges(v, f, cuv, vertex_normals(v, f), du, dv, 3)
    edges, _ = mesh_edges(f)
    for e, (a, b) in enumerate(edges):
        uv = s.uv[3 * e:3 * e + 3]
        if {a, b} == {2, 3} or {a, b} == {0, 3}:  # edges only in face 1
            assert np.all(uv[:, 0] >= 10)
        else:
            assert np.all(uv[:, 0] <= 1)
    np.testing.assert_allclose(s.positions[3 * 1:3 * 2].mean(axis=0),
                               v[edges[1]].mean(axis=0), atol=1e-15)


def test_linear_factor_along_x_integrates_exactly():
    # magnitude ramps linearly in x from 0 (x = -0.5) to 1 (x = 0.5): s(x) = 1 + w(x) (s - 1);
    # an x edge from x0 to x1 grows by the mean of s over it = s at its midpoint.
    surf = grid_surface(7, 3)
    layer = {"factor": 1.8, "magnitude": {"type": "gradient", "start": [-0.5, 0, 0],
                                          "end": [0.5, 0, 0]}, "samples": 2}
    res = evaluate_expansion(surf, [layer], {}, seed=0)
    edges, e, along_x, along_y = edge_kinds(surf)
    mid = surf.vertices[edges].mean(axis=1)[:, 0]
    np.testing.assert_allclose(res.edge_growth[along_x], 1 + 0.8 * (mid[along_x] + 0.5),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.edge_growth[along_y], 1.0, atol=1e-12)
    # The same through integrate_edge_growth directly, with an operator built by hand.
    verts, faces = surf.vertices, surf.faces
    du, dv = face_uv_jacobians(verts, faces, surf.corner_uv)
    s = sample_edges(verts, faces, surf.corner_uv, vertex_normals(verts, faces), du, dv, 1)
    F = np.tile(np.eye(3), (len(s.positions), 1, 1))
    F[:, 0, 0] = 1 + 0.8 * (s.positions[:, 0] + 0.5)
    np.testing.assert_allclose(integrate_edge_growth(s, F)[along_x],
                               1 + 0.8 * (mid[along_x] + 0.5), atol=1e-12)


def test_diagonal_edges_converge_with_samples():
    surf = grid_surface(4, 4)
    layer = {"factor": 2.5, "magnitude": {"type": "gradient", "start": [-0.5, 0, 0],
                                          "end": [0.5, 0, 0]}}
    edges, e, along_x, along_y = edge_kinds(surf)
    diag = ~(along_x | along_y)
    x0 = surf.vertices[edges[diag, 0], 0]
    x1 = surf.vertices[edges[diag, 1], 0]
    # exact: mean over t of sqrt(s(x(t))^2 cos^2 + sin^2) at 45 degrees
    tt = (np.arange(20000) + 0.5) / 20000
    xs = x0[:, None] + (x1 - x0)[:, None] * tt
    exact = np.sqrt(0.5 * (1 + 1.5 * (xs + 0.5)) ** 2 + 0.5).mean(axis=1)
    errors = [np.abs(evaluate_expansion(surf, [{**layer, "samples": k}], {}, seed=0)
                     .edge_growth[diag] - exact).max() for k in (1, 2, 4)]
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-6


# --- evaluate_expansion --------------------------------------------------------------------

def test_two_unidirectional_layers_compose():
    surf = grid_surface(5, 5)
    res = evaluate_expansion(surf, [{"factor": 1.2}, {"factor": 1.25, "name": "second"}], {},
                             seed=0)
    edges, e, along_x, along_y = edge_kinds(surf)
    diag = ~(along_x | along_y)
    np.testing.assert_allclose(res.edge_growth[along_x], 1.5, rtol=1e-14)
    np.testing.assert_allclose(res.edge_growth[along_y], 1.0, rtol=1e-14)
    np.testing.assert_allclose(res.edge_growth[diag], np.sqrt(0.5 * 1.5**2 + 0.5), rtol=1e-14)
    np.testing.assert_allclose(res.vertex_factor, 1.5, rtol=1e-14)
    np.testing.assert_allclose(np.abs(res.vertex_direction[:, 0]), 1.0, rtol=1e-14)
    np.testing.assert_allclose(res.vertex_anisotropy, 1 - 1 / 1.5, rtol=1e-13)
    np.testing.assert_allclose(res.vertex_stretch[:, 0, 0], 1.5, rtol=1e-14)
    assert res.edge_growth.shape == (len(edges),) and res.vertex_stretch.shape == (36, 3, 3)
    np.testing.assert_array_equal(res.vertex_wavelength, 0.05)
    np.testing.assert_array_equal(res.vertex_side, 0)


def test_ellipse_layer_with_angle():
    surf = grid_surface(3, 3)
    res = evaluate_expansion(surf, [{"type": "ellipse", "factors": [1.3, 0.9], "angle": 90.0}],
                             {"side": "out"}, seed=0)
    _, _, along_x, along_y = edge_kinds(surf)
    np.testing.assert_allclose(res.edge_growth[along_y], 1.3, rtol=1e-14)
    np.testing.assert_allclose(res.edge_growth[along_x], 0.9, rtol=1e-14)
    np.testing.assert_allclose(np.abs(res.vertex_direction[:, 1]), 1.0, rtol=1e-14)
    np.testing.assert_allclose(res.vertex_anisotropy, 1 - 0.9 / 1.3, rtol=1e-13)
    np.testing.assert_array_equal(res.vertex_side, 1)


def test_isotropic_layer_times_selection_mask(monkeypatch):
    surf = grid_surface(6, 6)
    inside = surf.vertices[:, 0] < -0.1  # a stand-in for select_vertices
    seen = {}

    def fake_select(surface, spec, where, base_dir):
        seen["spec"], seen["where"] = spec, where
        return inside

    monkeypatch.setattr(build, "_select", fake_select)
    layer = {"type": "isotropic", "factor": 1.6, "mask": {"box": {"min": [-1, -1, -1],
                                                                 "max": [-0.1, 1, 1]}}}
    res = evaluate_expansion(surf, [layer], {}, seed=0)
    assert seen["where"] == "expansion[0].mask" and "box" in seen["spec"]
    edges, _, _, _ = edge_kinds(surf)
    n_in = inside[edges].sum(axis=1)
    # |F e| = 1 + w (s - 1) with w linear along the edge: exact mean = ends' average.
    np.testing.assert_allclose(res.edge_growth, 1 + 0.6 * n_in / 2, rtol=1e-13)
    np.testing.assert_allclose(res.vertex_factor, np.where(inside, 1.6, 1.0), rtol=1e-14)
    np.testing.assert_allclose(res.vertex_anisotropy, 0.0, atol=1e-12)
    # isotropic: direction falls back to the UV u axis
    np.testing.assert_allclose(res.vertex_direction, np.tile([1.0, 0, 0], (len(inside), 1)),
                               atol=1e-12)


def test_isotropic_layer_times_field_mask():
    surf = grid_surface(4, 4)
    layer = {"type": "isotropic", "factor": 2.0, "magnitude": 0.5,
             "mask": {"type": "radial", "center": [0.5, 0.5], "radius": 0.3, "falloff": "linear"}}
    res = evaluate_expansion(surf, [layer], {}, seed=0)
    d = np.linalg.norm(surf.vertex_uv - 0.5, axis=1)
    np.testing.assert_allclose(res.vertex_factor, 1 + 0.5 * np.clip(1 - d / 0.3, 0, 1),
                               rtol=1e-13)


def test_image_magnitude_at_texel_centres(tmp_path):
    # A 4 x 3 grid whose vertex UVs are the texel centres of a 4 x 3 image... through the UV
    # mapping uv = (i + .5)/4, (j + .5)/3 assigned to the vertices.
    img = np.random.default_rng(1).integers(0, 256, size=(3, 4)).astype(np.uint8)
    Image.fromarray(img).save(tmp_path / "mag.png")
    surf = grid_surface(3, 2)
    i = np.rint(surf.vertex_uv[:, 0] * 3).astype(int)
    j = np.rint(surf.vertex_uv[:, 1] * 2).astype(int)
    uv = np.column_stack([(i + 0.5) / 4, (j + 0.5) / 3])
    surf = SimpleNamespace(**{**vars(surf), "vertex_uv": uv, "corner_uv": uv[surf.faces]})
    layer = {"factor": 2.0, "magnitude": {"type": "image", "file": "mag.png"}}
    res = evaluate_expansion(surf, [layer], {}, seed=0, base_dir=tmp_path)
    expected = 1.0 + img[2 - j, i] / 255.0
    np.testing.assert_allclose(res.vertex_factor, expected, rtol=1e-14)


def test_follow_stroke_layer_orients_along_the_path():
    surf = grid_surface(20, 20)
    stroke = {"type": "stroke", "points": [[0.1, 0.2], [0.7, 0.2], [0.7, 0.9]], "radius": 0.15}
    res = evaluate_expansion(surf, [{"factor": 1.5, "magnitude": stroke,
                                     "direction": {"follow_stroke": True}}], {}, seed=0)
    uv = surf.vertex_uv
    leg1 = (np.abs(uv[:, 1] - 0.2) < 0.05) & (uv[:, 0] > 0.15) & (uv[:, 0] < 0.6)
    leg2 = (np.abs(uv[:, 0] - 0.7) < 0.05) & (uv[:, 1] > 0.3) & (uv[:, 1] < 0.85)
    assert leg1.sum() > 10 and leg2.sum() > 10
    np.testing.assert_allclose(np.abs(res.vertex_direction[leg1, 0]), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.abs(res.vertex_direction[leg2, 1]), 1.0, atol=1e-12)
    assert np.all(res.vertex_factor[leg1 & (np.abs(uv[:, 1] - 0.2) < 1e-9)] == 1.5)


def test_fold_fields_and_determinism():
    surf = grid_surface(10, 10)
    layers = [{"factor": 1.4, "magnitude": {"type": "noise", "scale": 0.3}},
              {"factor": 1.2, "direction": {"uv_angle": 90},
               "magnitude": {"type": "spots", "count": 4, "radius": 0.2}}]
    folds = {"wavelength": {"type": "gradient", "start": [0, 0], "end": [1, 0], "from": 0.02,
                            "to": 0.06}, "regularity": 0.1, "side": "in"}
    a = evaluate_expansion(surf, layers, folds, seed=9)
    b = evaluate_expansion(surf, layers, folds, seed=9)
    c = evaluate_expansion(surf, layers, folds, seed=10)
    np.testing.assert_array_equal(a.edge_growth, b.edge_growth)
    assert np.abs(a.edge_growth - c.edge_growth).max() > 1e-3
    np.testing.assert_allclose(a.vertex_wavelength, 0.02 + 0.04 * surf.vertex_uv[:, 0],
                               atol=1e-15)
    np.testing.assert_array_equal(a.vertex_regularity, 0.1)
    np.testing.assert_array_equal(a.vertex_side, -1)
    assert a.vertex_side.dtype == np.int8 and a.report


def test_nan_and_bad_factor_errors_name_the_layer():
    surf = grid_surface(3, 3)
    with pytest.raises(FieldError, match=r"expansion\[1\]\.magnitude.*scale_by.*finite.*nan"):
        evaluate_expansion(surf, [{"factor": 1.2},
                                  {"factor": 1.3, "name": "bad",
                                   "magnitude": {"type": "uniform", "scale_by": float("nan")}}],
                           {}, seed=0)
    with pytest.raises(FieldError, match=r"expansion\[0\].*effective factor"):
        evaluate_expansion(surf, [{"factor": 0.5, "magnitude": 3.0}], {}, seed=0)
    with pytest.raises(FieldError, match=r"expansion\[0\]\.strength: unknown key"):
        evaluate_expansion(surf, [{"factor": 0.5, "strength": 3.0}], {}, seed=0)
    with pytest.raises(FieldError, match=r"expansion\[0\]\.factors"):
        evaluate_expansion(surf, [{"type": "ellipse"}], {}, seed=0)
    with pytest.raises(FieldError, match=r"folds\.wavelength"):
        evaluate_expansion(surf, [], {"wavelength": -0.01}, seed=0)
    with pytest.raises(FieldError, match=r"expansion\[0\].*exactly one"):
        evaluate_expansion(surf, [{"direction": {"vector": [1, 0, 0], "along": [0, 1, 0]}}], {},
                           seed=0)


def test_no_layers_and_degenerate_direction_report():
    surf = grid_surface(2, 2)
    res = evaluate_expansion(surf, [], {}, seed=0)
    np.testing.assert_array_equal(res.edge_growth, 1.0)
    res = evaluate_expansion(surf, [{"direction": {"vector": [0, 0, 1]}}], {}, seed=0)
    assert any("degenerate at 9 vertices" in line for line in res.report)
    _, _, along_x, _ = edge_kinds(surf)
    np.testing.assert_allclose(res.edge_growth[along_x], 1.5)  # fell back to the u direction


def test_with_the_real_surface_and_selections_on_settings_models():
    mesh = pytest.importorskip("foldgen.surface.mesh")
    pytest.importorskip("foldgen.surface.selections")
    stand_in = grid_surface(4, 4)
    surf = mesh.Surface(stand_in.vertices, stand_in.faces, stand_in.corner_uv, stand_in.vertex_uv,
                        {"left": stand_in.vertex_groups["left"]}, {}, "grid")
    # What the pipeline passes: the recipe's settings models (every key, defaults filled).
    layer = ExpansionLayer(type="unidirectional", factor=1.4, direction={"vector": [0.0, 1.0, 0.0]},
                           magnitude={"type": "uniform", "value": 1.0}, mask={"group": "left"},
                           samples=3, name="left side")
    folds = FoldSettings(wavelength=0.03, regularity=0.02, side="random", side_bias=0.02)
    res = evaluate_expansion(surf, [layer], folds, seed=0)
    left = stand_in.vertex_groups["left"]
    np.testing.assert_allclose(res.vertex_factor, np.where(left, 1.4, 1.0), rtol=1e-14)
    edges, _, _, along_y = edge_kinds(stand_in)
    both = left[edges].all(axis=1)
    np.testing.assert_allclose(res.edge_growth[both & along_y], 1.4, rtol=1e-14)


def test_errors_name_the_layer_and_key_without_uvs():
    stand_in = grid_surface(2, 2)
    surf = SimpleNamespace(**{**vars(stand_in), "corner_uv": None, "vertex_uv": None})
    res = evaluate_expansion(surf, [{"factor": 1.5}], {}, seed=0)
    assert any("no UVs" in line for line in res.report)
    _, _, along_x, _ = edge_kinds(stand_in)  # the world axis least aligned with +z is x
    np.testing.assert_allclose(res.edge_growth[along_x], 1.5, rtol=1e-14)
    with pytest.raises(FieldError, match=r"expansion\[0\]\.mask: .*without UVs"):
        evaluate_expansion(surf, [{"mask": {"type": "bands", "axis": "u", "period": 0.5,
                                            "width": 0.1}}], {},
                           seed=0)
    with pytest.raises(FieldError, match=r"expansion\[0\]\.direction: .*exactly one"):
        evaluate_expansion(surf, [{"direction": {"vector": [1, 0, 0], "along": [0, 1, 0]}}], {},
                           seed=0)
