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

**Morph targets** (the growth animation, docs/lookdev.md "Growth animation"): ``morph_targets``
are whole position sets of the same vertices; each is stored as its displacement from
POSITION (the specification's morph targets are deltas), with NORMAL deltas when normals are
given, names in ``mesh.extras.targetNames`` (the convention Blender and three.js read), and an
animation whose LINEAR sampler takes the weights from target k to target k + 1 between
``morph_times[k]`` and ``morph_times[k + 1]``: the shape passes through every target exactly
at its time and is the linear blend of two neighbours in between.
"""
from __future__ import annotations

import json
import re
import struct
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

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


def _morph_arrays(path, positions, normals, targets, target_normals, y_up):
    """Per target the POSITION (and NORMAL) deltas from the base, float32 (k, 3), in file axes."""
    turn = to_y_up if y_up else (lambda a: np.asarray(a, dtype=np.float64))
    base = turn(positions)
    k = len(base)
    if target_normals is not None and normals is None:
        raise FoldgenError(f"write_glb {path}: morph_normals need the base normals; got none")
    if target_normals is not None and len(target_normals) != len(targets):
        raise FoldgenError(f"write_glb {path}: {len(target_normals)} morph_normals for "
                           f"{len(targets)} morph_targets; expected one per target")
    out = []
    for index, target in enumerate(targets):
        pos = np.asarray(target, dtype=np.float64)
        if pos.shape != (k, 3):
            raise FoldgenError(f"write_glb {path}: morph target {index} has shape {pos.shape}; "
                               f"expected ({k}, 3), one position per vertex")
        delta = {"POSITION": (turn(pos) - base).astype("<f4")}
        if target_normals is not None:
            nrm = np.asarray(target_normals[index], dtype=np.float64)
            _check_unit(path, f"normals of morph target {index}", nrm)
            delta["NORMAL"] = (turn(nrm) - turn(normals)).astype("<f4")
        out.append(delta)
    return out


def _check_times(path, times, count):
    t = np.asarray(times, dtype=np.float64)
    if t.shape != (count + 1,) or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0) \
            or t[0] < 0:
        raise FoldgenError(f"write_glb {path}: morph_times must be {count + 1} increasing "
                           f"seconds >= 0 (the base at the first, then one per target); got "
                           f"{t.tolist()}")
    return t


def write_glb(path: str | Path, positions: np.ndarray, faces: np.ndarray, *,
              normals: np.ndarray | None = None, tangents: np.ndarray | None = None,
              uv: np.ndarray | None = None, normal_png: bytes | None = None,
              attributes: Mapping[str, np.ndarray] | None = None, y_up: bool = True,
              name: str = "lod", generator: str = "foldgen bake", material_name: str = "folded",
              extras: dict[str, Any] | None = None, material_extras: dict[str, Any] | None = None,
              morph_targets: Sequence[np.ndarray] | None = None,
              morph_normals: Sequence[np.ndarray] | None = None,
              morph_names: Sequence[str] | None = None,
              morph_times: npt.ArrayLike | None = None) -> Path:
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
    morph_targets : sequence of (k, 3) float, optional
        Positions of the same vertices, one set per morph target (stored as deltas).
    morph_normals : sequence of (k, 3) float, optional
        Unit normals per target (stored as deltas from ``normals``, which they need).
    morph_names : sequence of str, optional
        ``mesh.extras.targetNames``.
    morph_times : (T + 1,) float, optional
        Seconds, increasing: the base shape at ``morph_times[0]``, target k at
        ``morph_times[k + 1]``; writes one animation ("growth") of the weights, linear in
        between. None: targets without an animation.

    Returns
    -------
    Path
    """
    attrs = _vertex_arrays(path, positions, normals, tangents, uv, attributes, y_up)
    targets = _morph_arrays(path, positions, normals, morph_targets or (), morph_normals, y_up)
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
    target_index = []
    for delta in targets:
        entry = {}
        for key, arr in delta.items():
            # morph POSITION accessors need their bounds too (specification, 3.7.2.2)
            acc = {"bufferView": add_view(arr.tobytes(), _ARRAY_BUFFER), "componentType": _FLOAT,
                   "count": len(arr), "type": "VEC3"}
            if key == "POSITION":
                acc["min"] = arr.min(axis=0).tolist()
                acc["max"] = arr.max(axis=0).tolist()
            accessors.append(acc)
            entry[key] = len(accessors) - 1
        target_index.append(entry)
    animation = None
    if targets and morph_times is not None:
        times = _check_times(path, morph_times, len(targets)).astype("<f4")
        # keyframe 0 is the base (all weights 0), keyframe k + 1 has target k at weight 1
        weights = np.zeros((len(times), len(targets)), "<f4")
        weights[np.arange(1, len(times)), np.arange(len(targets))] = 1.0
        accessors.append({"bufferView": add_view(times.tobytes()), "componentType": _FLOAT,
                          "count": len(times), "type": "SCALAR",
                          "min": [float(times[0])], "max": [float(times[-1])]})
        accessors.append({"bufferView": add_view(weights.tobytes()), "componentType": _FLOAT,
                          "count": weights.size, "type": "SCALAR"})
        animation = {"name": "growth",
                     "samplers": [{"input": len(accessors) - 2, "output": len(accessors) - 1,
                                   "interpolation": "LINEAR"}],
                     "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}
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
    asset: dict[str, Any] = {"version": "2.0", "generator": generator}
    if extras:
        asset["extras"] = extras
    gltf: dict[str, Any] = {
        "asset": asset,
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [{"name": name, "primitives": [{"attributes": attr_index, "indices": index_accessor,
                                                   "material": 0, "mode": 4}]}],
        "materials": [material],
    }
    if targets:
        mesh = gltf["meshes"][0]
        mesh["primitives"][0]["targets"] = target_index
        mesh["weights"] = [0.0] * len(targets)
        if morph_names is not None:
            names = [str(n) for n in morph_names]
            if len(names) != len(targets):
                raise FoldgenError(f"write_glb {path}: {len(names)} morph_names for "
                                   f"{len(targets)} morph_targets; expected one per target")
            mesh["extras"] = {"targetNames": names}
    if animation is not None:
        gltf["animations"] = [animation]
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
