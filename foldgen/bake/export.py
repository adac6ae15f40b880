"""Geometry files: binary PLY (with per-vertex attributes), OBJ (+ MTL), and glTF 2.0 binary.

**Axes.** foldgen computes in metres with +Z up. Every file states its up axis, and the defaults
are what the common importers expect, so that Blender's stock importers with default settings
put folded.ply, lod.glb, lod.obj and lod.usda on top of each other:

* glTF: +Y up as the specification mandates; a foldgen point (x, y, z) is stored as (x, z, -y)
  (:func:`to_y_up`). Normals and tangents turn the same way (a rotation: the bitangent sign w is
  unchanged). Blender's glTF importer turns it back to (x, y, z).
* OBJ: +Y up by default, the same (x, z, -y): the convention of Maya, three.js and Blender's OBJ
  importer (forward -Z, up Y). ``up="z"`` writes foldgen's own (x, y, z) for Z-up tools.
* PLY: +Z up, (x, y, z) as solved, stated in a header comment (``comment up_axis Z``); Blender's
  PLY importer takes it as is.
* USD (:mod:`foldgen.bake.usd`): (x, y, z) with ``upAxis = "Z"``, ``metersPerUnit = 1``.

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

UP_AXES = ("y", "z")


def to_y_up(a):
    """foldgen's +Z-up (x, y, z) as +Y-up (x, z, -y); works on (..., 3) and on (..., 4) tangents."""
    a = np.asarray(a, dtype=np.float64)
    out = a.copy()
    out[..., 1] = a[..., 2]
    out[..., 2] = -a[..., 1]
    return out


def from_y_up(a):
    """Inverse of :func:`to_y_up`: +Y-up (x, y, z) back to foldgen's (x, -z, y)."""
    a = np.asarray(a, dtype=np.float64)
    out = a.copy()
    out[..., 1] = -a[..., 2]
    out[..., 2] = a[..., 1]
    return out


def axes_manifest(obj_up="y"):
    """What the manifest says about axes and units, per file kind."""
    return {
        "units": "metres",
        "foldgen": "+Z up, right-handed (x, y, z)",
        "glb": "+Y up (glTF): stored (x, z, -y)",
        "obj": "+Y up: stored (x, z, -y)" if obj_up == "y" else "+Z up: stored (x, y, z)",
        "ply": "+Z up: stored (x, y, z) (header comment up_axis Z)",
        "usd": "upAxis Z, metersPerUnit 1: stored (x, y, z)",
    }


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
    head = ["ply", "format binary_little_endian 1.0", "comment written by foldgen",
            "comment up_axis Z", "comment units metres", f"element vertex {n}"]
    head += [f"property {'double' if nm in 'xyz' else 'float'} {nm}" for nm in names]
    head += [f"element face {len(f)}", "property list uchar int vertex_indices", "end_header"]
    with open(path, "wb") as fh:
        fh.write(("\n".join(head) + "\n").encode("ascii"))
        fh.write(rows.tobytes())
        fh.write(frows.tobytes())
    return Path(path)


def write_obj(path, vertices, faces, *, uv=None, normals=None, uv_faces=None, mtl_name=None, material=None,
              up="y"):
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
    up : "y" or "z"
        Up axis of the file (foldgen's arrays are +Z up): "y" stores (x, z, -y).
    """
    if up not in UP_AXES:
        raise FoldgenError(f"write_obj {path}: up must be one of {UP_AXES}; got {up!r}")
    v = np.asarray(vertices, dtype=np.float64)
    if up == "y":
        v = to_y_up(v)
        normals = None if normals is None else to_y_up(normals)
    f = np.asarray(faces, dtype=np.int64) + 1
    lines = ["# written by foldgen", f"# metres, +{up.upper()} up" + (" (foldgen's x, y, z stored as x, z, -y)" if up == "y" else "")]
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


def write_mtl(path, material, normal_map, displacement_map=None, displacement_scale=None):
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
    normal_map : str
        Path relative to the MTL: OpenGL (+Y up) tangent-space normal map, linear.
    displacement_map, displacement_scale : str, float, optional
        A 16-bit height PNG with midlevel 0.5: height = (value - 0.5) * scale metres along the
        normal. Written as ``disp -mm base gain`` so value * gain + base is that height.
    """
    lines = ["# written by foldgen", f"newmtl {material}", "Kd 0.8 0.8 0.8", "Ks 0 0 0", "Ns 10", "illum 2",
             "# tangent-space normal map, MikkTSpace, +Y up (OpenGL), linear (not sRGB)",
             f"norm {normal_map}"]
    if displacement_map is not None:
        s = float(displacement_scale)
        lines += [f"# height map: metres = (value - 0.5) * {s:.9g} along the normal (midlevel 0.5, scale {s:.9g})",
                  f"disp -mm {-0.5 * s:.9g} {s:.9g} {displacement_map}"]
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


def write_glb(path, positions, normals, tangents, uv, faces, normal_png, *, name="lod", extras=None,
              material_extras=None):
    """Write a glTF 2.0 binary with one textured mesh, +Y up (foldgen's +Z-up arrays are turned).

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
    extras, material_extras : dict, optional
        JSON written as the asset's and the material's ``extras`` (glTF has no displacement
        field: the scalar map's midlevel and scale go there).
    """
    tan = np.asarray(tangents, dtype=np.float64)
    # glTF requires unit NORMAL and TANGENT.xyz and w = +-1 in every element (the validator's errors).
    for what, arr in (("normals", np.asarray(normals, dtype=np.float64)), ("tangents", tan[:, :3])):
        length = np.linalg.norm(arr, axis=1)
        bad = ~(np.abs(length - 1.0) < 1e-3)
        if bad.any():
            raise FoldgenError(f"write_glb {path}: {int(bad.sum())} {what} are not unit length "
                               f"(e.g. element {int(np.nonzero(bad)[0][0])}); glTF requires unit vectors")
    if not np.all(np.abs(tan[:, 3]) == 1.0):
        raise FoldgenError(f"write_glb {path}: TANGENT.w must be +1 or -1")
    attrs = {
        "POSITION": to_y_up(positions).astype("<f4"),
        "NORMAL": to_y_up(normals).astype("<f4"),
        "TANGENT": np.column_stack([to_y_up(tan[:, :3]), tan[:, 3]]).astype("<f4"),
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
    material = {"name": "folded", "doubleSided": True,
                "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0], "metallicFactor": 0.0,
                                         "roughnessFactor": 0.8},
                "normalTexture": {"index": 0, "texCoord": 0, "scale": 1.0}}
    if material_extras:
        material["extras"] = material_extras
    asset = {"version": "2.0", "generator": "foldgen bake"}
    if extras:
        asset["extras"] = extras
    gltf = {
        "asset": asset,
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [{"name": name, "primitives": [{"attributes": attr_index, "indices": index_accessor,
                                                   "material": 0, "mode": 4}]}],
        "materials": [material],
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
