"""The solver setup's fast paths give the numbers of the forms they replaced, bit for bit (#15).

kernels.scatter_add_rows for np.add.at, kernels.mixed_corner_area for the numpy mixed areas,
the vectorised boundary_neighbours and vertex_adjacency for their loops and lexsort, RestModel's
normals from mean_curvature for topology.vertex_normals, and unsubdivide's coarse edges.
"""
from __future__ import annotations

import numpy as np
import pytest

from foldgen.solver import forces, kernels
from foldgen.solver.hierarchy import unsubdivide
from foldgen.solver.rest import RestModel, boundary_neighbours, vertex_adjacency
from foldgen.surface import primitives
from foldgen.surface.topology import boundary_edges, mesh_edges, vertex_normals


def _bumpy(surface, seed=0, amplitude=0.003):
    v = np.asarray(surface.vertices, dtype=np.float64)
    v = v + amplitude * np.random.default_rng(seed).standard_normal(v.shape)
    return v, np.asarray(surface.faces)


MESHES = {
    "grid": lambda: _bumpy(primitives.grid(edge_length=0.05, size=(1.0, 0.6))),
    "sphere": lambda: _bumpy(primitives.sphere(edge_length=0.05)),
    "annulus": lambda: _bumpy(primitives.annulus(edge_length=0.05)),
}


def _bowtie():
    """Two fans that share vertex 0 only, plus a strip: boundary vertices with 4 boundary edges."""
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0], [0, 1, 0.1],
                  [2, 0, 0]], dtype=np.float64)
    f = np.array([[0, 1, 2], [0, 3, 4], [0, 2, 5], [1, 6, 2]])
    return v, f


def _boundary_neighbours_loop(faces, n):
    """The loop boundary_neighbours replaced (first two neighbours in boundary_edges order)."""
    nbr = np.full((n, 2), -1, dtype=np.int64)
    count = np.zeros(n, dtype=np.int64)
    for a, b in boundary_edges(faces):
        for u, w in ((a, b), (b, a)):
            if count[u] < 2:
                nbr[u, count[u]] = w
            count[u] += 1
    return nbr


def test_scatter_add_rows_is_add_at_bit_for_bit():
    rng = np.random.default_rng(3)
    index = rng.integers(0, 50, 5000)              # many repeats: the order of sums matters
    values = rng.standard_normal((5000, 3)) * 10.0 ** rng.uniform(-8, 8, (5000, 1))
    start = rng.standard_normal((50, 3))
    ref = start.copy()
    np.add.at(ref, index, values)
    out = start.copy()
    kernels.scatter_add_rows(out, index, values)
    assert out.tobytes() == ref.tobytes()
    # and a non-contiguous index column, as mean_curvature passes it
    faces = rng.integers(0, 50, (400, 3))
    ref = np.zeros((50, 3))
    np.add.at(ref, faces[:, 1], values[:400])
    out = np.zeros((50, 3))
    kernels.scatter_add_rows(out, faces[:, 1], values[:400])
    assert out.tobytes() == ref.tobytes()
    assert np.abs(out).max() > 0


@pytest.mark.parametrize("dim", [2, 3])
def test_mixed_area_kernel_is_the_numpy_definition(dim):
    rng = np.random.default_rng(dim)
    p = rng.standard_normal((3000, 3, dim)) * 0.01
    p[::5, 2] = 0.5 * (p[::5, 0] + p[::5, 1]) + 1e-7           # nearly flat, obtuse
    p[1::7, 2] = p[1::7, 1]                                    # degenerate: area 0
    ref = forces.mixed_vertex_area_numpy(p)
    out = forces.mixed_vertex_area(p)
    assert out.tobytes() == ref.tobytes()
    assert (ref[1::7] == 0).all() and (ref[2::7] > 0).all()
    # the obtuse rule (half the area at the obtuse corner) is exercised
    assert np.isclose(ref[5].max(), 2 * np.sort(ref[5])[1])
    with pytest.raises(ValueError, match="shape"):
        forces.mixed_vertex_area(np.zeros((4, 2, 3)))


@pytest.mark.parametrize("name", [*MESHES, "bowtie"])
def test_boundary_neighbours_and_adjacency_match_the_loops(name):
    v, f = _bowtie() if name == "bowtie" else MESHES[name]()
    n = len(v)
    ref = _boundary_neighbours_loop(f, n)
    assert np.array_equal(boundary_neighbours(f, n), ref)
    assert np.array_equal(boundary_neighbours(f, n, mesh_edges(f)), ref)
    if name == "bowtie":
        assert (ref[0] >= 0).all()          # the shared vertex keeps two of its four
    edges, _ = mesh_edges(f)
    both = np.concatenate([edges, edges[:, ::-1]]).astype(np.int64)
    both = both[np.lexsort((both[:, 1], both[:, 0]))]
    indptr, indices = vertex_adjacency(edges, n)
    assert np.array_equal(indices, both[:, 1])
    assert np.array_equal(np.diff(indptr), np.bincount(both[:, 0], minlength=n))


@pytest.mark.parametrize("name", list(MESHES))
def test_rest_model_normals_and_kappa0_are_the_reference_forms(name, monkeypatch):
    v, f = MESHES[name]()
    edges, _ = mesh_edges(f)
    rest = np.linalg.norm(v[edges[:, 1]] - v[edges[:, 0]], axis=1) * 1.2
    model = RestModel(v, f, rest)
    assert model.vertex_normal0.tobytes() == vertex_normals(v, f).tobytes()
    fast = forces.mean_curvature(v, f, model.vertex_boundary_neighbour)
    monkeypatch.setattr(kernels, "scatter_add_rows", np.add.at)    # the form it replaced
    slow = forces.mean_curvature(v, f, model.vertex_boundary_neighbour)
    for a, b in zip(fast, slow):
        assert a.tobytes() == b.tobytes()
    assert model.vertex_kappa0.tobytes() == slow[0].tobytes()
    assert np.abs(slow[0]).max() > 1.0                          # bumpy: a real curvature
    # topology.vertex_normals (the hierarchy's too) is the np.add.at form bit for bit
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    acc = np.zeros_like(v)
    for k in range(3):
        np.add.at(acc, f[:, k], cross)
    norm = np.linalg.norm(acc, axis=1)
    ref = np.zeros_like(acc)
    ref[norm > 0] = acc[norm > 0] / norm[norm > 0, None]
    assert ref.tobytes() == vertex_normals(v, f).tobytes()


def test_unsubdivide_edges_are_those_of_its_faces():
    surface = primitives.grid(edge_length=1.0 / 32, size=(1.0, 1.0))
    v, f = np.asarray(surface.vertices), np.asarray(surface.faces)
    c = unsubdivide(f, len(v), v)
    assert c is not None and len(c.faces) * 4 == len(f)
    assert np.array_equal(c.edges, mesh_edges(c.faces)[0])
    # oriented like the fine faces (+z)
    cv = v[c.coarse_vertex]
    cn = np.cross(cv[c.faces[:, 1]] - cv[c.faces[:, 0]], cv[c.faces[:, 2]] - cv[c.faces[:, 0]])
    assert (cn[:, 2] > 0).all()


def test_filter_gradients_and_shared_assembly_are_bit_identical():
    from foldgen.solver import diffusion

    v, f = MESHES["sphere"]()
    f = np.asarray(f, dtype=np.int64)
    d = np.tile([1.0, 0.0, 0.0], (len(v), 1))
    normal, _, _, area = diffusion._face_tensors(v, f, d, np.ones(len(v)))
    ref = np.empty((len(f), 3, 3))
    for k in range(3):                           # the numpy form face_gradients replaced
        e = v[f][:, (k + 2) % 3] - v[f][:, (k + 1) % 3]
        ref[:, k] = np.cross(normal, e) / (2.0 * area[:, None])
    grads = kernels.face_gradients(v, f, normal, area)
    assert grads.tobytes() == ref.tobytes()
    tangent = np.eye(3)[None] - np.einsum("ma,mb->mab", normal, normal)
    assembly = diffusion._Assembly(v, f, normal, area)
    a = diffusion._stiffness(v, f, normal, area, lambda: 0.01 * tangent, assembly)
    b = diffusion._stiffness(v, f, normal, area, lambda: 0.01 * tangent)
    rows, cols = np.repeat(f, 3, axis=1).ravel(), np.tile(f, (1, 3)).ravel()
    local = kernels.face_stiffness(ref, 0.01 * tangent, area)
    import scipy.sparse as sp
    c = sp.csr_matrix((local.ravel(), (rows, cols)), shape=(len(v), len(v)))
    for m in (a, b):
        assert m.data.tobytes() == c.data.tobytes()
        assert np.array_equal(m.indices, c.indices) and np.array_equal(m.indptr, c.indptr)
    # an assembly of other arrays is not reused
    assert not assembly.matches(v.copy(), f, normal, area)


def test_unsubdivide_takes_the_callers_edges():
    surface = primitives.grid(edge_length=1.0 / 32, size=(1.0, 1.0))
    v, f = np.asarray(surface.vertices), np.asarray(surface.faces)
    a = unsubdivide(f, len(v), v)
    b = unsubdivide(f, len(v), v, edges=mesh_edges(f)[0])
    for name in ("coarse_vertex", "faces", "edges", "edge_midpoint", "edge_halves"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
