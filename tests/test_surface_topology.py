"""Topology helpers added for the surface stage: boundary loops and face components."""
import numpy as np

from foldgen.surface.primitives import make_primitive
from foldgen.surface.topology import boundary_loops, face_components, mesh_edges


def test_boundary_loops_of_a_square_run_counter_clockwise():
    loops = boundary_loops([[0, 1, 2], [0, 2, 3]])
    assert [loop.tolist() for loop in loops] == [[0, 1, 2, 3]]
    assert loops[0].dtype == np.int32
    assert boundary_loops(make_primitive("sphere", 0.2).faces) == []


def test_boundary_loops_of_grid_annulus_and_cylinder():
    g = make_primitive("grid", 0.1)
    (loop,) = boundary_loops(g.faces)
    assert len(loop) == 40 and loop[0] == 0
    p = g.vertices[loop]
    # Shoelace area of the ordered loop: +1 (counter-clockwise, surface on the left).
    area = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    assert np.isclose(area, 1.0)
    # Consecutive loop vertices are joined by mesh edges.
    edges = {tuple(e) for e in mesh_edges(g.faces)[0].tolist()}
    assert all(tuple(sorted((int(a), int(b)))) in edges for a, b in zip(loop, np.roll(loop, -1)))
    a = make_primitive("annulus", 0.1)
    loops = boundary_loops(a.faces)
    assert len(loops) == 2
    as_sets = sorted(set(loop.tolist()) for loop in loops)
    expected = sorted([set(np.flatnonzero(a.vertex_groups["inner"]).tolist()), set(np.flatnonzero(a.vertex_groups["outer"]).tolist())])
    assert as_sets == expected
    c = make_primitive("cylinder", 0.1)
    loops = boundary_loops(c.faces)
    assert sorted(len(loop) for loop in loops) == [c.vertex_groups["bottom"].sum(), c.vertex_groups["top"].sum()]


def test_face_components_are_labelled_in_order_of_first_face():
    f = np.array([[4, 5, 6], [0, 1, 2], [0, 2, 3], [5, 7, 6]])
    n, label = face_components(f)
    assert n == 2 and label.tolist() == [0, 1, 1, 0]
    n, label = face_components(make_primitive("torus", 0.1).faces)
    assert n == 1 and np.all(label == 0)


def _mesh_edges_reference(faces):
    """The original np.unique(axis=0) definition of the canonical edge order."""
    faces = np.asarray(faces, dtype=np.int64)
    half = np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2)
    edges, inverse = np.unique(np.sort(half, axis=1), axis=0, return_inverse=True)
    return edges.astype(np.int32), inverse.reshape(-1, 3).astype(np.int32)


def test_mesh_edges_matches_the_reference_order_exactly():
    rng = np.random.default_rng(3)
    cases = [make_primitive("torus", 0.1).faces, make_primitive("grid", 0.2).faces,
             rng.integers(0, 50, size=(200, 3)), np.array([[5, 2, 9]]), np.zeros((0, 3), int)]
    for faces in cases:
        edges, face_edges = mesh_edges(faces)
        ref_edges, ref_face_edges = _mesh_edges_reference(faces)
        assert edges.dtype == np.int32 and face_edges.dtype == np.int32
        np.testing.assert_array_equal(edges, ref_edges)
        np.testing.assert_array_equal(face_edges, ref_face_edges)
        assert edges.shape[1:] == (2,) and face_edges.shape == (len(faces), 3)
