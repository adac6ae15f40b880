"""Up-front cost estimates of a recipe, refused above its `[limits]` before anything runs.

Every stage's size is known, or bounded, from the validated recipe and the headers of its
input files, without building anything:

* **vertices** of the surface the solver gets: a primitive has about 2·area / edge_length²
  (the primitives' own estimate); a mesh file has the vertex and face counts of its header,
  then 1-to-4 subdivisions until its longest edge is at most ``surface.edge_length`` (each
  halves the longest edge: V' = V + E, E' = 2E + 3F, F' = 4F); the fold refinement of the
  remesh stage asks for edges of λ / ``remesh.edges_per_wavelength`` where the growth exceeds
  1 + 2 % (:mod:`foldgen.remesh.sizing`), i.e. up to (2/√3)·area / h² vertices over the whole
  surface, with λ the smallest value the ``folds.wavelength`` field can take;
* **texels** of the bake: ``bake.resolution``² per LOD;
* **render samples**: width × height × spp × turntable frames, plus the comparison sheet;
* **variants**: the product of the ``[variants]`` lists (counted, never expanded);
* **image pixels**: width × height from each input image's header (PNG IHDR, EXR dataWindow).

Measured peak memory (tarp recipe, grid, this repository's solver): about 5.6 KB per vertex
while the expansion is evaluated on the base surface and 2.6 KB more in the solve, so the
default ``limits.max_vertices`` = 1e6 keeps a run near 8 GB.

Each problem is one report line naming the key, the estimate and the limit::

    folds.wavelength = 1e-09: the fold refinement would give up to ~1.8e+20 vertices, over
    limits.max_vertices = 1e+06
"""
from __future__ import annotations

import json
import math
import os
import struct
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from foldgen.errors import FoldgenError
from foldgen.recipe.errors import show

# Growth above 1 + this is a fold zone (foldgen.remesh.sizing.FOLD_THRESHOLD).
FOLD_THRESHOLD = 0.02
# Mesh files are loaded (for their longest edge and area) only up to this many faces.
LOAD_FACES = 200_000
MESH_KEYS = ("surface.file",)
SCENE_KEY = "render.scene"
# Look-dev renders besides the turntable (foldgen.pipeline.produce.render_stage).
_PREVIEW_SAMPLES = 384 * 384 * 16 + 512 * 512 * 16
# The comparison sheet (foldgen.render.compare): four panels; the image differences either from
# the panels (difference_spp 0: two more renders of a panel's samples, the bare LOD and the
# noise floor's second seed) or from four renders and a second seed at a third of the size.
_COMPARE_PANELS, _COMPARE_EXTRA, _COMPARE_FAR = 4, 2, 5

# Smallest primitive dimension (below it the primitives' vertices weld into duplicates).
MIN_DIMENSION = 1e-6
# Mesh colliders' distance grid (foldgen.solver.mesh_collider): spacing diagonal / 100, padded
# by margin + 4 spacings, at most this many cells.
COLLIDER_MAX_CELLS = 4_000_000

_MESH_CACHE: dict = {}
_IMAGE_CACHE: dict = {}
_SCENE_CACHE: dict = {}


def _limit(limits: Any, name: str) -> float:
    return float(getattr(limits, name))


def count_text(value: float) -> str:
    """A count as digits below 10^7 (so it never looks equal to the limit), else 3 digits."""
    return f"{value:.0f}" if math.isfinite(value) and value < 1e7 else f"{value:.3g}"


def _over(key: str, value: Any, what: str, estimate: float, unit: str, limit_name: str,
          limit: float) -> str:
    return (f"  {key} = {show(value)}: {what} ~{count_text(estimate)} {unit}, over limits.{limit_name} "
            f"= {limit:.12g}; expected a smaller setting or a larger limits.{limit_name}")


# ------------------------------------------------------------------ areas
def primitive_area(surface: Any) -> float:
    """Area of a primitive (m²), by the formulas of foldgen.surface.primitives."""
    kind = surface.primitive
    r, h = surface.radius, surface.height
    if kind == "grid":
        return surface.size[0] * surface.size[1]
    if kind == "disk":
        return math.pi * r * r
    if kind == "annulus":
        return math.pi * (r * r - surface.inner_radius ** 2)
    if kind == "cylinder":
        return 2 * math.pi * r * h + (2 * math.pi * r * r if surface.capped else 0.0)
    if kind == "sphere":
        return 4 * math.pi * r * r
    if kind == "capsule":
        return 4 * math.pi * r * r + 2 * math.pi * r * h
    if kind == "torus":
        return 4 * math.pi ** 2 * surface.major_radius * surface.minor_radius
    if kind == "box":
        x, y, z = surface.box_size
        return 2 * (x * y + y * z + z * x)
    raise AssertionError(kind)


def _per_area(area: float, edge: float, factor: float) -> float:
    """``factor`` · area / edge² without overflow or division by zero (inf when huge)."""
    try:
        value = factor * area / edge / edge
    except (OverflowError, ZeroDivisionError):
        return math.inf
    return value if math.isfinite(value) else math.inf


# ------------------------------------------------------------------ mesh files
def _ply_counts(head: bytes) -> tuple[int | None, int | None]:
    end = head.find(b"end_header")
    if end < 0:
        return None, None
    verts = faces = None
    for line in head[:end].splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == b"element":
            try:
                count = int(parts[2])
            except ValueError:
                continue
            if parts[1] == b"vertex":
                verts = count
            elif parts[1] == b"face":
                faces = count
    return verts, faces


def _count_in_file(path: Path, needles: tuple[bytes, ...], *, line_start: bool = True) -> list[int]:
    """Occurrences of each needle (at the start of a line), streamed in 4 MB blocks."""
    counts = [0] * len(needles)
    carry = b""
    with open(path, "rb") as handle:
        while True:
            block = handle.read(1 << 22)
            if not block:
                break
            text = carry + block
            cut = text.rfind(b"\n")
            if cut < 0:
                carry = text
                continue
            body, carry = b"\n" + text[:cut + 1], text[cut + 1:]
            for i, needle in enumerate(needles):
                counts[i] += body.count(b"\n" + needle if line_start else needle)
    body = b"\n" + carry
    for i, needle in enumerate(needles):
        counts[i] += body.count(b"\n" + needle if line_start else needle)
    return counts


def _gltf_counts(doc: dict) -> tuple[int | None, int | None]:
    accessors = doc.get("accessors") or []
    verts = faces = 0
    for mesh in doc.get("meshes") or []:
        for prim in mesh.get("primitives") or []:
            pos = (prim.get("attributes") or {}).get("POSITION")
            if isinstance(pos, int) and 0 <= pos < len(accessors):
                n = int(accessors[pos].get("count", 0))
                verts += n
                idx = prim.get("indices")
                if isinstance(idx, int) and 0 <= idx < len(accessors):
                    faces += int(accessors[idx].get("count", 0)) // 3
                else:
                    faces += n // 3
    return verts, faces


def mesh_header_counts(path: Path) -> tuple[int | None, int | None]:
    """(vertices, faces) a mesh file declares, read from its header or counted line by line
    (OBJ, ASCII STL); None where the file does not say."""
    suffix = path.suffix.lower()
    try:
        with open(path, "rb") as handle:
            head = handle.read(1 << 16)
        size = path.stat().st_size
        if suffix == ".ply":
            return _ply_counts(head)
        if suffix == ".stl":
            if len(head) >= 84:
                (faces,) = struct.unpack("<I", head[80:84])
                if 84 + 50 * faces == size:
                    return faces // 2 + 2, faces
            facets = _count_in_file(path, (b"facet normal",), line_start=False)[0]
            return facets // 2 + 2, facets
        if suffix == ".obj":
            verts, faces = _count_in_file(path, (b"v ", b"f "))
            return verts, faces
        if suffix == ".glb" and head[:4] == b"glTF" and len(head) >= 20:
            length, kind = struct.unpack("<I4s", head[12:20])
            if kind == b"JSON":
                with open(path, "rb") as handle:
                    handle.seek(20)
                    return _gltf_counts(json.loads(handle.read(length)))
        if suffix == ".gltf":
            return _gltf_counts(json.loads(path.read_text("utf-8")))
    except (OSError, ValueError, struct.error, UnicodeDecodeError, AttributeError, TypeError):
        pass
    return None, None


def mesh_info(path: str, scale: float, repair: bool, repair_nonmanifold: bool = False) -> dict:
    """Header counts of a mesh file and, when small enough to load (``LOAD_FACES``), what the
    surface stage's loader makes of it: longest edge, edge count, area, open edges and bounds
    after ``scale``, or its error (cached by path, size and modification time)."""
    p = Path(path)
    try:
        stat = p.stat()
    except OSError:
        return {}
    key = (str(p), stat.st_size, stat.st_mtime_ns, scale, repair, repair_nonmanifold)
    if key in _MESH_CACHE:
        return _MESH_CACHE[key]
    verts, faces = mesh_header_counts(p)
    info: dict = {"vertices": verts, "faces": faces}
    # The run's own loader (foldgen.surface.io), so validate refuses what the surface stage would.
    if faces is not None and faces <= LOAD_FACES:
        import numpy as np

        from foldgen.surface.io import load_mesh
        from foldgen.surface.topology import boundary_edges, face_normals_and_areas, mesh_edges

        try:
            surface, _ = load_mesh(p, scale=scale, repair=repair,
                                   repair_nonmanifold=repair_nonmanifold)
        except FoldgenError as exc:
            info["error"] = str(exc)
        else:
            edges, _ = mesh_edges(surface.faces)
            x = surface.vertices
            lengths = np.linalg.norm(x[edges[:, 1]] - x[edges[:, 0]], axis=1)
            info.update(vertices=surface.n_vertices, faces=surface.n_faces, edges=len(edges),
                        longest=float(lengths.max()) if len(lengths) else 0.0,
                        area=float(face_normals_and_areas(x, surface.faces)[1].sum()),
                        open_edges=len(boundary_edges(surface.faces)),
                        bounds=(x.min(axis=0).tolist(), x.max(axis=0).tolist())
                        if len(x) else None)
    _MESH_CACHE[key] = info
    return info


def subdivided_counts(info: dict, edge_length: float, max_levels: int = 8) -> tuple[float, int]:
    """Vertices after foldgen.surface.refine.refine_to_edge_length, and the levels it takes."""
    v, e, f = float(info["vertices"]), float(info["edges"]), float(info["faces"])
    longest, levels = info["longest"], 0
    while levels < max_levels and longest > edge_length:
        v, e, f = v + e, 2 * e + 3 * f, 4 * f
        longest /= 2
        levels += 1
    return v, levels


# ------------------------------------------------------------------ fields
def field_range(value: Any) -> tuple[float, float] | None:
    """(min, max) a scalar field can take, or None when it cannot be bounded cheaply."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value), float(value)
    kind = getattr(value, "type", None)
    if kind == "uniform":
        lo = hi = value.value
    elif kind == "gradient":
        lo, hi = min(value.from_, value.to), max(value.from_, value.to)
    elif kind in ("bands", "spots"):
        lo, hi = 0.0, 1.0
    elif kind in ("noise", "image"):
        lo, hi = min(value.low, value.high), max(value.low, value.high)
    elif kind == "radial":
        lo, hi = min(value.inner, value.outer), max(value.inner, value.outer)
    elif kind == "stroke":
        lo, hi = min(0.0, value.strength), max(0.0, value.strength)
    else:
        return None
    a, b = lo * value.scale_by + value.add, hi * value.scale_by + value.add
    return min(a, b), max(a, b)


def _may_fold(model: Any) -> bool:
    """Whether some layer can grow by more than the fold threshold somewhere."""
    for layer in model.expansion:
        factors = layer.factors if layer.type == "ellipse" else [layer.factor]
        w = field_range(layer.magnitude)
        # A selection mask (or an unbounded field) is taken as anywhere in [0, 1].
        mask = (1.0, 1.0) if layer.mask is None else (field_range(layer.mask) or (0.0, 1.0))
        if w is None:
            return True
        for s in factors:
            for wv in w:
                for mv in mask:
                    if 1 + wv * mv * (s - 1) > 1 + FOLD_THRESHOLD:
                        return True
    return False


# Fields whose extremes the values reach on a surface that spans them; noise and image values
# depend on the noise and the texels, so only the run (which evaluates them) can tell.
TIGHT_KINDS = (None, "uniform", "gradient", "bands", "spots", "radial", "stroke")


def tight_range(value: Any) -> tuple[float, float] | None:
    """field_range for the fields whose bounds are values they take, else None."""
    return field_range(value) if getattr(value, "type", None) in TIGHT_KINDS else None


def _span(value: Any) -> str:
    return f"[{value[0]:.4g}, {value[1]:.4g}]"


def _reaches(value: Any) -> tuple[tuple[float, float] | None, bool]:
    """(range, tight): a tight range's ends are values the field takes; a loose one (noise,
    image) only bounds them, so only a rule broken over the whole range is certain."""
    return field_range(value), getattr(value, "type", None) in TIGHT_KINDS


def field_problems(model: Any) -> list[str]:
    """Fields whose range (from their keys alone) breaks a rule the expansion stage enforces
    on every vertex: λ > 0, Λ >= 0, an effective factor 1 + w·(s − 1) > 0. Tight fields
    (uniform, gradient, bands, spots, radial, stroke) are refused when the range reaches the
    bad side, loose ones (noise, image) when all of it is there."""
    lines = []
    folds = model.folds
    lam, tight = _reaches(folds.wavelength)
    if lam is not None and (lam[0] if tight else lam[1]) <= 0:
        lines.append(f"  folds.wavelength = {show(folds.wavelength)}: the field's values span "
                     f"{_span(lam)}; expected > 0 everywhere (λ sets the mesh size λ / N)")
    reg, tight = _reaches(folds.regularity)
    if reg is not None and (reg[0] if tight else reg[1]) < 0:
        lines.append(f"  folds.regularity = {show(folds.regularity)}: the field's values span "
                     f"{_span(reg)}; expected >= 0 everywhere")
    for index, layer in enumerate(model.expansion):
        w, tight = _reaches(layer.magnitude)
        if w is None:
            continue
        mask: tuple[float, float] | None
        if layer.mask is None:
            mask = (1.0, 1.0)
        elif getattr(layer.mask, "type", "selection") in ("selection", None) or hasattr(
                layer.mask, "groups"):
            mask = (0.0, 1.0)                   # a selection: 1 inside, 0 outside
        else:
            mask, mask_tight = _reaches(layer.mask)
            tight = tight and mask_tight
            if mask is None:
                continue
        weights = [a * b for a in w for b in mask]
        factors = layer.factors if layer.type == "ellipse" else [layer.factor]
        ends = [1 + wv * (s - 1) for wv in weights for s in factors]
        if (min(ends) if tight else max(ends)) <= 0:
            lines.append(f"  expansion[{index}].magnitude = {show(layer.magnitude)}: the "
                         f"effective factor 1 + w·(s − 1) {'can reach' if tight else 'is at most'}"
                         f" {(min(ends) if tight else max(ends)):.4g} (w in "
                         f"{_span((min(weights), max(weights)))}); expected > 0 everywhere "
                         "(lower the magnitude or raise the factor)")
    return lines


def collider_problem(key: str, path: str) -> str | None:
    """A mesh collider must hold a closed triangle mesh (foldgen.solver.colliders)."""
    info = mesh_info(path, 1.0, True)
    if info.get("error"):
        return f"  {key} = {show(Path(path).name)}: {info['error']}"
    if info.get("faces") == 0:
        return f"  {key} = {show(Path(path).name)}: holds no triangle; expected a closed mesh"
    if info.get("open_edges"):
        return (f"  {key} = {show(Path(path).name)}: the mesh is not closed ({info['open_edges']} "
                "edges have one face); expected a closed triangle mesh")
    return None


def collider_grid_cells(bounds, margin: float) -> float:
    """Cells of a mesh collider's distance grid, as foldgen.solver.mesh_collider sizes it."""
    lo, hi = bounds
    extent = [b - a for a, b in zip(lo, hi)]
    h = math.sqrt(sum(e * e for e in extent)) / 100.0
    if not h > 0:
        return math.inf
    pad = margin + 4.0 * h
    cells = 1.0
    for e in extent:
        cells *= math.ceil((e + 2 * pad) / h)
    return cells


def collider_problems(model: Any, files: dict) -> list[str]:
    lines = []
    for index, collider in enumerate(model.collider):
        if collider.type != "mesh":
            continue
        key = f"collider[{index}].file"
        if key not in files:
            continue
        line = collider_problem(key, str(files[key]))
        if line:
            lines.append(line)
            continue
        info = mesh_info(str(files[key]), 1.0, True)
        if info.get("bounds"):
            try:
                cells = collider_grid_cells(info["bounds"], collider.margin)
            except OverflowError:
                cells = math.inf
            if cells > COLLIDER_MAX_CELLS:
                lines.append(f"  collider[{index}].margin = {show(collider.margin)}: the mesh "
                             f"collider's distance grid would have ~{count_text(cells)} cells "
                             f"(spacing = diagonal / 100, padded by the margin), over "
                             f"{COLLIDER_MAX_CELLS}; expected a smaller margin")
    return lines


# Vertex groups of each primitive (tests/test_faults_limits.py checks them against
# foldgen.surface.primitives, which is not imported here: it pulls in scipy).
PRIMITIVE_GROUPS = {
    "grid": ("bottom", "boundary", "left", "right", "top"),
    "disk": ("rim",),
    "annulus": ("inner", "outer"),
    "cylinder": ("bottom", "top"),
    "cylinder capped": ("bottom_cap", "top_cap"),
    "torus": (),
    "sphere": (),
    "capsule": ("bottom_cap", "top_cap"),
    "box": ("x_max", "x_min", "y_max", "y_min", "z_max", "z_min"),
}


def primitive_groups(surface: Any) -> tuple[str, ...] | None:
    """Vertex group names of the recipe's primitive."""
    kind = surface.primitive
    if kind == "cylinder" and surface.capped:
        kind = "cylinder capped"
    return PRIMITIVE_GROUPS.get(kind)


def _selections(model: Any):
    for index, item in enumerate(model.constraint):
        yield f"constraint[{index}].select", item.select
    for index, layer in enumerate(model.expansion):
        if layer.mask is not None and getattr(layer.mask, "type", None) is None:
            yield f"expansion[{index}].mask", layer.mask


def group_problems(model: Any) -> list[str]:
    """Selections naming vertex groups the primitive does not have (its groups are known)."""
    if model.surface.primitive is None:
        return []
    import difflib

    lines = []
    existing: Any = False
    for where, select in _selections(model):
        names = ([select.group] if getattr(select, "group", None) else []) + list(
            getattr(select, "groups", None) or [])
        for name in names:
            existing = primitive_groups(model.surface) if existing is False else existing
            if existing is not None and name not in existing:
                near = difflib.get_close_matches(name, existing, n=1)
                hint = f"; did you mean {near[0]!r}?" if near else ""
                lines.append(f"  {where} = {show(select)}: primitive {model.surface.primitive!r} "
                             f"has no vertex group {name!r}; its groups are: "
                             f"{', '.join(existing) or 'none'}{hint}")
    return lines


# ------------------------------------------------------------------ images and scenes
def image_problem(key: str, path: str, max_pixels: float) -> str | None:
    """The report line of an input image that is unreadable or too large, from its header."""
    from foldgen.errors import FieldError
    from foldgen.textures import check_image_size, image_header

    try:
        stat = os.stat(path)
        cache_key = (path, stat.st_size, stat.st_mtime_ns)
    except OSError:
        return None                      # reported as "file not found" by the loader
    header = _IMAGE_CACHE.get(cache_key)
    try:
        if header is None:
            header = _IMAGE_CACHE[cache_key] = image_header(path, key=key)
        check_image_size(header, max_pixels, path=path, key=key,
                         limit_key="limits.max_image_pixels")
    except FieldError as exc:
        return "  " + str(exc)
    return None


def scene_problem(path: str, shown: str) -> str | None:
    """A render.scene file must be well-formed XML whose root element is <scene>."""
    try:
        stat = os.stat(path)
    except OSError:
        return None
    cache_key = (path, stat.st_size, stat.st_mtime_ns)
    if cache_key not in _SCENE_CACHE:
        message = None
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as exc:
            message = f"not well-formed XML ({exc}); expected a Mitsuba XML scene file"
        except OSError as exc:
            message = f"cannot be read ({exc.strerror or exc}); expected a Mitsuba XML scene file"
        else:
            if root.tag != "scene":
                message = (f"its root element is <{root.tag}>, not <scene>; expected a Mitsuba "
                           "XML scene file")
            elif sum(1 for _ in root.iter("sensor")) != 1:
                message = (f"defines {sum(1 for _ in root.iter('sensor'))} sensors; expected a "
                           "scene with exactly one <sensor>")
        _SCENE_CACHE[cache_key] = message
    message = _SCENE_CACHE[cache_key]
    return f"  {SCENE_KEY} = {shown}: {message}" if message else None


# ------------------------------------------------------------------ the estimate
def vertex_estimate(model: Any) -> tuple[str, Any, str, float] | None:
    """(key, value, what, estimate) of the largest vertex count the recipe can reach."""
    surface = model.surface
    edge = surface.edge_length
    if surface.primitive is not None:
        area = primitive_area(surface)
        base = _per_area(area, edge, 2.0)
        found = ("surface.edge_length", edge, f"a {surface.primitive} of area {area:.3g} m² "
                 "would have", base)
    elif surface.file is not None:
        info = mesh_info(surface.file, surface.scale, surface.repair,
                         surface.repair_nonmanifold)
        if info.get("longest") is not None:
            base, levels = subdivided_counts(info, edge)
            area = info["area"]
            what = (f"{levels} subdivision(s) of the mesh file ({info['faces']} faces) to reach "
                    "it would give" if levels else "the mesh file has")
            found = ("surface.edge_length" if levels else "surface.file",
                     edge if levels else Path(surface.file).name, what, base)
        elif info.get("vertices") or info.get("faces"):
            base = float(info.get("vertices") or (info["faces"] / 2))
            found = ("surface.file", Path(surface.file).name,
                     f"the file's header declares {info.get('faces')} faces and", base)
            area = None
        else:
            return None
    else:
        return None
    if area and model.remesh.enabled and _may_fold(model):
        lam = field_range(model.folds.wavelength)
        if lam is not None and lam[0] > 0:
            h = lam[0] / model.remesh.edges_per_wavelength
            fold = _per_area(area, h, 2.0 / math.sqrt(3.0))
            if fold > found[3]:
                found = ("folds.wavelength", lam[0] if isinstance(
                    model.folds.wavelength, (int, float)) else model.folds.wavelength,
                         f"the fold refinement (λ / {model.remesh.edges_per_wavelength} = "
                         f"{h:.3g} m edges over {area:.3g} m²) would give up to", fold)
    return found


def budget_problems(model: Any, files: dict[str, Any] | None = None) -> list[str]:
    """Report lines of every estimate over its limit, and of unusable image / scene files."""
    limits = model.limits
    lines: list[str] = field_problems(model) + group_problems(model)
    surface = model.surface
    dims = {"grid": ("size", surface.size), "box": ("box_size", surface.box_size)}
    if surface.primitive in dims:
        key, values = dims[surface.primitive]
        if min(values) < MIN_DIMENSION:
            lines.append(f"  surface.{key} = {show(values)}: a dimension below "
                         f"{MIN_DIMENSION:g} m; expected every dimension >= {MIN_DIMENSION:g} m")
    lines += collider_problems(model, files or {})
    found = vertex_estimate(model)
    if found is not None:
        key, value, what, estimate = found
        limit = _limit(limits, "max_vertices")
        if estimate > limit:
            lines.append(_over(key, value, what, estimate, "vertices", "max_vertices", limit))
    if model.surface.file is not None:
        info = mesh_info(model.surface.file, model.surface.scale, model.surface.repair,
                         model.surface.repair_nonmanifold)
        if info.get("error"):
            lines.append(f"  surface.file = {show(Path(model.surface.file).name)}: "
                         f"{info['error']}")
    bake = model.bake
    if bake.enabled:
        lods = len(bake.lod_faces) if isinstance(bake.lod_faces, list) else 1
        texels = float(bake.resolution) ** 2 * lods
        limit = _limit(limits, "max_texels")
        if texels > limit:
            lines.append(_over("bake.resolution", bake.resolution,
                               f"{bake.resolution}² texels × {lods} LOD(s) =", texels,
                               "texels", "max_texels", limit))
    render = model.render
    if render.enabled:
        w, h = render.resolution
        # The growth turntable renders at the turntable's look (pipeline/produce.render_stage).
        frames = render.turntable_frames + render.growth_frames
        samples = (float(w) * h * render.spp * frames
                   + (_compare_samples(render) if render.compare else 0)
                   + _PREVIEW_SAMPLES)
        limit = _limit(limits, "max_render_samples")
        if samples > limit:
            ratios = {"render.resolution": (w * h / (512 * 512), render.resolution),
                      "render.spp": (render.spp / 64, render.spp),
                      "render.turntable_frames": (render.turntable_frames / 8,
                                                  render.turntable_frames),
                      "render.growth_frames": (render.growth_frames / 8, render.growth_frames)}
            key = max(ratios, key=lambda k: ratios[k][0])
            lines.append(_over(key, ratios[key][1],
                               f"{w} x {h} pixels × {render.spp} spp × "
                               f"{frames} frames (+ previews) =", samples,
                               "samples", "max_render_samples", limit))
    for key, path in sorted((files or {}).items()):
        path = str(path)
        if key in MESH_KEYS:
            continue
        if key.startswith("collider["):
            continue
        elif key == SCENE_KEY:
            line = scene_problem(path, show(render.scene))
        else:
            line = image_problem(key, path, _limit(limits, "max_image_pixels"))
        if line:
            lines.append(line)
    return lines


def variant_count_problem(counts: list[int], tree: dict) -> str | None:
    """The report line of a [variants] product over limits.max_variants (counted, not built)."""
    from foldgen.settings.limits import LimitSettings as Limits

    raw = (tree.get("limits") or {}).get("max_variants") if isinstance(
        tree.get("limits"), dict) else None
    limit = float(raw) if isinstance(raw, (int, float)) and not isinstance(raw, bool) \
        and raw >= 1 else float(Limits.model_fields["max_variants"].default)
    total = math.prod(counts)
    if total > limit:
        sizes = " × ".join(str(c) for c in counts)
        return (f"  variants: the product of its lists ({sizes}) gives {count_text(total)} variants, "
                f"over limits.max_variants = {limit:g}; expected fewer values or a zip group")
    return None


def _compare_samples(render) -> float:
    """Samples the comparison sheet renders (the render stage's rule, comparison_spp)."""
    from foldgen.settings.render import COMPARE_DISTANCE, COMPARE_RESOLUTION, comparison_spp

    pixels = float(COMPARE_RESOLUTION[0] * COMPARE_RESOLUTION[1])
    panel = pixels * comparison_spp(render)
    if render.difference_spp:
        far = _COMPARE_FAR * (pixels / COMPARE_DISTANCE ** 2) * render.difference_spp
    else:
        far = _COMPARE_EXTRA * panel
    return _COMPARE_PANELS * panel + far
