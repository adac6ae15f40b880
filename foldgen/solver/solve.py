"""One-shot fold solve and the :class:`Solver` holding its precomputed state.

Per stage: rest lengths for the stage → rest model → force model → relax to equilibrium
(positions after each update → colliders → constraints) → plasticity. The fold filter is
built once per mesh on the base surface. Coarse-to-fine: when the mesh is a subdivision
(hierarchy.py), every stage is solved on the coarsest level that keeps ~4 edges per λ, and each
finer level starts from the coarser equilibrium, subdivided, and solves the last stage only.
See docs/solver.md.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from foldgen.errors import SolverError
from foldgen.solver._threads import single_threaded_blas
from foldgen.solver.diffusion import BandPassFilter
from foldgen.solver.forces import ForceModel, Loads, vertex_side_bias
from foldgen.solver.foundation import Foundation
from foldgen.solver.lbfgs import relax_stage
from foldgen.solver.rest import RestModel
from foldgen.solver.cushion import CUSHION_THICKNESS, ColliderCushion
from foldgen.solver.self_contact import SelfContact, vertex_edge_length
from foldgen.solver.settle import SettleBending
from foldgen.solver.hierarchy import coarse_constraints, filter_wavelength, unsubdivide
from foldgen.solver.contact_policy import decide_self_contact
from foldgen.solver.staging import (apply_plasticity, edge_lengths, stage_count,
                                    stage_ratio)

# Intermediate stages only prepare the next one: they stop at this multiple of the tolerance.
INTERMEDIATE_TOLERANCE_FACTOR = 10.0
# A coarse level only gives the next one its start: its last stage stops at this multiple of
# the tolerance (measured on the 50k tarp: 3 → 12,769:2,407 + 50,625:569 iterations, 13.6 s;
# 1 → 12,769:4,113 + 50,625:336, 16.1 s; 10 stopped the coarse mesh before it had folded and
# left the fine one 787 iterations on the 10k tarp instead of 281).
COARSE_TOLERANCE_FACTOR = 3.0
# The fold phase of a stage hands over to the settle phase when its residual has not fallen by
# 30 % for this many iterations (relax.STALL_FACTOR).
SETTLE_STALL_WINDOW = 1000
# Largest step of a vertex in one iteration, in units of its mean edge length (after_step).
STEP_CAP = 0.5


@dataclass(frozen=True)
class SolverParams:
    """The ``[solver]`` recipe table (docs/recipe-keys.md) plus ``side_bias`` from ``[folds]``."""

    stretch_stiffness: float = 1.0
    incompressibility: float = 0.5
    curvature_stiffness: float = 1.0
    pressure: float = 1.0
    stages: object = "auto"
    plasticity: float = 0.0
    tolerance: float = 1e-3
    max_iterations: int = 20000
    allow_unconverged: bool = False
    method: str = "fire"
    backend: str = "numba"
    side_bias: float = 0.02
    # Coarse-to-fine (hierarchy.py): "auto" solves on every coarse level of a subdivided mesh
    # that keeps >= MIN_EDGES_PER_WAVELENGTH edges per λ, an int caps the number of coarse
    # levels (0: fine mesh only).
    multilevel: object = "auto"
    # Settle phase (docs/solver.md): after the last stage, anneal the fold pressure and the
    # side bias by settle_decay per round for settle_rounds rounds, then relax the
    # conservative forces alone to the tolerance. settle = False keeps the paper's solve.
    settle: bool = True
    settle_rounds: int = 3
    settle_decay: float = 0.3
    settle_bending: float = 0.1     # β of the settle bending, k_b = β μ ν² (settle.py)
    # Elastic (Winkler) foundation about the base surface, k_f relative (foundation.py);
    # 0: none. Acts in the fold and the settle phases.
    foundation: float = 0.0
    # Self-contact (self_contact.py): vertices kept contact_thickness × the local edge length
    # away from the triangles beyond their two-ring, by a penalty of contact_stiffness × μ.
    # "auto": on where folds can pack (Solver.self_contact_decision).
    self_contact: object = "auto"
    collider_cushion: bool = True   # smooth penalty layer over the colliders (cushion.py)
    contact_thickness: float = 0.5
    contact_stiffness: float = 10.0

    def __post_init__(self):
        def bad(key, value, expected):
            raise SolverError(f"solver.{key} must be {expected}; received {value!r}")

        if not self.stretch_stiffness > 0:
            bad("stretch_stiffness", self.stretch_stiffness, "> 0")
        for key in ("incompressibility", "curvature_stiffness", "pressure", "side_bias"):
            if not getattr(self, key) >= 0:
                bad(key, getattr(self, key), ">= 0")
        if not 0 <= self.plasticity <= 1:
            bad("plasticity", self.plasticity, "in [0, 1]")
        if not self.tolerance > 0:
            bad("tolerance", self.tolerance, "> 0")
        if not (isinstance(self.max_iterations, (int, np.integer)) and self.max_iterations >= 1):
            bad("max_iterations", self.max_iterations, "an int >= 1")
        if self.method not in ("fire", "explicit", "lbfgs"):
            bad("method", self.method, "'fire', 'explicit' or 'lbfgs'")
        if self.backend not in ("numba", "numpy"):
            bad("backend", self.backend, "'numba' or 'numpy'")
        if self.multilevel != "auto" and not (isinstance(self.multilevel, (int, np.integer))
                                              and not isinstance(self.multilevel, bool)
                                              and self.multilevel >= 0):
            bad("multilevel", self.multilevel, "'auto' or an int >= 0")
        if not isinstance(self.settle, (bool, np.bool_)):
            bad("settle", self.settle, "a bool")
        if not (isinstance(self.settle_rounds, (int, np.integer))
                and not isinstance(self.settle_rounds, bool) and self.settle_rounds >= 0):
            bad("settle_rounds", self.settle_rounds, "an int >= 0")
        if not self.foundation >= 0:
            bad("foundation", self.foundation, ">= 0")
        if not (self.self_contact == "auto" or isinstance(self.self_contact, (bool, np.bool_))):
            bad("self_contact", self.self_contact, "'auto' or a bool")
        if not isinstance(self.collider_cushion, (bool, np.bool_)):
            bad("collider_cushion", self.collider_cushion, "a bool")
        if not self.contact_thickness > 0:
            bad("contact_thickness", self.contact_thickness, "> 0")
        if not self.contact_stiffness > 0:
            bad("contact_stiffness", self.contact_stiffness, "> 0")
        if not self.settle_bending >= 0:
            bad("settle_bending", self.settle_bending, ">= 0")
        if not 0 <= self.settle_decay < 1:
            bad("settle_decay", self.settle_decay, "in [0, 1)")
        if self.stages != "auto" and not (isinstance(self.stages, (int, np.integer))
                                          and not isinstance(self.stages, bool)
                                          and self.stages >= 1):
            bad("stages", self.stages, "'auto' or an int >= 1")


@dataclass
class SolveResult:
    vertex_position: np.ndarray      # (n,3)
    edge_rest_length: np.ndarray     # (E,) after plasticity
    iterations: int                  # all stages
    residual: float                  # final, relative (see relax.py)
    stages: int
    timings: dict = field(default_factory=dict)
    history: list = field(default_factory=list)
    converged: bool = True


def _inv_mass(model):
    """1 / diagonal stiffness at rest, per vertex: (λ + 2μ + c_κ/2) Σ a0 |∇φ_i|².

    Σ a0 |∇φ_i|² is the diagonal of the cotangent Laplacian, so the last term is the normal
    stiffness of the curvature force; both bound the stable step (design.md trap 2).
    """
    rest = model.rest
    g2 = np.einsum("mja,mja->mj", rest.tri_shape_gradient, rest.tri_shape_gradient)
    w = (model.lam + 2 * model.mu + 0.5 * model.curv_coef) * rest.tri_rest_area[:, None] * g2
    n = len(rest.base_vertices)
    diag = np.zeros(n)
    for k in range(3):
        diag += np.bincount(rest.faces[:, k], weights=w[:, k], minlength=n)
    return 1.0 / np.maximum(diag, 1e-300)


class _StageProblem:
    """The relax.RestProblem of one stage on one level."""

    def __init__(self, level, model):
        self.solver = level
        self.model = model
        self.free = level.free
        self.inv_mass = _inv_mass(model)
        self._membrane_diag = 1.0 / self.inv_mass
        self.force_scale = model.mu * model.rest.mean_rest_edge_length
        self._out = np.empty((len(self.free), 3))
        self.drive = None
        self.contact = None
        self.bending = None         # settle.SettleBending during the settle phase
        self._x_prev = None         # positions of the last force evaluation (step limit)

    def make_bending(self, x, geom, beta):
        m = self.model
        return SettleBending(x, m.rest.faces, geom.area, geom.normal,
                             m.rest.vertex_kappa0 + self.solver.kstar,
                             beta * m.mu * m.vertex_nu ** 2)

    def force(self, x, refresh):
        s = self.solver
        self._x_prev = x.copy()
        geom = self.model.geometry(x)
        if refresh or s.kstar is None:
            t = time.perf_counter()
            s.kstar = s.filter.apply(geom.kappa - self.model.rest.vertex_kappa0)
            self.drive = self.model.fold_drive(s.kstar, geom.compression)
            s.filter_seconds += time.perf_counter() - t
            self._update_mass(geom)
        if self.drive is None:
            self.drive = self.model.fold_drive(s.kstar, geom.compression)
        f = self.model.total(geom, s.kstar, self.drive, out=self._out)
        if self.bending is not None:
            f += self.bending.force(x)
        if s.foundation is not None:
            f += s.foundation.force(x)
        rebuilt = False
        for layer in (s.self_contact, s.cushion):
            if layer is not None:
                layer.force(x, out=f)
                rebuilt |= layer.rebuilt
                layer.rebuilt = False
        if rebuilt and geom.weight_sum is not None:
            # New contacts stiffen their vertices now, not at the next filter refresh.
            self._update_mass(geom)
        if self.contact is not None:
            # The collider's reaction balances the push into it: that part is not a residual.
            idx, normal = self.contact
            fn = np.einsum("nc,nc->n", f[idx], normal)
            f[idx] -= np.minimum(fn, 0.0)[:, None] * normal
        if s.constraints is not None:
            f = s.constraints.project_velocity(f)
        return f

    def _update_mass(self, geom):
        """Per-vertex masses from the current state (paper §4.6: per-vertex rates): distorted
        triangles stiffen the curvature force (larger cotangents) and stretched ones the
        membrane; with rest masses only, fold defects crumpled locally (design.md trap 2)."""
        if geom.weight_sum is None:
            return
        stretch = np.maximum(1.0, 1.5 * (1.0 - geom.compression) - 0.5)
        diag = self._membrane_diag * stretch + 0.5 * self.model.curv_coef * geom.weight_sum
        if self.bending is not None:
            diag += self.bending.diag
        if self.solver.foundation is not None:
            diag += self.solver.foundation.diag
        for layer in (self.solver.self_contact, self.solver.cushion):
            if layer is not None:
                diag += layer.diag
        np.divide(1.0, np.maximum(diag, self._membrane_diag), out=self.inv_mass)

    def after_step(self, x, v):
        s = self.solver
        if self._x_prev is not None:
            # No vertex moves more than half its mean edge length in one step, nor (with
            # self-contact) half its contact thickness, so it cannot tunnel through the layer.
            # The first cap is a trust region: FIRE's velocity mixing is global, and on a
            # remeshed Suzanne one vertex whose triangles were 50× smaller than the mean gained
            # 20 edge lengths in three steps and the solve diverged (residual 7e5, stage 1).
            d = x - self._x_prev
            step = np.sqrt(np.einsum("nc,nc->n", d, d))
            cap = s.step_cap
            over = step > cap
            if over.any():
                shrink = cap[over] / step[over]
                x[over] = self._x_prev[over] + d[over] * shrink[:, None]
                v[over] *= shrink[:, None]
        if s.colliders is not None:
            x, contact, normal = s.colliders.resolve(x)
            contact = np.array(contact, dtype=bool)
            normal = np.array(normal, dtype=np.float64)
            if self.contact is not None:
                # A vertex resting exactly at the margin is not "inside" any more, but it is
                # still held: keep it in contact until it moves away, or its inward force
                # counts as a residual and it chatters between in and out.
                idx, n_old = self.contact
                held = (np.einsum("nc,nc->n", v[idx], n_old) <= 0.0) & ~contact[idx]
                contact[idx[held]] = True
                normal[idx[held]] = n_old[held]
            idx = np.flatnonzero(contact)
            self.contact = (idx, normal[idx]) if len(idx) else None
            if len(idx):
                if hasattr(s.colliders, "apply_friction"):
                    v[:] = s.colliders.apply_friction(v, contact, normal)
                else:   # any object with resolve(): stop the inward motion only
                    vn = np.einsum("nc,nc->n", v[idx], normal[idx])
                    v[idx] -= np.minimum(vn, 0.0)[:, None] * normal[idx]
        if s.constraints is not None:
            x = s.constraints.apply(x)
            v[:] = s.constraints.project_velocity(v)
        return np.ascontiguousarray(x, dtype=np.float64)


class _Level:
    """One mesh of the hierarchy with everything a stage on it needs."""

    def __init__(self, vertices, faces, edge_rest_length, wavelength, filter_wavelength, bias,
                 direction, regularity, anisotropy, constraints, colliders, foundation=0.0,
                 stretch_stiffness=1.0, self_contact=None, cushion=None):
        self.vertices = vertices
        self.rest = RestModel(vertices, faces, edge_rest_length)
        self.target_length = self.rest.edge_rest_length.copy()
        self.base_length = edge_lengths(vertices, self.rest.edges)
        if (self.base_length <= 0).any():
            raise SolverError(f"{(self.base_length <= 0).sum()} edges of the base surface have "
                              "zero length")
        self.wavelength = wavelength
        self.bias = bias
        self.filter = BandPassFilter(vertices, self.rest.faces, direction, filter_wavelength,
                                     regularity, anisotropy)
        self.constraints = constraints
        self.colliders = colliders
        n = len(vertices)
        fixed = (np.zeros(n, bool) if constraints is None
                 else np.asarray(constraints.fixed_mask, bool))
        self.free = ~fixed
        self.kstar = None
        self.filter_seconds = 0.0
        self.coarsening = None      # from the next coarser level to this one
        self.step_cap = STEP_CAP * vertex_edge_length(vertices, self.rest.faces)
        self.foundation = (Foundation(vertices, self.rest.faces, foundation, stretch_stiffness,
                                      wavelength) if foundation > 0 else None)
        # self_contact: (thickness, stiffness relative to μ) or None
        self.self_contact = (None if self_contact is None else
                             SelfContact(vertices, self.rest.faces,
                                         self_contact[1] * stretch_stiffness, self_contact[0]))
        if self.self_contact is not None:
            self.step_cap = np.minimum(self.step_cap, 0.5 * self.self_contact.vertex_thickness)
        # cushion: (thickness, stiffness relative to μ) or None
        self.cushion = None
        if cushion is not None and getattr(colliders, "colliders", None):
            self.cushion = ColliderCushion(
                colliders.colliders,
                CUSHION_THICKNESS * vertex_edge_length(vertices, self.rest.faces),
                cushion[1] * stretch_stiffness)


# Coarse levels keep at least this many edges per wavelength (4: a fold is still sampled by
# four edges; below, the coarse filter's pass band is near the mesh scale).
MIN_EDGES_PER_WAVELENGTH = 3.9
# ... and at least this many vertices. Measured on the 6.5k-vertex tarps (coarse 1,681): the
# coarse level fixed the pattern there — seeds 0 and 1 gave the same folds shifted by half a
# period (height correlation −0.98), and growth at 45° did not converge on the coarse mesh
# (residual ~1 after 20,000 iterations) — while the fine solve alone takes ~2 s: not worth it.
MIN_COARSE_VERTICES = 5000
# A coarse level cannot vary the ridges on a scale below its spacing: Λ must be ≥ this many
# coarse edges (Λ = 0.03 on a 0.025 coarse grid gave straight ridges).
MIN_EDGES_PER_REGULARITY = 2.0


class Solver:
    """Precomputed state of one fold solve (arguments as :func:`solve`).

    ``levels`` lists the meshes solved, coarsest first (one unless the mesh is a subdivision
    and ``params.multilevel`` allows coarse levels; see hierarchy.py).
    """

    def __init__(self, vertices, faces, edge_rest_length, *, vertex_direction,
                 vertex_wavelength, vertex_regularity, vertex_side, params=None,
                 constraints=None, colliders=None, forces=None, seed=0, vertex_anisotropy=None):
        t0 = time.perf_counter()
        self.params = params if params is not None else SolverParams()
        p = self.params
        self.vertices = np.array(vertices, dtype=np.float64, copy=True)
        n = len(self.vertices)
        wavelength = np.broadcast_to(np.asarray(vertex_wavelength, np.float64), (n,)).copy()
        side = np.broadcast_to(np.asarray(vertex_side, np.float64), (n,))
        bias = vertex_side_bias(side, p.side_bias, seed)
        self.loads = Loads.from_any(forces)
        direction = np.asarray(vertex_direction, dtype=np.float64).reshape(n, 3)
        regularity = np.broadcast_to(np.asarray(vertex_regularity, np.float64), (n,))
        anisotropy = (None if vertex_anisotropy is None else
                      np.broadcast_to(np.asarray(vertex_anisotropy, np.float64), (n,)))
        self.self_contact_decision = decide_self_contact(
            p, self.vertices, faces, edge_rest_length, colliders)
        fine = _Level(self.vertices, faces, edge_rest_length, wavelength, wavelength, bias,
                      direction, regularity, anisotropy, constraints, colliders,
                      p.foundation, p.stretch_stiffness, *self._contact_specs())
        self.levels = [fine]
        self.n_stages = stage_count(fine.base_length, fine.target_length, p.stages)
        self._build_coarse_levels(direction, regularity, anisotropy)
        # Attributes of the fine level, as before the hierarchy existed.
        self.rest, self.filter, self.constraints = fine.rest, fine.filter, fine.constraints
        self.colliders, self.free, self.wavelength = colliders, fine.free, fine.wavelength
        self.bias, self.base_length = fine.bias, fine.base_length
        self.target_length = fine.target_length
        self.setup_seconds = time.perf_counter() - t0

    def _build_coarse_levels(self, direction, regularity, anisotropy):
        p = self.params
        limit = 8 if p.multilevel == "auto" else int(p.multilevel)
        if p.plasticity > 0:
            # Plastic rest lengths evolve per stage on the mesh that carries them; a coarse
            # level would have to hand the fine one its history: not done, fine mesh only.
            limit = 0
        fine = self.levels[0]
        h_fine = np.sqrt(fine.filter.mass.sum() / len(fine.vertices))
        while len(self.levels) <= limit:
            top = self.levels[0]
            n = len(top.vertices)
            if n // 4 < MIN_COARSE_VERTICES:
                break
            c = unsubdivide(top.rest.faces, n, top.vertices)
            if c is None:
                break
            cv = c.restrict(top.vertices)
            h_c = np.sqrt(fine.filter.mass.sum() / len(cv))
            wl = c.restrict(fine.wavelength if top is fine else top.wavelength)
            if float(np.min(wl)) / h_c < MIN_EDGES_PER_WAVELENGTH:
                break
            if float(np.min(regularity)) / h_c < MIN_EDGES_PER_REGULARITY:
                break
            cons = coarse_constraints(top.constraints, c, n, cv, c.faces)
            level = _Level(cv, c.faces, c.restrict_length(top.target_length), wl,
                           filter_wavelength(wl, h_fine, h_c), c.restrict(top.bias),
                           c.restrict(direction), c.restrict(regularity),
                           None if anisotropy is None else c.restrict(anisotropy),
                           cons, top.colliders, p.foundation, p.stretch_stiffness,
                           *self._contact_specs())
            top.coarsening = c
            self.levels.insert(0, level)
            direction, regularity = c.restrict(direction), c.restrict(regularity)
            anisotropy = None if anisotropy is None else c.restrict(anisotropy)

    def _contact_specs(self):
        p = self.params
        spec = (p.contact_thickness, p.contact_stiffness)
        on = self.self_contact_decision["self_contact"]
        return (spec if on else None), (spec if p.collider_cushion else None)

    def _model(self, level, rest):
        p = self.params
        return ForceModel(rest, stretch_stiffness=p.stretch_stiffness,
                          incompressibility=p.incompressibility,
                          curvature_stiffness=p.curvature_stiffness, pressure=p.pressure,
                          vertex_wavelength=level.wavelength, vertex_bias=level.bias,
                          loads=self.loads, backend=p.backend)

    def run(self, progress=None):
        """Solve every stage (on the coarsest level; the finer ones start from the coarser
        equilibrium, subdivided, and solve the last stage only); returns a SolveResult."""
        with single_threaded_blas():
            return self._run(progress)

    def _run(self, progress):
        p = self.params
        t0 = time.perf_counter()
        total_it, history, outcome = 0, [], None
        x, rest_length = None, None
        for depth, level in enumerate(self.levels):
            ratio = stage_ratio(level.base_length, level.target_length, self.n_stages)
            if x is None:
                first = 1
                rest_length = level.base_length.copy()
                x = level.vertices.copy()
            else:
                first = self.n_stages
                rest_length = level.target_length / ratio
                x = self.levels[depth].coarsening.prolong(x, len(level.vertices))
            if level.constraints is not None:
                x = np.ascontiguousarray(level.constraints.apply(x), dtype=np.float64)
            level.kstar = None
            fine = depth == len(self.levels) - 1
            settle = fine and p.settle
            for stage in range(first, self.n_stages + 1):
                rest_length = rest_length * ratio
                rest = level.rest.with_rest_lengths(rest_length)
                problem = _StageProblem(level, self._model(level, rest))
                last = stage == self.n_stages
                tol = p.tolerance if last else p.tolerance * INTERMEDIATE_TOLERANCE_FACTOR
                if last and not fine:
                    tol = p.tolerance * COARSE_TOLERANCE_FACTOR
                # A coarse level only prepares a start: if it does not settle within a quarter
                # of the budget the finer level goes on from where it stopped. With the settle
                # phase, a fold phase that stalls (no equilibrium under the pressure, see
                # docs/solver.md) hands over too: only the settled state must converge.
                outcome = relax_stage(problem, x, lagged=True, proximal=p.settle_bending,
                                tolerance=tol,
                                max_iterations=(max(1, p.max_iterations // 4) if not fine
                                                else p.max_iterations),
                                allow_unconverged=p.allow_unconverged or not fine or settle,
                                method=p.method, stage=stage, progress=progress,
                                stall_window=SETTLE_STALL_WINDOW if settle else None)
                x = outcome.positions
                total_it += outcome.iterations
                history.append(self._record(stage, depth, level, outcome, rest, "fold", 1.0))
                if last and settle:
                    x, it = self._settle(problem, x, stage, depth, level, rest, history,
                                         progress)
                    total_it += it
                if p.plasticity > 0:
                    rest_length = apply_plasticity(rest_length,
                                                   edge_lengths(x, level.rest.edges),
                                                   p.plasticity)
        filter_seconds = sum(level.filter_seconds for level in self.levels)
        timings = {"setup": self.setup_seconds, "relax": time.perf_counter() - t0,
                   "filter": filter_seconds}
        timings["total"] = timings["setup"] + timings["relax"]
        final = history[-1]
        if p.settle:
            converged = final["converged"]
        else:
            converged = all(h["converged"] for h in history if h["level"] == 0)
        out = SolveResult(x, rest_length, total_it, final["residual"], self.n_stages, timings,
                          history, converged)
        out.method = p.method
        out.self_contact = dict(self.self_contact_decision)
        return out

    def _record(self, stage, depth, level, outcome, rest, phase, scale):
        return {"stage": stage, "level": len(self.levels) - 1 - depth,
                "vertices": len(level.vertices), "phase": phase, "pressure_scale": scale,
                "iterations": outcome.iterations, "residual": outcome.residual,
                "converged": outcome.converged, "stalled": outcome.stalled,
                "best_iteration": outcome.best_iteration, "method": getattr(outcome, "method", self.params.method),
                "evaluations": getattr(outcome, "evaluations", outcome.iterations),
                "seconds": outcome.seconds, "curve": outcome.history,
                "repaired_triangles": rest.n_repaired}

    def _settle(self, problem, x, stage, depth, level, rest, history, progress):
        """Settle phase (docs/solver.md, departure 5): the fold pressure and the side bias
        are annealed to zero, k_p, k_pi ← k_p, k_pi · settle_decay per round, then the
        conservative forces alone (membrane, curvature restoring, loads, contacts) are relaxed
        to the tolerance. The pressure only initiates the folds (side and wavelength); a
        buckled sheet is an equilibrium of the conservative forces, and where compression
        cannot be relieved by folding (next to pins, along constrained rims) the pressure,
        which never vanishes while C_a > 0, has no equilibrium at all."""
        p = self.params
        iterations = 0
        scale = 1.0
        problem.force(x, True)               # fresh κ* and geometry at the settle start
        problem.bending = problem.make_bending(x, problem.model.geometry(x), p.settle_bending)
        for _ in range(p.settle_rounds):
            scale *= p.settle_decay
            problem.model.set_drive_scale(scale, scale)
            problem.drive = None
            outcome = relax_stage(problem, x, lagged=True, proximal=0.0,
                            tolerance=p.tolerance * INTERMEDIATE_TOLERANCE_FACTOR,
                            max_iterations=max(1, p.max_iterations // (4 * p.settle_rounds)),
                            allow_unconverged=True, method=p.method, stage=stage,
                            progress=progress, stall_window=SETTLE_STALL_WINDOW)
            x = outcome.positions
            iterations += outcome.iterations
            history.append(self._record(stage, depth, level, outcome, rest, "settle", scale))
        problem.model.set_drive_scale(0.0, 0.0)
        problem.drive = None
        outcome = relax_stage(problem, x, lagged=False, proximal=0.0, tolerance=p.tolerance,
                        max_iterations=p.max_iterations,
                        allow_unconverged=p.allow_unconverged, method=p.method, stage=stage,
                        progress=progress)
        history.append(self._record(stage, depth, level, outcome, rest, "settle", 0.0))
        return outcome.positions, iterations + outcome.iterations


def solve(vertices, faces, edge_rest_length, *, vertex_direction, vertex_wavelength,
          vertex_regularity, vertex_side, params=None, constraints=None, colliders=None,
          forces=None, seed=0, progress=None, vertex_anisotropy=None):
    """Fold a surface to the equilibrium of its grown rest lengths.

    Parameters
    ----------
    vertices : (n,3) float64
        Base surface (also the initial state).
    faces : (m,3) int32
    edge_rest_length : (E,) float64
        Target rest length per canonical edge (base length × growth).
    vertex_direction : (n,3) float64
        Unit tangent of largest growth (fold heights oscillate along it); zero = isotropic.
    vertex_wavelength, vertex_regularity : (n,) float64 or float
        λ and Λ in metres.
    vertex_side : (n,) float64
        Preferred side along the oriented normal (+1 out, −1 in, 0 random).
    params : SolverParams
    constraints : object with ``project_velocity``, ``apply``, ``fixed_mask`` (or None)
    colliders : object with ``resolve(positions) -> (positions, contact, normal)`` (or None)
    forces : Loads, dict(gravity, density, load) or None
    seed : int
        Seed of the random side bias.
    progress : callable(stage, iteration, residual) or None
    vertex_anisotropy : (n,) float64 or None
        1 unidirectional … 0 isotropic growth (default 1 where a direction is given).

    Returns
    -------
    SolveResult
    """
    return Solver(vertices, faces, edge_rest_length, vertex_direction=vertex_direction,
                  vertex_wavelength=vertex_wavelength, vertex_regularity=vertex_regularity,
                  vertex_side=vertex_side, params=params, constraints=constraints,
                  colliders=colliders, forces=forces, seed=seed,
                  vertex_anisotropy=vertex_anisotropy).run(progress)
