"""Full remeshing passes: quality, sizing band, transfer, boundaries, strict invariants."""
import numpy as np
import pytest

from pydantic import ValidationError

from foldgen.errors import MeshError
from foldgen.remesh import (RemeshParams, RemeshState, check_invariants, edge_measure,
                            remesh_pass, sizing_field, vertex_growth_from_edges)
from foldgen.remesh.invariants import assert_invariants
from foldgen.remesh.state import corner_angles, face_lengths_3d
from foldgen.surface.primitives import grid, make_primitive
from foldgen.surface.topology import boundary_loops, euler_characteristic, mesh_edges

MIN_ANGLE = np.radians(20.0)


def own_state(surface, scale=1.0, **kw):
    e, _ = mesh_edges(surface.faces)
    v = surface.vertices
    length = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    return RemeshState(v, surface.faces, scale * length, corner_uv=surface.corner_uv,
                       vertex_data=dict(surface.vertex_groups), **kw)


def lengths_3d(state):
    e = state.topology.edges
    return np.linalg.norm(state.vertex_position[e[:, 0]] - state.vertex_position[e[:, 1]], axis=1)


def quality_fractions(state):
    rest = corner_angles(state.face_metric()[0]).min(axis=1)
    real = corner_angles(face_lengths_3d(state.vertex_position, state.faces)).min(axis=1)
    return np.mean(rest >= MIN_ANGLE - 1e-9), np.mean(real >= MIN_ANGLE - 1e-9)


def segment_distance(points, a, b):
    """Distance of each point (k,3) to the nearest of the segments a[i]-b[i]."""
    ab = b - a
    t = np.clip(np.einsum("ksc,sc->ks", points[:, None] - a[None], ab)
                / np.einsum("sc,sc->s", ab, ab)[None], 0, 1)
    nearest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - nearest, axis=2).min(axis=1)


def boundary_drift(before, after):
    segs = [(before.vertex_position[loop], before.vertex_position[np.roll(loop, -1)])
            for loop in boundary_loops(before.faces)]
    a = np.concatenate([s[0] for s in segs])
    b = np.concatenate([s[1] for s in segs])
    pts = after.vertex_position[after.topology.vertex_boundary]
    return segment_distance(pts, a, b).max()


def test_uniform_refinement_of_a_coarse_patch_lands_in_the_band():
    s = own_state(grid(0.25), 1.0)
    h = 0.03
    out, st = remesh_pass(s, np.full(s.n_vertices, h), strict=True)
    ratio = edge_measure(out) / h
    p = RemeshParams()
    assert st["splits"] > 1000
    assert ratio.min() >= p.collapse_ratio and ratio.max() <= p.split_ratio
    rest_q, real_q = quality_fractions(out)
    assert rest_q >= 0.99 and real_q >= 0.99
    assert euler_characteristic(out.n_vertices, out.faces) == 1
    assert boundary_drift(s, out) < 1e-12
    # Hysteresis: the same sizing again changes nothing.
    again, st2 = remesh_pass(out, np.full(out.n_vertices, h), strict=True)
    assert st2["splits"] == 0 and st2["collapses"] == 0
    assert again.n_faces == out.n_faces


@pytest.mark.parametrize("kind,scale", [("disk", 1.0), ("annulus", 2.5), ("grid", 0.7)])
def test_pass_on_flat_mesh_with_scaled_metric_keeps_rest_equal_to_s_times_3d(kind, scale):
    surface = make_primitive(kind, 0.08)
    s = own_state(surface, scale)
    x = s.vertex_position
    r = np.linalg.norm(x[:, :2], axis=1)
    # Fine near r = 0.4, coarser than the input elsewhere: splits, collapses, flips.
    h = max(scale, 1.0) * np.where(np.abs(r - 0.4) < 0.05, 0.02, 0.2)
    # Thresholds pinned so this case exercises all three operations whatever the defaults.
    out, st = remesh_pass(s, h, RemeshParams(split_ratio=1.4), strict=True)
    assert st["splits"] > 0 and st["collapses"] > 0 and st["flips"] > 0
    np.testing.assert_allclose(out.edge_rest_length, scale * lengths_3d(out), rtol=1e-9)
    rest_q, real_q = quality_fractions(out)
    assert rest_q >= 0.99 and real_q >= 0.99
    assert boundary_drift(s, out) < 1e-12
    assert len(boundary_loops(out.faces)) == len(boundary_loops(s.faces))
    assert euler_characteristic(out.n_vertices, out.faces) == \
        euler_characteristic(s.n_vertices, s.faces)


@pytest.mark.parametrize("kind", ["sphere", "torus", "cylinder"])
def test_pass_on_curved_closed_and_open_surfaces_holds_the_invariants(kind):
    surface = make_primitive(kind, 0.12)
    s = own_state(surface, 1.1)
    z = s.vertex_position[:, 2]
    h = 1.1 * (0.03 + 0.06 * (z - z.min()) / np.ptp(z))
    out, st = remesh_pass(s, h, strict=True)
    rest_q, real_q = quality_fractions(out)
    assert rest_q >= 0.99 and real_q >= 0.99
    # Curved: flips and collapses use the rest triangles laid flat, so rest ≈ 1.1 × chord.
    rel = out.edge_rest_length / (1.1 * lengths_3d(out)) - 1
    assert np.abs(rel).max() < 0.05
    assert euler_characteristic(out.n_vertices, out.faces) == \
        euler_characteristic(s.n_vertices, s.faces)


def test_uvs_groups_and_linear_attributes_follow_on_a_flat_grid():
    surface = grid(0.1)
    x0 = surface.vertices
    s = own_state(surface, 1.0)
    s = RemeshState(s.vertex_position, s.faces, s.edge_rest_length, corner_uv=s.corner_uv,
                    vertex_data={**s.vertex_data, "ramp": 3.0 * x0[:, 0] - x0[:, 1],
                                 "dir": np.tile([1.0, 0, 0], (len(x0), 1))},
                    vertex_axial=("dir",))
    h = np.where(x0[:, 0] < 0, 0.03, 0.2)
    out, st = remesh_pass(s, h, strict=True)
    x = out.vertex_position
    # grid UVs are (x + 0.5, y + 0.5): every corner keeps that after splits/flips/collapses.
    np.testing.assert_allclose(out.corner_uv, x[out.faces][..., :2] + 0.5, atol=1e-12)
    np.testing.assert_allclose(out.vertex_data["ramp"], 3 * x[:, 0] - x[:, 1], atol=1e-12)
    np.testing.assert_allclose(np.abs(out.vertex_data["dir"][:, 0]), 1.0)
    for side, axis, value in (("left", 0, -0.5), ("right", 0, 0.5), ("top", 1, 0.5)):
        assert np.allclose(x[out.vertex_data[side], axis], value)
        on_side = np.isclose(x[:, axis], value)
        assert np.array_equal(out.vertex_data[side], on_side)


def test_locked_vertices_survive_unmoved():
    surface = grid(0.1)
    s = own_state(surface, 1.0, vertex_locked=np.linalg.norm(surface.vertices[:, :2], axis=1) < 0.2)
    out, _ = remesh_pass(s, np.full(s.n_vertices, 0.3), strict=True)
    before = {tuple(p) for p in np.round(s.vertex_position[s.vertex_locked], 12).tolist()}
    after = {tuple(p) for p in np.round(out.vertex_position[out.vertex_locked], 12).tolist()}
    assert before <= after


def test_sizing_field_fold_zone_growth_gradient_and_curvature():
    surface = grid(0.05)
    x = surface.vertices
    growth = np.where(x[:, 0] > 0.1, 1.5, 1.0)
    h = sizing_field(x, surface.faces, vertex_wavelength=0.08, vertex_growth=growth,
                     edges_per_wavelength=8, max_length=0.05)
    fold = growth > 1.02
    assert np.allclose(h[fold & (x[:, 0] > 0.3)], 0.01)
    assert np.allclose(h[x[:, 0] < -0.3], 0.05)
    # Graded: h rises by at most 0.5 per metre along edges.
    e, _ = mesh_edges(surface.faces)
    length = np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)
    assert np.all(np.abs(h[e[:, 0]] - h[e[:, 1]]) <= 0.5 * length + 1e-12)
    # Growth steps: around x = 0.1 the ln-growth jump asks for short edges.
    assert h[np.abs(x[:, 0] - 0.1) < 0.03].max() <= 0.05
    # Curvature: on a sphere of radius r, h <= θ r (θ = normal angle).
    sph = make_primitive("sphere", 0.1, radius=0.5)
    hs = sizing_field(sph.vertices, sph.faces, normal_angle=20.0, max_length=1.0)
    assert hs.max() <= np.radians(20.0) * 0.5 * 1.3
    g = vertex_growth_from_edges(e, np.where(x[e[:, 0], 0] > 0, 2.0, 1.0), len(x))
    assert g.max() == 2.0 and g.min() == 1.0


def test_growth_change_splits_and_normal_angle_splits():
    surface = grid(0.1)
    s = own_state(surface)
    x = s.vertex_position
    growth = np.exp(2.0 * (x[:, 0] + 0.5))  # ln-growth changes by 0.2 per edge
    out, st = remesh_pass(s, np.full(s.n_vertices, 0.1), vertex_growth=growth, strict=True)
    e = out.topology.edges
    xo = out.vertex_position
    lg = 2.0 * (xo[:, 0] + 0.5)
    assert st["splits"] > 0
    assert np.abs(lg[e[:, 0]] - lg[e[:, 1]]).max() <= RemeshParams().growth_step + 1e-9
    # A bent sheet: edges across a 60° crease get split until they are short.
    v = surface.vertices.copy()
    v[:, 2] = np.where(v[:, 0] > 0, v[:, 0] * np.tan(np.radians(60)), 0.0)
    s2 = own_state(grid(0.1).__class__(v, surface.faces))
    out2, st2 = remesh_pass(s2, np.full(s2.n_vertices, 0.12), strict=True)
    assert st2["splits"] > 0
    assert check_invariants(out2, s2) == []


def test_invariants_catch_broken_meshes():
    surface = grid(0.5)
    s = own_state(surface)
    assert check_invariants(s) == []
    # Flip one face's orientation.
    f = s.faces.copy()
    f[0] = f[0, ::-1]
    bad = RemeshState(s.vertex_position, f, s.edge_rest_length)
    assert any("orientation" in p for p in check_invariants(bad))
    # A third face on an edge.
    f3 = np.vstack([s.faces, [[s.faces[0, 1], s.faces[0, 2], 1]]]).astype(np.int32)  # interior 3-4
    e3, _ = mesh_edges(f3)
    bad = RemeshState(s.vertex_position, f3, np.ones(len(e3)))
    assert any("non-manifold edges" in p for p in check_invariants(bad))
    # A rest triangle breaking the triangle inequality.
    rest = s.edge_rest_length.copy()
    rest[s.topology.face_edges[0, 0]] = 10.0
    bad = RemeshState(s.vertex_position, s.faces, rest)
    assert any("rest triangles are degenerate" in p for p in check_invariants(bad))
    with pytest.raises(MeshError, match="strict remeshing invariants"):
        assert_invariants(bad)
    # Euler characteristic compared with a reference.
    s = own_state(grid(0.25))
    inner = np.flatnonzero(~s.topology.vertex_boundary[s.faces].any(axis=1))[0]
    holed = np.delete(s.faces, inner, axis=0)
    sub = RemeshState(s.vertex_position, holed, np.ones(len(mesh_edges(holed)[0])))
    problems = check_invariants(sub, s)
    assert any("Euler characteristic changed from 1 to 0" in p for p in problems)
    assert any("boundary loops changed from 1 to 2" in p for p in problems)


def test_params_and_inputs_are_validated():
    # One declaration (foldgen/settings/remesh.py): the recipe's rules hold for the core too.
    with pytest.raises(ValidationError, match="split_ratio"):
        RemeshParams(split_ratio=1.0)
    with pytest.raises(ValidationError, match="collapse_ratio"):
        RemeshParams(split_ratio=1.2, collapse_ratio=0.7)
    with pytest.raises(ValidationError, match="edges_per_wavlength"):
        RemeshParams.from_settings({"edges_per_wavlength": 8})
    assert RemeshParams.from_settings({"edges_per_wavelength": 6}).edges_per_wavelength == 6
    s = own_state(grid(0.5))
    with pytest.raises(MeshError, match="sizing"):
        remesh_pass(s, np.ones(3))
