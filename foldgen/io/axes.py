"""Up axes of the mesh files: foldgen's +Z-up frame and the +Y-up frame of glTF and OBJ.

foldgen computes in metres with +Z up. Every file states its up axis, and the defaults are what
the common importers expect, so that Blender's stock importers with default settings put
folded.ply, lod.glb, lod.obj and lod.usda on top of each other:

* glTF: +Y up as the specification mandates; a foldgen point (x, y, z) is stored as (x, z, -y)
  (:func:`to_y_up`). Normals and tangents turn the same way (a rotation: the bitangent sign w is
  unchanged). Blender's glTF importer turns it back to (x, y, z).
* OBJ: +Y up by default, the same (x, z, -y): the convention of Maya, three.js and Blender's OBJ
  importer (forward -Z, up Y). ``up="z"`` writes foldgen's own (x, y, z) for Z-up tools.
* PLY: +Z up, (x, y, z) as solved, stated in a header comment (``comment up_axis Z``); Blender's
  PLY importer takes it as is.
* USD (:mod:`foldgen.bake.usd`): (x, y, z) with ``upAxis = "Z"``, ``metersPerUnit = 1``.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["UP_AXES", "axes_manifest", "from_y_up", "to_y_up"]

UP_AXES = ("y", "z")


def to_y_up(a: npt.ArrayLike) -> np.ndarray:
    """foldgen's +Z-up (x, y, z) as +Y-up (x, z, -y).

    Parameters
    ----------
    a : (..., 3) or (..., 4) array_like
        Points or vectors; a fourth column (a tangent's bitangent sign) is kept.

    Returns
    -------
    (..., 3) or (..., 4) float64
        A new array.
    """
    a = np.asarray(a, dtype=np.float64)
    out = a.copy()
    out[..., 1] = a[..., 2]
    out[..., 2] = -a[..., 1]
    return out


def from_y_up(a: npt.ArrayLike) -> np.ndarray:
    """Inverse of :func:`to_y_up`: +Y-up (x, y, z) back to foldgen's (x, -z, y); same shapes."""
    a = np.asarray(a, dtype=np.float64)
    out = a.copy()
    out[..., 1] = -a[..., 2]
    out[..., 2] = a[..., 1]
    return out


def axes_manifest(obj_up: str = "y") -> dict[str, str]:
    """What the manifest says about axes and units, per file kind (a dict of str)."""
    return {
        "units": "metres",
        "foldgen": "+Z up, right-handed (x, y, z)",
        "glb": "+Y up (glTF): stored (x, z, -y)",
        "obj": "+Y up: stored (x, z, -y)" if obj_up == "y" else "+Z up: stored (x, y, z)",
        "ply": "+Z up: stored (x, y, z) (header comment up_axis Z)",
        "usd": "upAxis Z, metersPerUnit 1: stored (x, y, z)",
    }
