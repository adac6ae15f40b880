"""Coarse levels of subdivided meshes (hierarchy.py): detection, exact structure, transfer."""
import numpy as np

from foldgen.solver.hierarchy import unsubdivide
from foldgen.surface.mesh import Surface
from foldgen.surface.refine import subdivide_midpoint
from foldgen.surface.topology import mesh_edges

from reference_forces import grid_mesh, icosphere


def _face_set(faces):
    f = np.asarray(faces)
    rot = [tuple(np.roll(r, -int(np.argmin(r)))) for r in f]
    return set(rot)


def test_checkerboard_grid_with_even_cells_is_two_bisections_of_a_coarse_grid():
    v, f = grid_mesh(9, 9)                         # 8 × 8 cells
    c = unsubdivide(f, len(v), v)
    assert c is not None
    assert len(c.coarse_vertex) == 25 and len(c.faces) == 32
    # coarse vertices are the even rows and columns
    ij = np.round((v[c.coarse_vertex, :2] + 0.5) * 8).astype(int)
    assert (ij % 2 == 0).all()
    # the base is its own prolongation, and the halves of a coarse edge add up to it
    np.testing.assert_allclose(c.prolong(v[c.coarse_vertex], len(v)), v, atol=1e-15)
    edges, _ = mesh_edges(f)
    fine_len = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    cv = v[c.coarse_vertex]
    coarse_len = np.linalg.norm(cv[c.edges[:, 0]] - cv[c.edges[:, 1]], axis=1)
    np.testing.assert_allclose(c.restrict_length(fine_len), coarse_len, rtol=1e-12)
    # coarse faces keep the fine orientation (+z)
    n = np.cross(cv[c.faces[:, 1]] - cv[c.faces[:, 0]], cv[c.faces[:, 2]] - cv[c.faces[:, 0]])
    assert (n[:, 2] > 0).all()


def test_midpoint_subdivision_is_undone_exactly():
    v, f = icosphere(1)
    fine = subdivide_midpoint(Surface(vertices=v, faces=f.astype(np.int32)))
    c = unsubdivide(fine.faces, len(fine.vertices), fine.vertices)
    assert c is not None
    # coarse vertices are the original ones (subdivide_midpoint keeps them first, in order)
    np.testing.assert_array_equal(c.coarse_vertex, np.arange(len(v)))
    assert _face_set(c.faces) == _face_set(f)
    np.testing.assert_allclose(c.prolong(v, len(fine.vertices)), fine.vertices, atol=1e-15)


def test_meshes_that_are_no_subdivision_give_none():
    v, f = grid_mesh(10, 10)                       # 9 cells: odd
    assert unsubdivide(f, len(v), v) is None
    v, f = grid_mesh(9, 9)
    moved = v.copy()
    moved[10, 0] += 0.01                          # one midpoint off the middle of its edge
    assert unsubdivide(f, len(v), moved) is None
    v, f = icosphere(2)                           # midpoints projected onto the sphere
    assert unsubdivide(f, len(v), v) is None
