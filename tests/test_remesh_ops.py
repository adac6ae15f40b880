"""Remeshing operations one at a time: counts, Euler characteristic, rest-length transfer."""
import numpy as np
import pytest

from foldgen.errors import MeshError
from foldgen.remesh import (RemeshParams, RemeshState, build_topology, check_invariants,
                            collapse_edges, face_quality, flip_edges, split_edges)
from foldgen.remesh.geometry import flip_evaluate
from foldgen.remesh.ops import face_quality_reference, flip_candidates
from foldgen.remesh.state import corner_angles
from foldgen.remesh.transfer import flip_diagonal, interpolate_vertex_data, unfold_length
from foldgen.surface.primitives import grid, make_primitive
from foldgen.surface.topology import euler_characteristic, mesh_edges


def own_state(vertices, faces, scale=1.0, **kw):
    e, _ = mesh_edges(faces)
    length = np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)
    return RemeshState(vertices, faces, scale * length, **kw)


def jittered_grid(edge_length=0.1, amount=0.25, seed=0):
    g = grid(edge_length)
    v = g.vertices.copy()
    inner = ~g.vertex_groups["boundary"]
    rng = np.random.default_rng(seed)
    v[inner, :2] += rng.uniform(-amount, amount, (inner.sum(), 2)) * edge_length
    return g, v


def lengths_3d(state):
    e = state.topology.edges
    return np.linalg.norm(state.vertex_position[e[:, 0]] - state.vertex_position[e[:, 1]], axis=1)


def counts(state):
    return state.n_vertices, len(state.topology.edges), state.n_faces


def test_topology_matches_mesh_edges_on_primitives_and_shuffled_faces():
    rng = np.random.default_rng(1)
    for kind in ("grid", "sphere", "torus", "annulus"):
        s = make_primitive(kind, 0.2)
        faces = s.faces[rng.permutation(len(s.faces))]
        topo = build_topology(faces, len(s.vertices))
        edges, face_edges = mesh_edges(faces)
        assert np.array_equal(topo.edges, edges)
        assert np.array_equal(topo.face_edges, face_edges)
        # edge_local points back at the edge inside its faces
        for side in (0, 1):
            ok = topo.edge_faces[:, side] >= 0
            f, k = topo.edge_faces[ok, side], topo.edge_local[ok, side]
            assert np.array_equal(topo.face_edges[f, k], np.flatnonzero(ok))


def test_state_refuses_bad_shapes_and_never_aliases_inputs():
    g = grid(0.5)
    e, _ = mesh_edges(g.faces)
    with pytest.raises(MeshError, match="edge_rest_length"):
        RemeshState(g.vertices, g.faces, np.ones(len(e) - 1))
    with pytest.raises(MeshError, match="finite and > 0"):
        RemeshState(g.vertices, g.faces, np.zeros(len(e)))
    v = g.vertices.copy()
    s = RemeshState(v, g.faces, np.ones(len(e)))
    v[0] = 99.0
    assert s.vertex_position[0, 0] != 99.0


def test_split_interior_and_boundary_edges_counts_euler_and_halved_rest():
    g = grid(0.25)
    s = own_state(g.vertices, g.faces, 1.5, corner_uv=g.corner_uv)
    topo = s.topology
    interior = int(np.flatnonzero(topo.edge_count == 2)[0])
    boundary = int(np.flatnonzero(topo.edge_count == 1)[0])
    chi = euler_characteristic(s.n_vertices, s.faces)
    V, E, F = counts(s)
    s1, done = split_edges(s, [interior])
    assert done.tolist() == [interior]
    assert counts(s1) == (V + 1, E + 3, F + 2)
    assert euler_characteristic(s1.n_vertices, s1.faces) == chi
    a, b = topo.edges[interior]
    mid = V
    half = s.edge_rest_length[interior] / 2
    for end in (a, b):
        key = np.flatnonzero((s1.topology.edges == sorted((end, mid))).all(axis=1))
        assert s1.edge_rest_length[key] == pytest.approx(half, rel=1e-15)
    # Flat mesh whose rest metric is its own ×1.5: the medians are exactly 1.5 × 3D.
    np.testing.assert_allclose(s1.edge_rest_length, 1.5 * lengths_3d(s1), rtol=1e-13)
    s2, _ = split_edges(s1, [boundary])
    assert counts(s2) == (V + 2, E + 5, F + 3)
    assert check_invariants(s2, s1) == []


def test_split_picks_face_disjoint_edges_by_priority():
    g = grid(0.5)  # 2 x 2 cells, 8 faces
    s = own_state(g.vertices, g.faces)
    all_edges = np.arange(len(s.topology.edges))
    s1, done = split_edges(s, all_edges, priority=lengths_3d(s))
    # Every face is touched at most once and the longest edges (diagonals) go first.
    faces_used = s.topology.edge_faces[done].ravel()
    faces_used = faces_used[faces_used >= 0]
    assert len(np.unique(faces_used)) == len(faces_used)
    assert np.allclose(lengths_3d(s)[done], np.sqrt(2) * 0.5)
    assert len(done) == 4


def test_flip_diagonal_is_the_flat_layout_of_the_two_rest_triangles():
    # Flat mesh, rest = own lengths: the new diagonal's rest length is its 3D length.
    g, v = jittered_grid(0.1)
    s = own_state(v, g.faces)
    cand = np.flatnonzero(s.topology.edge_count == 2)
    s1, flipped = flip_edges(s, cand, require_gain=False)
    assert len(flipped) > 20
    assert counts(s1) == counts(s)
    np.testing.assert_allclose(s1.edge_rest_length, lengths_3d(s1), rtol=1e-12)
    assert check_invariants(s1, s) == []
    # A non-embeddable metric: lay out by hand.
    lab, lbc, lca, lad, ldb = 1.0, 0.9, 0.8, 0.7, 1.1
    xc = (lab**2 + lca**2 - lbc**2) / (2 * lab)
    xd = (lab**2 + lad**2 - ldb**2) / (2 * lab)
    c = np.array([xc, np.sqrt(lca**2 - xc**2)])
    d = np.array([xd, -np.sqrt(lad**2 - xd**2)])
    length, cross = flip_diagonal(lab, lbc, lca, lad, ldb)
    assert length == pytest.approx(np.linalg.norm(c - d), rel=1e-14)
    assert 0 < cross < 1
    # Non-convex layout (d far beyond b): the flip is refused.
    _, cross = flip_diagonal(1.0, 0.9, 0.8, 2.5, 1.6)
    assert not 0 < cross < 1


def test_flip_raises_the_smallest_angle_and_refuses_nonconvex_rest_quads():
    # A flat kite split along its long diagonal 0-1: flipping to 2-3 raises the smallest angle.
    v = np.array([[0, 0, 0], [2, 0, 0], [1, 0.3, 0], [1, -0.3, 0]], float)
    faces = np.array([[0, 1, 2], [1, 0, 3]], np.int32)  # diagonal 0-1 is the long one
    s = own_state(v, faces)
    q0 = face_quality(s).min()
    s1, flipped = flip_edges(s)
    assert len(flipped) == 1 and face_quality(s1).min() > q0
    assert sorted(map(tuple, np.sort(s1.faces, axis=1).tolist())) == [(0, 2, 3), (1, 2, 3)]
    # Flipping back would lower it: nothing happens.
    s2, again = flip_edges(s1)
    assert len(again) == 0
    # Same 3D quad but a rest metric making the quad non-convex: refused.
    rest = s.edge_rest_length.copy()
    e = s.topology.edges.tolist()
    # d laid out at (-0.5, -0.05): the segment c-d passes outside the edge 0-1.
    rest[e.index([0, 3])] = np.hypot(0.5, 0.05)
    rest[e.index([1, 3])] = np.hypot(2.5, 0.05)
    s3 = RemeshState(v, faces, rest)
    _, none = flip_edges(s3, require_gain=False)
    assert len(none) == 0


def test_numba_flip_evaluation_matches_the_numpy_reference():
    g, v = jittered_grid(0.1, 0.35, seed=3)
    v[:, 2] = 0.02 * np.sin(7 * v[:, 0])
    s = own_state(v, g.faces, 1.2, corner_uv=g.corner_uv)
    ref = flip_candidates(s)
    topo = s.topology
    gain, valid, diag = flip_evaluate(ref["edge"], s.faces, s.face_metric(), s.corner_uv, True,
                                      s.vertex_position, topo.edge_faces, topo.edge_local,
                                      topo.vf_indptr, topo.vf_faces, np.cos(np.radians(20)),
                                      1e-3)
    assert np.array_equal(valid, ref["valid"])
    np.testing.assert_allclose(gain[valid], ref["gain"][valid], atol=1e-12)
    np.testing.assert_allclose(diag, ref["diag"], rtol=1e-12)
    np.testing.assert_allclose(face_quality(s), face_quality_reference(s), atol=1e-12)


def test_collapse_interior_edge_counts_euler_and_exact_flat_transfer():
    g, v = jittered_grid(0.1)
    s = own_state(v, g.faces, 2.0, corner_uv=g.corner_uv)
    topo = s.topology
    inner = ~(topo.vertex_boundary[topo.edges[:, 0]] | topo.vertex_boundary[topo.edges[:, 1]])
    e = int(np.flatnonzero(inner)[10])
    V, E, F = counts(s)
    s1, done = collapse_edges(s, [e], params=RemeshParams(min_angle=1.0))
    assert done.tolist() == [e]
    assert counts(s1) == (V - 1, E - 3, F - 2)
    assert euler_characteristic(s1.n_vertices, s1.faces) == euler_characteristic(V, s.faces)
    # Rest fans unfolded flat: exact on a flat mesh whose metric is its own ×2.
    np.testing.assert_allclose(s1.edge_rest_length, 2.0 * lengths_3d(s1), rtol=1e-12)
    a, b = topo.edges[e]
    assert np.allclose(s1.vertex_position[a], 0.5 * (v[a] + v[b]))
    assert check_invariants(s1, s) == []


def test_collapse_keeps_corners_locked_vertices_and_group_outlines():
    g = grid(0.1)
    s = own_state(g.vertices, g.faces, vertex_data={"left": g.vertex_groups["left"]},
                  vertex_locked=np.abs(g.vertices[:, 1]) < 1e-9)
    topo = s.topology
    p = RemeshParams(min_angle=1.0)
    everything = np.arange(len(topo.edges))
    s1, done = collapse_edges(s, everything, params=p)
    assert len(done) > 5
    # Locked vertices (the row y = 0) are all still there, unmoved.
    locked_before = np.sort(np.round(g.vertices[s.vertex_locked], 12), axis=0)
    locked_after = np.sort(np.round(s1.vertex_position[s1.vertex_locked], 12), axis=0)
    assert np.array_equal(locked_before, locked_after)
    # The four corners are not straight boundary vertices: never removed.
    corners = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
    for c in corners:
        assert np.min(np.linalg.norm(s1.vertex_position[:, :2] - c, axis=1)) < 1e-12
    # Group 'left' still sits on x = -0.5, and boundary vertices stay on the square.
    assert np.allclose(s1.vertex_position[s1.vertex_data["left"], 0], -0.5)
    b = s1.topology.vertex_boundary
    on_square = np.isclose(np.abs(s1.vertex_position[b, :2]).max(axis=1), 0.5)
    assert on_square.all()
    assert check_invariants(s1, s) == []


def test_collapse_refuses_link_condition_and_low_valence():
    # Tetrahedron: every edge's ends share exactly the two opposite corners, but collapsing
    # would leave valence-2 vertices: refused.
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.int32)
    s = own_state(v, f)
    _, done = collapse_edges(s, np.arange(6), params=RemeshParams(min_angle=1.0,
                                                                   normal_angle=179.0))
    assert len(done) == 0
    # An interior edge joining two boundary vertices would pinch the surface: refused.
    g = grid(0.5)
    s = own_state(g.vertices, g.faces)
    topo = s.topology
    both = topo.vertex_boundary[topo.edges].all(axis=1) & (topo.edge_count == 2)
    _, done = collapse_edges(s, np.flatnonzero(both), params=RemeshParams(min_angle=1.0))
    assert len(done) == 0


def test_unfold_and_interpolation_helpers():
    # Law of cosines: right angle.
    assert unfold_length(3.0, 4.0, np.pi / 2) == pytest.approx(5.0)
    data = {"w": np.array([[0.0], [2.0]]), "g": np.array([True, False]),
            "d": np.array([[1.0, 0, 0], [-1.0, 0, 0]]), "id": np.array([4, 7])}
    out = interpolate_vertex_data(data, ("d",), np.array([0]), np.array([1]), np.array([0.5]))
    assert out["w"].tolist() == [[1.0]]
    assert out["g"].tolist() == [False]
    assert out["d"].tolist() == [[1.0, 0.0, 0.0]]  # axial: d and -d agree
    assert out["id"].tolist() == [4]
    ang = corner_angles(np.array([[1.0, 1.0, 1.0]]))
    np.testing.assert_allclose(ang, np.pi / 3)
