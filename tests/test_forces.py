"""Forces of the fold solver: membrane FEM, curvature, compression, against references."""
import numpy as np
import pytest

from foldgen.solver.forces import (ForceModel, areal_compression, mean_curvature,
                                   membrane_force, vertex_side_bias)
from foldgen.solver.rest import RestModel
from foldgen.surface.topology import mesh_edges

from reference_forces import (areal_compression_reference, grid_mesh, icosphere,
                              mean_curvature_reference, membrane_reference)

LAM, MU = 0.5, 1.0


def _perturbed_case(seed=0, nx=6, ny=5):
    rng = np.random.default_rng(seed)
    v, f = grid_mesh(nx, ny, size=(0.5, 0.4))
    edges, _ = mesh_edges(f)
    base_len = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    rest_len = base_len * rng.uniform(0.9, 1.3, len(edges))
    x = v + rng.normal(scale=0.01, size=v.shape)
    return v, f, rest_len, x


def _model(v, f, rest_len, backend="numba", **kw):
    rest = RestModel(v, f, rest_len)
    args = dict(stretch_stiffness=MU, incompressibility=LAM, curvature_stiffness=1.0,
                pressure=1.0, vertex_wavelength=0.05, vertex_bias=0.0, backend=backend)
    args.update(kw)
    return rest, ForceModel(rest, **args)


def test_membrane_matches_paper_reference_on_all_backends():
    v, f, rest_len, x = _perturbed_case()
    rest, model = _model(v, f, rest_len)
    ref_force, ref_energy = membrane_reference(x, f, rest_len[rest.face_edges], LAM, MU)
    assert np.abs(ref_force).max() > 1e-3          # the check is not about zeros
    geom = model.geometry(x)
    np.testing.assert_allclose(geom.membrane, ref_force, rtol=1e-10, atol=1e-13)
    assert geom.energy == pytest.approx(ref_energy, rel=1e-12)
    npf, npe = membrane_force(x, rest.faces, rest.tri_shape_gradient, rest.tri_rest_area,
                              LAM, MU)
    np.testing.assert_allclose(npf, ref_force, rtol=1e-10, atol=1e-13)


def test_membrane_force_is_minus_energy_gradient():
    v, f, rest_len, x = _perturbed_case(seed=3)
    rest, model = _model(v, f, rest_len)
    force = model.geometry(x).membrane.copy()
    assert np.linalg.norm(force) > 1e-2
    h = 1e-6
    fd = np.zeros_like(x)
    for i in range(len(x)):
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, c] += h
            xm[i, c] -= h
            fd[i, c] = -(model.geometry(xp).energy - model.geometry(xm).energy) / (2 * h)
    np.testing.assert_allclose(force, fd, rtol=1e-5, atol=1e-8 * np.abs(force).max())


def test_rest_state_gives_zero_force_flat_and_curved():
    for v, f in (grid_mesh(7, 6), icosphere(2, radius=0.3)):
        edges, _ = mesh_edges(f)
        rest_len = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
        for backend in ("numba", "numpy"):
            _, model = _model(v, f, rest_len, backend=backend, vertex_bias=0.3)
            geom = model.geometry(v)
            total = model.total(geom, np.zeros(len(v)))
            assert np.abs(geom.compression).max() < 1e-12
            assert np.abs(total).max() < 1e-12


def test_rigid_motion_rotates_forces():
    v, f, rest_len, x = _perturbed_case(seed=5)
    _, model = _model(v, f, rest_len, vertex_bias=0.1)
    kstar = np.sin(np.arange(len(v)))
    g = model.geometry(x)
    base_total = model.total(g, kstar).copy()
    base_kappa, base_ca = g.kappa.copy(), g.compression.copy()
    angle = 0.7
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    moved = x @ R.T + np.array([0.3, -1.0, 2.0])
    g2 = model.geometry(moved)
    np.testing.assert_allclose(g2.kappa, base_kappa, atol=1e-9)
    np.testing.assert_allclose(g2.compression, base_ca, atol=1e-12)
    np.testing.assert_allclose(model.total(g2, kstar), base_total @ R.T,
                               atol=1e-10)
    assert np.abs(base_total).max() > 1e-3


def test_sphere_mean_curvature_is_inverse_radius():
    r = 0.37
    v, f = icosphere(4, radius=r)
    nbr = -np.ones((len(v), 2), dtype=np.int64)
    kappa, normal, _ = mean_curvature(v, f, nbr)
    assert np.abs(kappa * r - 1).max() < 0.01
    assert np.all(np.einsum("nc,nc->n", normal, v / r) > 0.999)
    ref_kappa, _ = mean_curvature_reference(v, f)
    np.testing.assert_allclose(kappa, ref_kappa, rtol=1e-10)


def test_boundary_curvature_is_one_sided_and_consistent():
    # Cylinder patch z = sqrt(R² − x²) − R: H = 1/2R everywhere, boundary rows included; the
    # open fan's cotangent sum alone would give the boundary rows a wrong value (trap 1).
    R = 0.4
    v, f = grid_mesh(31, 21, size=(0.6, 0.4))
    v[:, 2] = np.sqrt(R**2 - v[:, 0] ** 2) - R
    edges, _ = mesh_edges(f)
    rest_len = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    rest, model = _model(v, f, rest_len)
    kappa = model.geometry(v).kappa
    top = np.isclose(v[:, 1], 0.2) & (np.abs(v[:, 0]) < 0.25)
    interior = (np.abs(v[:, 1]) < 0.15) & (np.abs(v[:, 0]) < 0.25)
    assert np.abs(kappa[interior] * 2 * R - 1).max() < 0.02
    assert np.abs(kappa[top] * 2 * R - 1).max() < 0.02
    np.testing.assert_allclose(rest.vertex_kappa0, kappa, atol=1e-12)


def test_areal_compression_exact_on_scaled_triangles():
    v, f = grid_mesh(5, 4)
    edges, _ = mesh_edges(f)
    rest_len = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    rest = RestModel(v, f, rest_len)
    for s in (0.5, 0.8, 1.0, 1.3):
        ca = areal_compression(v * s, f, rest.tri_rest_area)
        np.testing.assert_allclose(ca, 1 - s**2, atol=1e-14)
        np.testing.assert_allclose(ca, areal_compression_reference(v * s, f, rest.tri_rest_area),
                                   atol=1e-14)


def test_numba_kernels_equal_numpy_backend():
    v, f, rest_len, x = _perturbed_case(seed=9, nx=9, ny=8)
    _, fast = _model(v, f, rest_len, backend="numba", vertex_bias=np.linspace(-1, 1, len(v)),
                     loads={"gravity": (0.0, 0.0, -9.81), "density": 0.2, "load": (0.1, 0, 0)})
    _, slow = _model(v, f, rest_len, backend="numpy", vertex_bias=np.linspace(-1, 1, len(v)),
                     loads={"gravity": (0.0, 0.0, -9.81), "density": 0.2, "load": (0.1, 0, 0)})
    kstar = np.cos(np.arange(len(v)) * 0.3) * 5
    ga, gb = fast.geometry(x), slow.geometry(x)
    for name in ("membrane", "normal", "area", "kappa", "compression"):
        np.testing.assert_allclose(getattr(ga, name), getattr(gb, name), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(fast.fold_drive(kstar), slow.fold_drive(kstar))
    np.testing.assert_allclose(fast.total(ga, kstar), slow.total(gb, kstar), rtol=1e-10,
                               atol=1e-12)
    ref_ca = areal_compression_reference(x, f, RestModel(v, f, rest_len).tri_rest_area)
    np.testing.assert_allclose(ga.compression, ref_ca, atol=1e-13)


def test_pressure_and_curvature_signs():
    # A compressed sheet with a bump: pressure pushes the crest further out (κ* > 0), the
    # curvature force pulls it back; both act along the normal only.
    v, f = grid_mesh(11, 11, size=(0.2, 0.2))
    edges, _ = mesh_edges(f)
    rest_len = 1.2 * np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    x = v.copy()
    x[:, 2] = 0.002 * np.exp(-(x[:, 0] ** 2 + x[:, 1] ** 2) / 0.002)
    c = np.argmin(np.linalg.norm(v[:, :2], axis=1))
    _, push = _model(v, f, rest_len, curvature_stiffness=0.0)
    _, pull = _model(v, f, rest_len, pressure=0.0)
    g = push.geometry(x)
    assert g.kappa[c] > 0 and g.compression[c] > 0
    assert push.total(g, np.full(len(v), 1e3))[c, 2] > 0
    g = pull.geometry(x)
    assert pull.total(g, np.zeros(len(v)))[c, 2] < 0


def test_side_bias_seeded_and_signed():
    side = np.array([0, 0, 1, -1, 0])
    a = vertex_side_bias(side, 0.02, seed=4)
    np.testing.assert_array_equal(a, vertex_side_bias(side, 0.02, seed=4))
    assert not np.array_equal(a, vertex_side_bias(side, 0.02, seed=5))
    assert a[2] == 0.02 and a[3] == -0.02 and np.all(np.abs(a) <= 0.02)


def test_settle_bending_is_conservative_and_free_on_the_fold_band():
    from foldgen.solver.settle import SettleBending, cotangent_laplacian
    from foldgen.solver.forces import mean_curvature

    rng = np.random.default_rng(2)
    n = 9
    g = np.linspace(0.0, 1.0, n)
    xx, yy = np.meshgrid(g, g)
    x0 = np.column_stack([xx.ravel(), yy.ravel(), 0.05 * np.sin(2 * np.pi * xx.ravel())])
    faces = np.array([[i * n + j, i * n + j + 1, (i + 1) * n + j + 1] for i in range(n - 1)
                      for j in range(n - 1)] + [[i * n + j, (i + 1) * n + j + 1, (i + 1) * n + j]
                                                for i in range(n - 1) for j in range(n - 1)])
    lap = cotangent_laplacian(x0, faces)
    np.testing.assert_allclose(lap @ np.ones(len(x0)), 0.0, atol=1e-12)
    bnbr = -np.ones((len(x0), 2), dtype=np.int64)        # interior formula everywhere
    kappa, normal, area = mean_curvature(x0, faces, bnbr)
    bend = SettleBending(x0, faces, area, normal, kappa, np.full(len(x0), 0.3))
    # the start shape keeps its own curvature: no force there
    np.testing.assert_allclose(bend.force(x0), 0.0, atol=1e-10)
    # force = −∂E/∂x (central differences), E quadratic in x
    x = x0 + 0.01 * rng.standard_normal(x0.shape)
    f = bend.force(x)
    for i, c in [(10, 2), (40, 0), (33, 1)]:
        e = np.zeros_like(x)
        e[i, c] = 1e-6
        fd = -(bend.energy(x + e) - bend.energy(x - e)) / 2e-6
        assert abs(fd - f[i, c]) < 1e-6 * max(1.0, abs(f[i, c])), (fd, f[i, c])
    # a flat reference penalises the fold: the force pushes the crest back down
    flat = SettleBending(x0, faces, area, normal, np.zeros(len(x0)), np.full(len(x0), 0.3))
    crest = np.argmax(x0[:, 2] * (np.abs(x0[:, 1] - 0.5) < 0.2))
    assert flat.force(x0)[crest, 2] < 0


def test_foundation_force_is_minus_energy_gradient_and_zero_at_base():
    from foldgen.solver.foundation import Foundation

    v, f = icosphere(2)
    fd = Foundation(v, f, stiffness=0.7, stretch_stiffness=2.0, vertex_wavelength=0.3)
    np.testing.assert_array_equal(fd.force(v), 0.0)
    assert fd.energy(v) == 0.0
    rng = np.random.default_rng(3)
    x = v + rng.normal(scale=0.02, size=v.shape)
    force = fd.force(x)
    h = 1e-6
    for i, c in [(0, 0), (5, 1), (17, 2), (30, 0)]:
        xp, xm = x.copy(), x.copy()
        xp[i, c] += h
        xm[i, c] -= h
        fd_grad = (fd.energy(xp) - fd.energy(xm)) / (2 * h)
        np.testing.assert_allclose(force[i, c], -fd_grad, rtol=1e-6, atol=1e-12)
    # tangential motion is free, normal motion is restored
    t = np.cross(fd.normal, [0.3, 0.5, 0.8])
    np.testing.assert_allclose(fd.force(v + 1e-3 * t), 0.0, atol=1e-14)
    out = fd.force(v + 1e-3 * fd.normal)
    assert (np.einsum("nc,nc->n", out, fd.normal) < 0).all()


def test_foundation_stiffness_per_unit_area_is_resolution_independent():
    from foldgen.solver.foundation import Foundation, vertex_base_area

    lam = 0.2
    for n in (6, 12):
        v, f = grid_mesh(n, n, size=(1.0, 1.0))
        fd = Foundation(v, f, stiffness=1.5, stretch_stiffness=1.0, vertex_wavelength=lam)
        np.testing.assert_allclose(vertex_base_area(v, f).sum(), 1.0)
        # a uniform lift d along the normal costs ½ k μ/ν² d² per unit area
        d = 0.01
        np.testing.assert_allclose(fd.energy(v + d * fd.normal),
                                   0.5 * 1.5 / (lam / (2 * np.pi)) ** 2 * d ** 2, rtol=1e-12)
