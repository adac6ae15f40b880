"""Material correspondence for the vector-displacement maps: which folded point a texel stands for.

The scalar map answers "where along the LOD normal is the folded surface"; a vector map can say
more: "where did *this piece of cloth* go". The solver keeps the mesh (the folded surface and
its rest surface share faces), so a point of the rest surface, given as (face, barycentrics),
names a material point, and the same (face, barycentrics) on the folded surface is where it went.
The LOD only needs a map from its points to material points:

* ``lod="base"``: the LOD *is* the rest surface (same faces): a texel's (face, barycentrics) on
  the LOD is its material point, exactly.
* a simplified LOD (made from the folded surface): each LOD vertex lies on the folded surface;
  a short ray along its normal finds the folded face and barycentrics there, i.e. its material
  point ``R_v`` on the rest surface. A texel interpolates its corners' ``R_v`` and is projected
  back onto the rest surface (a ray along the interpolated rest normal); that face and
  barycentrics, evaluated on the folded surface, give the target.

Where a ray finds nothing the texel keeps the scalar map's target (the hit along the normal).
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from foldgen.bake.cast import RayCaster
from foldgen.surface.topology import vertex_normals


def _at(values, faces, face, bary):
    return np.einsum("pk,pkj->pj", bary, values[faces[face]])


def _near(caster, origins, directions, reach, delta):
    """Nearest surface point either way; origins are moved ``delta`` off first, since a ray that
    starts exactly on a triangle (a LOD vertex on the folded surface, a point of a flat rest
    surface) is not reported as hitting it."""
    return caster.nearest_both_ways(origins + delta * directions, directions, reach + delta)


def base_targets(split_faces: np.ndarray, lod_faces_to_hi: npt.ArrayLike, hi_vertices: npt.ArrayLike,
                 hi_faces: npt.ArrayLike) -> Callable[..., np.ndarray]:
    """Targets for ``lod="base"``: the LOD's split face ``f`` is the hi face ``lod_faces_to_hi[f]``
    with the same corner order, so a texel's barycentrics carry over."""
    hi_v = np.asarray(hi_vertices, dtype=np.float64)
    hi_f = np.asarray(hi_faces, dtype=np.int64)
    mapping = np.asarray(lod_faces_to_hi, dtype=np.int64)

    def targets(face, bary, p, hits):
        return _at(hi_v, hi_f, mapping[face], np.asarray(bary, dtype=np.float64))

    return targets


def simplified_targets(split_positions: npt.ArrayLike, split_normals: npt.ArrayLike,
                       split_faces: npt.ArrayLike, caster_hi: RayCaster, hi_vertices: npt.ArrayLike,
                       hi_faces: npt.ArrayLike, rest_vertices: npt.ArrayLike,
                       max_distance: float, variants: Sequence[str]) -> Callable[..., np.ndarray]:
    """Targets for a simplified LOD through the rest surface (see the module docstring)."""
    hi_v = np.asarray(hi_vertices, dtype=np.float64)
    hi_f = np.asarray(hi_faces, dtype=np.int64)
    rest = np.asarray(rest_vertices, dtype=np.float64)
    rest_n = vertex_normals(rest, hi_f)
    pos = np.asarray(split_positions, dtype=np.float64)
    nrm = np.asarray(split_normals, dtype=np.float64)
    sf = np.asarray(split_faces, dtype=np.int64)
    extent = float(np.linalg.norm(hi_v.max(axis=0) - hi_v.min(axis=0)))
    on_hi = _near(caster_hi, pos, nrm, max_distance, 1e-4 * extent)
    ok_v = on_hi.hit
    r_v = np.full_like(pos, np.nan)
    rn_v = np.full_like(pos, np.nan)
    r_v[ok_v] = _at(rest, hi_f, on_hi.face[ok_v], on_hi.bary[ok_v])
    rn_v[ok_v] = _at(rest_n, hi_f, on_hi.face[ok_v], on_hi.bary[ok_v])
    caster_rest = RayCaster(rest, hi_f, variants)
    rest_extent = float(np.linalg.norm(rest.max(axis=0) - rest.min(axis=0)))

    def targets(face, bary, p, hits):
        b = np.asarray(bary, dtype=np.float64)
        r = _at(r_v, sf, face, b)
        rn = _at(rn_v, sf, face, b)
        good = np.all(np.isfinite(r), axis=1)
        out = np.full((len(face), 3), np.nan)
        if not good.any():
            return out
        rn_len = np.linalg.norm(rn[good], axis=1, keepdims=True)
        direction = rn[good] / np.maximum(rn_len, 1e-300)
        # The interpolated material point lies within the rest surface's sag over a LOD triangle.
        found = _near(caster_rest, r[good], direction, 0.05 * rest_extent, 1e-4 * rest_extent)
        idx = np.nonzero(good)[0][found.hit]
        out[idx] = _at(hi_v, hi_f, found.face[found.hit], found.bary[found.hit])
        return out

    return targets
