"""Large growth (paper §4.5): staged partial expansions and plasticity.

A growth of factor s per edge is reached in S stages, stage k asking for base·s^(k/S) (equal
ratios, so every stage is the same relative step). At each stage's equilibrium plasticity moves
the rest lengths towards the realised ones, l0 ← (1 − ε) l0 + ε l, and the next stage multiplies
that l0 by its own ratio s^(1/S): stresses that cannot dissipate then do not accumulate.
"""
from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from foldgen.errors import SolverError

# Largest growth ratio asked of one stage by stages = "auto".
AUTO_STAGE_RATIO = 1.25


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
