"""Vertex selections: the ``select`` of a constraint and the selection form of a layer's ``mask``.

A selection spec is a mapping with exactly one of these keys (docs/recipe-keys.md, "Selections")
and an optional ``invert = true``:

=============================================  ==================================================
``group = "name"``                             a vertex group (primitive sides, file groups)
``groups = ["a", "b"]``                        the union of groups
``boundary = true``                            every vertex on a boundary edge
``box = {min = [x, y, z], max = [x, y, z]}``   inside the axis-aligned box, faces included
``sphere = {center = [x, y, z], radius = r}``  within ``r`` of the centre, surface included
``halfspace = {point = [..], normal = [..]}``  on the side the normal points to, plane included
``image = {file, channel = "r", threshold}``   mask texture at the vertex UV above threshold (0.5)
=============================================  ==================================================

Geometric tests allow 1e-9 of the surface's bounding-box diagonal so that a box edge typed as
``-0.5`` catches vertices computed as ``-0.49999999999``.
"""
from __future__ import annotations

import difflib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from foldgen.errors import RecipeError
from foldgen.surface.mesh import Surface
from foldgen.surface.topology import boundary_vertex_mask

__all__ = ["SELECTION_KEYS", "select_vertices"]

SELECTION_KEYS = ("group", "groups", "boundary", "box", "sphere", "halfspace", "image")
_TOLERANCE = 1e-9


def _vector(where, value, length=3):
    try:
        vector = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise RecipeError(f"{where}: expected {length} numbers, got {value!r}") from exc
    if vector.shape != (length,) or not np.all(np.isfinite(vector)):
        raise RecipeError(f"{where}: expected {length} finite numbers, got {value!r}")
    return vector


def _table(where, value, required, optional=()):
    if not isinstance(value, Mapping):
        raise RecipeError(f"{where}: expected a table with keys {', '.join(required)}, got {value!r}")
    missing = [key for key in required if key not in value]
    unknown = sorted(set(value) - set(required) - set(optional))
    if missing or unknown:
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing)}")
        if unknown:
            parts.append(f"unknown {', '.join(unknown)}")
        raise RecipeError(
            f"{where}: expected keys {', '.join(required + tuple(optional))}; {'; '.join(parts)}"
        )
    return value


def _group(surface, name, where):
    if not isinstance(name, str):
        raise RecipeError(f"{where}: expected a group name (string), got {name!r}")
    if name not in surface.vertex_groups:
        existing = sorted(surface.vertex_groups)
        near = difflib.get_close_matches(name, existing, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        listed = ", ".join(existing) if existing else "none"
        raise RecipeError(
            f"{where}: surface {surface.name!r} has no vertex group {name!r}{hint}; its groups are: {listed}"
        )
    return surface.vertex_groups[name]


def _scale(surface):
    v = surface.vertices
    if len(v) == 0:
        return 0.0
    return _TOLERANCE * float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))


def _image(surface, spec, where, base_dir):
    spec = _table(where, spec, ("file",), ("channel", "threshold", "wrap"))
    if surface.vertex_uv is None:
        raise RecipeError(f"{where}: an image selection reads the mask through UVs, but surface {surface.name!r} has none")
    path = Path(spec["file"])
    if base_dir is not None and not path.is_absolute():
        path = Path(base_dir) / path
    if not path.exists():
        raise RecipeError(f"{where}.file: mask image {str(path)!r} does not exist")
    threshold = spec.get("threshold", 0.5)
    if not isinstance(threshold, (int, float)) or isinstance(threshold, bool):
        raise RecipeError(f"{where}.threshold: expected a number, got {threshold!r}")
    # Imported here: only image selections need the texture reader.
    from foldgen import textures

    texture = textures.load_texture(path)
    value = textures.sample_texture(
        texture, surface.vertex_uv, channel=spec.get("channel", "r"), wrap=spec.get("wrap", "repeat")
    )
    value = np.asarray(value, dtype=np.float64)
    if value.shape != (surface.n_vertices,):
        raise RecipeError(f"{where}: sampling {str(path)!r} gave shape {value.shape}, expected ({surface.n_vertices},)")
    return value > float(threshold)


def select_vertices(surface: Surface, spec: Mapping, *, where: str = "select",
                    base_dir: str | Path | None = None) -> np.ndarray:
    """Vertices selected by a selection spec.

    Parameters
    ----------
    surface : Surface
    spec : mapping
        One selection key (see the module docstring) and optionally ``invert``.
    where : str
        Key path used in messages, e.g. ``"constraint[0].select"``.
    base_dir : path or None
        Folder relative image paths are read from (the recipe's folder).

    Returns
    -------
    selected : (n,) bool
    """
    if hasattr(spec, "model_dump"):
        spec = spec.model_dump(exclude_none=True)
    if not isinstance(spec, Mapping):
        raise RecipeError(f"{where}: expected a table with one of {', '.join(SELECTION_KEYS)}, got {spec!r}")
    # A schema dump carries every key, the unset ones as None.
    spec = {key: value for key, value in spec.items() if value is not None}
    invert = spec.pop("invert", False)
    if not isinstance(invert, bool):
        raise RecipeError(f"{where}.invert: expected true or false, got {invert!r}")
    unknown = sorted(set(spec) - set(SELECTION_KEYS))
    if unknown:
        near = difflib.get_close_matches(unknown[0], SELECTION_KEYS, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise RecipeError(f"{where}: unknown key {unknown[0]!r}{hint}; expected one of {', '.join(SELECTION_KEYS)} and invert")
    if len(spec) != 1:
        given = ", ".join(spec) if spec else "none"
        raise RecipeError(f"{where}: expected exactly one of {', '.join(SELECTION_KEYS)}, got {given}")
    (key, value), = spec.items()
    here = f"{where}.{key}"
    p = surface.vertices
    tol = _scale(surface)

    if key == "group":
        selected = _group(surface, value, here).copy()
    elif key == "groups":
        if isinstance(value, str) or not hasattr(value, "__iter__") or len(list(value)) == 0:
            raise RecipeError(f"{here}: expected a non-empty list of group names, got {value!r}")
        selected = np.zeros(surface.n_vertices, bool)
        for name in value:
            selected |= _group(surface, name, here)
    elif key == "boundary":
        if value is not True:
            raise RecipeError(
                f"{here}: expected boundary = true (use invert = true to select the interior), got {value!r}"
            )
        selected = boundary_vertex_mask(surface.faces, surface.n_vertices)
    elif key == "box":
        _table(here, value, ("min", "max"))
        low, high = _vector(f"{here}.min", value["min"]), _vector(f"{here}.max", value["max"])
        if np.any(low > high):
            raise RecipeError(f"{here}: expected min ≤ max on every axis, got min {low.tolist()} and max {high.tolist()}")
        selected = np.all((p >= low - tol) & (p <= high + tol), axis=1)
    elif key == "sphere":
        _table(here, value, ("center", "radius"))
        center = _vector(f"{here}.center", value["center"])
        radius = value["radius"]
        if not isinstance(radius, (int, float)) or isinstance(radius, bool) or not radius > 0:
            raise RecipeError(f"{here}.radius: expected a number > 0, got {radius!r}")
        selected = np.linalg.norm(p - center, axis=1) <= radius + tol
    elif key == "halfspace":
        _table(here, value, ("point", "normal"))
        point, normal = _vector(f"{here}.point", value["point"]), _vector(f"{here}.normal", value["normal"])
        length = np.linalg.norm(normal)
        if length == 0:
            raise RecipeError(f"{here}.normal: expected a non-zero vector, got {value['normal']!r}")
        selected = (p - point) @ (normal / length) >= -tol
    else:
        selected = _image(surface, value, here, base_dir)
    return ~selected if invert else selected
