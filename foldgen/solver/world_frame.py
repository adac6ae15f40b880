"""λ where the folds are seen: re-tuning the fold filter to the sheet's in-plane stretch
(``folds.frame = "balanced"``; issue #12, "In space, folds do not keep the asked spacing").

The fold filter measures λ on the base surface (the material frame: the paper's, and where
the artist paints it). A pinned sheet does not fold next to its pins, so the material there
lies flat and long, and the folded middle is pushed together: on the default tarp the crests
are 0.076–0.116 m apart on screen (p10–p90) for 0.1 asked, the spectral world λ −15 %, while the
material λ is −2.6 %. A viewer sees crest spacing w = J · m, with m the material spacing and J
the stretch of the sheet's smoothed in-plane motion along the growth direction
(:func:`in_plane_stretch`). Once the folds have formed, the solver can re-tune the filter to
λ_f = λ / J^½ and run the fold phase again (schedule.run_schedule): the world spacing becomes
λ·J^½ and the material one λ·J^-½, so both frames are within √J of λ (for J in 0.8–1.2:
within 10 %), instead of one exact and the other off by J.

Why not λ / J (the world frame exactly): measured on the tarp, one pass of λ / J over-corrects
(world spectral λ 0.0848 → 0.1132 for 0.1, material 0.1101): the sliding is itself a response
to the filter's λ field, and moves when the field does; repeating the pass oscillates (0.0904
after the second). Half the correction, once, lands both frames within 5 % (docs/solver.md,
"λ in the world frame").
"""
from __future__ import annotations

import numpy as np

from foldgen.analysis.world import smoothed_world_positions
from foldgen.surface.topology import mesh_edges

# Stretch factors outside this range are clipped before the filter is re-tuned: a flat strip
# beside a pin (J up to the growth factor) would otherwise ask for folds far finer than the
# mesh there, where none can form anyway.
STRETCH_RANGE = (0.6, 1.6)
# The exponent of the correction λ_f = λ / J^BALANCE (module docstring).
BALANCE = 0.5


def in_plane_stretch(base_vertices: np.ndarray, faces: np.ndarray, folded: np.ndarray,
                     vertex_direction: np.ndarray, wavelength: float) -> np.ndarray:
    """Stretch J (n,) of the folded sheet's in-plane motion along the growth direction.

    The displacement is low-passed above λ (:func:`foldgen.analysis.world.smoothed_world_
    positions`, the same smoothing the world-frame metrics use), so the fold flanks do not
    count, only the sliding of the sheet as a whole. At each vertex, J is the least-squares
    ratio of the smoothed motion's length along d to the base length along d over its edges
    (edges across d weigh nothing); 1 where a vertex has no direction.

    Parameters
    ----------
    base_vertices : (n,3) float64
    faces : (m,3) int
    folded : (n,3) float64
        The equilibrium.
    vertex_direction : (n,3) float64
        Unit growth direction (zero: isotropic).
    wavelength : float
        λ (median), the smoothing's scale.
    """
    base = np.asarray(base_vertices, np.float64)
    moved = smoothed_world_positions(base, faces, folded, wavelength)
    d = np.asarray(vertex_direction, np.float64)
    edges, _ = mesh_edges(np.asarray(faces))
    n = len(base)
    e_base = base[edges[:, 1]] - base[edges[:, 0]]
    e_moved = moved[edges[:, 1]] - moved[edges[:, 0]]
    num = np.zeros(n)
    den = np.zeros(n)
    for end in (0, 1):
        dv = d[edges[:, end]]
        along = np.einsum("ij,ij->i", e_base, dv)
        num += np.bincount(edges[:, end], along * np.einsum("ij,ij->i", e_moved, dv), n)
        den += np.bincount(edges[:, end], along * along, n)
    ok = den > 1e-12 * max(float(den.max()), 1e-300)
    return np.where(ok, num / np.where(ok, den, 1.0), 1.0)


def balanced_wavelength(vertex_wavelength: np.ndarray, stretch: np.ndarray) -> np.ndarray:
    """The filter's λ field (n,) that splits the frames' error: λ / clip(J)^BALANCE."""
    j = np.clip(np.asarray(stretch, np.float64), *STRETCH_RANGE)
    return np.asarray(vertex_wavelength, np.float64) / j ** BALANCE
