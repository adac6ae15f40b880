"""Large growth (paper §4.5): staged partial expansions and plasticity.

A growth of factor s per edge is reached in S stages, stage k asking for base·s^(k/S) (equal
ratios, so every stage is the same relative step). At each stage's equilibrium plasticity moves
the rest lengths towards the realised ones, l0 ← (1 − ε) l0 + ε l, and the next stage multiplies
that l0 by its own ratio s^(1/S): stresses that cannot dissipate then do not accumulate.

:class:`FoldHandover` guards the loose hand-over of the last fold phase
(``solver.fold_handover``): it lets the phase stop at the looser tolerance only once the
folds have taken up the growth (docs/solver.md, "The flat-start trap").
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from foldgen.errors import SolverError
from foldgen.surface.topology import face_normals_and_areas

if TYPE_CHECKING:
    from foldgen.solver.rest import RestModel

# Largest growth ratio asked of one stage by stages = "auto".
AUTO_STAGE_RATIO = 1.25
# The loose hand-over of a fold phase (FoldHandover) is armed once at most this fraction of
# the area compression the flat base would hold is left. A flat sheet pinned all round keeps
# all of it (1.0: it is force-free flat, the trap); a folded one keeps a few per cent.
HANDOVER_COMPRESSION_LEFT = 0.5
# ... tested at most every this many iterations (an area sum over the faces).
HANDOVER_CHECK_EVERY = 5
# Below this mean compression at the base (a fraction of the rest area) nothing has to fold
# (contraction, or growth the base already holds): the hand-over is armed from the start.
HANDOVER_MIN_COMPRESSION = 1e-3


def stage_count(base_length: npt.ArrayLike, target_length: npt.ArrayLike,
                stages: int | str = "auto") -> int:
    """Number of stages: ``stages`` if an int ≥ 1, else ceil(log max ratio / log 1.25).

    The ratio counts contraction too (1/s for s < 1); at least one stage.
    """
    if stages != "auto":
        if isinstance(stages, bool) or not isinstance(stages, (int, np.integer)) or stages < 1:
            raise SolverError(f"solver.stages must be 'auto' or an int >= 1; received {stages!r}")
        return int(stages)
    ratio = np.asarray(target_length, np.float64) / np.asarray(base_length, np.float64)
    worst = float(np.max(np.maximum(ratio, 1.0 / ratio)))
    if not math.isfinite(worst):
        raise SolverError("edge rest lengths give a non-finite growth ratio")
    return max(1, int(math.ceil(math.log(worst) / math.log(AUTO_STAGE_RATIO) - 1e-9)))


def stage_ratio(base_length: npt.ArrayLike, target_length: npt.ArrayLike, n_stages: int
                ) -> np.ndarray:
    """Per-edge growth applied at each stage, (E,) = (target/base)^(1/S)."""
    return (np.asarray(target_length, np.float64) / np.asarray(base_length, np.float64)) ** (
        1.0 / n_stages)


def apply_plasticity(rest_length: npt.ArrayLike, current_length: npt.ArrayLike, epsilon: float
                     ) -> np.ndarray:
    """l0 ← (1 − ε) l0 + ε l, (E,)."""
    if not 0.0 <= epsilon <= 1.0:
        raise SolverError(f"solver.plasticity must be in [0, 1]; received {epsilon!r}")
    return (1.0 - epsilon) * np.asarray(rest_length) + epsilon * np.asarray(current_length)


def edge_lengths(vertices: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Current length of each canonical edge, (E,)."""
    return np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)


def area_compression(positions: npt.ArrayLike, faces: np.ndarray, rest_area: np.ndarray
                     ) -> float:
    """Σ_t max(0, a0_t − a_t) / Σ_t a0_t: the rest area the triangles lack at ``positions``
    (n,3) — the area measure of the fold pressure's compression C_a (paper 4.5), summed over
    the faces (m,3) with rest areas ``rest_area`` (m,); stretched triangles count 0."""
    _, area = face_normals_and_areas(positions, faces)
    return float(np.sum(np.maximum(rest_area - area, 0.0)) / np.sum(rest_area))


class FoldTakeUp:
    """How much of a stage's growth the folds have taken up: the area compression left at a
    state as a fraction of the flat base's (:func:`area_compression`; 1 flat, a few per cent
    folded). Used by the loose hand-over's guard (:class:`FoldHandover`) and the early stall
    of a fold phase (schedule.py, relax.EarlyStall).

    Parameters
    ----------
    rest : RestModel
        The stage's rest model (its base vertices, faces and rest triangle areas).

    Attributes
    ----------
    base_compression : float
        The compression of the flat base, :func:`area_compression` at ``rest.base_vertices``.
    """

    def __init__(self, rest: RestModel) -> None:
        self._faces = rest.faces
        self._rest_area = rest.tri_rest_area
        self.base_compression = area_compression(rest.base_vertices, rest.faces,
                                                 rest.tri_rest_area)

    def left(self, positions: np.ndarray) -> float:
        """The fraction of ``base_compression`` left at ``positions`` (n,3); 0 when the base
        holds no compression to fold (below HANDOVER_MIN_COMPRESSION)."""
        if self.base_compression < HANDOVER_MIN_COMPRESSION:
            return 0.0
        return area_compression(positions, self._faces, self._rest_area) / self.base_compression

    def folded(self, positions: np.ndarray) -> bool:
        """True when at most HANDOVER_COMPRESSION_LEFT of the compression is left."""
        return self.left(positions) <= HANDOVER_COMPRESSION_LEFT


class FoldHandover:
    """The guard of a loose fold hand-over (``solver.fold_handover`` > 1).

    A sheet pinned all round is force-free while flat: the membrane is compressed uniformly,
    the pressure acts only through the side bias, and a residual of a few 1e-3 meets a loose
    tolerance at iteration 0, before anything buckles; the settle phase then keeps it flat
    (area −33 % in every boundary-pinned case of the quick matrix). So the loose tolerance
    applies only once the folds have taken up the growth: the area compression left
    (:class:`FoldTakeUp`) is at most ``HANDOVER_COMPRESSION_LEFT`` of the base's. Until
    then the phase runs to the stage's own tolerance, as with ``fold_handover`` = 1. Once
    armed it stays armed (a folded sheet does not flatten under the pressure).

    Parameters
    ----------
    rest : RestModel
        The stage's rest model.
    tolerance : float
        The loose tolerance, fold_handover × the stage's.

    Attributes
    ----------
    tolerance : float
    take_up : FoldTakeUp
    armed_at : int or None
        The iteration at which the loose tolerance was armed (None: never).
    compression_left : float or None
        The fraction of the base's compression left at the last test.
    """

    def __init__(self, rest: RestModel, tolerance: float, take_up: FoldTakeUp | None = None) -> None:
        self.tolerance = float(tolerance)
        self.take_up = FoldTakeUp(rest) if take_up is None else take_up
        self.armed_at: int | None = None
        self.compression_left: float | None = None
        self._tested_at: int | None = None

    @property
    def base_compression(self) -> float:
        return self.take_up.base_compression

    def ready(self, positions: np.ndarray, iteration: int) -> bool:
        """True when the loose tolerance applies at ``positions`` (n,3), iteration
        ``iteration`` of the phase (tested at most every HANDOVER_CHECK_EVERY iterations)."""
        if self.armed_at is not None:
            return True
        if self._tested_at is not None and iteration - self._tested_at < HANDOVER_CHECK_EVERY:
            return False
        self._tested_at = iteration
        self.compression_left = self.take_up.left(positions)
        if self.compression_left <= HANDOVER_COMPRESSION_LEFT:
            self.armed_at = iteration
        return self.armed_at is not None
