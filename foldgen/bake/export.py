"""The bake's geometry files: PLY, OBJ + MTL and GLB, written by :mod:`foldgen.io` (moved in #14).

The axes of each file are described in :mod:`foldgen.io.axes`, the GLB's layout (tangents, the
embedded normal map, the UV flip) in :mod:`foldgen.io.gltf`. Only :func:`write_glb` is more than
a re-export here: it keeps the bake's positional argument order.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from foldgen.io import gltf as _gltf
from foldgen.io.axes import UP_AXES, axes_manifest, from_y_up, to_y_up  # re-export: moved in #14
from foldgen.io.obj import write_mtl, write_obj  # re-export: moved in #14
from foldgen.io.ply import write_ply  # re-export: moved in #14

__all__ = ["UP_AXES", "axes_manifest", "from_y_up", "to_y_up", "write_glb", "write_mtl",
           "write_obj", "write_ply"]


def write_glb(path: str | Path, positions: np.ndarray, normals: np.ndarray, tangents: np.ndarray,
              uv: np.ndarray, faces: np.ndarray, normal_png: bytes, *, name: str = "lod",
              extras: dict[str, Any] | None = None,
              material_extras: dict[str, Any] | None = None) -> Path:
    """A textured LOD as glTF 2.0 binary, +Y up: :func:`foldgen.io.gltf.write_glb` in the bake's order.

    Parameters
    ----------
    positions, normals : (k, 3) float
    tangents : (k, 4) float
    uv : (k, 2) float
    faces : (l, 3) int
    normal_png : bytes
    name : str
    extras, material_extras : dict, optional

    Returns
    -------
    Path
    """
    return _gltf.write_glb(path, positions, faces, normals=normals, tangents=tangents, uv=uv,
                           normal_png=normal_png, name=name, extras=extras,
                           material_extras=material_extras)
