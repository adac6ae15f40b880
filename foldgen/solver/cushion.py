"""A penalty layer ("cushion") on top of every collider, so that contacts are smooth forces.

Colliders resolve by projection (colliders.py): after each step a vertex closer than the margin
is put back at the margin and its inward force and velocity are removed. That guarantees that
nothing ends inside, but as the only contact response it is non-smooth: a vertex pressed against
a curved collider alternates between "projected" and "just outside with an inward force", and
the residual never settles. Measured on the scrunchie (a torus tube grown ×1.6 over a rigid
core, 2.5k vertices, no pressure, no bending): residual chattering between 0.13 and 0.26 for
3,000 iterations, the largest forces on vertices at 1.0–1.5 × the margin, pushing inwards.

The cushion adds, for sd < margin + h, the
penalty energy ½ k (margin + h − sd)², force k (margin + h − sd) ∇sd (h = CUSHION_THICKNESS
× the local edge length): pressed vertices come
to rest inside the layer under a smooth force that balances the push, the equilibrium and
its residual are well defined, and the projection is left as a backstop. Vertices within
reach are listed (sd < margin + h + skin) and the list is refreshed when one of them, or any
vertex, has moved more than skin/2 (a Verlet list, as self_contact.py).
"""
from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from foldgen.solver._collider_base import Collider

# Cushion thickness relative to the local edge length: thin, because pressed vertices rest
# inside it (a sheet on the ground floats by up to this much above the margin), yet several
# times the step of a settling vertex so that the contact force varies smoothly.
CUSHION_THICKNESS = 0.2
# Skin of the vertex list, relative to the cushion thickness.
SKIN_FACTOR = 0.5


class ColliderCushion:
    """Precomputed state of the cushion over the colliders of one mesh.

    Parameters
    ----------
    colliders : sequence of colliders with ``margin`` and ``_distance_normal(points)``
    vertex_thickness : (n,) float64
        Cushion thickness per vertex (m).
    stiffness : float
        Penalty stiffness k (N/m per vertex).
    """

    def __init__(self, colliders: Iterable[Collider], vertex_thickness: npt.ArrayLike,
                 stiffness: float) -> None:
        self.colliders = [c for c in colliders if hasattr(c, "_distance_normal")]
        self.vertex_thickness = np.asarray(vertex_thickness, dtype=np.float64)
        self.stiffness = float(stiffness)
        n = len(self.vertex_thickness)
        self.diag = np.zeros(n)
        self._x_built = None
        self._near = [np.empty(0, np.int64) for _ in self.colliders]
        self.active = 0
        self.rebuilt = False

    def _rebuild(self, x):
        skin = SKIN_FACTOR * self.vertex_thickness
        self.diag = np.zeros(len(x))
        self._near = []
        for c in self.colliders:
            sd = c.signed_distance(x)
            near = np.flatnonzero(sd < c.margin + self.vertex_thickness + skin)
            self._near.append(near)
            self.diag[near] += self.stiffness
        self._x_built = x.copy()
        self.rebuilt = True

    def update(self, x: np.ndarray) -> None:
        if self._x_built is None:
            self._rebuild(x)
            return
        d = x - self._x_built
        moved = np.einsum("nc,nc->n", d, d)
        if np.any(moved > (0.5 * SKIN_FACTOR * self.vertex_thickness) ** 2):
            self._rebuild(x)

    def energy_and_force(self, x: np.ndarray, out: np.ndarray) -> tuple[float, np.ndarray]:
        """(E, out): the cushion energy at positions ``x`` (n,3) — ½ k depth² up to the cap
        of two thicknesses, linear beyond it, where the force is capped — and its negative
        gradient added to ``out`` (n,3), in one pass."""
        self.update(x)
        active = 0
        total = 0.0
        for c, near in zip(self.colliders, self._near):
            if len(near) == 0:
                continue
            sd, normal = c._distance_normal(x[near])
            h = self.vertex_thickness[near]
            depth = c.margin + h - sd
            on = depth > 0
            active += int(on.sum())
            # Deep vertices (past the margin: the projection puts them back) get a bounded push.
            d, cap = depth[on], 2.0 * h[on]
            inner = np.minimum(d, cap)
            total += float(np.sum(0.5 * self.stiffness * inner ** 2
                                  + self.stiffness * cap * (d - inner)))
            out[near[on]] += (self.stiffness * inner)[:, None] * normal[on]
        self.active = active
        return total, out

    def force(self, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Add the cushion forces at positions ``x`` (n,3) to ``out`` (n,3); returns ``out``."""
        return self.energy_and_force(x, out)[1]

    def energy(self, x: np.ndarray) -> float:
        """The energy whose negative gradient :meth:`force` adds."""
        return self.energy_and_force(x, np.zeros((len(x), 3)))[0]
