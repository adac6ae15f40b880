"""Geometry files: binary PLY (with per-vertex attributes), OBJ (+ MTL), and glTF 2.0 binary.

The GLB holds one mesh with POSITION, NORMAL, TANGENT (MikkTSpace, w = bitangent sign),
TEXCOORD_0 and the normal map as an embedded PNG referenced by the material's ``normalTexture``.
glTF puts the UV origin at the image's *top*-left corner, the bake at the bottom-left (OpenGL),
so TEXCOORD_0 stores ``(u, 1 - v)``; the image bytes are the same top-row-first PNG, so every
texel lands where it was baked. The tangent frame does not change with that flip: glTF's "+Y up"
normal maps have green along ``w cross(N, T)``, which points toward the image's top, as baked.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from foldgen.errors import FoldgenError


def write_ply(path, vertices, faces, vertex_attributes=None):
    """Binary little-endian PLY: double x, y, z; float attributes; int vertex_indices.

    Parameters
    ----------
    path : str or Path
    vertices : (n, 3) float
    faces : (m, 3) int
    vertex_attributes : dict of str -> (n,) or (n, k) float, optional
        Written as float properties ``name`` or ``name_0 .. name_{k-1}``.
    """
    v = np.asarray(vertices, dtype="<f8")
    f = np.asarray(faces, dtype="<i4")
    n = len(v)
    names = ["x", "y", "z"]
    columns = [v[:, 0], v[:, 1], v[:, 2]]
    for name, values in (vertex_attributes or {}).items():
        a = np.asarray(values, dtype=np.float64)
        if a.shape[0] != n or a.ndim > 2:
            raise FoldgenError(f"write_ply {path}: attribute {name!r} must be (n,) or (n, k) with n = {n}; got {a.shape}")
        if a.ndim == 1:
            names.append(name)
            columns.append(a)
        else:
            for k in range(a.shape[1]):
                names.append(f"{name}_{k}")
                columns.append(a[:, k])
    dtype = np.dtype([(nm, "<f8" if nm in "xyz" else "<f4") for nm in names])
    rows = np.empty(n, dtype=dtype)
    for nm, col in zip(names, columns):
        rows[nm] = col
    frows = np.empty(len(f), dtype=np.dtype([("count", "u1"), ("idx", "<i4", (3,))]))
    frows["count"] = 3
    frows["idx"] = f
    head = ["ply", "format binary_little_endian 1.0", "comment written by foldgen", f"element vertex {n}"]
    head += [f"property {'double' if nm in 'xyz' else 'float'} {nm}" for nm in names]
    head += [f"element face {len(f)}", "property list uchar int vertex_indices", "end_header"]
    with open(path, "wb") as fh:
        fh.write(("\n".join(head) + "\n").encode("ascii"))
        fh.write(rows.tobytes())
        fh.write(frows.tobytes())
    return Path(path)


def write_obj(path, vertices, faces, *, uv=None, normals=None, uv_faces=None, mtl_name=None, material=None):
    """Wavefront OBJ; optional per-vertex normals, UVs (own index list) and an MTL reference.

    Parameters
    ----------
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
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64) + 1
    lines = ["# written by foldgen"]
    if mtl_name:
        lines.append(f"mtllib {mtl_name}")
    out = ["\n".join(lines), "\n"]
    out.append("".join(f"v {a:.9g} {b:.9g} {c:.9g}\n" for a, b, c in v))
    if uv is not None:
        out.append("".join(f"vt {a:.9g} {b:.9g}\n" for a, b in np.asarray(uv, dtype=np.float64)))
    if normals is not None:
        out.append("".join(f"vn {a:.6g} {b:.6g} {c:.6g}\n" for a, b, c in np.asarray(normals, dtype=np.float64)))
    if material:
        out.append(f"usemtl {material}\n")
    ft = f if uv_faces is None else np.asarray(uv_faces, dtype=np.int64) + 1
    if uv is not None and normals is not None:
        out.append("".join(f"f {a}/{ta}/{a} {b}/{tb}/{b} {c}/{tc}/{c}\n" for (a, b, c), (ta, tb, tc) in zip(f, ft)))
    elif uv is not None:
        out.append("".join(f"f {a}/{ta} {b}/{tb} {c}/{tc}\n" for (a, b, c), (ta, tb, tc) in zip(f, ft)))
    elif normals is not None:
        out.append("".join(f"f {a}//{a} {b}//{b} {c}//{c}\n" for a, b, c in f))
    else:
        out.append("".join(f"f {a} {b} {c}\n" for a, b, c in f))
    Path(path).write_text("".join(out))
    return Path(path)


def write_mtl(path, material, normal_map):
    """An MTL with one material whose normal map is ``normal_map`` (a path relative to the MTL)."""
    text = (f"# written by foldgen\nnewmtl {material}\nKd 0.8 0.8 0.8\nKs 0 0 0\nNs 10\nillum 2\n"
            f"# tangent-space normal map, MikkTSpace, +Y up (OpenGL)\nnorm {normal_map}\nmap_Bump -bm 1 {normal_map}\n")
    Path(path).write_text(text)
    return Path(path)


def write_glb(path, positions, normals, tangents, uv, faces, normal_png, *, name="lod"):
    """Write a glTF 2.0 binary with one textured mesh.

    Parameters
    ----------
    positions, normals : (k, 3) float
    tangents : (k, 4) float
        MikkTSpace tangents (xyz unit, w = ±1).
    uv : (k, 2) float
        OpenGL convention; stored flipped for glTF.
    faces : (l, 3) int
    normal_png : bytes
        The normal map as a PNG file's bytes (top row = v = 1).
    """
    attrs = {
        "POSITION": np.asarray(positions, dtype="<f4"),
        "NORMAL": np.asarray(normals, dtype="<f4"),
        "TANGENT": np.asarray(tangents, dtype="<f4"),
        "TEXCOORD_0": np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]).astype("<f4"),
    }
    index = np.asarray(faces, dtype="<u4").ravel()
    blob = bytearray()
    views, accessors = [], []

    def add_view(data, target=None):
        while len(blob) % 4:
            blob.append(0)
        view = {"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        blob.extend(data)
        views.append(view)
        return len(views) - 1

    kinds = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}
    attr_index = {}
    for key, arr in attrs.items():
        acc = {"bufferView": add_view(arr.tobytes(), 34962), "componentType": 5126, "count": len(arr),
               "type": kinds[arr.shape[1]]}
        if key == "POSITION":
            acc["min"] = arr.min(axis=0).tolist()
            acc["max"] = arr.max(axis=0).tolist()
        accessors.append(acc)
        attr_index[key] = len(accessors) - 1
    accessors.append({"bufferView": add_view(index.tobytes(), 34963), "componentType": 5125, "count": len(index),
                      "type": "SCALAR"})
    index_accessor = len(accessors) - 1
    image_view = add_view(bytes(normal_png))
    while len(blob) % 4:
        blob.append(0)
    gltf = {
        "asset": {"version": "2.0", "generator": "foldgen bake"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [{"name": name, "primitives": [{"attributes": attr_index, "indices": index_accessor,
                                                   "material": 0, "mode": 4}]}],
        "materials": [{"name": "folded", "doubleSided": True,
                       "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0], "metallicFactor": 0.0,
                                                "roughnessFactor": 0.8},
                       "normalTexture": {"index": 0, "texCoord": 0, "scale": 1.0}}],
        "textures": [{"sampler": 0, "source": 0}],
        "samplers": [{"magFilter": 9729, "minFilter": 9987, "wrapS": 33071, "wrapT": 33071}],
        "images": [{"bufferView": image_view, "mimeType": "image/png", "name": "normal"}],
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": views,
        "accessors": accessors,
    }
    js = json.dumps(gltf, separators=(",", ":")).encode("utf-8")
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + len(blob)
    with open(path, "wb") as fh:
        fh.write(struct.pack("<III", 0x46546C67, 2, total))
        fh.write(struct.pack("<II", len(js), 0x4E4F534A))
        fh.write(js)
        fh.write(struct.pack("<II", len(blob), 0x004E4942))
        fh.write(bytes(blob))
    return Path(path)
