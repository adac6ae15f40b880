"""One mesh of the solve with everything a stage on it needs, and the coarse-to-fine hierarchy.

A solve relaxes one :class:`Level` per mesh, coarsest first: the fine mesh alone, or, when it
is a subdivision (hierarchy.py), the coarse meshes below it as well. A level is built once per
:class:`~foldgen.solver.solve.Solver` and keeps what every stage on it shares: the rest model
of the base surface, the fold filter, the constraints, colliders and contact layers, the step
cap. Once the hierarchy is built, its only mutable part is the fold filter's output of the
current relaxation (``kstar``, ``filter_seconds``), which the stage problem (problem.py) and
the L-BFGS energy (energy.py) refresh. See docs/solver.md, "Coarse-to-fine".
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from foldgen.errors import SolverError
from foldgen.solver import contact_barrier
from foldgen.solver.cushion import CUSHION_THICKNESS, ColliderCushion
from foldgen.solver.diffusion import BandPassFilter
from foldgen.solver.foundation import Foundation
from foldgen.solver.hierarchy import (Coarsening, coarse_constraints, filter_wavelength,
                                      unsubdivide)
from foldgen.solver.rest import RestModel
from foldgen.solver.self_contact import SelfContact, vertex_edge_length
from foldgen.solver.staging import edge_lengths

# Largest step of a vertex in one iteration, in units of its mean edge length
# (problem.StageProblem.after_step).
STEP_CAP = 0.5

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
# multilevel = "auto" adds coarse levels while the limits above allow, up to this many.
AUTO_COARSE_LEVELS = 8
# A coarse level's fold filter is factorised and solved in float32 (BandPassFilter.single):
# its κ* only steers the fold pattern that the fine level's settle starts from. 200k tarp
# (coarse 50k): the same 1,206 coarse iterations, coarse fold phase 13.5 → 12.6 CPU s, κ* within
# 2e-5 of float64 (session s26). False: float64, as the fine level.
COARSE_FILTER_SINGLE = True


class ContactSpec(NamedTuple):
    """A penalty layer: ``thickness`` in local edge lengths, ``stiffness`` relative to μ."""

    thickness: float
    stiffness: float


@dataclass(frozen=True)
class LevelOptions:
    """What every level of one solve is built with (from :class:`SolverParams`).

    Attributes
    ----------
    foundation : float
        k_f of the elastic foundation, relative (foundation.py); 0 for none.
    stretch_stiffness : float
        μ, which scales the foundation and the contact penalties.
    self_contact : ContactSpec or None
        The self-contact layer (self_contact.py), or None where it is off.
    cushion_stiffness : float or None
        Stiffness of the collider cushion relative to μ (cushion.py; its thickness is
        ``CUSHION_THICKNESS`` edge lengths), or None for no cushion.
    filter_type : type
        The fold filter's class, called as ``BandPassFilter(vertices, faces, direction,
        wavelength, regularity, anisotropy)``.
    """

    foundation: float = 0.0
    stretch_stiffness: float = 1.0
    self_contact: ContactSpec | None = None
    cushion_stiffness: float | None = None
    filter_type: type = BandPassFilter


@dataclass(kw_only=True, eq=False)
class Level:
    """One mesh of the hierarchy with everything a stage on it needs (build with :meth:`build`).

    Attributes
    ----------
    vertices : (n,3) float64
        Base positions of this mesh.
    rest : RestModel
        Rest model of the base surface at the target rest lengths; each stage derives its own
        with ``rest.with_rest_lengths``.
    target_length, base_length : (E,) float64
        Rest lengths after growth, and the edge lengths of the base surface.
    wavelength : (n,) float64
        λ per vertex, for the force model and the foundation.
    bias : (n,) float64
        k_pi per vertex (relative side bias).
    filter : BandPassFilter
        The fold filter on this mesh.
    constraints, colliders : object or None
        As :func:`~foldgen.solver.solve.solve` takes them (coarse levels: restricted).
    free : (n,) bool
        Vertices the constraints do not fix.
    step_cap : (n,) float64
        Largest move of each vertex in one iteration.
    foundation : Foundation or None
    self_contact : SelfContact or None
    cushion : ColliderCushion or None
    coarsening : Coarsening or None
        From the next coarser level to this one (None on the coarsest).
    kstar : (n,) float64 or None
        Filtered curvature κ* of the last filter refresh; None before the first.
    filter_seconds : float
        Time spent in the fold filter, over all stages on this level.
    direction : (n,3) float64 or None
        The growth direction the filter was built with (zero: isotropic).
    filter_factory : callable or None
        ``filter_factory(vertex_wavelength) -> filter``: this level's fold filter re-tuned to
        another λ field, with the same direction, Λ and anisotropy (world_frame.py).
    """

    vertices: np.ndarray
    rest: RestModel
    target_length: np.ndarray
    base_length: np.ndarray
    wavelength: np.ndarray
    bias: np.ndarray
    filter: Any
    constraints: Any
    colliders: Any
    free: np.ndarray
    step_cap: np.ndarray
    foundation: Foundation | None = None
    self_contact: SelfContact | None = None
    cushion: ColliderCushion | None = None
    coarsening: Coarsening | None = None
    kstar: np.ndarray | None = None
    filter_seconds: float = 0.0
    direction: np.ndarray | None = None
    filter_factory: Any = None

    @classmethod
    def build(cls, *, vertices: np.ndarray, faces: np.ndarray, edge_rest_length: np.ndarray,
              wavelength: np.ndarray, bias: np.ndarray, direction: np.ndarray,
              regularity: np.ndarray, anisotropy: np.ndarray | None, constraints: Any,
              colliders: Any, options: LevelOptions,
              filter_wavelength: np.ndarray | None = None) -> Level:
        """The level of one mesh.

        Parameters
        ----------
        vertices : (n,3) float64
        faces : (m,3) int
        edge_rest_length : (E,) float64
            Target rest length per canonical edge.
        wavelength : (n,) float64
            λ per vertex.
        bias : (n,) float64
            k_pi per vertex.
        direction : (n,3) float64
        regularity : (n,) float64
        anisotropy : (n,) float64 or None
            Fields of the fold filter (diffusion.py).
        constraints, colliders : object or None
        options : LevelOptions
        filter_wavelength : (n,) float64, optional
            λ the fold filter is tuned to (``hierarchy.filter_wavelength`` on a coarse level);
            ``wavelength`` when not given.

        Returns
        -------
        Level
        """
        if filter_wavelength is None:
            filter_wavelength = wavelength
        rest = RestModel(vertices, faces, edge_rest_length)
        target_length = rest.edge_rest_length.copy()
        base_length = edge_lengths(vertices, rest.edges)
        if (base_length <= 0).any():
            raise SolverError(f"{(base_length <= 0).sum()} edges of the base surface have "
                              "zero length")
        def filter_factory(field: np.ndarray) -> Any:
            return options.filter_type(vertices, rest.faces, direction, field, regularity,
                                       anisotropy)

        fold_filter = filter_factory(filter_wavelength)
        n = len(vertices)
        fixed = (np.zeros(n, bool) if constraints is None
                 else np.asarray(constraints.fixed_mask, bool))
        mu = options.stretch_stiffness
        step_cap = STEP_CAP * vertex_edge_length(vertices, rest.faces)
        foundation = (Foundation(vertices, rest.faces, options.foundation, mu, wavelength)
                      if options.foundation > 0 else None)
        self_contact = None
        if options.self_contact is not None:
            self_contact = SelfContact(vertices, rest.faces, options.self_contact.stiffness * mu,
                                       options.self_contact.thickness, may_sleep=True)
            # Nor more than half the contact thickness: a vertex cannot tunnel through it.
            step_cap = np.minimum(step_cap, 0.5 * self_contact.vertex_thickness)
            # Gaps beyond this cannot lower a vertex's cap (problem.StageProblem.step_cap):
            # the layer need not measure them exactly.
            self_contact.gap_reach = step_cap / contact_barrier.GAP_FRACTION
        cushion = None
        # (a ColliderSet without colliders, or another object with resolve(): no cushion)
        if options.cushion_stiffness is not None and getattr(colliders, "colliders", None):
            cushion = ColliderCushion(colliders.colliders,
                                      CUSHION_THICKNESS * vertex_edge_length(vertices, rest.faces),
                                      options.cushion_stiffness * mu)
        return cls(vertices=vertices, rest=rest, target_length=target_length,
                   base_length=base_length, wavelength=wavelength, bias=bias,
                   filter=fold_filter, constraints=constraints, colliders=colliders,
                   free=~fixed, step_cap=step_cap, foundation=foundation,
                   self_contact=self_contact, cushion=cushion,
                   direction=np.asarray(direction, np.float64), filter_factory=filter_factory)


def coarse_level_limit(multilevel: Any, plasticity: float) -> int:
    """How many coarse levels ``solver.multilevel`` ("auto" or an int >= 0) allows below the
    fine mesh."""
    if plasticity > 0:
        # Plastic rest lengths evolve per stage on the mesh that carries them; a coarse
        # level would have to hand the fine one its history: not done, fine mesh only.
        return 0
    return AUTO_COARSE_LEVELS if multilevel == "auto" else int(multilevel)


def build_hierarchy(fine: Level, *, limit: int, direction: np.ndarray, regularity: np.ndarray,
                    anisotropy: np.ndarray | None, options: LevelOptions) -> list[Level]:
    """The levels of a solve, coarsest first, ending with ``fine``.

    A coarser level is added while the mesh on top is a subdivision (hierarchy.unsubdivide)
    and its coarse mesh keeps ``MIN_COARSE_VERTICES`` vertices, ``MIN_EDGES_PER_WAVELENGTH``
    edges per λ and ``MIN_EDGES_PER_REGULARITY`` per Λ, up to ``limit`` coarse levels. Sets
    ``coarsening`` of each level that gets a coarser one.

    Parameters
    ----------
    fine : Level
    limit : int
        Most coarse levels (:func:`coarse_level_limit`).
    direction : (n,3) float64
    regularity : (n,) float64
    anisotropy : (n,) float64 or None
        The fine mesh's filter fields, restricted level by level.
    options : LevelOptions

    Returns
    -------
    list of Level
    """
    levels = [fine]
    h_fine = np.sqrt(fine.filter.mass.sum() / len(fine.vertices))
    while len(levels) <= limit:
        top = levels[0]
        n = len(top.vertices)
        if n // 4 < MIN_COARSE_VERTICES:
            break
        c = unsubdivide(top.rest.faces, n, top.vertices, edges=top.rest.edges)
        if c is None:
            break
        cv = c.restrict(top.vertices)
        # the same area as h_fine: h_c / h_fine is the ratio of the mean spacings
        h_c = np.sqrt(fine.filter.mass.sum() / len(cv))
        wl = c.restrict(top.wavelength)
        if float(np.min(wl)) / h_c < MIN_EDGES_PER_WAVELENGTH:
            break
        if float(np.min(regularity)) / h_c < MIN_EDGES_PER_REGULARITY:
            break
        level = Level.build(
            vertices=cv, faces=c.faces, edge_rest_length=c.restrict_length(top.target_length),
            wavelength=wl, filter_wavelength=filter_wavelength(wl, h_fine, h_c),
            bias=c.restrict(top.bias), direction=c.restrict(direction),
            regularity=c.restrict(regularity),
            anisotropy=None if anisotropy is None else c.restrict(anisotropy),
            constraints=coarse_constraints(top.constraints, c, n, cv, c.faces),
            colliders=top.colliders, options=options)
        if COARSE_FILTER_SINGLE and hasattr(level.filter, "single"):
            level.filter.single = True
        top.coarsening = c
        levels.insert(0, level)
        direction, regularity = c.restrict(direction), c.restrict(regularity)
        anisotropy = None if anisotropy is None else c.restrict(anisotropy)
    return levels
