"""Self-contact layer and collider cushion of the fold solver (fast)."""
import numpy as np
import pytest

from foldgen.solver import SolverParams, solve
from foldgen.solver.colliders import build_colliders
from foldgen.solver.constraints import Constraints, ConstraintSpec
from foldgen.solver.cushion import ColliderCushion
from foldgen.solver.self_contact import REST_CAP, SelfContact, vertex_edge_length
from foldgen.solver.settle import MAX_COT, cotangent_laplacian
from foldgen.surface.topology import mesh_edges

from reference_forces import grid_mesh


def _energy(x, faces, pairs, pair_h, k):
    """Reference penalty energy, pair by pair, with a brute-force closest point."""
    total = 0.0
    for (v, t), h in zip(pairs, pair_h):
        a, b, c = x[faces[t]]
        # dense barycentric sampling is too slow; project and clamp by edges instead
        best = np.inf
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n)
        q = x[v] - np.dot(x[v] - a, n) * n
        m = np.array([b - a, c - a]).T
        w = np.linalg.lstsq(m, q - a, rcond=None)[0]
        if w.min() >= 0 and w.sum() <= 1:
            best = np.linalg.norm(x[v] - q)
        for p0, p1 in ((a, b), (b, c), (c, a)):
            s = np.clip(np.dot(x[v] - p0, p1 - p0) / np.dot(p1 - p0, p1 - p0), 0, 1)
            best = min(best, np.linalg.norm(x[v] - (p0 + s * (p1 - p0))))
        if best < h:
            total += 0.5 * k * (h - best) ** 2
    return total


def _two_sheets(gap=0.03, n=5):
    """Two parallel 4×4-cell grids of edge 0.05, ``gap`` apart (one mesh, two components)."""
    v, f = grid_mesh(n, n, size=(0.2, 0.2))
    top = v + [0.013, 0.007, gap]
    return np.vstack([v, top]), np.vstack([f, f + len(v)]).astype(np.int32)


def test_vertex_over_a_triangle_exact_force_and_zero_net_force():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.3, 0.1], [1.2, 0.3, 0.1],
                  [0.2, 1.3, 0.1]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    # at rest the second triangle lies 1 m higher: pair thicknesses are capped at the rest
    # distance, so a rest state that touches would have no contact
    rest = v + np.array([0.0, 0.0, 1.0]) * (np.arange(6) >= 3)[:, None]
    sc = SelfContact(rest, f, stiffness=2.0, thickness=0.2, edges=False)   # vertex–triangle only
    h = sc.vertex_thickness
    force = sc.force(v)
    assert sc.active > 0
    # vertex 3 over the interior of triangle 0 at distance 0.1: force 2 (h - 0.1) along +z
    # from that pair; its reaction is spread on triangle 0 by the weights (0.5, 0.2, 0.3)
    assert force.sum(axis=0) == pytest.approx(np.zeros(3), abs=1e-12)
    pair = [(int(a), int(b)) for a, b in zip(sc.pair_vertex, sc.pair_triangle)]
    assert (3, 0) in pair
    q = pair.index((3, 0))
    expected = 2.0 * (sc.pair_thickness[q] - 0.1)
    lone = SelfContact(rest, f, stiffness=2.0, thickness=0.2, edges=False)
    lone._rebuild(v)
    keep = [q]
    lone.pair_vertex, lone.pair_triangle = lone.pair_vertex[keep], lone.pair_triangle[keep]
    lone.pair_thickness = lone.pair_thickness[keep]
    lone._x_built = v.copy()
    fq = lone.force(v)
    np.testing.assert_allclose(fq[3], [0, 0, expected], atol=1e-12)
    np.testing.assert_allclose(fq[:3, 2], -expected * np.array([0.5, 0.2, 0.3]), atol=1e-12)
    assert np.all(h > 0)


def test_forces_are_minus_the_energy_gradient():
    # the sheets 1 m apart at rest (no rest cap), pressed to 0.018 (thickness 0.025)
    v, f = _two_sheets(gap=0.018)
    rng = np.random.default_rng(3)
    x = v + rng.normal(scale=0.002, size=v.shape)
    sc = SelfContact(_two_sheets(gap=1.0)[0], f, stiffness=5.0, thickness=0.5,
                     edges=False)   # vertex–triangle only
    force = sc.force(x)
    pairs = list(zip(sc.pair_vertex, sc.pair_triangle))
    assert np.abs(force).max() > 1e-3          # the layer is engaged
    eps = 1e-7
    for i in rng.choice(len(x), 8, replace=False):
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, c] += eps
            xm[i, c] -= eps
            fd = -(_energy(xp, f, pairs, sc.pair_thickness, 5.0)
                   - _energy(xm, f, pairs, sc.pair_thickness, 5.0)) / (2 * eps)
            assert force[i, c] == pytest.approx(fd, rel=1e-4, abs=1e-7)


def test_rigid_motion_rotates_the_forces():
    v, f = _two_sheets(gap=0.02)
    rest = _two_sheets(gap=1.0)[0]          # apart at rest: no rest cap
    sc = SelfContact(rest, f, stiffness=1.0, thickness=0.5)
    f0 = sc.force(v)
    assert np.abs(f0).max() > 0
    th = 0.7
    rot = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1.0]])
    rot = rot @ np.array([[1, 0, 0], [0, np.cos(0.4), -np.sin(0.4)], [0, np.sin(0.4), np.cos(0.4)]])
    moved = v @ rot.T + [0.3, -1.0, 2.0]
    f1 = SelfContact(rest @ rot.T + [0.3, -1.0, 2.0], f, stiffness=1.0,
                     thickness=0.5).force(moved)
    np.testing.assert_allclose(f1, f0 @ rot.T, atol=1e-12)


def test_a_flat_or_gently_bent_sheet_touches_nothing():
    v, f = grid_mesh(15, 15, size=(0.7, 0.7))
    sc = SelfContact(v, f, stiffness=1.0, thickness=0.5)
    # the nearest two-ring triangles, 0.71 edges away, are listed (reach 0.75) but not touched
    assert np.all(sc.force(v) == 0.0) and sc.active == 0
    bent = v.copy()
    bent[:, 2] = 0.3 * np.sin(3 * v[:, 0])          # radius of curvature ≥ 1.1 m ≫ h
    assert np.all(sc.force(bent) == 0.0)
    np.testing.assert_allclose(vertex_edge_length(v, f)[7 * 15 + 7],
                               (4 * 0.05 + 4 * 0.05 * np.sqrt(2)) / 8, rtol=1e-12)


def test_the_pair_list_follows_large_moves():
    v, f = _two_sheets(gap=0.2)
    sc = SelfContact(v, f, stiffness=1.0, thickness=0.5)
    assert np.all(sc.force(v) == 0) and sc.builds == 1
    x = v.copy()
    x[25:, 2] -= 0.19                                 # the top sheet drops to 1 cm
    assert np.abs(sc.force(x)).max() > 0 and sc.builds == 2


def _pressed_sheets(self_contact):
    # The bottom sheet is pinned; the top one, 3 cm above, is pushed down by a load.
    v, f = _two_sheets(gap=0.03, n=9)
    edges, _ = mesh_edges(f)
    rest = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    bottom = np.arange(len(v)) < len(v) // 2
    corners = ~bottom & np.isin(np.arange(len(v)) - len(v) // 2, [0, 8, 72, 80])
    cons = Constraints(v, [ConstraintSpec("pin", bottom),
                           ConstraintSpec("axis", corners, axis=(0.0, 0.0, 1.0))])
    return v, solve(v, f, rest, vertex_direction=np.zeros((len(v), 3)), vertex_wavelength=0.1,
                    vertex_regularity=0.1, vertex_side=0.0, constraints=cons,
                    forces={"load": (0.0, 0.0, -2.0)},
                    params=SolverParams(self_contact=self_contact, max_iterations=4000,
                                        allow_unconverged=not self_contact))


def test_a_sheet_pressed_onto_another_rests_on_it_at_the_thickness():
    v, res = _pressed_sheets(True)
    top = res.vertex_position[len(v) // 2:]
    # thickness: half the mean edge at a vertex, 0.0125 (valence 4) to 0.0151 (valence 8)
    assert res.converged and res.residual < 1e-3
    assert top[:, 2].min() > 0.5 * 0.0125, top[:, 2].min()   # held off the bottom sheet
    assert top[:, 2].max() < 1.5 * 0.0151                    # and it did come down onto it
    _, free = _pressed_sheets(False)
    assert free.vertex_position[len(v) // 2:, 2].min() < -0.01   # without it: falls through


def test_cushion_holds_a_pressed_sheet_inside_its_layer_and_converges():
    v, f = grid_mesh(11, 11, size=(0.5, 0.5))
    v[:, 2] = 0.02
    edges, _ = mesh_edges(f)
    rest = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    ground = build_colliders([{"type": "sphere", "center": [0, 0, -0.3], "radius": 0.3,
                               "margin": 0.002}])
    pins = np.isclose(np.abs(v[:, 0]), 0.25)
    cons = Constraints(v, [ConstraintSpec("pin", pins)])
    res = solve(v, f, rest, vertex_direction=np.zeros((len(v), 3)), vertex_wavelength=0.1,
                vertex_regularity=0.1, vertex_side=0.0, constraints=cons, colliders=ground,
                forces={"load": (0.0, 0.0, -0.5)}, params=SolverParams())
    assert res.converged and res.residual < 1e-3
    sd = ground.colliders[0].signed_distance(res.vertex_position)
    h = 0.5 * vertex_edge_length(v, f)
    touching = sd < 0.002 + h
    assert touching.sum() > 5
    assert sd.min() >= 0.002 - 1e-12
    # the cushion balances the load: pressed vertices sit inside it, not on the backstop
    assert np.median(sd[touching & ~pins]) > 0.002 + 0.05 * h.mean()


def test_cushion_force_and_stiffness():
    plane = build_colliders([{"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1],
                              "margin": 0.01}]).colliders
    x = np.array([[0, 0, 0.015], [0, 0, 0.035], [0, 0, 0.2]])   # reach 0.01 + 0.02 + 0.01
    cushion = ColliderCushion(plane, np.full(3, 0.02), stiffness=3.0)
    out = cushion.force(x, np.zeros((3, 3)))
    np.testing.assert_allclose(out, [[0, 0, 3.0 * (0.03 - 0.015)], [0, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(cushion.diag, [3.0, 3.0, 0.0])   # listed within the skin


def test_settle_laplacian_weights_are_bounded_on_crumpled_triangles():
    x = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1e-9, 0], [0.5, -1, 0]], float)
    lap = cotangent_laplacian(x, np.array([[0, 1, 2], [0, 3, 1]]))
    assert np.abs(lap.toarray()).max() <= MAX_COT + 1.0


def test_parts_touching_at_rest_are_not_pushed_apart():
    # two parallel triangles 0.05 apart at rest, thickness 0.2 × edge ≈ 0.2: capped at
    # REST_CAP (0.6) × the rest distance, the rest state carries no contact, nor does the cap's
    # distance; pressed closer, the pair resists
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, 0.05], [1.2, 0.2, 0.05],
                  [0.2, 1.2, 0.05]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    sc = SelfContact(v, f, stiffness=2.0, thickness=0.2)
    assert sc.energy(v) == 0.0 and sc.active == 0
    assert len(sc.pair_vertex) > 0                      # listed, within reach
    closer = v.copy()
    closer[3:, 2] = REST_CAP * 0.05
    assert sc.energy(closer) == 0.0
    closer[3:, 2] = 0.02
    assert sc.energy(closer) > 0.0 and sc.active > 0
    assert sc.pair_thickness.min() == pytest.approx(REST_CAP * 0.05)   # the nearest pair
