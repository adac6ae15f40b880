"""solver.self_contact = "auto": when the contact layer is on (solver.contact_policy)."""
from __future__ import annotations

import numpy as np

from foldgen.solver import SolverParams
from foldgen.solver.contact_policy import decide_self_contact
from foldgen.surface.topology import mesh_edges

from reference_forces import grid_mesh


def _decide(edge_factor):
    v, f = grid_mesh(21, 21, size=(1.0, 1.0))
    e = mesh_edges(f)[0]
    length = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    mid = 0.5 * (v[e[:, 0]] + v[e[:, 1]])
    return decide_self_contact(SolverParams(), v, f, length * edge_factor(mid), None)


def test_uniform_growth_reads_the_whole_sheet():
    assert _decide(lambda m: np.full(len(m), 1.5 ** 0.5))["self_contact"]        # area ×1.5
    off = _decide(lambda m: np.full(len(m), 1.1))                                 # area ×1.21
    assert not off["self_contact"] and "< 1.25" in off["reason"]


def test_a_spot_that_grows_deep_turns_contact_on():
    # a spot of radius 0.25 (20 % of the sheet) grown ×1.3 in length (×1.69 in area): the
    # whole sheet gains ×1.1, the spot ×1.69 — folds there can lie over one another
    spot = lambda m: np.where(np.linalg.norm(m[:, :2], axis=1) < 0.25, 1.3, 1.0)
    d = _decide(spot)
    assert d["self_contact"] and "where it grows" in d["reason"], d
    # a spot that grows little stays off
    mild = lambda m: np.where(np.linalg.norm(m[:, :2], axis=1) < 0.25, 1.08, 1.0)
    assert not _decide(mild)["self_contact"]
