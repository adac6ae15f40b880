"""Remeshing between growth stages (remesh.between_stages, foldgen/pipeline/stage_remesh.py).

The test suite runs in strict mode (tests/conftest.py sets FOLDGEN_STRICT=1): every batched
remesh operation of these passes is checked by foldgen.remesh.invariants, and a fixed vertex
that a pass moved raises.
"""
import numpy as np
import foldgen.remesh.remesh as remesh_module
from foldgen.analysis.variant import measure_material
from foldgen.remesh import RemeshParams
from foldgen.remesh.remesh import strict_from_env
from foldgen.solver import SolverParams, solve
from foldgen.solver.constraints import Constraints, ConstraintSpec
from foldgen.solver.level import Level, LevelOptions
from foldgen.pipeline.stage_remesh import BetweenStages, StageRemesh
from foldgen.surface.topology import mesh_edges

from reference_forces import grid_mesh, tarp_problem


def _tiny_level(n=11, size=0.2):
    """A size × size sheet of (n−1)² checkerboard cells, left and right edges pinned, grown
    ×1.5 along x (target rest lengths), λ = 8 edges (the pre-solve refinement's), as the
    solver's one level."""
    v, f = grid_mesh(n, n, size=(size, size))
    edges, _ = mesh_edges(f)
    e = v[edges[:, 1]] - v[edges[:, 0]]
    length = np.linalg.norm(e, axis=1)
    target = length * np.sqrt(1.0 + 1.25 * (e[:, 0] / length) ** 2)
    pins = np.isclose(np.abs(v[:, 0]), size / 2)
    cons = Constraints(v, [ConstraintSpec("pin", pins, name="sides")])
    d = np.tile([1.0, 0.0, 0.0], (len(v), 1))
    level = Level.build(vertices=v, faces=f, edge_rest_length=target,
                        wavelength=np.full(len(v), 0.16), bias=np.zeros(len(v)), direction=d,
                        regularity=np.full(len(v), 0.05), anisotropy=None, constraints=cons,
                        colliders=None, options=LevelOptions())
    return level, pins


def _ridge(v, height=0.04, sigma=0.02):
    """Positions with a smooth ridge along y at x = 0 (a Gaussian of ``height``, ``sigma``):
    its vertex normals turn by more than stage_normal_angle (40°) along the 0.02 m edges of
    the crest's flanks, by less once split (measured: 62 splits, no collapse; at height 0.03
    none); flat elsewhere."""
    x = v.copy()
    x[:, 2] = height * np.exp(-0.5 * (v[:, 0] / sigma) ** 2)
    return x


def test_strict_mode_is_on_in_the_test_suite():
    # the invariant checks below run because of this (tests/conftest.py)
    assert strict_from_env()


def test_stage_boundary_remesh_is_exact_where_nothing_was_split(monkeypatch):
    level, pins = _tiny_level()
    v = level.vertices
    n_stages = 2
    stage_rest = level.base_length * (level.target_length / level.base_length) ** 0.5
    x = level.constraints.apply(_ridge(v))
    checks = []
    real = remesh_module.assert_invariants
    monkeypatch.setattr(remesh_module, "assert_invariants",
                        lambda *a, **k: (checks.append(k.get("where")), real(*a, **k)))
    hook = BetweenStages(StageRemesh(RemeshParams(between_stages=True)), level,
                         regularity=np.full(len(v), 0.05), anisotropy=None,
                         options=LevelOptions(), n_stages=n_stages)
    new_level, x_new, rest_new, ratio = hook(level, x, stage_rest, 1)
    rec = hook.records[0]
    # the crest was refined, nothing was collapsed, and strict mode checked every operation
    assert rec["splits"] > 0 and rec["collapses"] == 0 and rec["sliver_collapses"] == 0
    assert any("split" in w for w in checks)
    n = len(v)
    assert len(x_new) == n + rec["splits"] + rec["sliver_splits"]
    # splits append vertices: the old ones keep their index and, bit for bit, their position
    assert np.array_equal(x_new[:n], x)
    # pins: the old ones and the new ones between two of them are fixed, where they were
    fixed = ~new_level.free
    assert np.array_equal(fixed[:n], pins)
    assert np.array_equal(new_level.constraints.apply(x_new)[fixed], x_new[fixed])
    assert np.array_equal(x_new[:n][pins], v[pins])
    # the rest metric is carried: every edge that is still there keeps its stage rest length,
    # its target and its base length exactly; the stage ratio is (target / base)^(1/S)
    old = {tuple(e): i for i, e in enumerate(level.rest.edges.tolist())}
    kept = [(j, old[tuple(e)]) for j, e in enumerate(new_level.rest.edges.tolist())
            if tuple(e) in old and max(e) < n]
    j, i = np.array(kept).T
    assert len(kept) > 0.5 * len(level.rest.edges)
    assert np.array_equal(new_level.target_length[j], level.target_length[i])
    assert np.array_equal(new_level.base_length[j], level.base_length[i])
    # (a flipped diagonal gets the far corners' laid-flat length; the others keep theirs)
    assert np.mean(rest_new[j] == stage_rest[i]) > 0.9
    assert np.array_equal(ratio, (new_level.target_length / new_level.base_length) ** 0.5)
    # the base positions and κ0 are carried (flat: κ0 = 0), not the folded ones
    assert np.array_equal(new_level.vertices[:n], v)
    assert np.all(new_level.vertices[:, 2] == 0.0)
    assert np.all(new_level.rest.vertex_kappa0 == 0.0)


def test_a_pass_bisects_at_most_once():
    # A sharper ridge asks for finer edges, but one pass halves the crest's edges once (the
    # sizing's floor at half the local edge, bending splits above 2 · λ/16): measured, height
    # 0.05 asks for 154 splits unfloored and gets the 62 of height 0.04.
    counts = []
    for height in (0.04, 0.05):
        level, _ = _tiny_level()
        hook = BetweenStages(StageRemesh(RemeshParams(between_stages=True)), level,
                             regularity=np.full(len(level.vertices), 0.05), anisotropy=None,
                             options=LevelOptions(), n_stages=2)
        stage_rest = level.base_length * (level.target_length / level.base_length) ** 0.5
        hook(level, level.constraints.apply(_ridge(level.vertices, height)), stage_rest, 1)
        counts.append(hook.records[0]["splits"])
    assert counts[0] == counts[1] > 0


def test_a_pass_with_nothing_to_do_keeps_the_level():
    level, _ = _tiny_level()
    hook = BetweenStages(StageRemesh(RemeshParams(between_stages=True)), level,
                         regularity=np.full(len(level.vertices), 0.05), anisotropy=None,
                         options=LevelOptions(), n_stages=2)
    x = level.vertices.copy()
    out = hook(level, x, level.base_length.copy(), 1)
    assert out[0] is level and out[1] is x
    assert hook.records[0]["splits"] == 0 and hook.records[0]["flips"] == 0
    assert hook.mesh() is None


def test_the_hook_is_not_built_where_no_stage_boundary_can_be_remeshed():
    level, _ = _tiny_level()
    kw = dict(regularity=np.full(len(level.vertices), 0.05), anisotropy=None,
              options=LevelOptions())
    off = StageRemesh(RemeshParams())
    assert off.between_stages([level], warm=False, keep_stages=False, n_stages=3, **kw) == (
        None, "")
    on = StageRemesh(RemeshParams(between_stages=True))
    hook, reason = on.between_stages([level], warm=False, keep_stages=False, n_stages=3, **kw)
    assert isinstance(hook, BetweenStages) and reason == ""
    for args, word in (({"n_stages": 1}, "one stage"), ({"warm": True}, "warm"),
                       ({"keep_stages": True}, "keep_stages")):
        call = dict(warm=False, keep_stages=False, n_stages=3)
        call.update(args)
        hook, reason = on.between_stages([level], **call, **kw)
        assert hook is None and word in reason
    hook, reason = on.between_stages([level, level], warm=False, keep_stages=False,
                                     n_stages=3, **kw)
    assert hook is None and "coarse levels" in reason


def _tarp_solve(stage_remesh, **params):
    v, f, rest, d, pins = tarp_problem(wavelength=0.1, size=0.5)
    cons = Constraints(v, [ConstraintSpec("pin", pins)])
    res = solve(v, f, rest, vertex_direction=d, vertex_wavelength=0.1, vertex_regularity=0.1,
                vertex_side=0.0, params=SolverParams(**params), constraints=cons, seed=3,
                stage_remesh=stage_remesh)
    return v, f, rest, pins, res


def test_key_off_is_the_solve_without_it_bit_for_bit():
    _, _, _, _, a = _tarp_solve(None)
    _, _, _, _, b = _tarp_solve(StageRemesh(RemeshParams()))
    assert a.iterations == b.iterations
    assert np.array_equal(a.vertex_position, b.vertex_position)
    assert np.array_equal(a.edge_rest_length, b.edge_rest_length)
    assert b.mesh is None and b.stage_remesh == []


def test_folds_curvature_refines_between_stages_within_the_robustness_rule():
    """The 0.5 m tarp (λ 0.1 on λ/8, ×1.5 in two stages): after stage 1 the forming crests
    turn more than stage_normal_angle (40°) per edge and are split; the folds on the refined
    mesh keep λ within 10 %, the area gain within 3 % and cross nowhere (measured: 154
    splits, 1,681 → 1,835 vertices, 642 → 721 iterations)."""
    v, f, rest, pins, res = _tarp_solve(StageRemesh(RemeshParams(between_stages=True)))
    assert res.converged
    (rec,) = res.stage_remesh
    assert rec["stage"] == 1 and rec["splits"] >= 50 and rec["collapses"] == 0
    mesh = res.mesh
    assert mesh is not None and len(mesh.vertices) == len(v) + rec["splits"] + rec["sliver_splits"]
    assert res.vertex_position.shape == mesh.vertices.shape
    # the pins held: the input's pinned vertices, and the ones split between them, at rest
    assert mesh.fixed.sum() >= pins.sum()
    assert np.array_equal(res.vertex_position[mesh.fixed], mesh.vertices[mesh.fixed])
    m = measure_material(mesh.vertices, mesh.faces, res.vertex_position,
                         np.array([1.0, 0.0, 0.0]), 0.1, mesh.edge_target_length)
    assert abs(m["wavelength"] / 0.1 - 1) < 0.10
    assert abs(m["area_gain"] / m["expected_area_gain"] - 1) < 0.03
    assert m["self_intersections"] == 0
    # the same solve without the key, for the record of what it changes
    _, _, _, _, off = _tarp_solve(None)
    m0 = measure_material(v, f, off.vertex_position, np.array([1.0, 0.0, 0.0]), 0.1, rest)
    assert abs(m["wavelength"] - m0["wavelength"]) < 0.1 * 0.1


def test_non_rebuildable_constraints_skip_the_pass():
    level, pins = _tiny_level()

    class Pins:                      # not a foldgen Constraints: cannot be rebuilt
        fixed_mask = pins

        def apply(self, x):
            return x

        def project_velocity(self, v):
            return v

    level.constraints = Pins()
    hook = BetweenStages(StageRemesh(RemeshParams(between_stages=True)), level,
                         regularity=np.full(len(level.vertices), 0.05), anisotropy=None,
                         options=LevelOptions(), n_stages=2)
    x = _ridge(level.vertices)
    out = hook(level, x, level.base_length.copy(), 1)
    assert out[0] is level and "cannot be rebuilt" in hook.records[0]["skipped"]


SHEET = """
name = "stage-remesh"
seed = 3
[surface]
primitive = "grid"
size = [0.5, 0.5]
edge_length = 0.0125
[[expansion]]
factor = 1.5
[folds]
wavelength = 0.1
regularity = 0.1
[[constraint]]
select = { groups = ["left", "right"] }
[remesh]
between_stages = true
"""


def test_the_pipeline_adopts_the_mesh_the_solve_ended_on(tmp_path):
    from foldgen.pipeline.adapt import adopt_remeshed, stage_remesh_of
    from foldgen.pipeline.contracts import SolveInput
    from foldgen.pipeline.stages import prepare_solve
    from foldgen.recipe import load_recipe

    path = tmp_path / "sheet.toml"
    path.write_text(SHEET)
    model = load_recipe(path).model
    prep = prepare_solve(SolveInput.of(model))
    spec = stage_remesh_of(prep.surface, prep.expansion, model.remesh)
    assert spec is not None and stage_remesh_of(prep.surface, prep.expansion, {}) is None
    # prepare_solve carries it into the solve's keywords (stages.PreparedSolve.stage_remesh)
    assert prep.stage_remesh is not None
    res = solve(prep.surface.vertices, prep.surface.faces, prep.edge_rest_length,
                **prep.solve_kwargs())
    assert res.converged and res.mesh is not None
    new = adopt_remeshed(prep, res)
    s, e = new.surface, new.expansion
    n = s.n_vertices
    assert n == len(res.vertex_position) > prep.surface.n_vertices
    assert len(new.edges) == len(new.edge_rest_length) == len(e.edge_growth)
    for name in ("vertex_direction", "vertex_wavelength", "vertex_side", "vertex_factor",
                 "vertex_stretch"):
        assert len(getattr(e, name)) == n
    assert e.vertex_side.dtype == prep.expansion.vertex_side.dtype
    # the pinned groups, carried, select exactly the fixed vertices of the new mesh
    assert np.array_equal(s.vertex_groups["left"] | s.vertex_groups["right"], res.mesh.fixed)
    assert np.array_equal(new.constraints.fixed_mask, res.mesh.fixed)
    # growth ×1.5 along x: the carried target / base of every edge stays within 1 .. 1.5
    assert e.edge_growth.min() > 1 - 1e-9 and e.edge_growth.max() < 1.5 + 1e-9
    assert s.corner_uv is not None and s.corner_uv.shape == (s.n_faces, 3, 2)
    assert new.remesh_stats["between_stages"][0]["splits"] == res.stage_remesh[0]["splits"]
    m = measure_material(s.vertices, s.faces, res.vertex_position, np.array([1.0, 0, 0]), 0.1,
                         new.edge_rest_length, corner_uv=s.corner_uv)
    assert abs(m["wavelength"] / 0.1 - 1) < 0.10 and m["self_intersections"] == 0
    # a solve that kept its mesh leaves the prepared solve's arrays as they were
    same = adopt_remeshed(prep, solve(prep.surface.vertices, prep.surface.faces,
                                      prep.edge_rest_length,
                                      **{**prep.solve_kwargs(), "stage_remesh": None}))
    assert same.surface is prep.surface and same.edge_rest_length is prep.edge_rest_length
