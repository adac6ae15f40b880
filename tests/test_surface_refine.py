"""Subdivision of mesh files (foldgen.surface.refine): midpoint and Loop."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from foldgen.surface.mesh import Surface
from foldgen.surface.refine import loop_positions, refine_to_edge_length, subdivide_loop
from foldgen.surface.topology import mesh_edges

TETRA = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
TETRA_FACES = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
SUZANNE = Path(__file__).resolve().parents[2] / "shared" / "meshes" / "suzanne.obj"


def test_loop_on_a_tetrahedron_by_hand():
    x = loop_positions(TETRA, TETRA_FACES)
    edges, _ = mesh_edges(TETRA_FACES)
    # valence 3: β = 3/16, v' = (1 − 9/16) v + 3/16 Σ others = 7/16 v − 3/16 v (Σ all = 0)
    assert np.allclose(x[:4], (7 / 16 - 3 / 16) * TETRA, atol=1e-15)
    # an edge (a, b) with far corners c, d = the other two: 3/8 (a + b) + 1/8 (c + d), Σ = 0
    for k, (a, b) in enumerate(edges):
        assert np.allclose(x[4 + k], 0.25 * (TETRA[a] + TETRA[b]), atol=1e-15)


def _plane(n=6):
    u, v = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    flat = np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], 1)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n)))
    a = j * (n + 1) + i
    faces = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    return flat, faces


def test_loop_keeps_a_plane_and_commutes_with_rigid_motion():
    flat, faces = _plane()
    rng = np.random.default_rng(3)
    bumpy = flat + [0, 0, 1] * rng.normal(0, 0.05, (len(flat), 1))
    # affine invariance: a flat mesh stays in its plane, and a regular grid's interior
    # vertices stay put (valence 6, symmetric neighbours)
    x = loop_positions(flat, faces)
    assert np.abs(x[:, 2]).max() == 0.0
    interior = (flat[:, :2] > 0.01).all(1) & (flat[:, :2] < 0.99).all(1)
    assert np.allclose(x[:len(flat)][interior], flat[interior], atol=1e-14)
    # the straight boundary stays straight (¾ v + ⅛ of its two boundary neighbours) but for
    # its corners, which Loop's rules round off (no corner rule)
    edge_row = (np.abs(flat[:, 1]) < 1e-12) & (flat[:, 0] > 0.01) & (flat[:, 0] < 0.99)
    assert np.allclose(x[:len(flat)][edge_row, 1], 0.0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    t = rng.normal(size=3)
    assert np.allclose(loop_positions(bumpy @ q.T + t, faces),
                       loop_positions(bumpy, faces) @ q.T + t, atol=1e-12)
    # and it smooths: the bumps' rms shrinks (a guard against an identity "subdivision")
    assert np.std(loop_positions(bumpy, faces)[:len(flat)][interior, 2]) < \
        0.7 * np.std(bumpy[interior, 2])


def test_subdivide_loop_carries_what_midpoint_carries():
    flat, faces = _plane(3)
    uv = flat[:, :2][faces]
    s = Surface(vertices=flat + [0, 0, 0.1] * np.sin(flat[:, :1] * 3), faces=faces,
                corner_uv=uv, vertex_groups={"left": flat[:, 0] < 0.01},
                vertex_attributes={"w": flat[:, 0]})
    out = subdivide_loop(s)
    assert out.n_vertices == s.n_vertices + len(mesh_edges(faces)[0]) and out.n_faces == 4 * s.n_faces
    assert out.vertex_groups["left"].sum() == 2 * s.vertex_groups["left"].sum() - 1
    assert np.allclose(out.corner_uv.reshape(-1, 2).min(0), 0) and out.vertex_attributes["w"].max() == 1
    assert not np.allclose(out.vertices[:s.n_vertices], s.vertices)     # moved, unlike midpoint


@pytest.mark.skipif(not SUZANNE.is_file(), reason=f"{SUZANNE} is absent")
def test_loop_smooths_suzannes_facets():
    from foldgen.surface.io import load_mesh

    s, _ = load_mesh(SUZANNE, scale=0.4, repair=True, repair_nonmanifold=True)

    def dihedral_p95(surface):
        import trimesh

        m = trimesh.Trimesh(surface.vertices, surface.faces, process=False)
        return np.percentile(np.degrees(m.face_adjacency_angles), 95)

    mid, levels = refine_to_edge_length(s, 0.08)
    loop, levels_loop = refine_to_edge_length(s, 0.08, scheme="loop")
    assert levels == levels_loop == 2 and mid.n_vertices == loop.n_vertices
    # measured: 95th percentile of the angle between neighbouring faces' normals 54° on the
    # facets (each facet split flat, its creases kept), 19° after two Loop steps
    assert dihedral_p95(mid) > 45 and dihedral_p95(loop) < 25
