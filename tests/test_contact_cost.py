"""The self-contact layer on uneven meshes (#12's contact-cost change, fast).

A graded, anisotropic mesh (the remeshed Suzanne and teapot of the robustness matrix) listed
tens of thousands of idle pairs at rest: a vertex's thickness was ½ its *mean* edge, more than
the spacing of its small neighbours, pairs nearer than their thickness were capped exactly at
their rest distance, and every listed pair added k to the FIRE masses. Now the thickness is
½ the shortest edge, a pair is capped at REST_CAP × its rest distance, its skin is the sum of
its two sides' moves, and only pairs within MASS_REACH thicknesses weigh. Here: at rest such a
mesh weighs nothing, while two parts brought together are still caught and pushed apart, with
forces that are the energy's negative gradient.
"""
import numpy as np
import pytest

from foldgen.solver import self_contact as SC
from foldgen.solver.self_contact import SelfContact

from reference_forces import grid_mesh
from test_contact_barrier import assert_minus_gradient


def graded_sheet(n=21):
    """A 0.6 m grid whose spacing grows 12× along x and 3× along y (cells up to 36:1), as
    (vertices, faces)."""
    v, f = grid_mesh(n, n, size=(1.0, 1.0))
    u = v[:, 0] + 0.5
    w = v[:, 1] + 0.5
    v = v.copy()
    v[:, 0] = 0.6 * (u + 5.5 * u ** 2) / 6.5
    v[:, 1] = 0.6 * (w + w ** 2) / 2.0
    return v, f.astype(np.int64)


def two_graded_sheets(gap=1.0):
    """Two copies of graded_sheet, the second ``gap`` above the first (one mesh)."""
    v, f = graded_sheet()
    top = v + [0.0, 0.0, gap]
    return np.vstack([v, top]), np.vstack([f, f + len(v)]), len(v)


def _old_rules(monkeypatch):
    """The layer as before the change: mean-edge thickness, rest cap 1, every pair weighs."""
    monkeypatch.setattr(SC, "THICKNESS_SPACING", "mean")
    monkeypatch.setattr(SC, "REST_CAP", 1.0)
    monkeypatch.setattr(SC, "MASS_REACH", np.inf)


def test_an_uneven_mesh_at_rest_weighs_nothing(monkeypatch):
    v, f = graded_sheet()
    bent = v.copy()
    bent[:, 2] = 0.05 * np.sin(6.0 * v[:, 0]) * np.cos(4.0 * v[:, 1])   # a gently bent base
    sc = SelfContact(bent, f, stiffness=10.0)
    e = sc.energy_and_force(bent.copy())[0]
    assert e == 0.0 and sc.active == 0
    assert not sc.diag.any()                    # no pair adds to the FIRE masses at rest
    assert sc.pair_weight.sum() == 0 and not sc.pair_edge_weight.any()
    # guard: the same mesh under the old rules lists and weighs many idle pairs
    with monkeypatch.context() as m:
        _old_rules(m)
        old = SelfContact(bent, f, stiffness=10.0)
        old.energy_and_force(bent.copy())
    assert len(old.pair_vertex) + len(old.pair_edge) > 200
    assert np.count_nonzero(old.diag) > 100 and old.active <= 2    # idle, and weighing
    assert len(sc.pair_vertex) + len(sc.pair_edge) < 0.2 * (len(old.pair_vertex)
                                                            + len(old.pair_edge))


def test_an_approaching_part_is_caught_and_pushed_back():
    x_rest, f, n = two_graded_sheets(gap=1.0)
    sc = SelfContact(x_rest, f, stiffness=10.0)
    h = sc.vertex_thickness
    x = x_rest.copy()
    seen = False
    # the top sheet comes down in steps of a quarter of the thinnest thickness (the solver's
    # step cap is half of a vertex's), the pair lists following it by partial updates
    final = 0.3 * h.min()
    for z in np.linspace(1.0, final, int(np.ceil((1.0 - final) / (0.25 * h.min()))) + 1):
        x[n:, 2] = x_rest[n:, 2] - 1.0 + z
        e, force = sc.energy_and_force(x)
        if e > 0.0:
            seen = True
            assert force[n:, 2].sum() > 0.0 and force[:n, 2].sum() < 0.0   # apart
            np.testing.assert_allclose(force.sum(axis=0), 0.0, atol=1e-9 * np.abs(force).max())
    assert seen and sc.active > 50 and sc.partial_builds + sc.builds > 10
    # where the sheets are 0.3 × the thinnest thickness apart, every vertex of the top sheet
    # above the bottom one's interior is pushed: each of them is in an active pair
    gap = x[n:, 2] - x[:n, 2]
    np.testing.assert_allclose(gap, final)
    active_vertices = np.unique(sc.pair_vertex[_active(sc, x)])
    inner = np.flatnonzero((x_rest[:n, 0] > 0.05) & (x_rest[:n, 0] < 0.55)
                           & (x_rest[:n, 1] > 0.05) & (x_rest[:n, 1] < 0.55))
    assert np.isin(inner + n, active_vertices).all()
    assert sc.diag[inner + n].min() > 0.0      # the near pairs weigh


def _active(sc, x):
    """Indices of the listed vertex–triangle pairs of ``sc`` within their thickness at x."""
    from foldgen.solver.self_contact import _closest

    out = []
    for q, (v, t) in enumerate(zip(sc.pair_vertex, sc.pair_triangle)):
        wa, wb, wc, _ = _closest(x, v, *sc.faces[t])
        if np.linalg.norm(x[v] - np.array([wa, wb, wc]) @ x[sc.faces[t]]) < sc.pair_thickness[q]:
            out.append(q)
    return np.array(out, dtype=np.int64)


def test_forces_are_minus_the_energy_gradient_on_an_uneven_mesh():
    x_rest, f, n = two_graded_sheets(gap=1.0)
    rng = np.random.default_rng(3)
    sc = SelfContact(x_rest, f, stiffness=7.0)
    h = sc.vertex_thickness
    x = x_rest.copy()
    x[n:, 2] -= 1.0 - 0.5 * np.median(h)        # the top sheet within the layer, crumpled
    x[:, 2] += 0.3 * rng.normal(size=len(x)) * h
    x[:, :2] += 0.1 * rng.normal(size=(len(x), 2)) * h[:, None]
    e, force = sc.energy_and_force(x)
    assert sc.active > 50 and sc.active_edges > 20 and np.abs(force).max() > 0.0   # engaged
    # some pairs are 1e-6 m apart, deep in the barrier (contact_barrier.py), whose force
    # varies as 1/d: differences of 1e-7 are 2e-3 off there, 1e-9 are 2e-7 off
    assert_minus_gradient(sc, x, force, rng.choice(np.unique(sc.pair_vertex), 12,
                                                   replace=False), eps=1e-9)
