"""Meshes that once broke the remesher, kept in tests/data/remesh/ under the failure's name."""
from pathlib import Path

import numpy as np

from foldgen.remesh import RemeshState, check_invariants, remesh_pass
from foldgen.surface.io import load_mesh

DATA = Path(__file__).parent / "data" / "remesh"


def test_splitting_right_angle_creases_is_not_a_fold_over():
    # The nut's edges are exactly 90° and not axis-aligned: their split halves came out a
    # rounding error past 90° and strict mode reported "folded-over edges rose from 0 to 224".
    surface, _ = load_mesh(DATA / "hex_nut_right_angle_creases_false_foldover.obj")
    e = surface.edges
    length = np.linalg.norm(surface.vertices[e[:, 1]] - surface.vertices[e[:, 0]], axis=1)
    state = RemeshState(surface.vertices, surface.faces, length)
    out, stats = remesh_pass(state, np.full(surface.n_vertices, 0.02), strict=True)
    assert stats["splits"] > 100
    assert check_invariants(out, state) == []
    # The nut keeps its height: top and bottom faces stay flat at z = ±0.125.
    z = out.vertex_position[:, 2]
    assert np.isclose(z.max(), 0.125) and np.isclose(z.min(), -0.125)
