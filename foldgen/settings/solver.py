"""Settings of the solver stage: the `[solver]` table."""
from __future__ import annotations

from typing import Any, Literal

from pydantic import Field

from foldgen.settings.expansion import FoldSettings
from foldgen.settings.table import Table
from foldgen.settings.types import auto_or, auto_or_bool


class SolverSettings(Table):
    """`[solver]`: equilibrium search."""

    stretch_stiffness: float = Field(1.0, gt=0, description="μ of Hooke's law (4.2)")
    incompressibility: float = Field(0.5, ge=0, description="λ of Hooke's law (4.2)")
    curvature_stiffness: float = Field(1.0, ge=0, description="k_κ (4.4), relative")
    pressure: float = Field(1.0, ge=0, description="k_p (4.5), relative")
    stages: auto_or(int, minimum=1, inclusive=True, doc='"auto" or int >= 1') = Field(
        "auto", description="number of partial expansions")
    plasticity: float = Field(0.0, ge=0, le=1, description="ε: l0 ← (1−ε) l0 + ε l at each "
                                                           "stage's equilibrium")
    tolerance: float = Field(1e-3, gt=0, description="relative residual at which a stage is in "
                                                     "equilibrium")
    max_iterations: int = Field(20000, ge=1, description="per stage; reaching it is an error "
                                                         "unless allow_unconverged")
    allow_unconverged: bool = Field(False, description="accept a stage that reached "
                                                       "max_iterations")
    method: Literal["fire", "explicit", "lbfgs"] = Field("fire", description="equilibrium search")
    backend: Literal["numba", "numpy", "drjit"] = Field(
        "numba", description="force kernels: numba (CPU), numpy (reference), drjit (LLVM on "
                             "CPU, CUDA where a GPU exists; no self-contact, colliders, rigid "
                             "constraints or lbfgs: docs/backends.md)")
    multilevel: auto_or(int, minimum=0, inclusive=True, doc='"auto" or int >= 0') = Field(
        "auto", description="coarse levels solved first on subdivided meshes (0: one mesh)")
    settle: bool = Field(True, description="after the growth, fade the fold pressure out and "
                                           "relax membrane + bending to equilibrium "
                                           "(docs/solver.md)")
    settle_rounds: int = Field(3, ge=0, description="rounds of the pressure fade-out")
    fold_handover: float = Field(
        10.0, ge=1, description="the last stage's fold phase hands over to the settle phase at "
                                "this multiple of tolerance once its folds have taken up half "
                                "the growth's area compression (a flat start runs to the "
                                "tolerance; 1: always to the tolerance, the behaviour before "
                                "#15; docs/solver.md)")
    settle_decay: float = Field(0.3, ge=0, lt=1, description="pressure factor per settle round")
    settle_bending: float = Field(0.1, ge=0, description="bending stiffness of the settle phase, "
                                                         "relative to μ ν²")
    foundation: float = Field(0.0, ge=0, description="stiffness of an elastic foundation holding "
                                                     "the surface near its base along the normal "
                                                     "(relative; 0: none)")
    self_contact: auto_or_bool(doc='"auto" or bool') = Field(
        "auto", description="keep the sheet from passing through itself (vertex-triangle and "
                            "edge-edge repulsion, docs/solver.md); \"auto\": on where the growth "
                            "can pack folds (area gain >= 1.25 over the surface or where it "
                            "grows) or a collider or foundation presses them")
    collider_cushion: bool = Field(True, description="smooth penalty layer of the contact "
                                                     "thickness over every collider "
                                                     "(docs/solver.md)")
    contact_thickness: float = Field(0.5, gt=0, description="self-contact and cushion "
                                                            "thickness relative to the local "
                                                            "edge length")
    contact_stiffness: float = Field(10.0, gt=0, description="self-contact penalty stiffness "
                                                             "relative to μ")




class SolverParams(SolverSettings):
    """What the solver core receives: the ``[solver]`` table plus ``folds.side_bias``,
    ``folds.frame`` (as ``wavelength_frame``) and ``folds.regularity_drive``: they live with the folds in the recipe, the
    solver applies them.

    Python callers may build it directly (``SolverParams(tolerance=1e-4)``); the rules are the
    recipe's, so a bad value raises pydantic's ``ValidationError`` naming the key.
    """

    # The one declaration of side_bias (default, bounds, text) is the [folds] table's.
    side_bias: float = FoldSettings.model_fields["side_bias"]
    # ... and folds.frame's, which the solver carries out (solver/world_frame.py).
    wavelength_frame: Literal["material", "balanced"] = FoldSettings.model_fields["frame"]
    # ... and folds.regularity_drive's (solver/diffusion.py, RegularityDrive).
    regularity_drive: bool = FoldSettings.model_fields["regularity_drive"]

    @classmethod
    def from_settings(cls, settings: SolverSettings | dict | None = None,
                      **extra: Any) -> SolverParams:
        """From the validated ``[solver]`` table (or a dict of its keys) plus ``extra``
        (``side_bias``, or keys replacing the table's)."""
        if isinstance(settings, SolverSettings):
            settings = settings.model_dump()
        return cls(**{**(settings or {}), **extra})
