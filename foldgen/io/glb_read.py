"""Reading back the binary glTF (GLB) files the bake writes: one mesh primitive and its normal map.

The writer is :mod:`foldgen.io.gltf`: glTF is +Y up, foldgen is +Z up (:mod:`foldgen.io.axes`),
and :func:`read_glb` turns the arrays back unless asked not to.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np

from foldgen.io.axes import from_y_up

__all__ = ["read_glb"]


def read_glb(path: str | Path, *, z_up: bool = True) -> dict[str, Any]:
    """Mesh arrays of a one-primitive GLB file.

    Parameters
    ----------
    path : str or Path
    z_up : bool
        Turn glTF's +Y-up POSITION, NORMAL and TANGENT back into foldgen's +Z-up frame,
        (x, -z, y) (the default); ``False`` returns them as stored.

    Returns
    -------
    dict
        ``POSITION``, ``NORMAL``, ``TANGENT``, ``TEXCOORD_0`` (those the primitive has, float64),
        ``indices`` ((l, 3) int64) and ``normal_image`` (the normal texture's image bytes).

    Raises
    ------
    ValueError
        The file is not a glTF 2.0 binary.
    """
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
        for key in ("POSITION", "NORMAL"):
            if key in out:
                out[key] = from_y_up(out[key])
        if "TANGENT" in out:
            out["TANGENT"][:, :3] = from_y_up(out["TANGENT"][:, :3])
    material = gltf["materials"][prim["material"]]
    image = gltf["images"][gltf["textures"][material["normalTexture"]["index"]]["source"]]
    view = gltf["bufferViews"][image["bufferView"]]
    start = view.get("byteOffset", 0)
    out["normal_image"] = bytes(body[start:start + view["byteLength"]])
    return out
