"""Fidelity of a bake, measured from the files it wrote (tests, benchmarks, reruns).

* :func:`displacement_fidelity`: tessellate every LOD triangle finely, displace the points by
  the displacement map (scalar or vector, bilinear lookups in the EXR as written), and measure how
  far that surface lies from the high-res one, both ways: from each displaced point along the LOD
  normal to the high-res surface, and from each high-res vertex along its normal to the displaced
  surface. A distance along a ray bounds the true distance to the surface from above, so the RMS
  figures are upper bounds. The same numbers for the undisplaced LOD show what the map adds.
* :func:`normal_fidelity`: read the GLB back (its NORMAL, TANGENT, TEXCOORD_0), decode the normal
  map in those frames at random points of the LOD, and compare with the high-res vertex normal
  interpolated at the point the LOD normal hits.
* :func:`surface_fidelity`: symmetric closest-point distances (not along rays) between the
  displaced LOD and the high-res surface
  (:func:`foldgen.analysis.closest.closest_point_distances`).

``foldgen.bake.fidelity`` re-exports this module, and the GLB reader
(:func:`foldgen.io.glb_read.read_glb`).
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from foldgen.analysis.closest import closest_point_distances
# The one bake module is the tangent-frame decode the maps were written in: a fidelity figure
# has to decode the maps exactly as the bake encoded them.
from foldgen.surface.tangents import decode_normals, pixel_frames
from foldgen.io.glb_read import read_glb
from foldgen.mitsuba.cast import RayCaster
from foldgen.surface.topology import vertex_normals
from foldgen.textures import load_texture, sample_texture

__all__ = ["displacement_fidelity", "normal_fidelity", "surface_fidelity", "barycentric_grid"]


def barycentric_grid(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Points and triangles of a regular subdivision of the unit triangle into ``level``² parts.

    Returns
    -------
    bary : (q, 3) float64, tris : (level², 3) int64
    """
    idx = {}
    pts: list[tuple[float, float, float]] = []
    for i in range(level + 1):
        for j in range(level + 1 - i):
            idx[i, j] = len(pts)
            pts.append((level - i - j, i, j))
    tris = []
    for i in range(level):
        for j in range(level - i):
            tris.append((idx[i, j], idx[i + 1, j], idx[i, j + 1]))
            if i + j + 1 < level:
                tris.append((idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]))
    return np.array(pts, dtype=np.float64) / level, np.array(tris, dtype=np.int64)


def _sample(texture, uv, channels):
    return np.stack([sample_texture(texture, uv, c, wrap="clamp") for c in channels], axis=1)


def displacement_fidelity(result: Any, hi_vertices: npt.ArrayLike, hi_faces: npt.ArrayLike, *,
                          level: int = 6, kind: str = "scalar",
                          variants: Sequence[str] | None = None) -> dict[str, Any]:
    """How well the LOD displaced by its map reproduces the high-res surface.

    Parameters
    ----------
    result : foldgen.bake.BakeResult
    hi_vertices : (n, 3) float, hi_faces : (m, 3) int
    level : int
        Each LOD triangle is split into ``level``² triangles.
    kind : "scalar", "vector", "vector_object" or "none"
        Which map displaces the points: the scalar map along the unit normal, the tangent-space
        vector map decoded as Blender's Vector Displacement node does (``r T + g N + b B``), the
        object-space vector map, or none (the bare LOD, for comparison).

    Returns
    -------
    dict
        ``rms_to_hi``, ``rms_from_hi`` (metres), ``rms`` (the larger), ``diagonal``,
        ``relative`` (rms / diagonal), ``miss_to_hi``, ``miss_from_hi`` (fractions).
    """
    hi_v = np.asarray(hi_vertices, dtype=np.float64)
    hi_f = np.asarray(hi_faces, dtype=np.int64)
    diag = float(np.linalg.norm(hi_v.max(0) - hi_v.min(0)))
    variants = variants or (result.variant,)
    moved, soup_faces, n = _displaced_soup(result, kind, level, with_normals=True)
    reach = 4.0 * result.max_distance
    to_hi = RayCaster(hi_v, hi_f, variants).nearest_both_ways(moved, n, reach)
    hi_n = vertex_normals(hi_v, hi_f)
    from_hi = RayCaster(moved, soup_faces, variants).nearest_both_ways(hi_v, hi_n, reach)
    rms_to = float(np.sqrt(np.mean(to_hi.t[to_hi.hit] ** 2)))
    rms_from = float(np.sqrt(np.mean(from_hi.t[from_hi.hit] ** 2)))
    rms = max(rms_to, rms_from)
    return {"rms_to_hi": rms_to, "rms_from_hi": rms_from, "rms": rms, "diagonal": diag, "relative": rms / diag,
            "miss_to_hi": float(1 - to_hi.hit.mean()), "miss_from_hi": float(1 - from_hi.hit.mean())}


def normal_fidelity(result: Any, hi_vertices: npt.ArrayLike, hi_faces: npt.ArrayLike, *,
                    samples: int = 200_000, seed: int = 0, source: str = "exr",
                    variants: Sequence[str] | None = None) -> dict[str, Any]:
    """Angular error of the normal map decoded in the GLB's own tangent frames.

    Parameters
    ----------
    result : foldgen.bake.BakeResult
    source : "exr", "png16" or "glb"
        The float EXR, the 16-bit PNG, or the PNG embedded in the GLB.

    Returns
    -------
    dict
        ``median_deg``, ``p95_deg``, ``max_deg``, and the same for the glTF Sample Viewer's
        variant of the decode (T, B, N normalised separately) as ``viewer_median_deg`` /
        ``viewer_p95_deg``; ``frame_gap_p95_deg`` between the two decodes; ``miss``.
    """
    hi_v = np.asarray(hi_vertices, dtype=np.float64)
    hi_f = np.asarray(hi_faces, dtype=np.int64)
    glb = read_glb(result.paths["lod_glb"])
    faces = glb["indices"]
    pos, nrm, tan = glb["POSITION"], glb["NORMAL"], glb["TANGENT"]
    uv = glb["TEXCOORD_0"].copy()
    uv[:, 1] = 1.0 - uv[:, 1]  # glTF's top-left origin back to the bake's bottom-left
    if source == "exr":
        tex = load_texture(result.paths["normal_exr"])
        scale, offset = 1.0, 0.0
    elif source in ("png16", "glb"):
        if source == "png16":
            tex = load_texture(result.paths["normal_png"])
        else:
            import tempfile

            with tempfile.NamedTemporaryFile(suffix=".png", delete=False) as fh:
                fh.write(glb["normal_image"])
            tex = load_texture(fh.name)
            Path(fh.name).unlink()
        scale, offset = 2.0, -1.0
    else:
        raise ValueError(f"source must be 'exr', 'png16' or 'glb'; got {source!r}")
    rng = np.random.default_rng(seed)
    face = rng.integers(0, len(faces), samples)
    r = rng.random((samples, 2))
    flip = r.sum(axis=1) > 1
    r[flip] = 1 - r[flip]
    b = np.column_stack([1 - r.sum(axis=1), r])
    p = np.einsum("pk,pkj->pj", b, pos[faces[face]])
    puv = np.einsum("pk,pkj->pj", b, uv[faces[face]])
    vT, vB, vN = pixel_frames(nrm, tan, faces, face, b)
    coeff = _sample(tex, puv, ("r", "g", "b")) * scale + offset
    decoded = decode_normals(coeff, vT, vB, vN)
    unit = [x / np.linalg.norm(x, axis=1, keepdims=True) for x in (vT, vB, vN)]
    viewer = decode_normals(coeff, *unit)
    n = unit[2]
    hits = RayCaster(hi_v, hi_f, variants or (result.variant,)).nearest_both_ways(p, n, result.max_distance)
    ok = hits.hit
    hi_n = vertex_normals(hi_v, hi_f)
    ref = np.einsum("pk,pkj->pj", hits.bary[ok], hi_n[hi_f[hits.face[ok]]])
    ref /= np.linalg.norm(ref, axis=1, keepdims=True)

    def angles(a, bb):
        return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, bb), -1.0, 1.0)))

    err = angles(decoded[ok], ref)
    err_viewer = angles(viewer[ok], ref)
    gap = angles(decoded, viewer)
    return {"median_deg": float(np.median(err)), "p95_deg": float(np.percentile(err, 95)),
            "max_deg": float(err.max()), "viewer_median_deg": float(np.median(err_viewer)),
            "viewer_p95_deg": float(np.percentile(err_viewer, 95)),
            "frame_gap_p95_deg": float(np.percentile(gap, 95)), "miss": float(1 - ok.mean())}


def surface_fidelity(result: Any, hi_vertices: npt.ArrayLike, hi_faces: npt.ArrayLike, *,
                     kind: str = "scalar", level: int = 4, samples: int = 60_000, seed: int = 0
                     ) -> dict[str, Any]:
    """Symmetric closest-point distances between the displaced LOD and the high-res surface.

    The LOD's triangles are split into ``level``² each and displaced by the map (as in
    :func:`displacement_fidelity`); then, for a random sample of points of each surface, the
    distance to the other surface (closest point, not along a ray). Returns ``rms_to_hi``,
    ``rms_from_hi``, ``rms`` (of both samples together), ``hausdorff`` (the largest sampled
    distance either way), in metres, and ``diagonal``.
    """
    hi_v = np.asarray(hi_vertices, dtype=np.float64)
    hi_f = np.asarray(hi_faces, dtype=np.int64)
    moved, soup = _displaced_soup(result, kind, level)
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(moved), min(samples, len(moved)), replace=False)
    to_hi = closest_point_distances(moved[pick], hi_v, hi_f)
    hi_pts = _surface_samples(hi_v, hi_f, samples, rng)
    from_hi = closest_point_distances(hi_pts, moved, soup)
    both = np.concatenate([to_hi, from_hi])
    diag = float(np.linalg.norm(hi_v.max(0) - hi_v.min(0)))
    return {"rms_to_hi": float(np.sqrt(np.mean(to_hi ** 2))), "rms_from_hi": float(np.sqrt(np.mean(from_hi ** 2))),
            "rms": float(np.sqrt(np.mean(both ** 2))), "hausdorff": float(both.max()), "diagonal": diag}


def _surface_samples(v, f, count, rng):
    face = rng.integers(0, len(f), count)
    r = rng.random((count, 2))
    flip = r.sum(axis=1) > 1
    r[flip] = 1 - r[flip]
    b = np.column_stack([1 - r.sum(axis=1), r])
    return np.einsum("pk,pkj->pj", b, v[f[face]])


def _displaced_soup(result, kind, level, *, with_normals=False):
    """Points of the LOD split ``level``² per triangle and displaced by map ``kind``; the soup's
    triangles over them; and (``with_normals``) the LOD's unit normal at each point."""
    bary, tris = barycentric_grid(level)
    faces = result.split_faces
    pos = result.lod_vertices[result.split_vertex_index]
    nrm = result.split_normals if result.split_normals is not None else result.lod_normals[result.split_vertex_index]
    q = len(bary)
    face = np.repeat(np.arange(len(faces)), q)
    b = np.tile(bary, (len(faces), 1))
    p = np.einsum("pk,pkj->pj", b, pos[faces[face]])
    uv = np.einsum("pk,pkj->pj", b, result.split_uv[faces[face]])
    vT, vB, vN = pixel_frames(nrm, result.split_tangents, faces, face, b)
    n = vN / np.linalg.norm(vN, axis=1, keepdims=True)
    if kind == "scalar":
        moved = p + sample_texture(load_texture(result.paths["displacement_exr"]), uv, "r", wrap="clamp")[:, None] * n
    elif kind == "vector":
        c = _sample(load_texture(result.paths["vector_displacement_exr"]), uv, ("r", "g", "b"))
        bn = vB / np.maximum(np.linalg.norm(vB, axis=1, keepdims=True), 1e-300)
        moved = p + c[:, :1] * vT + c[:, 1:2] * n + c[:, 2:3] * bn
    elif kind == "vector_object":
        moved = p + _sample(load_texture(result.paths["vector_displacement_object_exr"]), uv, ("r", "g", "b"))
    elif kind == "none":
        moved = p
    else:
        raise ValueError(f"kind must be 'scalar', 'vector', 'vector_object' or 'none'; got {kind!r}")
    soup = (np.arange(len(faces))[:, None, None] * q + tris[None]).reshape(-1, 3)
    return (moved, soup, n) if with_normals else (moved, soup)
