"""glTF 2.0 binary (GLB): the one writer, for the bake's LODs and for ``save_mesh``.

The file holds one mesh with POSITION and, when given, NORMAL, TANGENT (MikkTSpace, w =
bitangent sign), TEXCOORD_0, application-specific float attributes (``_name``, as the
specification asks of custom attributes) and a normal map as an embedded PNG referenced by the
material's ``normalTexture``. Written here rather than through trimesh so the bake controls
every byte (the tangents, the texture's sampler, the extras) and the files are reproducible.

**Axes.** +Y up as the specification mandates: foldgen's (x, y, z) is stored as (x, z, -y)
(:func:`foldgen.io.axes.to_y_up`), normals and tangents alike. ``y_up=False`` stores the arrays
as they are (what :func:`foldgen.surface.io.save_mesh` has always written, read back by
:func:`foldgen.surface.io.load_mesh` unchanged).

**UVs.** glTF puts the UV origin at the image's *top*-left corner, the bake at the bottom-left
(OpenGL), so TEXCOORD_0 stores ``(u, 1 - v)``; the image bytes are the same top-row-first PNG,
so every texel lands where it was baked. The tangent frame does not change with that flip:
glTF's "+Y up" normal maps have green along ``w cross(N, T)``, which points toward the image's
top, as baked.
"""
from __future__ import annotations

import json
import re
import struct
from pathlib import Path

import numpy as np

from foldgen.errors import FoldgenError
from foldgen.io.axes import to_y_up

__all__ = ["write_glb"]

_KINDS = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_FLOAT, _UNSIGNED_INT = 5126, 5125
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _check_unit(path, what, arr):
    """glTF requires unit NORMAL and TANGENT.xyz in every element (the validator's errors)."""
    length = np.linalg.norm(arr, axis=1)
    bad = ~(np.abs(length - 1.0) < 1e-3)
    if bad.any():
        raise FoldgenError(f"write_glb {path}: {int(bad.sum())} {what} are not unit length "
                           f"(e.g. element {int(np.nonzero(bad)[0][0])}); glTF requires unit vectors")


def _vertex_arrays(path, positions, normals, tangents, uv, attributes, y_up):
    """The primitive's attributes in file order, as float32 (k, c) arrays."""
    turn = to_y_up if y_up else (lambda a: np.asarray(a, dtype=np.float64))
    out = {"POSITION": turn(positions).astype("<f4")}
    if normals is not None:
        nrm = np.asarray(normals, dtype=np.float64)
        _check_unit(path, "normals", nrm)
        out["NORMAL"] = turn(nrm).astype("<f4")
    if tangents is not None:
        tan = np.asarray(tangents, dtype=np.float64)
        _check_unit(path, "tangents", tan[:, :3])
        if not np.all(np.abs(tan[:, 3]) == 1.0):
            raise FoldgenError(f"write_glb {path}: TANGENT.w must be +1 or -1")
        out["TANGENT"] = np.column_stack([turn(tan[:, :3]), tan[:, 3]]).astype("<f4")
    if uv is not None:
        uv = np.asarray(uv)  # no cast: 1 - v is taken in the caller's precision, then float32
        out["TEXCOORD_0"] = np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]).astype("<f4")
    k = len(out["POSITION"])
    for name, values in (attributes or {}).items():
        a = np.asarray(values, dtype="<f4")
        if not _NAME.fullmatch(str(name)) or a.shape != (k,):
            raise FoldgenError(f"write_glb {path}: attribute {name!r} must be named with letters, "
                               f"digits and underscores and have shape ({k},); got {a.shape}")
        out[f"_{name}"] = a.reshape(k, 1)
    for key, arr in out.items():
        if len(arr) != k:
            raise FoldgenError(f"write_glb {path}: {key} has {len(arr)} rows; expected one per "
                               f"position ({k})")
    return out


def write_glb(path, positions, faces, *, normals=None, tangents=None, uv=None, normal_png=None,
              attributes=None, y_up=True, name="lod", generator="foldgen bake",
              material_name="folded", extras=None, material_extras=None):
    """Write a glTF 2.0 binary with one mesh (and one material).

    Parameters
    ----------
    path : str or Path
    positions : (k, 3) float
    faces : (l, 3) int
        Indices into ``positions`` (one vertex per distinct corner: split at UV seams first).
    normals : (k, 3) float, optional
        Unit vectors.
    tangents : (k, 4) float, optional
        MikkTSpace tangents (xyz unit, w = ±1).
    uv : (k, 2) float, optional
        OpenGL convention; stored flipped for glTF.
    normal_png : bytes, optional
        The normal map as a PNG file's bytes (top row = v = 1), the material's normalTexture.
    attributes : dict of str -> (k,) float, optional
        Custom float attributes, stored as ``_name``.
    y_up : bool
        Turn foldgen's +Z-up arrays into glTF's +Y up (default); False stores them as given.
    name, generator, material_name : str
        The node's and mesh's name, the asset's generator, the material's name.
    extras, material_extras : dict, optional
        JSON written as the asset's and the material's ``extras`` (glTF has no displacement
        field: the scalar map's midlevel and scale go there).

    Returns
    -------
    Path
    """
    attrs = _vertex_arrays(path, positions, normals, tangents, uv, attributes, y_up)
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

    attr_index = {}
    for key, arr in attrs.items():
        acc = {"bufferView": add_view(arr.tobytes(), _ARRAY_BUFFER), "componentType": _FLOAT,
               "count": len(arr), "type": _KINDS[arr.shape[1]]}
        if key == "POSITION":
            acc["min"] = arr.min(axis=0).tolist()
            acc["max"] = arr.max(axis=0).tolist()
        accessors.append(acc)
        attr_index[key] = len(accessors) - 1
    accessors.append({"bufferView": add_view(index.tobytes(), _ELEMENT_ARRAY_BUFFER),
                      "componentType": _UNSIGNED_INT, "count": len(index), "type": "SCALAR"})
    index_accessor = len(accessors) - 1
    image_view = None if normal_png is None else add_view(bytes(normal_png))
    while len(blob) % 4:
        blob.append(0)
    material = {"name": material_name, "doubleSided": True,
                "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0], "metallicFactor": 0.0,
                                         "roughnessFactor": 0.8}}
    if normal_png is not None:
        material["normalTexture"] = {"index": 0, "texCoord": 0, "scale": 1.0}
    if material_extras:
        material["extras"] = material_extras
    asset = {"version": "2.0", "generator": generator}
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
    }
    if normal_png is not None:
        gltf["textures"] = [{"sampler": 0, "source": 0}]
        gltf["samplers"] = [{"magFilter": 9729, "minFilter": 9987, "wrapS": 33071, "wrapT": 33071}]
        gltf["images"] = [{"bufferView": image_view, "mimeType": "image/png", "name": "normal"}]
    gltf["buffers"] = [{"byteLength": len(blob)}]
    gltf["bufferViews"] = views
    gltf["accessors"] = accessors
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
