"""Scalar fields of the recipe (docs/recipe-keys.md, "Scalar fields"), evaluated at points.

Each field is a small class holding what can be computed once (spot centres drawn from the
seed, noise tables, a decoded image, a stroke's segments) with
``evaluate(positions (k,3), uv (k,2) or None, footprint=None) -> (k,) float64``;
:func:`make_field` builds one from a recipe table (a dict with the documented keys, as the
schema's ``model_dump()`` gives it) or a float.

Points given as 2-vectors (``start``, ``center``, stroke ``points``, a bands ``axis``) are UV
coordinates and 3-vectors are world coordinates, whatever ``space`` says; ``space = "world"``
with 2D points is refused. Random fields draw from ``default_rng([seed, seed_offset])``: the same
table with the same seed gives the same pattern wherever it is used (a mask and a magnitude can
share one noise), and ``seed_offset`` decorrelates two of them.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pydantic import BaseModel, TypeAdapter, ValidationError

from foldgen.errors import FieldError
from foldgen.expansion.strokes import FALLOFFS, Stroke, falloff_profile
from foldgen.settings.errors import problem_lines
from foldgen.settings.fields import FIELD_TYPES, scalar_field

# The recipe's scalar-field type: its models declare every key, default and rule once.
_SPEC = TypeAdapter(scalar_field())

# fBm normalised by sqrt(sum of squared amplitudes) has a standard deviation near 0.2 whatever
# the octaves (measured: 0.19 in 3D, 0.21 in 2D); 0.5 + 1.0 * n maps about ±2.5 sigma onto
# [low, high] and clamps the rest (measured: 0.2-1.5 % of points).
_NOISE_GAIN = 1.0


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


class Field:
    """Base class: subclasses implement ``_values``; ``scale_by`` and ``add`` apply to all."""

    kind = "field"

    def __init__(self, spec: dict[str, Any]) -> None:
        self.scale_by = float(spec["scale_by"])
        self.add = float(spec["add"])
        self.notes: list[str] = []  # report lines (e.g. fewer spots placed than asked)

    def evaluate(self, positions: np.ndarray, uv: np.ndarray | None,
                 footprint: np.ndarray | None = None) -> np.ndarray:
        """Field values at k points.

        Parameters
        ----------
        positions : (k, 3) float
        uv : (k, 2) float or None
            None when the surface has no UVs (UV-space fields then refuse).
        footprint : (k,) float, optional
            Size in UV units of the region each point stands for (image maps box-filter over it).

        Returns
        -------
        (k,) float64
        """
        return self._values(positions, uv, footprint) * self.scale_by + self.add

    def _values(self, positions, uv, footprint):
        raise NotImplementedError

    def _coords(self, space, positions, uv):
        if space == "world":
            return np.asarray(positions, dtype=np.float64)
        if uv is None:
            raise FieldError(f"{self.kind} field in UV space on a surface without UVs; give the "
                             "surface UVs or use world-space points")
        return np.asarray(uv, dtype=np.float64)


class UniformField(Field):
    kind = "uniform"

    def __init__(self, spec: dict[str, Any]) -> None:
        super().__init__(spec)
        self.value = float(spec["value"])

    def _values(self, positions, uv, footprint):
        return np.full(len(positions), self.value)


class GradientField(Field):
    kind = "gradient"

    def __init__(self, spec: dict[str, Any]) -> None:
        super().__init__(spec)
        self.start = _point(spec, "start")
        self.end = _point(spec, "end", len(self.start))
        self.space = _space_of(spec, self.start, "gradient")
        self.low, self.high = float(spec["from"]), float(spec["to"])
        delta = self.end - self.start
        length2 = float(delta @ delta)
        if length2 == 0:
            raise FieldError(f"gradient field: start and end are the same point {self.start.tolist()}")
        self.axis = delta / length2

    def _values(self, positions, uv, footprint):
        x = self._coords(self.space, positions, uv)
        t = np.clip((x - self.start) @ self.axis, 0.0, 1.0)
        return self.low + (self.high - self.low) * t


class BandsField(Field):
    kind = "bands"

    def __init__(self, spec: dict[str, Any]) -> None:
        super().__init__(spec)
        axis = spec["axis"]
        if isinstance(axis, str):
            if axis not in ("u", "v"):
                raise FieldError(f"bands field: axis must be 'u', 'v' or a vector, got {axis!r}")
            self.space = "uv"
            if spec["space"] == "world":
                raise FieldError("bands field: axis 'u'/'v' with space='world'; give a 3D vector")
            self.axis = np.array([1.0, 0.0]) if axis == "u" else np.array([0.0, 1.0])
        else:
            vec = _point(spec, "axis")
            self.space = _space_of(spec, vec, "bands")
            norm = np.linalg.norm(vec)
            if norm == 0:
                raise FieldError("bands field: axis vector is zero")
            self.axis = vec / norm
        self.period = _positive(spec, "period", "bands")
        self.width = _positive(spec, "width", "bands")
        if self.width >= self.period:
            raise FieldError(f"bands field: width must be < period, got width {self.width} and "
                             f"period {self.period}")
        self.offset = float(spec["offset"])
        self.softness = float(spec["softness"])
        if self.softness < 0:
            raise FieldError(f"bands field: softness must be >= 0, got {self.softness}")

    def _values(self, positions, uv, footprint):
        x = self._coords(self.space, positions, uv) @ self.axis
        # Distance to the nearest band centre, periodic; bands start at offset.
        centre = self.offset + 0.5 * self.width
        q = np.abs(np.mod(x - centre + 0.5 * self.period, self.period) - 0.5 * self.period)
        edge = 0.5 * self.width - q
        if self.softness == 0:
            return (edge > 0).astype(np.float64)
        return _smoothstep(edge / self.softness + 0.5)


class SpotsField(Field):
    """Smooth bumps at seeded random centres; in UV space they tile the unit square."""

    kind = "spots"

    def __init__(self, spec: dict[str, Any], seed: int, surface: Any) -> None:
        super().__init__(spec)
        self.count = int(spec["count"] if spec["count"] is not None else 0)
        if self.count <= 0:
            raise FieldError(f"spots field: count must be a positive integer, got {spec['count']!r}")
        self.radius = _positive(spec, "radius", "spots")
        self.jitter = float(spec["radius_jitter"])
        self.softness = float(spec["softness"])
        if not 0 <= self.jitter <= 1 or not 0 <= self.softness <= 1:
            raise FieldError("spots field: radius_jitter and softness must be in [0, 1], got "
                             f"{self.jitter} and {self.softness}")
        self.space = spec["space"]
        if self.space not in ("uv", "world"):
            raise FieldError(f"spots field: space must be 'uv' or 'world', got {self.space!r}")
        rng = np.random.default_rng([int(seed), int(spec["seed_offset"])])
        min_distance = float(spec["min_distance"])
        if self.space == "uv":
            draw = lambda n: rng.uniform(0.0, 1.0, size=(n, 2))  # noqa: E731
        else:
            if surface is None:
                raise FieldError("spots field in world space needs the surface to place spots on")
            draw = _surface_sampler(surface, rng)
        self.centres = _place(draw, self.count, min_distance, self.space == "uv")
        if len(self.centres) < self.count:
            self.notes.append(f"spots: placed {len(self.centres)} of {self.count} spots with "
                              f"min_distance {min_distance}")
        self.radii = self.radius * (1.0 + self.jitter * rng.uniform(-1.0, 1.0, len(self.centres)))

    def _values(self, positions, uv, footprint):
        from scipy.spatial import cKDTree

        x = self._coords(self.space, positions, uv)
        box = None
        if self.space == "uv":
            x = np.mod(x, 1.0)
            box = 1.0
        r_max = float(self.radii.max())
        pairs = cKDTree(x, boxsize=box).sparse_distance_matrix(
            cKDTree(self.centres, boxsize=box), r_max, output_type="ndarray")
        t = pairs["v"] / self.radii[pairs["j"]]
        # Bumps are flat (1) out to (1 - softness) r, then fall smoothly to 0 at r.
        if self.softness > 0:
            bump = 1.0 - _smoothstep((t - (1.0 - self.softness)) / self.softness)
        else:
            bump = (t < 1.0).astype(np.float64)
        total = np.bincount(pairs["i"], weights=bump, minlength=len(x))
        return np.minimum(total, 1.0)


class NoiseField(Field):
    """Fractal (fBm) gradient noise, mapped to [low, high]."""

    kind = "noise"

    def __init__(self, spec: dict[str, Any], seed: int) -> None:
        super().__init__(spec)
        self.scale = _positive(spec, "scale", "noise")
        self.octaves = int(spec["octaves"])
        self.persistence = float(spec["persistence"])
        if not 1 <= self.octaves <= 12 or not 0 <= self.persistence <= 1:
            raise FieldError(f"noise field: octaves must be 1..12 and persistence 0..1, got "
                             f"{self.octaves} and {self.persistence}")
        self.space = spec["space"]
        if self.space not in ("uv", "world"):
            raise FieldError(f"noise field: space must be 'uv' or 'world', got {self.space!r}")
        self.low, self.high = float(spec["low"]), float(spec["high"])
        dim = 2 if self.space == "uv" else 3
        rng = np.random.default_rng([int(seed), int(spec["seed_offset"])])
        self.perm = rng.permutation(256).astype(np.int64)
        grad = rng.normal(size=(256, dim))
        self.grad = grad / np.linalg.norm(grad, axis=1, keepdims=True)
        # Each octave is shifted so lattice points (where gradient noise is 0) do not line up.
        self.shift = rng.uniform(0.0, 256.0, size=(self.octaves, dim))

    def _lattice_noise(self, p):
        cell = np.floor(p)
        f = p - cell
        cell = cell.astype(np.int64)
        w = f * f * f * (f * (f * 6.0 - 15.0) + 10.0)
        dim = p.shape[1]
        out = np.zeros(len(p))
        # Hash prefixes are shared between corners: h(x, y, z) = perm[perm[perm[x] + y] + z].
        prefixes = [(np.zeros(len(p), np.int64), np.ones(len(p)), ())]
        for a in range(dim):
            grown = []
            for h, weight, bits in prefixes:
                for bit in (0, 1):
                    grown.append((self.perm[(h + cell[:, a] + bit) & 255],
                                  weight * (w[:, a] if bit else 1.0 - w[:, a]), bits + (bit,)))
            prefixes = grown
        for h, weight, bits in prefixes:
            g = self.grad[h]
            dot = g[:, 0] * (f[:, 0] - bits[0])
            for a in range(1, dim):
                dot += g[:, a] * (f[:, a] - bits[a])
            out += weight * dot
        return out

    def fbm(self, coords: npt.ArrayLike) -> np.ndarray:
        """Raw fBm (k,): zero mean, standard deviation about 0.2 for any octave count."""
        x = np.asarray(coords, dtype=np.float64) / self.scale
        total, norm, amp = np.zeros(len(x)), 0.0, 1.0
        for o in range(self.octaves):
            total += amp * self._lattice_noise(x * (2.0 ** o) + self.shift[o])
            norm += amp * amp
            amp *= self.persistence
        return total / np.sqrt(norm)

    def _values(self, positions, uv, footprint):
        n = self.fbm(self._coords(self.space, positions, uv))
        t = np.clip(0.5 + _NOISE_GAIN * n, 0.0, 1.0)
        return self.low + (self.high - self.low) * t


class RadialField(Field):
    kind = "radial"

    def __init__(self, spec: dict[str, Any]) -> None:
        super().__init__(spec)
        self.center = _point(spec, "center")
        self.space = _space_of(spec, self.center, "radial")
        self.radius = _positive(spec, "radius", "radial")
        self.falloff = _falloff(spec, "radial")
        self.inner, self.outer = float(spec["inner"]), float(spec["outer"])

    def _values(self, positions, uv, footprint):
        d = np.linalg.norm(self._coords(self.space, positions, uv) - self.center, axis=1)
        return self.outer + (self.inner - self.outer) * falloff_profile(d / self.radius,
                                                                        self.falloff)


class ImageField(Field):
    kind = "image"

    def __init__(self, spec: dict[str, Any], base_dir: str | Path | None) -> None:
        from foldgen.textures import CHANNELS, WRAPS, load_texture

        super().__init__(spec)
        if not spec["file"]:
            raise FieldError("image field: 'file' is required")
        path = Path(spec["file"])
        if base_dir is not None and not path.is_absolute():
            path = Path(base_dir) / path
        self.channel, self.wrap = spec["channel"], spec["wrap"]
        if self.channel not in CHANNELS or self.wrap not in WRAPS:
            raise FieldError(f"image field {path}: channel must be one of {CHANNELS} and wrap one "
                             f"of {WRAPS}, got {self.channel!r} and {self.wrap!r}")
        self.texture = load_texture(path)
        self.low, self.high = float(spec["low"]), float(spec["high"])

    def _values(self, positions, uv, footprint):
        from foldgen.textures import sample_texture, sample_texture_filtered

        uv = self._coords("uv", positions, uv)
        if footprint is None:
            x = sample_texture(self.texture, uv, self.channel, self.wrap)
        else:
            x = sample_texture_filtered(self.texture, uv, footprint, self.channel, self.wrap)
        return self.low + (self.high - self.low) * x


class StrokeField(Field):
    kind = "stroke"

    def __init__(self, spec: dict[str, Any]) -> None:
        super().__init__(spec)
        pts = np.asarray(spec["points"] if spec["points"] is not None else [], dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) == 0:
            raise FieldError(f"stroke field: points must be a list of [u, v] or [x, y, z] points, "
                             f"got {spec['points']!r}")
        self.space = "uv" if pts.shape[1] == 2 else "world"
        if spec["space"] == "world" and self.space == "uv":
            raise FieldError("stroke field: space='world' needs [x, y, z] points, got [u, v]")
        radius = _positive(spec, "radius", "stroke")
        self.stroke = Stroke(pts, radius, float(spec["strength"]), _falloff(spec, "stroke"))

    def _values(self, positions, uv, footprint):
        return self.stroke.value(self._coords(self.space, positions, uv))

    def tangent(self, positions: np.ndarray, uv: np.ndarray | None) -> np.ndarray:
        """Unit travel direction of the nearest part of the path, (k, 2) UV or (k, 3) world."""
        return self.stroke.tangent(self._coords(self.space, positions, uv))


# ---------------------------------------------------------------------------------------------

def _point(spec, key, length=None):
    value = spec[key]
    try:
        vec = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        vec = np.zeros(0)
    if vec.ndim != 1 or len(vec) not in (2, 3) or not np.all(np.isfinite(vec)):
        raise FieldError(f"{spec['type']} field: {key} must be a finite [2] (UV) or [3] (world) "
                         f"point, got {value!r}")
    if length is not None and len(vec) != length:
        raise FieldError(f"{spec['type']} field: {key} must have the same length as the start "
                         f"point ({length}), got {value!r}")
    return vec


def _space_of(spec, vec, kind):
    space = "uv" if len(vec) == 2 else "world"
    if spec.get("space") == "world" and space == "uv":
        raise FieldError(f"{kind} field: space='world' needs 3D points/vectors, got {vec.tolist()}")
    return space


def _positive(spec, key, kind):
    value = spec[key]
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = float("nan")
    if not np.isfinite(x) or x <= 0:
        raise FieldError(f"{kind} field: {key} must be a number > 0, got {value!r}")
    return x


def _falloff(spec, kind):
    if spec["falloff"] not in FALLOFFS:
        raise FieldError(f"{kind} field: falloff must be one of {', '.join(FALLOFFS)}, got "
                         f"{spec['falloff']!r}")
    return spec["falloff"]


def _surface_sampler(surface, rng):
    v = np.asarray(surface.vertices, dtype=np.float64)
    f = np.asarray(surface.faces, dtype=np.int64)
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    cdf = np.cumsum(area) / area.sum()

    def draw(n):
        tri = np.minimum(np.searchsorted(cdf, rng.uniform(size=n)), len(f) - 1)
        r1, r2 = rng.uniform(size=n), rng.uniform(size=n)
        s = np.sqrt(r1)
        bary = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
        return np.einsum("kc,kcd->kd", bary, v[f[tri]])

    return draw


def _place(draw, count, min_distance, periodic):
    """``count`` points from ``draw``; with ``min_distance``, dart throwing (30 tries a spot)."""
    if min_distance <= 0:
        return draw(count)
    accepted = np.zeros((0, draw(1).shape[1]))
    for _ in range(30):
        for cand in draw(count):
            if len(accepted) >= count:
                return accepted
            diff = accepted - cand
            if periodic:
                diff -= np.round(diff)
            if len(accepted) == 0 or np.min(np.sum(diff * diff, axis=1)) >= min_distance ** 2:
                accepted = np.vstack([accepted, cand])
    return accepted


def normalise_spec(spec: BaseModel | Mapping[str, Any] | float) -> dict[str, Any]:
    """A field table as a dict with every key of its type, defaults filled.

    The keys, defaults and rules are those of :mod:`foldgen.settings.fields` (the recipe's own
    scalar-field models): ``spec`` may be such a model, a dict of its keys, or a number (a
    uniform field). A dict that breaks the rules raises :class:`FieldError` naming each key.
    """
    if isinstance(spec, BaseModel):
        model = spec
    else:
        if isinstance(spec, dict):
            spec = {k: v for k, v in spec.items() if v is not None}
        try:
            model = _SPEC.validate_python(spec)
        except ValidationError as exc:
            raise FieldError("; ".join(problem_lines(exc, "scalar field"))) from None
    if not isinstance(model, BaseModel):
        model = FIELD_TYPES["uniform"](value=float(model))
    return model.model_dump(by_alias=True)


def make_field(spec: BaseModel | Mapping[str, Any] | float, *, seed: int, surface: Any = None,
               base_dir: str | Path | None = None) -> Field:
    """Build a field from a recipe table or a float.

    Parameters
    ----------
    spec : dict or float
        A scalar-field table (docs/recipe-keys.md) or a constant.
    seed : int
        The recipe's seed (spots and noise draw from ``default_rng([seed, seed_offset])``).
    surface : object with ``vertices`` and ``faces``, optional
        Needed by world-space spots (centres are drawn on the surface, area-weighted).
    base_dir : path, optional
        Folder that relative image paths are relative to.

    Returns
    -------
    Field
    """
    spec = normalise_spec(spec)
    kind = spec["type"]
    if kind == "uniform":
        return UniformField(spec)
    if kind == "gradient":
        return GradientField(spec)
    if kind == "bands":
        return BandsField(spec)
    if kind == "spots":
        return SpotsField(spec, seed, surface)
    if kind == "noise":
        return NoiseField(spec, seed)
    if kind == "radial":
        return RadialField(spec)
    if kind == "image":
        return ImageField(spec, base_dir)
    return StrokeField(spec)
