"""Fidelity of a bake, measured from the files it wrote (tests, benchmarks, the lead's reruns).

* :func:`displacement_fidelity`: tessellate every LOD triangle finely, displace the points by
  the displacement map (scalar or vector, bilinear lookups in the EXR as written), and measure how
  far that surface lies from the high-res one, both ways: from each displaced point along the LOD
  normal to the high-res surface, and from each high-res vertex along its normal to the displaced
  surface. A distance along a ray bounds the true distance to the surface from above, so the RMS
  figures are upper bounds. The same numbers for the undisplaced LOD show what the map adds.
* :func:`normal_fidelity`: read the GLB back (its NORMAL, TANGENT, TEXCOORD_0), decode the normal
  map in those frames at random points of the LOD, and compare with the high-res vertex normal
  interpolated at the point the LOD normal hits.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from foldgen.bake.cast import RayCaster
from foldgen.bake.tangents import decode_normals, pixel_frames
from foldgen.surface.topology import vertex_normals
from foldgen.textures import load_texture, sample_texture


def read_glb(path, *, z_up=True):
    """Mesh arrays of a one-primitive GLB: dict with POSITION, NORMAL, TANGENT, TEXCOORD_0,
    indices (l, 3), and the normal texture's image bytes (``normal_image``).

    ``z_up`` (default) turns glTF's +Y-up arrays back into foldgen's +Z-up frame, (x, -z, y);
    ``z_up=False`` returns them as stored."""
    blob = Path(path).read_bytes()
    magic, version, _ = struct.unpack_from("<III", blob, 0)
    if magic != 0x46546C67 or version != 2:
        raise ValueError(f"{path}: not a glTF 2.0 binary")
    json_len, _ = struct.unpack_from("<II", blob, 12)
    gltf = json.loads(blob[20:20 + json_len])
    bin_start = 20 + json_len + 8
    body = blob[bin_start:]
    comp = {5126: np.float32, 5125: np.uint32, 5123: np.uint16}
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}

    def accessor(k):
        acc = gltf["accessors"][k]
        view = gltf["bufferViews"][acc["bufferView"]]
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        n = acc["count"] * width[acc["type"]]
        arr = np.frombuffer(body, dtype=comp[acc["componentType"]], count=n, offset=start)
        return arr.reshape(acc["count"], width[acc["type"]]) if width[acc["type"]] > 1 else arr

    prim = gltf["meshes"][0]["primitives"][0]
    out = {name: accessor(k).astype(np.float64) for name, k in prim["attributes"].items()}
    out["indices"] = accessor(prim["indices"]).astype(np.int64).reshape(-1, 3)
    if z_up:
        from foldgen.bake.export import from_y_up

        for key in ("POSITION", "NORMAL"):
            if key in out:
                out[key] = from_y_up(out[key])
        if "TANGENT" in out:
            out["TANGENT"][:, :3] = from_y_up(out["TANGENT"][:, :3])
    material = gltf["materials"][prim["material"]]
    image = gltf["images"][gltf["textures"][material["normalTexture"]["index"]]["source"]]
    view = gltf["bufferViews"][image["bufferView"]]
    out["normal_image"] = bytes(body[view.get("byteOffset", 0):view.get("byteOffset", 0) + view["byteLength"]])
    return out


def barycentric_grid(level):
    """Points and triangles of a regular subdivision of the unit triangle into ``level``² parts.

    Returns
    -------
    bary : (q, 3) float64, tris : (level², 3) int64
    """
    idx = {}
    pts = []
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


def displacement_fidelity(result, hi_vertices, hi_faces, *, level=6, kind="scalar", variants=None):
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


def normal_fidelity(result, hi_vertices, hi_faces, *, samples=200_000, seed=0, source="exr", variants=None):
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


def closest_point_distances(points, vertices, faces, candidates=16):
    """Distance from each point to a triangle mesh: exact among the ``candidates`` triangles whose
    centroids are nearest (Ericson's closest point on a triangle, vectorised)."""
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=np.float64)
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    k = min(candidates, len(f))
    _, near = cKDTree(v[f].mean(axis=1)).query(p, k=k)
    near = near.reshape(len(p), k)
    a, b, c = (v[f[near, i]] for i in range(3))
    q = p[:, None, :]
    ab, ac, ap = b - a, c - a, q - a
    dot = lambda x, y: np.einsum("pkj,pkj->pk", x, y)  # noqa: E731
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp = q - b
    d3, d4 = dot(ab, bp), dot(ac, bp)
    cp = q - c
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = np.where(va + vb + vc == 0, 1e-300, va + vb + vc)
    v_ = vb / denom
    w_ = vc / denom
    out = a + ab * v_[..., None] + ac * w_[..., None]                      # inside the face
    t = np.clip(d1 / np.where(d1 - d3 == 0, 1e-300, d1 - d3), 0, 1)
    edge_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    out = np.where(edge_ab[..., None], a + t[..., None] * ab, out)
    t = np.clip(d2 / np.where(d2 - d6 == 0, 1e-300, d2 - d6), 0, 1)
    edge_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    out = np.where(edge_ac[..., None], a + t[..., None] * ac, out)
    t = np.clip((d4 - d3) / np.where((d4 - d3) + (d5 - d6) == 0, 1e-300, (d4 - d3) + (d5 - d6)), 0, 1)
    edge_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    out = np.where(edge_bc[..., None], b + t[..., None] * (c - b), out)
    out = np.where(((d1 <= 0) & (d2 <= 0))[..., None], a, out)
    out = np.where(((d3 >= 0) & (d4 <= d3))[..., None], b, out)
    out = np.where(((d6 >= 0) & (d5 <= d6))[..., None], c, out)
    return np.linalg.norm(out - q, axis=2).min(axis=1)


def surface_fidelity(result, hi_vertices, hi_faces, *, kind="scalar", level=4, samples=60_000, seed=0):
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
