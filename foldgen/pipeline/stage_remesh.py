"""Remeshing between growth stages (paper §4.2, §4.6; ``remesh.between_stages``).

The solver takes a :class:`StageRemesh` (``solve(..., stage_remesh=)``) and asks it for its
between-stage hook (:meth:`StageRemesh.between_stages`), which the schedule calls after every
stage but the last (schedule.run_schedule ``remesh_between``); the solver package itself does
not import the remesher.

After each stage's equilibrium but the last, the mesh is remeshed where the forming folds
bend: the sizing is recomputed on the current positions (``remesh.sizing.sizing_field``:
λ/N where the growth folds, growth gradient, and the normal turn of the folds now formed),
capped by the mesh's own local edge length so nothing is coarsened, and one
``remesh.remesh_pass`` runs on a state whose rest metric is the stage's rest lengths. What the
stage solve reads per vertex and per edge is carried through every operation:

* edge metrics ``target`` (the final rest length, base × growth) and ``base`` (the base
  surface's length): the stage ratio of the new mesh is (target / base)^(1/S) per edge, as
  the unremeshed schedule's, so remeshed and untouched edges grow alike;
* per vertex the base positions, λ, the side bias, Λ, the anisotropy, κ0 and the base normal
  (κ0 carried, not recomputed from interpolated base positions, which lie on chords of a
  curved base), the growth direction (axial), the constraints' rest positions and one bool
  mask per constraint spec; the fixed vertices are locked (never moved, never removed);
* whatever the caller hands in :class:`StageRemesh` (the pipeline's vertex groups, attributes,
  the expansion's per-vertex fields, corner UVs), returned on the final mesh (:class:`StageMesh`).

Then the level is rebuilt on the new mesh (rest model, fold filter, foundation, contact
layers, step cap, constraints from the carried masks): positions are the remeshed current
positions (unchanged where nothing was split or collapsed), velocities start at zero as every
stage's do. A pass that does nothing keeps the level as it was. Only a one-level solve is
remeshed (a subdivision hierarchy solves its intermediate stages on its coarse level, whose
coarsening a remesh would break) and not a warm start (no intermediate stage).

Why here, in the pipeline package: the remesher (foldgen.remesh) works on arrays and knows
nothing of the solver, the solver knows nothing of the remesher (they are packages of one
floor, scripts/import_graph.py); this module is the one place that knows both, as adapt.py is
for the pre-solve refinement.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from foldgen.errors import MeshError
from foldgen.remesh import RemeshParams, RemeshState, remesh_pass, sizing_field
from foldgen.remesh.remesh import edge_measure, strict_from_env
from foldgen.remesh.sizing import vertex_growth_from_edges
from foldgen.solver.constraints import Constraints
from foldgen.solver.level import Level, LevelOptions

# Prefix of the caller's carried vertex data inside the remesh state.
_CARRY = "carry:"


@dataclass(frozen=True, eq=False)
class StageRemesh:
    """What remeshing between stages is asked with (``Solver(stage_remesh=...)``).

    Attributes
    ----------
    params : RemeshParams
        The ``[remesh]`` settings; nothing is remeshed unless ``params.between_stages``.
    vertex_data : dict[str, (n,) or (n,k)]
        Caller's per-vertex data on the input mesh, carried to the final mesh (float:
        interpolated; bool: set membership; int: copied; see foldgen.remesh.state).
    vertex_axial : tuple of str
        Names in ``vertex_data`` of (n,3) axial unit fields.
    corner_uv : (m,3,2) float64 or None
        Per face corner, carried (seams are never flipped across, moved or removed).
    """

    params: RemeshParams
    vertex_data: dict = field(default_factory=dict)
    vertex_axial: tuple = ()
    corner_uv: np.ndarray | None = None

    @property
    def enabled(self) -> bool:
        return bool(self.params.between_stages)

    def between_stages(self, levels: list, *, warm: bool, keep_stages: bool,
                       regularity: np.ndarray, anisotropy: np.ndarray | None,
                       options: LevelOptions, n_stages: int
                       ) -> tuple[BetweenStages | None, str]:
        """The schedule's hook for one solve (``Solver.run`` calls this), or None with the
        reason the solve is not remeshed ("" when ``between_stages`` is off).

        Parameters
        ----------
        levels : list of Level
            The solve's levels, coarsest first.
        warm, keep_stages : bool
            As ``Solver.run`` takes them.
        regularity : (n,) float64
        anisotropy : (n,) float64 or None
        options : LevelOptions
        n_stages : int
        """
        if not self.enabled:
            return None, ""
        if n_stages < 2:
            return None, "one stage: no stage boundary"
        if warm:
            return None, "warm start: the last stage alone"
        if keep_stages:
            return None, "keep_stages: every stage's positions are handed out on one mesh"
        if len(levels) > 1:
            return None, ("coarse levels: the intermediate stages run on the subdivision's "
                          "coarse mesh")
        return BetweenStages(self, levels[0], regularity=regularity, anisotropy=anisotropy,
                             options=options, n_stages=n_stages), ""


@dataclass(eq=False)
class StageMesh:
    """The mesh a solve with remeshing between stages ended on (``SolveResult.mesh``).

    Attributes
    ----------
    vertices : (n',3) float64
        Base positions (interpolated on new vertices).
    faces : (m',3) int32
    edge_target_length : (E',) float64
        The final rest length of each canonical edge (base × growth, carried).
    edge_base_length : (E',) float64
        The base length of each edge, carried (for a split edge: half; not the chord of the
        interpolated base positions on a curved base).
    fixed : (n',) bool
        Vertices the constraints fix.
    constraints : Constraints or None
        Rebuilt on the final mesh.
    vertex_data : dict
        :attr:`StageRemesh.vertex_data` on the final mesh.
    corner_uv : (m',3,2) float64 or None
    """

    vertices: np.ndarray
    faces: np.ndarray
    edge_target_length: np.ndarray
    edge_base_length: np.ndarray
    fixed: np.ndarray
    constraints: Any
    vertex_data: dict
    corner_uv: np.ndarray | None


class BetweenStages:
    """The schedule's between-stage hook (schedule.run_schedule ``remesh_between``).

    Parameters
    ----------
    spec : StageRemesh
    level : Level
        The one level of the solve, as built.
    regularity : (n,) float64
    anisotropy : (n,) float64 or None
        The fold filter's fields (the level keeps them only inside its filter factory).
    options : LevelOptions
        The solve's, to rebuild the level.
    n_stages : int

    Attributes
    ----------
    records : list of dict
        One per call: stage, splits, collapses, flips, vertices/faces before and after,
        seconds (remesh, rebuild), or ``skipped`` with its reason.
    """

    def __init__(self, spec: StageRemesh, level: Level, *, regularity: np.ndarray,
                 anisotropy: np.ndarray | None, options: LevelOptions, n_stages: int):
        self.spec, self.options, self.n_stages = spec, options, int(n_stages)
        self.records: list[dict] = []
        self.changed = False
        n = len(level.vertices)
        cons = level.constraints
        self._rebuildable = cons is None or type(cons) is Constraints
        data: dict[str, np.ndarray] = {
            "base": level.vertices, "wavelength": level.wavelength, "bias": level.bias,
            "regularity": np.broadcast_to(np.asarray(regularity, np.float64), (n,)),
            "kappa0": level.rest.vertex_kappa0, "normal0": level.rest.vertex_normal0,
            "direction": _direction(level, n)}
        if anisotropy is not None:
            data["anisotropy"] = np.broadcast_to(np.asarray(anisotropy, np.float64), (n,))
        if type(cons) is Constraints:
            data["constraint_rest"] = cons.rest_positions
            for i, s in enumerate(cons.specs):
                data[f"constraint:{i}"] = np.asarray(s.vertex_mask, bool)
        for k, v in spec.vertex_data.items():
            data[_CARRY + k] = np.asarray(v)
        self._data = data
        self._axial = ("direction",) + tuple(_CARRY + k for k in spec.vertex_axial)
        self._corner_uv = spec.corner_uv
        self._target = level.target_length
        self._base = level.base_length
        self._level = level

    def __call__(self, level: Level, x: np.ndarray, rest_length: np.ndarray, stage: int
                 ) -> tuple[Level, np.ndarray, np.ndarray, np.ndarray]:
        """Remesh after ``stage``'s equilibrium ``x`` (n,3) at rest lengths ``rest_length``
        (E,); returns the level, positions (n',3), rest lengths (E',) and the per-edge stage
        ratio (E',) to go on with."""
        ratio = (self._target / self._base) ** (1.0 / self.n_stages)
        if not self._rebuildable:
            self.records.append({"stage": stage, "skipped": "constraints are not a "
                                 "foldgen Constraints (cannot be rebuilt on a new mesh)"})
            return level, x, rest_length, ratio
        t0 = time.perf_counter()
        p = stage_params(self.spec.params, self._data["wavelength"])
        strict = bool(p.strict) or strict_from_env()
        state = RemeshState(x, level.rest.faces, rest_length,
                            edge_metric={"target": self._target, "base": self._base},
                            vertex_data=self._data, vertex_axial=self._axial,
                            vertex_locked=~level.free, corner_uv=self._corner_uv)
        sizing, growth = stage_sizing(state, p)
        new, stats = remesh_pass(state, sizing, p, strict=strict, vertex_growth=growth)
        record = {"stage": stage, "vertices_in": state.n_vertices, "faces_in": state.n_faces,
                  "vertices": new.n_vertices, "faces": new.n_faces,
                  **{k: int(stats[k]) for k in ("splits", "collapses", "flips",
                                                "sliver_collapses", "sliver_splits")},
                  "remesh_seconds": time.perf_counter() - t0}
        self.records.append(record)
        work = sum(record[k] for k in ("splits", "collapses", "flips", "sliver_collapses",
                                       "sliver_splits"))
        if work == 0:
            record["rebuild_seconds"] = 0.0
            return level, x, rest_length, ratio
        t1 = time.perf_counter()
        level = self._rebuild(new, level)
        x_new = np.ascontiguousarray(new.vertex_position, dtype=np.float64)
        if level.constraints is not None:
            applied = np.ascontiguousarray(level.constraints.apply(x_new), dtype=np.float64)
            if strict and not np.array_equal(applied[~level.free], x_new[~level.free]):
                raise MeshError(f"remesh between stages (after stage {stage}): fixed vertices "
                                "moved; expected the constraints to hold them where they were")
            x_new = applied
        self._data = {k: v for k, v in new.vertex_data.items()}
        self._corner_uv = new.corner_uv
        self._target = new.edge_metric["target"]
        self._base = new.edge_metric["base"]
        self._level = level
        self.changed = True
        record["rebuild_seconds"] = time.perf_counter() - t1
        return (level, x_new, np.array(new.edge_rest_length, dtype=np.float64),
                (self._target / self._base) ** (1.0 / self.n_stages))

    def _rebuild(self, new: RemeshState, old: Level) -> Level:
        """The level on the remeshed state (module docstring)."""
        d = new.vertex_data
        n = new.n_vertices
        base = np.array(d["base"], dtype=np.float64)
        cons = None
        if "constraint_rest" in d:
            old_cons = old.constraints
            specs = [replace(s, vertex_mask=np.array(d[f"constraint:{i}"], bool))
                     for i, s in enumerate(old_cons.specs)]
            cons = Constraints(np.array(d["constraint_rest"], np.float64), specs,
                               faces=new.faces)
        level = Level.build(vertices=base, faces=new.faces,
                            edge_rest_length=np.array(new.edge_metric["target"]),
                            wavelength=np.array(d["wavelength"], np.float64),
                            bias=np.array(d["bias"], np.float64),
                            direction=np.array(d["direction"], np.float64),
                            regularity=np.array(d["regularity"], np.float64),
                            anisotropy=(np.array(d["anisotropy"], np.float64)
                                        if "anisotropy" in d else None),
                            constraints=cons, colliders=old.colliders, options=self.options)
        # κ0 and the base normals carried, not recomputed from the chords
        normal0 = np.array(d["normal0"], np.float64)
        normal0 /= np.maximum(np.linalg.norm(normal0, axis=1), 1e-300)[:, None]
        level.rest.vertex_kappa0 = np.array(d["kappa0"], np.float64)
        level.rest.vertex_normal0 = normal0
        level.base_length = np.array(new.edge_metric["base"], np.float64)
        level.filter_seconds = old.filter_seconds
        if len(level.vertices) != n:
            raise MeshError(f"remesh between stages: rebuilt level has {len(level.vertices)} "
                            f"vertices; expected {n}")
        return level

    @property
    def filter_seconds(self) -> float:
        """Time in the fold filter over every stage (carried across rebuilt levels)."""
        return float(self._level.filter_seconds)

    def mesh(self) -> StageMesh | None:
        """The final mesh, or None when no pass changed the input's."""
        if not self.changed:
            return None
        d = self._data
        level = self._level
        return StageMesh(vertices=level.vertices, faces=level.rest.faces,
                         edge_target_length=level.target_length,
                         edge_base_length=level.base_length, fixed=~level.free,
                         constraints=level.constraints,
                         vertex_data={k[len(_CARRY):]: v for k, v in d.items()
                                      if k.startswith(_CARRY)},
                         corner_uv=self._corner_uv)


def _direction(level: Level, n: int) -> np.ndarray:
    """The level's growth direction (n,3), zero where it has none (isotropic)."""
    if level.direction is None:
        return np.zeros((n, 3))
    return np.broadcast_to(level.direction, (n, 3))


def stage_params(params: RemeshParams, vertex_wavelength: np.ndarray) -> RemeshParams:
    """The pass's settings between stages: ``normal_angle`` = ``stage_normal_angle`` (the
    folded surface's own threshold: a λ/8 mesh folds with 12-70° per edge) and, unless set,
    ``min_length`` = λ_min / (2 N), so bending splits stop at λ/16 (at the default λ / (4 N)
    the ×2 quick tarp went from 1,991 to 20,730 vertices after its second stage, 18,809
    splits, and its third stage stalled)."""
    update: dict = {"normal_angle": params.stage_normal_angle}
    if params.min_length is None:
        update["min_length"] = (float(np.min(vertex_wavelength))
                                / (2 * params.edges_per_wavelength))
    return params.model_copy(update=update)


def stage_sizing(state: RemeshState, params: RemeshParams) -> tuple[np.ndarray, np.ndarray]:
    """Target edge length h (n,) between stages and the per-vertex growth (n,).

    h = min(the current mean edge length at each vertex (larger of rest and 3D), the sizing
    field of the current positions: λ/N in the base metric where the growth (target / base)
    folds, growth gradient, normal turn of the folds formed so far). The first term keeps the
    pass from coarsening anything (the pre-solve refinement and the input resolution stay);
    the second refines a mesh coarser than λ/N (``remesh.enabled = false``); the last is what
    refines the folds: along forming crests whose normals turn faster than ``normal_angle``
    per edge (the pass is given ``stage_normal_angle`` as its ``normal_angle``). Floored at
    half the local edge (one bisection a pass) and at 2 · min_length / split_ratio (where
    the bending splits stop): unfloored, the ×2 quick tarp refined 1,681 → 1,991 → 5,296 →
    11,550 vertices over its stages and its last stage did not converge.

    Parameters
    ----------
    state : RemeshState
        With ``edge_metric`` ``target`` and ``base`` and ``vertex_data["wavelength"]``.
    params : RemeshParams

    Returns
    -------
    sizing : (n,) float64
    growth : (n,) float64
    """
    edges = state.topology.edges
    n = state.n_vertices
    growth = vertex_growth_from_edges(edges, state.edge_metric["target"]
                                      / state.edge_metric["base"], n)
    length = edge_measure(state)
    total = np.bincount(edges.ravel(), weights=np.repeat(length, 2), minlength=n)
    local = total / np.maximum(np.bincount(edges.ravel(), minlength=n), 1)
    # λ/N holds in the base metric (λ is a material length): the stage's rest lengths have
    # grown by up to ``stretch`` at a vertex so far, so the λ/N edges of the pre-solve
    # refinement measure λ/N · stretch now (unscaled, every diagonal of the ×1.5 tarp was
    # split after its first stage: 6,400 splits, none for the folds' curvature)
    stretch = np.ones(n)
    np.maximum.at(stretch, edges.ravel(),
                  np.repeat(state.edge_rest_length / state.edge_metric["base"], 2))
    h = sizing_field(state.vertex_position, state.faces,
                     vertex_wavelength=state.vertex_data["wavelength"] * stretch,
                     vertex_growth=growth,
                     edges_per_wavelength=params.edges_per_wavelength,
                     growth_step=params.growth_step, normal_angle=params.normal_angle,
                     max_length=float(length.max()), min_length=params.min_length,
                     edge_rest_length=state.edge_rest_length)
    # at most one bisection per pass, and length splits stop where bending splits do
    # (2 · min_length; remesh_pass splits above split_ratio · h)
    floor = np.maximum(0.5 * local, 2.0 * float(params.min_length or 0.0) / params.split_ratio)
    return np.maximum(np.minimum(h, local), np.minimum(floor, local)), growth
