"""Contact logic shared by every collider of the fold solver (see :mod:`foldgen.solver.colliders`).

A collider answers ``signed_distance`` (negative inside) and ``_distance_normal``; the base
class turns them into ``gradient``, ``_contacts`` and ``resolve``. Private module, split off so
that :mod:`foldgen.solver.mesh_collider` and :mod:`foldgen.solver.colliders` share it without
importing each other; the public names are re-exported by :mod:`foldgen.solver.colliders`.
"""
from __future__ import annotations

import numpy as np

from foldgen.errors import RecipeError

_TINY = 1e-300


def _points(points):
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be (k, 3), got shape {p.shape}")
    return p


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _normalise_rows(v, fallback):
    """Unit rows of ``v``; rows of zero length get the matching row of ``fallback``."""
    length = np.linalg.norm(v, axis=1)
    ok = length > _TINY
    out = np.where(ok[:, None], v / np.where(ok, length, 1.0)[:, None], fallback)
    return out, length


class Collider:
    """Common contact logic; subclasses provide the distance and the outward normal.

    Parameters
    ----------
    margin : float >= 0
        Thickness kept between the surface and the collider.
    friction : float in [0, 1]
        Tangential velocity damping of contacts (see
        :meth:`foldgen.solver.colliders.ColliderSet.apply_friction`).
    name : str
        Label for error messages.
    """

    kind = "collider"

    def __init__(self, margin=0.002, friction=0.0, name=""):
        self.name = name
        label = self._label()
        margin = float(margin)
        friction = float(friction)
        if not (np.isfinite(margin) and margin >= 0.0):
            raise RecipeError(f"{label}: `margin` must be >= 0, got {margin!r}")
        if not (0.0 <= friction <= 1.0):
            raise RecipeError(f"{label}: `friction` must be in [0, 1], got {friction!r}")
        self.margin = margin
        self.friction = friction

    def _label(self):
        return f"{self.kind} collider" + (f" {self.name}" if self.name else "")

    # Subclasses implement these two on (k, 3) float64 arrays.
    def signed_distance(self, points):
        """Signed distance (k,) float64, negative inside, of points (k, 3)."""
        raise NotImplementedError

    def _distance_normal(self, points):
        """Signed distance (k,) and unit outward normal (k, 3) at the points."""
        raise NotImplementedError

    def gradient(self, points):
        """Unit outward normal (k, 3): the gradient of the signed distance."""
        return self._distance_normal(_points(points))[1]

    def _contacts(self, points):
        """Points with distance < margin: mask (k,), their new positions and outward normals."""
        sd = self.signed_distance(points)
        mask = sd < self.margin
        sub = points[mask]
        sd_sub, normal = self._distance_normal(sub)
        return mask, sub + (self.margin - sd_sub)[:, None] * normal, normal

    def resolve(self, points):
        """Push points closer than ``margin`` out to distance ``margin`` along the normal.

        Parameters
        ----------
        points : (k, 3) float64

        Returns
        -------
        points : (k, 3) float64
            A new array; rows not in ``inside_mask`` are bit-equal to the input.
        inside_mask : (k,) bool
            Rows that were closer than ``margin`` (and were moved).
        """
        p = _points(points)
        mask, moved, _ = self._contacts(p)
        out = p.copy()
        out[mask] = moved
        return out, mask
