"""Wavefront OBJ and its MTL: the one writer of each.

The OBJ writer serves the bake (``lod.obj`` with UVs, normals and an MTL reference, +Y up by
default, 9 significant digits) and :func:`foldgen.surface.io.save_mesh` (+Z up as solved, 17
digits so positions read back bit for bit, UVs with their own index list). OBJ has no place for
per-vertex attributes or groups. Axes: :mod:`foldgen.io.axes`.
"""
from __future__ import annotations

from pathlib import Path
from typing import cast

import numpy as np

from foldgen.errors import FoldgenError
from foldgen.io.axes import UP_AXES, to_y_up

__all__ = ["write_mtl", "write_obj"]


def _rows(values, digits):
    """``v`` / ``vt`` / ``vn`` lines' numbers, formatted as ``%.{digits}g``."""
    fmt = " ".join([f"{{:.{digits}g}}"] * np.shape(values)[1])
    return [fmt.format(*row) for row in np.asarray(values, dtype=np.float64).tolist()]


def write_obj(path: str | Path, vertices: np.ndarray, faces: np.ndarray, *,
              uv: np.ndarray | None = None, normals: np.ndarray | None = None,
              uv_faces: np.ndarray | None = None, mtl_name: str | None = None,
              material: str | None = None, up: str = "y", digits: int = 9,
              comments: list[str] | None = None) -> Path:
    """Wavefront OBJ; optional per-vertex normals, UVs (own index list) and an MTL reference.

    Parameters
    ----------
    path : str or Path
    vertices : (n, 3) float
    faces : (m, 3) int
    uv : (k, 2) float, optional
        OpenGL convention (OBJ's too: v = 0 at the bottom).
    normals : (n, 3) float, optional
        Indexed like ``vertices``.
    uv_faces : (m, 3) int, optional
        Indices into ``uv``; defaults to ``faces``.
    mtl_name, material : str, optional
        ``mtllib`` file name and ``usemtl`` material name.
    up : "y" or "z"
        Up axis of the file (foldgen's arrays are +Z up): "y" stores (x, z, -y).
    digits : int
        Significant digits of positions and UVs (normals get 6); 17 round-trips float64.
    comments : list of str, optional
        Header comment lines (without ``#``); default: who wrote the file, units and up axis.

    Returns
    -------
    Path
    """
    if up not in UP_AXES:
        raise FoldgenError(f"write_obj {path}: up must be one of {UP_AXES}; got {up!r}")
    v = np.asarray(vertices, dtype=np.float64)
    if up == "y":
        v = to_y_up(v)
        normals = None if normals is None else to_y_up(normals)
    if comments is None:
        comments = ["written by foldgen", f"metres, +{up.upper()} up"
                    + (" (foldgen's x, y, z stored as x, z, -y)" if up == "y" else "")]
    lines = [f"# {line}" for line in comments]
    if mtl_name:
        lines.append(f"mtllib {mtl_name}")
    lines += [f"v {row}" for row in _rows(v, digits)]
    if uv is not None:
        lines += [f"vt {row}" for row in _rows(uv, digits)]
    if normals is not None:
        lines += [f"vn {row}" for row in _rows(normals, 6)]
    if material:
        lines.append(f"usemtl {material}")
    f = (np.asarray(faces, dtype=np.int64) + 1).tolist()
    ft = f if uv_faces is None else (np.asarray(uv_faces, dtype=np.int64) + 1).tolist()
    if uv is not None and normals is not None:
        lines += [f"f {a}/{ta}/{a} {b}/{tb}/{b} {c}/{tc}/{c}" for (a, b, c), (ta, tb, tc) in zip(f, ft)]
    elif uv is not None:
        lines += [f"f {a}/{ta} {b}/{tb} {c}/{tc}" for (a, b, c), (ta, tb, tc) in zip(f, ft)]
    elif normals is not None:
        lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in f]
    else:
        lines += [f"f {a} {b} {c}" for a, b, c in f]
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


def write_mtl(path: str | Path, material: str, normal_map: str,
              displacement_map: str | None = None, displacement_scale: float | None = None
              ) -> Path:
    """An MTL with one material: ``norm`` = the tangent-space normal map; ``disp`` = height.

    What the common readers do with an MTL's texture statements (read in their sources):

    * three.js ``MTLLoader``: ``norm`` -> ``normalMap`` (linear, as it must be); ``map_Bump`` and
      ``bump`` -> ``bumpMap``, a *height* map, as the MTL specification defines ``bump``. So a
      normal map named by ``map_Bump`` is applied twice there, once as a normal map and once as
      a height map; we write only ``norm``.
    * Blender's OBJ importer: ``map_Bump`` / ``bump`` -> an image through a Normal Map node, the
      image in the default (sRGB) colour space; ``norm`` and ``disp`` are ignored. Blender
      therefore gets no normal map from this MTL; its glTF and USD importers do read the map
      correctly (Non-Color, tangent space), which is what docs/bake.md recommends for Blender.

    Parameters
    ----------
    path : str or Path
    material : str
        The ``newmtl`` name.
    normal_map : str
        Path relative to the MTL: OpenGL (+Y up) tangent-space normal map, linear.
    displacement_map, displacement_scale : str, float, optional
        A 16-bit height PNG with midlevel 0.5: height = (value - 0.5) * scale metres along the
        normal. Written as ``disp -mm base gain`` so value * gain + base is that height.

    Returns
    -------
    Path
    """
    lines = ["# written by foldgen", f"newmtl {material}", "Kd 0.8 0.8 0.8", "Ks 0 0 0", "Ns 10",
             "illum 2",
             "# tangent-space normal map, MikkTSpace, +Y up (OpenGL), linear (not sRGB)",
             f"norm {normal_map}"]
    if displacement_map is not None:
        s = float(cast(float, displacement_scale))     # given with displacement_map
        lines += [f"# height map: metres = (value - 0.5) * {s:.9g} along the normal (midlevel "
                  f"0.5, scale {s:.9g})",
                  f"disp -mm {-0.5 * s:.9g} {s:.9g} {displacement_map}"]
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)
