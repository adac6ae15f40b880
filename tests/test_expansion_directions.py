"""Direction specs → unit tangents: UV frames, procedural directions, maps, strokes, fallbacks."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from foldgen.errors import FieldError
from foldgen.expansion.directions import (face_uv_jacobians, make_direction,
                                          orthonormal_uv_frame, vertex_uv_jacobians)
from foldgen.expansion.fields import make_field

Z = np.array([0.0, 0.0, 1.0])
RNG = np.random.default_rng(5)


def _flat(k, uv=None):
    """k points in z = 0 with normal +z and a UV Jacobian dp/du = x, dp/dv = y."""
    p = np.column_stack([RNG.uniform(-1, 1, (k, 2)), np.zeros(k)])
    n = np.tile(Z, (k, 1))
    return p, n, (p[:, :2] if uv is None else uv), np.tile([1.0, 0, 0], (k, 1)), np.tile(
        [0, 1.0, 0], (k, 1))


def test_face_jacobian_of_a_rotated_and_scaled_chart():
    v = np.array([[0.0, 0, 0], [2, 0, 0], [0, 2, 0]])
    f = np.array([[0, 1, 2]])
    a = np.deg2rad(30)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    cuv = (0.5 * v[:, :2] @ rot.T)[None]  # uv = R p / 2  => dp/du = 2 R^T e_u
    dpdu, dpdv = face_uv_jacobians(v, f, cuv)
    np.testing.assert_allclose(dpdu[0, :2], 2 * rot.T[:, 0], atol=1e-14)
    np.testing.assert_allclose(dpdv[0, :2], 2 * rot.T[:, 1], atol=1e-14)
    # zero UV area -> zero Jacobian, which the frame replaces by a world axis (and flags)
    dpdu0, dpdv0 = face_uv_jacobians(v, f, np.zeros((1, 3, 2)))
    t_u, t_v, bad = orthonormal_uv_frame(dpdu0, dpdv0, Z[None])
    assert bad[0] and abs(t_u[0] @ Z) < 1e-15 and abs(np.linalg.norm(t_u) - 1) < 1e-15
    vu, vv = vertex_uv_jacobians(v, f, cuv)
    np.testing.assert_allclose(vu / np.linalg.norm(vu, axis=1, keepdims=True),
                               np.tile(dpdu[0] / np.linalg.norm(dpdu[0]), (3, 1)), atol=1e-14)


@pytest.mark.parametrize("angle", [0.0, 30.0, 90.0, 135.0])
def test_uv_angle(angle):
    p, n, uv, du, dv = _flat(10)
    d, fb = make_direction({"uv_angle": angle}).evaluate(p, n, uv, du, dv)
    a = np.deg2rad(angle)
    np.testing.assert_allclose(d, np.tile([np.cos(a), np.sin(a), 0], (10, 1)), atol=1e-15)
    assert fb.sum() == 0
    # mirrored chart (dp/dv = -y): 90 degrees still follows +v
    d, _ = make_direction({"uv_angle": 90.0}).evaluate(p, n, uv, du, -dv)
    np.testing.assert_allclose(d, np.tile([0, -1.0, 0], (10, 1)), atol=1e-15)


def test_vector_along_and_parallel_fallback():
    p, n, uv, du, dv = _flat(6)
    d, fb = make_direction({"vector": [1.0, 1.0, 5.0]}).evaluate(p, n, uv, du, dv)
    np.testing.assert_allclose(d, np.tile([np.sqrt(.5), np.sqrt(.5), 0], (6, 1)), atol=1e-15)
    assert fb.sum() == 0
    d, fb = make_direction({"along": [0.0, 0.0, 2.0]}).evaluate(p, n, uv, du, dv)
    assert fb.sum() == 6
    np.testing.assert_allclose(d, np.tile([1.0, 0, 0], (6, 1)), atol=1e-15)  # UV u direction


def test_around_and_radial_with_centre_and_axis_points():
    c = np.array([0.2, -0.1, 0.0])
    p = np.array([[1.2, -0.1, 0], [0.2, 0.9, 0], [0.2, -0.1, 0], [-0.8, -0.1, 0]])
    n = np.tile(Z, (4, 1))
    du, dv = np.tile([1.0, 0, 0], (4, 1)), np.tile([0, 1.0, 0], (4, 1))
    d, fb = make_direction({"around": [0, 0, 1], "center": c.tolist()}).evaluate(
        p, n, None, du, dv)
    np.testing.assert_allclose(d[[0, 1, 3]], [[0, 1, 0], [-1, 0, 0], [0, -1, 0]], atol=1e-15)
    assert fb.tolist() == [False, False, True, False] and np.allclose(d[2], [1, 0, 0])
    d, fb = make_direction({"radial": [0, 0, 1], "center": c.tolist()}).evaluate(
        p, n, None, du, dv)
    np.testing.assert_allclose(d[[0, 1, 3]], [[1, 0, 0], [0, 1, 0], [-1, 0, 0]], atol=1e-15)
    assert fb.sum() == 1
    # on a cylinder around z, 'around' gives the circumferential direction
    th = RNG.uniform(0, 2 * np.pi, 20)
    pc = np.column_stack([np.cos(th), np.sin(th), RNG.uniform(-1, 1, 20)])
    nc = pc * [1, 1, 0]
    d, fb = make_direction({"around": [0, 0, 1]}).evaluate(pc, nc, None, np.zeros((20, 3)),
                                                          np.zeros((20, 3)))
    np.testing.assert_allclose(d, np.column_stack([-np.sin(th), np.cos(th), np.zeros(20)]),
                               atol=1e-14)
    assert fb.sum() == 0


def test_direction_map(tmp_path):
    # (r, g) = (0.5 + 0.5 cos a, 0.5 + 0.5 sin a) encodes angle a in the UV frame.
    rgb8 = np.zeros((2, 2, 3), np.uint8)
    rgb8[..., 0], rgb8[..., 1] = 255, 128  # +u everywhere ...
    rgb8[0, 1, :2] = [128, 255]  # ... but the top-right texel (file row 0): +v
    Image.fromarray(rgb8).save(tmp_path / "dir.png")
    uv = np.array([[0.25, 0.25], [0.75, 0.75]])
    p, n, _, du, dv = _flat(2)
    d, fb = make_direction({"map": "dir.png"}, base_dir=tmp_path).evaluate(p, n, uv, du, dv)
    g = 2 * 128 / 255 - 1  # 8-bit 128 is not exactly 0.5
    np.testing.assert_allclose(d[0], np.array([1.0, g, 0]) / np.hypot(1, g), atol=1e-12)
    np.testing.assert_allclose(d[1], np.array([g, 1.0, 0]) / np.hypot(1, g), atol=1e-12)
    assert fb.sum() == 0


def test_follow_stroke_maps_uv_tangent_through_the_jacobian():
    stroke = make_field({"type": "stroke", "points": [[0.1, 0.1], [0.6, 0.1], [0.6, 0.7]],
                         "radius": 0.1}, seed=0)
    uv = np.array([[0.3, 0.12], [0.62, 0.4]])
    p = np.zeros((2, 3))
    n = np.tile(Z, (2, 1))
    # a chart where u runs along world y and v along world -x
    du, dv = np.tile([0, 2.0, 0], (2, 1)), np.tile([-3.0, 0, 0], (2, 1))
    d, fb = make_direction({"follow_stroke": True}, magnitude=stroke).evaluate(p, n, uv, du, dv)
    np.testing.assert_allclose(d, [[0, 1, 0], [-1, 0, 0]], atol=1e-15)
    with pytest.raises(FieldError, match="stroke"):
        make_direction({"follow_stroke": True}, magnitude=make_field(1.0, seed=0))


def test_direction_spec_errors_and_default():
    p, n, uv, du, dv = _flat(3)
    d, _ = make_direction(None).evaluate(p, n, uv, du, dv)
    np.testing.assert_allclose(d, np.tile([1.0, 0, 0], (3, 1)))
    d, _ = make_direction({"uv_angle": 0.0, "vector": [0, 1, 0], "map": None}).evaluate(
        p, n, uv, du, dv)
    np.testing.assert_allclose(d, np.tile([0, 1.0, 0], (3, 1)))
    with pytest.raises(FieldError, match="exactly one"):
        make_direction({"vector": [1, 0, 0], "around": [0, 0, 1]})
    with pytest.raises(FieldError, match="exactly one"):
        make_direction({"vector": [1, 0, 0], "uv_angle": 45})
    with pytest.raises(FieldError, match="unknown"):
        make_direction({"angle": 45})
    with pytest.raises(FieldError, match="center goes only"):
        make_direction({"vector": [1, 0, 0], "center": [0, 0, 0]})
