"""Re-expressing a MikkTSpace tangent-space normal map in the frame Mitsuba's ``normalmap`` uses.

The bake writes normals the glTF way (:mod:`foldgen.surface.tangents`): a texel ``(x, y, z)`` means
the world normal ``normalize(x vT + y vB + z vN)`` with ``vN``, ``vT`` the interpolated vertex
normal and tangent and ``vB = w cross(vN, vT)``, ``w = -1`` on mirrored UV charts.

Mitsuba 3.9's ``normalmap`` BSDF reads the same texel in the surface interaction's shading
frame instead: ``n = normalize(interpolated vertex normal)``, ``s = normalize(dp/du - n (n .
dp/du))`` with ``dp/du`` the *triangle's* position derivative along u, ``t = cross(n, s)``, and
no handedness sign. On mirrored charts ``t = -vB``, so a MikkTSpace map renders with its y
component flipped there (folds lit from the wrong side on half the charts), and everywhere the
per-triangle ``s`` differs slightly from the smooth ``vT``. :func:`mikk_to_mitsuba` fixes both:
per texel it decodes the world normal the MikkTSpace way and encodes it in Mitsuba's frame, so
Mitsuba shows what a glTF viewer shows. The exported GLB keeps the MikkTSpace map.

Both maps use the bake's array order: row 0 at v = 0 (:mod:`foldgen.bake.raster`), which is
also the order Mitsuba's bitmap reads an array in (v = 0 at its first row), so nothing is
flipped here; files (row 0 = v = 1) are flipped on reading by :func:`load_normal_map`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from foldgen.errors import FieldError, RenderError


def load_normal_map(path: str | Path) -> np.ndarray:
    """Read a tangent-space normal map file into (H, W, 3) float64 in [-1, 1], row 0 at v = 0.

    EXR files hold the components as they are; PNG files (8 or 16 bit) hold ``(n + 1) / 2``.

    Raises
    ------
    RenderError
        Missing or unreadable file, or fewer than three channels.
    """
    from foldgen.textures import load_texture

    path = Path(path)
    try:
        tex = load_texture(path)
    except FieldError as exc:
        raise RenderError(f"normal map: {exc}") from None
    if tex.channel_names[:3] != ("r", "g", "b"):
        raise RenderError(f"normal map {path} must have RGB channels; it has {tex.channel_names}")
    data = np.asarray(tex.data[..., :3], dtype=np.float64)
    if path.suffix.lower() != ".exr":
        data = 2.0 * data - 1.0
    return data


def triangle_dp_du(vertices: npt.ArrayLike, uv: npt.ArrayLike, faces: npt.ArrayLike) -> np.ndarray:
    """(l, 3) position derivative along u per triangle, as Mitsuba computes it.

    Triangles with a degenerate UV map get zeros (Mitsuba then picks an arbitrary tangent;
    :func:`mitsuba_frames` does the same with its own choice).
    """
    p = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(uv, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    dp0 = p[f[:, 1]] - p[f[:, 0]]
    dp1 = p[f[:, 2]] - p[f[:, 0]]
    duv0 = t[f[:, 1]] - t[f[:, 0]]
    duv1 = t[f[:, 2]] - t[f[:, 0]]
    det = duv0[:, 0] * duv1[:, 1] - duv0[:, 1] * duv1[:, 0]
    ok = np.abs(det) > 1e-20
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    return (duv1[:, 1:2] * dp0 - duv0[:, 1:2] * dp1) * inv[:, None]


def mitsuba_frames(vertices: npt.ArrayLike, normals: npt.ArrayLike, uv: npt.ArrayLike,
                   faces: npt.ArrayLike, face: np.ndarray, bary: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mitsuba's shading frame ``(s, t, n)`` at points given by triangle and barycentrics.

    Parameters
    ----------
    vertices : (k, 3) float
    normals : (k, 3) float
    uv : (k, 2) float
    faces : (l, 3) int
    face : (p,) int
    bary : (p, 3) float
        Weights of the triangle's corners 0, 1, 2.

    Returns
    -------
    s, t, n : (p, 3) float64 each, orthonormal with ``t = cross(n, s)``.
    """
    corners = np.asarray(faces, dtype=np.int64)[face]
    n = np.einsum("pk,pkj->pj", bary, np.asarray(normals, dtype=np.float64)[corners])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    dpdu = triangle_dp_du(vertices, uv, faces)[face]
    s = dpdu - n * np.einsum("ij,ij->i", n, dpdu)[:, None]
    length = np.linalg.norm(s, axis=1)
    bad = length < 1e-12
    if bad.any():
        nb = n[bad]
        axis = np.where(np.abs(nb[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        s[bad] = np.cross(axis, nb)
        length[bad] = np.linalg.norm(s[bad], axis=1)
    s /= length[:, None]
    return s, np.cross(n, s), n


def mikk_to_mitsuba(normal_map: npt.ArrayLike, vertices: npt.ArrayLike, faces: npt.ArrayLike,
                    uv: npt.ArrayLike, normals: npt.ArrayLike, tangents: npt.ArrayLike | None, *,
                    band: float = 1.5, padding: int = 8) -> np.ndarray:
    """Re-express a MikkTSpace normal map in Mitsuba's ``normalmap`` frame.

    Parameters
    ----------
    normal_map : (H, W, 3) float
        Tangent-space unit normals, components in [-1, 1], row 0 at v = 0.
    vertices : (k, 3) float
    faces : (l, 3) int
    uv : (k, 2) float
        The split LOD the map was baked for (one vertex per position and UV), OpenGL UVs.
    normals : (k, 3) float
        Its unit vertex normals (continuous across seams: the welded LOD's).
    tangents : (k, 4) float
        MikkTSpace tangents, w = ±1 (glTF TANGENT).
    band : float
        Texels within this many texels of a triangle are re-expressed in its (extrapolated)
        frame, as the bake evaluated them.
    padding : int
        Rings of gutter filled from their neighbours beyond the band.

    Returns
    -------
    (H, W, 3) float32
        Unit vectors ``(N . s, N . t, N . n)`` of the MikkTSpace-decoded world normal ``N``,
        row 0 at v = 0. Texels outside every chart and its padding are (0, 0, 1).
    """
    from foldgen.bake.raster import dilate, rasterise
    from foldgen.surface.tangents import decode_normals, pixel_frames

    nm = np.asarray(normal_map, dtype=np.float64)
    if nm.ndim != 3 or nm.shape[2] != 3:
        raise RenderError(f"normal map must have shape (H, W, 3); got {nm.shape}")
    v = np.asarray(vertices, dtype=np.float64)
    tex = np.asarray(uv, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    tan = np.asarray(tangents, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int32)
    k = len(v)
    for name, arr, width in (("uv", tex, 2), ("normals", nrm, 3), ("tangents", tan, 4)):
        if arr.shape != (k, width):
            raise RenderError(f"{name} must have shape ({k}, {width}) (one row per LOD vertex); "
                              f"got {arr.shape}")
    h, w = nm.shape[:2]
    raster = rasterise(tex, f, (w, h), band=band)
    filled = raster.filled
    face = raster.face[filled]
    bary = raster.bary[filled]
    vT, vB, vN = pixel_frames(nrm, tan, f, face, bary)
    world = decode_normals(nm[filled], vT, vB, vN)
    s, t, n = mitsuba_frames(v, nrm, tex, f, face, bary)
    coeff = np.stack([np.einsum("ij,ij->i", world, e) for e in (s, t, n)], axis=1)
    coeff /= np.maximum(np.linalg.norm(coeff, axis=1, keepdims=True), 1e-300)
    out = np.zeros((h, w, 3), dtype=np.float32)
    out[..., 2] = 1.0
    out[filled] = coeff
    if padding > 0 and filled.any():
        out, known = dilate(out, filled, int(padding))
        out = np.where(known[..., None], out, np.array([0.0, 0.0, 1.0], dtype=np.float32))
    length = np.linalg.norm(out, axis=2, keepdims=True)
    return (out / np.maximum(length, 1e-12)).astype(np.float32)


def decode_mitsuba(coeff: np.ndarray, s: np.ndarray, t: np.ndarray, n: np.ndarray) -> np.ndarray:
    """World normals ``normalize(x s + y t + z n)``: what Mitsuba's ``normalmap`` shades with."""
    out = coeff[:, 0:1] * s + coeff[:, 1:2] * t + coeff[:, 2:3] * n
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-300)
