"""The solver's parameters: :class:`SolverParams`, the ``[solver]`` recipe table.

Self-contained on purpose (numpy and the solver's error type only): the typed settings of
``foldgen.settings`` are to replace this class, and nothing else in the solver package
defines or checks a parameter. Defaults and their measurements: docs/solver.md, "Defaults";
keys: docs/recipe-keys.md.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foldgen.errors import SolverError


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
