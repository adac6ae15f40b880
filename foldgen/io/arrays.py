"""The one check of triangle-mesh arrays handed between stages and to file writers.

The project convention is vertices ``(n, 3) float64`` and faces ``(m, 3) int32``;
:func:`check_mesh` returns exactly that, or raises :class:`~foldgen.errors.MeshError` saying
what was wrong, what was expected and what came. The bake (:mod:`foldgen.bake.lod`), the
previews (:mod:`foldgen.render`) and the Mitsuba mesh conversion (:mod:`foldgen.mitsuba.mesh`)
all validate through it; it imports nothing of foldgen but the errors, so every package can.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

from foldgen.errors import MeshError

__all__ = ["check_mesh", "check_vertex_array"]


def _prefix(what):
    return f"{what}: " if what else ""


def check_vertex_array(name: str, values: npt.ArrayLike, n: int, width: int, *,
                       what: str | None = None) -> np.ndarray:
    """One row of ``width`` finite floats per vertex, as a float64 array.

    Parameters
    ----------
    name : str
        What the array is, for messages (``"normals"``, ``"uv"``, ...).
    values : (n, width) array_like
    n, width : int
        Expected shape.
    what : str, optional
        Who asks (``"bake: folded surface"``), put before the message.

    Returns
    -------
    (n, width) float64

    Raises
    ------
    MeshError
        Another shape, or a NaN / infinite entry (the first bad row is named).
    """
    a = np.asarray(values, dtype=np.float64)
    if a.shape != (n, width):
        raise MeshError(f"{_prefix(what)}{name} must have shape ({n}, {width}) (one row per "
                        f"vertex); got {a.shape}")
    finite = np.isfinite(a).all(axis=1)
    if not finite.all():
        bad = int(np.flatnonzero(~finite)[0])
        raise MeshError(f"{_prefix(what)}{name} must be finite; {int((~finite).sum())} row(s) "
                        f"are not, the first is row {bad}: {a[bad].tolist()}")
    return a


def check_mesh(vertices: npt.ArrayLike, faces: npt.ArrayLike, what: str | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Validate a triangle mesh and return it in the project's dtypes.

    Parameters
    ----------
    vertices : (n, 3) array_like of float, n >= 3
    faces : (m, 3) array_like of int, m >= 1
        Indices into ``vertices``.
    what : str, optional
        Which mesh, for messages (``"bake: folded surface"``); the message starts with it.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int32

    Raises
    ------
    MeshError
        Wrong shapes, fewer than three vertices, non-finite coordinates, non-integer indices,
        no faces, or indices outside ``0 .. n - 1``.
    """
    p = _prefix(what)
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) < 3:
        raise MeshError(f"{p}vertices must be an (n, 3) array with n >= 3; got shape {v.shape}")
    v = check_vertex_array("vertices", v, len(v), 3, what=what)
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3:
        raise MeshError(f"{p}faces must be an (m, 3) array; got shape {f.shape}")
    if len(f) == 0:
        raise MeshError(f"{p}faces is empty; expected at least one triangle (m >= 1)")
    if not np.issubdtype(f.dtype, np.integer):
        raise MeshError(f"{p}faces must hold integer vertex indices; got dtype {f.dtype}")
    lo, hi = int(f.min()), int(f.max())
    if lo < 0 or hi >= len(v):
        raise MeshError(f"{p}faces index vertices 0..{len(v) - 1}; got indices from {lo} to {hi}")
    return v, f.astype(np.int32)
