"""One stage on one level as the equilibrium search sees it (relax.RelaxProblem).

:class:`StageProblem` joins a stage's force model to its level: the total force (model,
settle bending, foundation, contact layers, the collider reaction, the constraints), the
per-vertex masses that precondition FIRE, and what happens after each step (step cap,
colliders, constraints). relax.py (FIRE) and lbfgs.py / energy.py (L-BFGS) drive it; the
schedule (schedule.py) builds one per stage. See docs/solver.md, "Equilibrium".
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from foldgen.solver import kernels
from foldgen.solver.constraints import Constraints
from foldgen.solver.forces import ForceModel, Loads
from foldgen.solver.level import Level
from foldgen.solver.rest import RestModel
from foldgen.solver.settle import SettleBending


def stage_force_model(params: Any, level: Level, rest: RestModel, loads: Loads) -> ForceModel:
    """The force model of one stage.

    Parameters
    ----------
    params : SolverParams
    level : Level
        Gives the per-vertex wavelength (n,) and side bias (n,).
    rest : RestModel
        The level's rest model at this stage's rest lengths.
    loads : Loads

    Returns
    -------
    ForceModel
        A backend_drjit.DrjitForceModel for ``solver.backend = "drjit"``, after
        backend_drjit.check_supported has refused what that backend does not do.
    """
    p = params
    kind = ForceModel
    if p.backend == "drjit":
        # drjit is imported only when asked for (backend_drjit.py, docs/backends.md)
        from foldgen.solver.backend_drjit import DrjitForceModel, check_supported

        check_supported(p, level)
        kind = DrjitForceModel
    return kind(rest, stretch_stiffness=p.stretch_stiffness,
                incompressibility=p.incompressibility,
                curvature_stiffness=p.curvature_stiffness, pressure=p.pressure,
                vertex_wavelength=level.wavelength, vertex_bias=level.bias,
                loads=loads, backend=p.backend)


def rest_inverse_mass(model: ForceModel) -> np.ndarray:
    """1 / diagonal stiffness at rest, per vertex (n,): (λ + 2μ + c_κ/2) Σ a0 |∇φ_i|².

    Σ a0 |∇φ_i|² is the diagonal of the cotangent Laplacian, so the last term is the normal
    stiffness of the curvature force; both bound the stable step (too large a step diverges
    only once folds have formed).
    """
    rest = model.rest
    g2 = np.einsum("mja,mja->mj", rest.tri_shape_gradient, rest.tri_shape_gradient)
    w = (model.lam + 2 * model.mu + 0.5 * model.curv_coef) * rest.tri_rest_area[:, None] * g2
    n = len(rest.base_vertices)
    diag = np.zeros(n)
    for k in range(3):
        diag += np.bincount(rest.faces[:, k], weights=w[:, k], minlength=n)
    return 1.0 / np.maximum(diag, 1e-300)


def free_component_weights(level: Any, model: Any) -> tuple[np.ndarray, np.ndarray, int] | None:
    """Vertex labels and weights of the pieces of a mesh that nothing holds, or None.

    Suzanne's eyes are separate shells: with no pin, collider, foundation or load on them, the
    fold drive's pressure along their normals (which, unlike the membrane, does not sum to
    zero over a piece) pushed them off the head as the spots grew (quick suzanne-spots: both
    eyes ended a head's height above it). A piece nothing holds has its equilibrium only up
    to a rigid motion, so its net force is taken out (spread by rest area): it keeps its
    place and still grows and folds. A mesh of one piece is left alone (no piece can drift
    from another), as is every piece with a fixed vertex, and every mesh under gravity or
    a load, or with colliders or a foundation, which do hold or move pieces.

    Returns
    -------
    (label (n,) int64, weight (n,) float64, count) or None
        ``label`` numbers the free pieces 0..count−1 (count for every other vertex);
        ``weight`` each vertex's share of its piece's rest area (0 elsewhere).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if np.any(model.gravity) or np.any(model.load) or level.foundation is not None:
        return None
    colliders = level.colliders
    if colliders is not None and len(getattr(colliders, "colliders", (colliders,))):
        return None
    faces = model.rest.faces
    n = len(level.free)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    count, label = connected_components(graph, directed=False)
    if count < 2:
        return None
    held = np.zeros(count, bool)
    held[label[~level.free]] = True
    if held.all():
        return None
    keep = np.cumsum(~held) - 1                  # new numbers of the free pieces
    out = np.where(held[label], int((~held).sum()), keep[label]).astype(np.int64)
    area = model.rest.vertex_rest_area
    free_n = int((~held).sum())
    total = np.bincount(out, weights=area, minlength=free_n + 1)
    weight = np.where(out < free_n, area / np.maximum(total[out], 1e-300), 0.0)
    return out, weight, free_n


def remove_net_force(force: np.ndarray, label: np.ndarray, weight: np.ndarray,
                     count: int) -> None:
    """Subtract, in place, each free piece's net force from ``force`` (n,3), by ``weight``."""
    for k in range(3):
        net = np.bincount(label, weights=force[:, k], minlength=count + 1)
        net[count] = 0.0
        force[:, k] -= net[label] * weight


def cap_steps_numpy(x: np.ndarray, x_prev: np.ndarray, v: np.ndarray, cap: np.ndarray) -> None:
    """kernels.cap_steps in numpy, for arrays the kernel does not take (in place on x, v)."""
    d = x - x_prev
    step = np.sqrt(np.einsum("nc,nc->n", d, d))
    over = step > cap
    if over.any():
        shrink = cap[over] / step[over]
        x[over] = x_prev[over] + d[over] * shrink[:, None]
        v[over] *= shrink[:, None]


def _barrier_on(layer: Any) -> bool:
    """Whether the self-contact ``layer`` (or None) has a pair within its barrier now."""
    return layer is not None and layer.barrier and layer.barrier_vertices > 0


def _kernel_ready(*arrays: np.ndarray) -> bool:
    """Whether every array is a writable C-contiguous float64 one (what the kernels edit)."""
    return all(isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous
               and a.flags.writeable for a in arrays)


class StageProblem:
    """The relax.RelaxProblem of one stage on one level.

    Parameters
    ----------
    level : Level
        The mesh and what acts on it; its ``kstar`` and ``filter_seconds`` are updated.
    model : ForceModel
        The stage's forces (stage_force_model).

    Attributes
    ----------
    inv_mass : (n,) float64
        FIRE's per-vertex inverse masses, updated at each filter refresh.
    force_scale : float
        μ h̄, the unit of the residual (relax.py).
    drive : (n,) float64 or None
        Fold drive S(κ*) of the last refresh; None asks for a recomputation.
    contact : ((k,) int, (k,3) float64) or None
        Vertices held by a collider and their contact normals.
    bending : SettleBending or None
        The settle phase's bending (settle.py), None in the fold phase.
    """

    def __init__(self, level: Level, model: ForceModel):
        self.level = level
        self.model = model
        self.free = level.free
        self.inv_mass = rest_inverse_mass(model)
        self._membrane_diag = 1.0 / self.inv_mass
        self.force_scale = model.mu * model.rest.mean_rest_edge_length
        self._out = np.empty((len(self.free), 3))
        self.drive: np.ndarray | None = None
        self.contact: tuple[np.ndarray, np.ndarray] | None = None
        self.bending: SettleBending | None = None
        # positions of the last force evaluation (step limit)
        self._x_prev: np.ndarray | None = None
        # the masses' diagonal before the barrier (_update_mass), and whether the barrier's
        # stiffness is in inv_mass now
        self._diag: np.ndarray | None = None
        self._barrier_weighed = False
        self._drift = free_component_weights(level, model)

    def make_bending(self, x: np.ndarray, geom: Any, beta: float) -> SettleBending:
        """The settle bending frozen at ``x`` (n,3) and its geometry, k_b = β μ ν²."""
        m = self.model
        return SettleBending(x, m.rest.faces, geom.area, geom.normal,
                             m.rest.vertex_kappa0 + self.level.kstar,
                             beta * m.mu * m.vertex_nu ** 2)

    def force(self, x: np.ndarray, refresh: bool) -> np.ndarray:
        """Total force (n,3) at ``x`` (n,3), projected by the constraints and with the push
        into held collider contacts removed; ``refresh`` recomputes the fold filter."""
        s = self.level
        if self._x_prev is None or self._x_prev.shape != x.shape:
            self._x_prev = x.copy()
        else:
            self._x_prev[:] = x
        if (not refresh and s.kstar is not None
                and getattr(self.model, "membrane_total", None) is not None
                and self.model.membrane_total(x, self._out)):
            # the settle's last round between refreshes: the membrane force is all there is
            f = self._out
            geom = None
        else:
            geom = self.model.geometry(x)
            f = self._geometry_force(geom, refresh)
        if self._drift is not None:
            remove_net_force(f, *self._drift)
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
        if rebuilt:
            # New contacts stiffen their vertices now, not at the next filter refresh.
            self._update_mass(self.model.geometry(x) if geom is None else geom)
        elif self._diag is not None and (self._barrier_weighed or _barrier_on(s.self_contact)):
            # The barrier's stiffness changes with every gap: weighed at every evaluation
            # while a pair is within it (and once more when the last one left).
            self._weigh_barrier()
        if self.contact is not None:
            # The collider's reaction balances the push into it: that part is not a residual.
            idx, normal = self.contact
            fn = np.einsum("nc,nc->n", f[idx], normal)
            f[idx] -= np.minimum(fn, 0.0)[:, None] * normal
        if s.constraints is not None:
            f = s.constraints.project_velocity(f)
        return f

    def _geometry_force(self, geom: Any, refresh: bool) -> np.ndarray:
        """The force model's total (n,3) from ``geom``, the fold filter refreshed first when
        ``refresh`` (or when there is no κ* yet)."""
        s = self.level
        if refresh or s.kstar is None:
            if s.kstar is None or not getattr(self.model, "drive_free", False):
                # Without pressure, side bias and curvature force (the settle's last round)
                # the force does not read κ* or S(κ*): the stale ones are kept, no filter
                # solve (a fifth of that round's time at 50k) and the same positions bit for
                # bit, since their terms are multiplied by zero.
                t = time.perf_counter()
                s.kstar = s.filter.apply(geom.kappa - self.model.rest.vertex_kappa0)
                self.drive = self.model.fold_drive(s.kstar, geom.compression)
                s.filter_seconds += time.perf_counter() - t
            self._update_mass(geom)
        if self.drive is None:
            self.drive = self.model.fold_drive(s.kstar, geom.compression)
        return self.model.total(geom, s.kstar, self.drive, out=self._out)

    def _update_mass(self, geom):
        """Per-vertex masses from the current state (paper §4.6: per-vertex rates): distorted
        triangles stiffen the curvature force (larger cotangents) and stretched ones the
        membrane; with rest masses only, fold defects crumpled locally."""
        if geom.weight_sum is None:
            return
        s = self.level
        stretch = np.maximum(1.0, 1.5 * (1.0 - geom.compression) - 0.5)
        diag = self._membrane_diag * stretch + 0.5 * self.model.curv_coef * geom.weight_sum
        if self.bending is not None:
            diag += self.bending.diag
        if s.foundation is not None:
            diag += s.foundation.diag
        for layer in (s.self_contact, s.cushion):
            if layer is not None:
                diag += layer.diag
        self._diag = diag
        if _barrier_on(s.self_contact) or self._barrier_weighed:
            self._weigh_barrier()
            return
        np.divide(1.0, np.maximum(diag, self._membrane_diag), out=self.inv_mass)

    def _weigh_barrier(self):
        """FIRE's masses: the last diagonal of :meth:`_update_mass` plus the self-contact
        barrier's stiffness at the last evaluation (contact_barrier.py)."""
        sc = self.level.self_contact
        diag = self._diag + sc.barrier_diag
        np.divide(1.0, np.maximum(diag, self._membrane_diag), out=self.inv_mass)
        self._barrier_weighed = sc.barrier_vertices > 0

    def step_cap(self) -> np.ndarray:
        """Largest move (n,) of each vertex from the positions of the last force evaluation:
        the level's static cap, and with the self-contact barrier GAP_FRACTION × the vertex's
        smallest gap there (SelfContact.step_limit), so a listed pair keeps at least
        1 − 2 GAP_FRACTION of its gap over one step and none reaches contact."""
        sc = self.level.self_contact
        if sc is None or not sc.barrier:
            return self.level.step_cap
        return np.minimum(self.level.step_cap, sc.step_limit())

    def after_step(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Positions (n,3) after the step cap, the colliders and the constraints; edits the
        velocities ``v`` (n,3) in place to match (friction, stopped inward motion)."""
        s = self.level
        if self._x_prev is not None:
            # No vertex moves more than half its mean edge length in one step, nor (with
            # self-contact) half its contact thickness, so it cannot tunnel through the layer.
            # The first cap is a trust region: FIRE's velocity mixing is global, and on a
            # remeshed Suzanne one vertex whose triangles were 50× smaller than the mean gained
            # 20 edge lengths in three steps and the solve diverged (residual 7e5, stage 1).
            # With the self-contact barrier the cap is also 0.45 of each vertex's gap at
            # the step's start (the last evaluation), and the velocity is scaled with the
            # step, as for the static cap (step_cap).
            cap = self.step_cap()
            if _kernel_ready(x, v):
                kernels.cap_steps(x, self._x_prev, v, cap)
            else:
                cap_steps_numpy(x, self._x_prev, v, cap)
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
        c = s.constraints
        if c is not None:
            if isinstance(c, Constraints) and c.pins_only and _kernel_ready(x, v):
                c.hold_pins(x, v)        # the same values in place, no copies
            else:
                x = c.apply(x)
                v[:] = c.project_velocity(v)
        x = np.ascontiguousarray(x, dtype=np.float64)
        sc = s.self_contact
        if sc is not None and sc.dormant and sc.guard is not None and self._x_prev is not None \
                and sc.guard.state(x) == "back":
            # The step would leave the sheet's graphs, where a crossing can be made: taken
            # back to the last evaluation's positions, which passed, and the layer lists its
            # pairs there (contact_dormant.py); the velocities zeroed, as at a FIRE restart.
            sc.wake()
            x = self._x_prev.copy()
            v[:] = 0.0
        return x
