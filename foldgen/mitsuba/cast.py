"""Vectorised ray casting against a triangle mesh with Mitsuba (``scene.ray_intersect_preliminary``).

One launch evaluates every ray: Mitsuba's LLVM or CUDA back end traverses its BVH for all of them
at once (about 11 Mrays/s against 500k triangles on this 2-core machine when it is idle). The
scalar variant would trace one ray per Python call, so the caster refuses it rather than loop.
(drjit finds its libLLVM through ``foldgen/__init__``, which Python runs before this module.)
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from foldgen.errors import RenderError
from foldgen.mitsuba.variants import choose_variant
from foldgen.settings.render import MITSUBA_VARIANTS

__all__ = ["Hits", "RayCaster", "VECTOR_PREFIXES", "choose_cast_variant"]

VECTOR_PREFIXES = ("cuda_", "llvm_")


def choose_cast_variant(preferences: Sequence[str] = MITSUBA_VARIANTS) -> str:
    """Activate the first *vectorised* Mitsuba variant of ``preferences`` that loads; return it."""
    vector = tuple(v for v in preferences if v.startswith(VECTOR_PREFIXES))
    if not vector:
        raise RenderError(
            f"bake: ray casting needs a vectorised Mitsuba variant (cuda_* or llvm_*); "
            f"the preferences {tuple(preferences)!r} name none"
        )
    return choose_variant(vector)


@dataclass(frozen=True, eq=False)
class Hits:
    """Nearest hits along rays.

    Attributes
    ----------
    t : (p,) float64
        Signed distance along the direction (negative: found behind the origin); NaN on a miss.
    face : (p,) int64
        Hit triangle, -1 on a miss.
    bary : (p, 3) float64
        Barycentric weights of the triangle's three corners at the hit.
    """

    t: np.ndarray
    face: np.ndarray
    bary: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.face >= 0


class RayCaster:
    """A Mitsuba scene holding one triangle mesh, for repeated casts.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    variants : sequence of str
        Mitsuba variants, best first; only cuda_* and llvm_* ones are used. Default
        :data:`foldgen.settings.render.MITSUBA_VARIANTS`.
    """

    def __init__(self, vertices: npt.ArrayLike, faces: npt.ArrayLike,
                 variants: Sequence[str] = MITSUBA_VARIANTS) -> None:
        self.variant = choose_cast_variant(variants)
        import drjit as dr
        import mitsuba as mi

        self._mi = mi
        self._dr = dr
        v = np.ascontiguousarray(vertices, dtype=np.float32)
        f = np.ascontiguousarray(faces, dtype=np.uint32)
        mesh = mi.Mesh("target", vertex_count=len(v), face_count=len(f),
                       has_vertex_normals=False, has_vertex_texcoords=False)
        params = mi.traverse(mesh)
        params["vertex_positions"] = mi.Float(v.ravel())
        params["faces"] = mi.UInt32(f.ravel())
        params.update()
        self.scene = mi.load_dict({"type": "scene", "target": mesh})

    def first_hits(self, origins: npt.ArrayLike, directions: npt.ArrayLike,
                   max_distance: float | np.ndarray) -> Hits:
        """Closest hit in front of each origin within ``max_distance`` (scalar or (p,))."""
        mi = self._mi
        o = np.ascontiguousarray(origins, dtype=np.float32)
        d = np.ascontiguousarray(directions, dtype=np.float32)
        ray = mi.Ray3f(mi.Point3f(mi.Float(o[:, 0]), mi.Float(o[:, 1]), mi.Float(o[:, 2])),
                       mi.Vector3f(mi.Float(d[:, 0]), mi.Float(d[:, 1]), mi.Float(d[:, 2])))
        ray.maxt = mi.Float(np.broadcast_to(np.asarray(max_distance, dtype=np.float32), (len(o),)).copy())
        pi = self.scene.ray_intersect_preliminary(ray, coherent=False)
        valid_dr = pi.is_valid()
        # One kernel for all outputs: converting them one by one would re-trace the rays.
        self._dr.eval(pi.t, pi.prim_index, pi.prim_uv, valid_dr)
        t = np.array(pi.t, dtype=np.float64)
        valid = np.array(valid_dr, dtype=bool)
        face = np.where(valid, np.array(pi.prim_index, dtype=np.int64), -1)
        uv = np.array(pi.prim_uv, dtype=np.float64).reshape(2, -1)
        # Mitsuba's prim_uv (u, v) weighs corners 1 and 2: p = (1 - u - v) p0 + u p1 + v p2.
        bary = np.stack([1.0 - uv[0] - uv[1], uv[0], uv[1]], axis=1)
        t = np.where(valid, t, np.nan)
        return Hits(t, face, bary)

    def nearest_both_ways(self, origins: npt.ArrayLike, directions: npt.ArrayLike,
                          max_distance: float | np.ndarray) -> Hits:
        """Nearest hit along ``+direction`` or ``-direction`` within ``max_distance``.

        The forward cast goes first; the backward one only needs to look as far as the forward
        hit (a farther backward hit loses anyway), which prunes most of its BVH traversal.
        Ties go to the forward hit.
        """
        o = np.asarray(origins, dtype=np.float64)
        d = np.asarray(directions, dtype=np.float64)
        p = len(o)
        md = np.broadcast_to(np.asarray(max_distance, dtype=np.float64), (p,))
        fwd = self.first_hits(o, d, md)
        reach = np.where(np.isnan(fwd.t), md, fwd.t)
        back = self.first_hits(o, -d, reach)
        tf, tb = fwd.t, back.t
        use_back = np.isnan(tf) | (~np.isnan(tb) & (tb < tf))
        t = np.where(use_back, -tb, tf)
        face = np.where(use_back, back.face, fwd.face)
        bary = np.where(use_back[:, None], back.bary, fwd.bary)
        return Hits(t, face, bary)
