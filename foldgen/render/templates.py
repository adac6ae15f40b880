"""Look-dev scene and material templates: finding them, their ``$params``, and loading them.

A template is a Mitsuba XML file in ``scenes/`` (or any path) that declares its parameters with
``<default name= value=>``; foldgen checks a recipe's overrides against those names before
Mitsuba sees them, so an unknown or foldgen-managed name is an error that lists the known ones.
Moved out of :mod:`foldgen.render.scenes` in #15 (that module re-exports every name here).
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from foldgen.errors import RenderError

SCENES = ("studio", "clay", "backlit")
MATERIALS = ("clay", "cloth", "plastic")
# Set by foldgen for every render, so a recipe cannot override them through the template.
MANAGED_PARAMS = ("width", "height", "spp", "sampler", "fov", "ground_z")
# Read by foldgen, not by Mitsuba.
FOLDGEN_PARAMS = ("background",)
OVERRIDE_KEYS = ("scene", "lights", "material", "camera", "background")
CAMERA_KEYS = ("azimuth", "elevation", "fov", "distance")


def scenes_dir() -> Path:
    """Folder of the built-in templates: ``$FOLDGEN_SCENES`` or the repository's ``scenes/``."""
    env = os.environ.get("FOLDGEN_SCENES")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "scenes"


def _resolve(name, builtins, folder, what):
    if isinstance(name, Path) or (isinstance(name, str) and (name.endswith(".xml") or os.sep in name)):
        path = Path(name)
    elif name in builtins:
        path = folder / f"{name}.xml"
    else:
        raise RenderError(f"unknown {what} {name!r}; expected one of {', '.join(builtins)} "
                          f"or a path to a Mitsuba XML file")
    if not path.is_file():
        raise RenderError(f"{what} file not found: {path} (expected a Mitsuba XML {what} "
                          f"template; built-in ones live in {folder})")
    return path


def resolve_scene(scene) -> Path:
    """Path of a look-dev scene: a built-in name (:data:`SCENES`) or an XML file path."""
    return _resolve(scene, SCENES, scenes_dir(), "scene")


def resolve_material(material) -> Path:
    """Path of a material template: a built-in name (:data:`MATERIALS`) or an XML file path."""
    return _resolve(material, MATERIALS, scenes_dir() / "materials", "material")


def template_defaults(path) -> dict:
    """The ``<default name= value=>`` declarations of a template, as ``{name: str}``.

    Raises
    ------
    RenderError
        The file is missing or is not well-formed XML (the message names the file and line).
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise RenderError(f"scene file not found: {path}") from None
    except ET.ParseError as exc:
        raise RenderError(f"scene file {path} is not valid XML: {exc}") from None
    except OSError as exc:
        raise RenderError(f"cannot read scene file {path}: {exc}") from None
    return {d.get("name"): d.get("value", "") for d in root.iter("default") if d.get("name")}


def format_param(name, value) -> str:
    """A Python value as the string Mitsuba substitutes for ``$name`` (lists become ``a, b, c``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, np.integer, np.floating)):
        return repr(float(value)) if isinstance(value, (float, np.floating)) else str(int(value))
    if isinstance(value, str):
        return value
    try:
        items = [float(v) for v in value]
    except (TypeError, ValueError):
        raise RenderError(f"scene parameter {name!r} must be a number, a string or a list of "
                          f"numbers; got {value!r}") from None
    return ", ".join(repr(v) for v in items)


def check_overrides(overrides):
    """Validate the ``overrides`` mapping; returns a dict with every key of :data:`OVERRIDE_KEYS`."""
    ov = dict(overrides or {})
    unknown = sorted(set(ov) - set(OVERRIDE_KEYS))
    if unknown:
        raise RenderError(f"unknown render override {unknown[0]!r}; expected keys among "
                          f"{', '.join(OVERRIDE_KEYS)}")
    for key in ("scene", "lights", "material", "camera"):
        value = ov.get(key) or {}
        if not isinstance(value, dict):
            raise RenderError(f"render override {key!r} must be a table of names to values; "
                              f"got {value!r}")
        ov[key] = dict(value)
    bad = sorted(set(ov["camera"]) - set(CAMERA_KEYS))
    if bad:
        raise RenderError(f"unknown camera override {bad[0]!r}; expected among {', '.join(CAMERA_KEYS)}")
    ov.setdefault("background", None)
    return ov


def load_template(path, params=None, *, managed=()):
    """Load a template with Mitsuba after checking the parameter names against its defaults.

    Parameters
    ----------
    path : Path
    params : dict, optional
        ``$param`` values (numbers, strings, lists of numbers).
    managed : sequence of str
        Names foldgen sets itself; a user value for them is refused.

    Returns
    -------
    object
        What Mitsuba built (a ``mi.Scene`` for scenes, a ``mi.BSDF`` for materials).

    Raises
    ------
    RenderError
        Missing or malformed file, an unknown parameter (the message lists the known ones), or
        Mitsuba refusing the file (its message is included).
    """
    import mitsuba as mi

    path = Path(path)
    defaults = template_defaults(path)
    values = {}
    for name, value in (params or {}).items():
        if name not in defaults:
            raise RenderError(f"{path}: no parameter {name!r}; this template takes "
                              f"{', '.join(sorted(set(defaults) - set(managed)))}")
        if name in FOLDGEN_PARAMS:
            continue
        values[name] = format_param(name, value)
    try:
        return mi.load_file(str(path), **values)
    except Exception as exc:  # noqa: BLE001 -- Mitsuba raises plain Exception/RuntimeError
        msg = " ".join(str(exc).split())
        raise RenderError(f"Mitsuba cannot load scene file {path}: {msg}") from None
