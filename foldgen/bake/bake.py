"""The bake stage end to end: LOD, UVs, tangents, maps, files.

See docs/bake.md for the conventions (UV origin, tangent frames, normal-map handedness, map
channels and units) and the measured figures.
"""
from __future__ import annotations

import json
import time
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from pydantic import ValidationError

from foldgen.bake import cast as _cast
from foldgen.bake import correspondence as _corr
from foldgen.bake.exr import encode_png, write_exr, write_png
from foldgen.bake.export import axes_manifest, write_glb, write_mtl, write_obj, write_ply
from foldgen.bake.lod import check_mesh, simplify
from foldgen.bake.maps import Maps, auto_max_distance, bake_maps
from foldgen.bake.raster import rasterise
from foldgen.surface.tangents import vertex_tangents
from foldgen.bake.uv import split_corner_uv, unwrap
from foldgen.errors import MeshError, RecipeError
from foldgen.settings.bake import BakeSettings
from foldgen.settings.errors import problem_lines
from foldgen.settings.render import MITSUBA_VARIANTS
from foldgen.surface.topology import vertex_normals

# The scalar displacement map's decode, for every file that states it: metres along the LOD's
# unit normal = (value - midlevel) * scale. The EXR stores metres (midlevel 0, scale 1); the
# 16-bit PNG stores 0.5 + metres / scale with scale = 2 * max_distance (never clipped).
EXR_MIDLEVEL, EXR_SCALE = 0.0, 1.0
PNG_MIDLEVEL = 0.5
DEFAULT_VARIANTS = MITSUBA_VARIANTS     # re-export (the one list: foldgen/settings/render.py)


@dataclass(eq=False)
class BakeResult:
    """What :func:`bake` produced.

    Attributes
    ----------
    paths : dict of str -> Path
        Files written, by role ("folded_ply", "lod_glb", "normal_exr", ...).
    lod_vertices : (k, 3) float64, lod_faces : (l, 3) int32
        The LOD (welded: one vertex per position).
    lod_normals : (k, 3) float64
        Its unit vertex normals (continuous across UV seams).
    split_vertex_index : (s,) int32, split_faces : (l, 3) int32, split_uv : (s, 2) float64,
    split_tangents : (s, 4) float64
        The LOD as written to the GLB: vertices split at UV seams (``split_vertex_index`` maps them
        to LOD vertices), UVs in the OpenGL convention, MikkTSpace tangents.
    maps : Maps
        The baked arrays (row 0 at v = 0).
    covered_texels, missed_texels : int
    miss_fraction : float
    max_distance : float
        Ray length used, metres.
    chart_count : int
    variant : str
        Mitsuba variant that cast the rays.
    timings : dict of str -> float
        Seconds per part: simplify, unwrap, tangents, rasterise, scene, distance, cast, encode,
        pad, write, total.
    others : list of BakeResult
        Further LODs when ``lod_faces`` listed several counts.
    split_normals : (s, 3) float64
        The split LOD's unit vertex normals as written: ``lod_normals[split_vertex_index]``
        except at the corners :func:`agree_with_winding` gave their face's normal.
    winding_fixed_corners : int
        How many such corners.
    winding_turned_normals : int
        LOD vertex normals :func:`fit_vertex_normals` turned to agree with their faces.
    settings : dict
        Export settings (up axis of the OBJ, normal-map conventions, displacement decode).
    """

    paths: dict
    lod_vertices: np.ndarray
    lod_faces: np.ndarray
    lod_normals: np.ndarray
    split_vertex_index: np.ndarray
    split_faces: np.ndarray
    split_uv: np.ndarray
    split_tangents: np.ndarray
    maps: Maps
    max_distance: float
    chart_count: int
    variant: str
    timings: dict
    others: list = field(default_factory=list)
    split_normals: np.ndarray | None = None
    winding_fixed_corners: int = 0
    winding_turned_normals: int = 0
    settings: dict = field(default_factory=dict)

    @property
    def covered_texels(self) -> int:
        return self.maps.covered_texels

    @property
    def missed_texels(self) -> int:
        return self.maps.missed_texels

    @property
    def miss_fraction(self) -> float:
        return self.maps.miss_fraction

    def manifest(self, root: str | Path | None = None) -> dict[str, Any]:
        """JSON-ready summary; paths relative to ``root`` when given."""
        def rel(p):
            return str(Path(p).relative_to(root)) if root is not None else str(p)

        return {
            "files": {k: rel(p) for k, p in self.paths.items()},
            "lod_faces": int(len(self.lod_faces)),
            "lod_vertices": int(len(self.lod_vertices)),
            "chart_count": self.chart_count,
            "resolution": list(self.maps.displacement.shape[::-1]),
            "covered_texels": self.covered_texels,
            "missed_texels": self.missed_texels,
            "miss_fraction": self.miss_fraction,
            "max_distance": self.max_distance,
            "mitsuba_variant": self.variant,
            "winding_fixed_corners": int(self.winding_fixed_corners),
            "winding_turned_normals": int(self.winding_turned_normals),
            **self.settings,
            "timings": {k: round(v, 4) for k, v in self.timings.items()},
            "others": [o.manifest(root) for o in self.others],
        }


def bake_settings(settings: BakeSettings | None = None, **options: Any) -> BakeSettings:
    """The bake's settings: ``settings`` (default: the recipe defaults) with ``options``
    (``[bake]`` keys) replacing its values, checked by the one declaration of the ``[bake]``
    table (foldgen/settings/bake.py)."""
    values = {} if settings is None else settings.model_dump()
    for key, value in options.items():
        # The Python API may hand tuples and numpy scalars; the table is strict TOML types.
        if isinstance(value, tuple):
            value = list(value)
        elif isinstance(value, np.generic):
            value = value.item()
        values[key] = value
    try:
        return BakeSettings(**values)
    except ValidationError as exc:
        raise RecipeError("; ".join(problem_lines(exc, "bake"))) from None


def bake(folded_vertices: npt.ArrayLike, faces: npt.ArrayLike, *, out_dir: str | Path,
         settings: BakeSettings | None = None, base_vertices: npt.ArrayLike | None = None,
         base_faces: npt.ArrayLike | None = None, base_corner_uv: np.ndarray | None = None,
         fixed_mask: np.ndarray | None = None, variants: Sequence[str] = MITSUBA_VARIANTS,
         vertex_attributes: dict[str, np.ndarray] | None = None, glb_normal_bits: int = 8,
         usd_folded: bool | None = None, skip_formats: Collection[str] = (), **options: Any
         ) -> BakeResult:
    """Bake a folded high-res surface onto a LOD and write the maps and meshes.

    The ``[bake]`` keys (``lod``, ``lod_faces``, ``resolution``, ``padding``,
    ``max_distance``, ``formats``, ``obj_up_axis``, ``normal_maps``) come in ``settings``
    (a :class:`foldgen.settings.BakeSettings`, what the pipeline passes) or as keyword
    ``options`` replacing its values; their defaults and rules are declared once, in
    foldgen/settings/bake.py (docs/recipe-keys.md), and described below.

    Parameters
    ----------
    folded_vertices : (n, 3) float
    faces : (m, 3) int
        The folded high-res surface.
    base_vertices : (n0, 3) float, optional
        The unfolded base surface (needed for ``lod="base"``).
    base_faces : (m0, 3) int, optional
        Its faces; default ``faces`` (the solver kept the topology).
    base_corner_uv : (m0, 3, 2) float, optional
        The primitive's UVs, kept when ``lod="base"`` (otherwise the base is unwrapped, which is
        refused above 200k faces).
    lod : "simplified" or "base"
    lod_faces : int or sequence of int
        Target face counts of simplified LODs; the first gets the canonical file names
        (``lod.glb``, ``maps/normal.exr``...), others ``lod_<count>.glb``, ``maps/lod_<count>/``.
    resolution : int
        Map width and height.
    padding : int
        Texels of gutter around charts, filled by dilation.
    max_distance : "auto" or float
        Ray length each way (metres); "auto" measures the high-res surface's distance from the LOD
        (:func:`foldgen.bake.maps.auto_max_distance`).
    fixed_mask : (n,) bool, optional
        Pinned vertices, kept by the simplifier.
    out_dir : Path
        Folder to write into (created).
    formats : sequence of "ply", "obj", "glb", "usd"
        ``ply``/``obj``: the folded surface as folded.ply / folded.obj; ``glb``: lod.glb;
        ``usd``: lod.usda (LOD with its material, and the folded surface; needs usd-core,
        ``pip install 'foldgen[usd]'``). The LOD's OBJ + MTL and the maps are always written.
    variants : sequence of str
        Mitsuba variants, best first; only vectorised ones (cuda_*, llvm_*) cast rays.
    vertex_attributes : dict of str -> (n,) or (n, k), optional
        Extra per-vertex data for folded.ply (expansion, strain, ...).
    glb_normal_bits : 8 or 16
        Bit depth of the PNG embedded in the GLB (8 is what every viewer reads; the 16-bit PNG is
        in maps/ regardless).
    obj_up_axis : "y" or "z"
        Up axis of the OBJ files ("y": stored (x, z, -y), what Blender's and Maya's importers
        expect by default). glTF is always +Y up, PLY and USD +Z up (declared in the files).
    normal_maps : sequence of "opengl", "directx"
        Normal-map PNGs to write: ``maps/normal.png`` (OpenGL, +Y = green up; what glTF, USD,
        Blender and the MTL use) is always written; "directx" adds ``maps/normal_directx.png``
        with green flipped (Unreal, 3ds Max, DirectX engines).
    usd_folded : bool, optional
        Whether lod.usda also holds the folded high-res surface (default: yes).
    skip_formats : sequence of str
        Formats of ``settings`` not to write here (the pipeline's solve stage writes
        folded.ply itself).

    Returns
    -------
    BakeResult
    """
    t_start = time.perf_counter()
    hi_v, hi_f = check_mesh(folded_vertices, faces, "folded surface")
    chosen = bake_settings(settings, **options)
    lod, resolution, padding = chosen.lod, chosen.resolution, chosen.padding
    max_distance, obj_up_axis = chosen.max_distance, chosen.obj_up_axis
    formats = [f for f in chosen.formats if f not in skip_formats]
    normal_maps = chosen.normal_maps
    counts = [chosen.lod_faces] if isinstance(chosen.lod_faces, int) else list(chosen.lod_faces)
    if "usd" in formats:
        from foldgen.bake.usd import require_usd

        require_usd()
    options = {"obj_up": obj_up_axis, "directx": "directx" in normal_maps}
    if glb_normal_bits not in (8, 16):
        raise RecipeError(f"bake: glb_normal_bits must be 8 or 16; got {glb_normal_bits!r}")
    if fixed_mask is not None and np.asarray(fixed_mask).shape != (len(hi_v),):
        raise MeshError(f"bake: fixed_mask must have shape ({len(hi_v)},); got {np.asarray(fixed_mask).shape}")
    out = Path(out_dir)
    (out / "maps").mkdir(parents=True, exist_ok=True)
    diagonal = float(np.linalg.norm(hi_v.max(axis=0) - hi_v.min(axis=0)))
    hi_n = vertex_normals(hi_v, hi_f)

    timings = {}
    t = time.perf_counter()
    caster_hi = _cast.RayCaster(hi_v, hi_f, variants)
    timings["scene"] = time.perf_counter() - t

    paths = {}
    t = time.perf_counter()
    if "ply" in formats:
        paths["folded_ply"] = write_ply(out / "folded.ply", hi_v, hi_f, vertex_attributes)
    if "obj" in formats:
        paths["folded_obj"] = write_obj(out / "folded.obj", hi_v, hi_f, normals=hi_n, up=obj_up_axis)
    t_geometry = time.perf_counter() - t

    # Material correspondence for the vector maps needs the rest surface on the folded one's faces.
    rest = None
    if base_vertices is not None and np.shape(base_vertices) == hi_v.shape and (
            base_faces is None or np.array_equal(np.asarray(base_faces), hi_f)):
        rest = np.asarray(base_vertices, dtype=np.float64)
    if lod == "base":
        if base_vertices is None:
            raise RecipeError("bake.lod = \"base\" needs the base surface (base_vertices); none was given")
        bf = hi_f if base_faces is None else base_faces
        base_v, base_f = check_mesh(base_vertices, bf, "base surface")
        jobs: list[tuple[str, int | None, tuple[np.ndarray, np.ndarray] | None]] = [
            ("", None, (base_v, base_f))]
    else:
        jobs = [("" if k == 0 else f"lod_{c}", c, None) for k, c in enumerate(counts)]

    results = []
    for prefix, count, given in jobs:
        res = _bake_one(hi_v, hi_f, hi_n, caster_hi, diagonal, out, prefix, count, given, base_corner_uv,
                        int(resolution), int(padding), max_distance, fixed_mask, "glb" in formats,
                        glb_normal_bits, dict(timings), options, rest)
        results.append(res)
    main = results[0]
    main.others = results[1:]
    main.paths.update(paths)
    main.timings["write"] += t_geometry
    if "usd" in formats:
        from foldgen.bake.usd import write_usd

        t = time.perf_counter()
        main.paths["lod_usd"] = write_usd(out / "lod.usda", main, out,
                                          folded=(hi_v, hi_f) if usd_folded is not False else None)
        main.timings["write"] += time.perf_counter() - t
    main.timings["total"] = time.perf_counter() - t_start
    summary = out / "bake.json"
    summary.write_text(json.dumps(main.manifest(out), indent=2))
    main.paths["bake_json"] = summary
    return main


def _unit_face_normals(vertices, faces):
    """Unit face normals (0 for degenerate faces), twice the face areas, and which faces are not
    degenerate (area above 1e-12 of the largest)."""
    fn = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                  vertices[faces[:, 2]] - vertices[faces[:, 0]])
    length = np.linalg.norm(fn, axis=1)
    ok = length > 1e-12 * max(float(length.max()) if len(length) else 0.0, 1e-300)
    return np.where(ok[:, None], fn / np.maximum(length, 1e-300)[:, None], 0.0), length, ok


def fit_vertex_normals(vertices: npt.ArrayLike, faces: npt.ArrayLike, normals: npt.ArrayLike, *,
                       iterations: int = 30, margin: float = 0.05) -> tuple[np.ndarray, int]:
    """Turn welded vertex normals, where needed, until they agree with every incident face.

    A vertex normal whose dot product with an incident face's normal is below ``margin`` is
    pushed toward that face's normal, a little more than the shortfall, and renormalised; a few
    passes settle it. Where the incident faces do not fit in a hemisphere (a triangle folded
    right over) no normal agrees with them all: those vertices keep their area-weighted normal
    and :func:`agree_with_winding` splits the corners still against their face. Normals stay
    continuous (one per vertex) everywhere else, so displaced surfaces do not tear.

    Returns
    -------
    (n, 3) float64 unit normals, int: vertices turned
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    start = np.asarray(normals, dtype=np.float64)
    fn, length, ok = _unit_face_normals(v, f)
    n = start.copy()
    for _ in range(iterations):
        d = np.einsum("fkj,fj->fk", n[f], fn)
        bad = (d < margin) & ok[:, None]
        if not bad.any():
            break
        fb, kb = np.nonzero(bad)
        np.add.at(n, f[fb, kb], (margin - d[fb, kb] + 0.1)[:, None] * fn[fb])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        n = np.where(length > 1e-6, n / np.maximum(length, 1e-300), start)  # pushes that cancel: give up
    d = np.einsum("fkj,fj->fk", n[f], fn)
    failed = ~np.all(np.isfinite(n), axis=1)
    failed[f[(d <= 0.0) & ok[:, None]]] = True
    n[failed] = start[failed]
    # An area-weighted normal can vanish (a fan whose faces cancel: a triangle folded flat onto
    # its neighbour): give such a vertex its largest incident face's normal, so that no normal
    # written is zero (glTF requires unit normals).
    zero = ~(np.linalg.norm(n, axis=1) > 0.5)
    if zero.any():
        pick = np.zeros((len(v), 3))
        corner_face = np.repeat(np.arange(len(f)), 3)
        order = np.argsort(length[corner_face], kind="stable")   # ascending: the largest face writes last
        pick[f.ravel()[order]] = fn[corner_face[order]]
        n[zero] = pick[zero]
        still = zero & ~(np.linalg.norm(n, axis=1) > 0.5)
        n[still] = [0.0, 0.0, 1.0]
    moved = np.any(np.abs(n - start) > 1e-12, axis=1)
    return n, int(np.count_nonzero(moved))


def agree_with_winding(positions: np.ndarray, normals: np.ndarray, faces: np.ndarray,
                       vertex_index: np.ndarray, uv: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Make every corner's vertex normal agree with its face's winding (positive dot product).

    A simplified LOD can fold triangles over (the scrunchie's 5k-face LOD had 14 faces with all
    three vertex normals against the face, 606 with at least one): viewers shade them dark.
    :func:`fit_vertex_normals` first turns welded normals where one normal can agree with all
    incident faces; each corner still against its face then gets a vertex of its own (same
    position and UV) whose normal is the face's. The tangent frames and maps are built on these
    normals, so the bake stays exact. Zero-area faces are left alone.

    Returns
    -------
    positions, normals, faces, vertex_index, uv : the split arrays, extended
    fixed : int
        Corners given their own vertex.
    """
    pos = np.asarray(positions, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    f = np.array(faces, dtype=np.int64)
    fn, _, ok = _unit_face_normals(pos, f)
    dots = np.einsum("fkj,fj->fk", nrm[f], fn)
    bad_f, bad_k = np.nonzero((dots <= 0.0) & ok[:, None])
    if len(bad_f) == 0:
        return pos, nrm, f.astype(np.int32), np.asarray(vertex_index), np.asarray(uv), 0
    old = f[bad_f, bad_k]
    new = len(pos) + np.arange(len(old))
    pos = np.concatenate([pos, pos[old]])
    nrm = np.concatenate([nrm, fn[bad_f]])
    vertex_index = np.concatenate([np.asarray(vertex_index), np.asarray(vertex_index)[old]])
    uv = np.concatenate([np.asarray(uv), np.asarray(uv)[old]])
    f[bad_f, bad_k] = new
    # Vertices all of whose corners moved to copies are left unreferenced: drop them (a glTF
    # validator checks every accessor element, used or not).
    used = np.zeros(len(pos), dtype=bool)
    used[f.ravel()] = True
    remap = np.cumsum(used) - 1
    return (pos[used], nrm[used], remap[f].astype(np.int32), vertex_index[used].astype(np.int32), uv[used],
            int(len(old)))


def winding_disagreements(positions: npt.ArrayLike, normals: npt.ArrayLike, faces: npt.ArrayLike
                          ) -> np.ndarray:
    """Faces (indices) with a corner whose vertex normal has a non-positive dot with the face normal."""
    pos = np.asarray(positions, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = np.cross(pos[f[:, 1]] - pos[f[:, 0]], pos[f[:, 2]] - pos[f[:, 0]])
    dots = np.einsum("fkj,fj->fk", np.asarray(normals, dtype=np.float64)[f], fn)
    return np.nonzero((dots <= 0.0).any(axis=1) & (np.linalg.norm(fn, axis=1) > 0))[0]


def _bake_one(hi_v, hi_f, hi_n, caster_hi, diagonal, out, prefix, count, given, base_corner_uv,
              resolution, padding, max_distance, fixed_mask, want_glb, glb_bits, timings, options, rest=None):
    t = time.perf_counter()
    if given is None:
        lod_mesh = simplify(hi_v, hi_f, count, fixed_mask=fixed_mask)
        lod_v, lod_f = lod_mesh.vertices, lod_mesh.faces
    else:
        lod_v, lod_f = given
    timings["simplify"] = time.perf_counter() - t

    t = time.perf_counter()
    if given is not None and base_corner_uv is not None:
        atlas = split_corner_uv(lod_f, base_corner_uv)
    else:
        atlas = unwrap(lod_v, lod_f, resolution=resolution, padding=padding)
    timings["unwrap"] = time.perf_counter() - t

    t = time.perf_counter()
    lod_n, turned = fit_vertex_normals(lod_v, lod_f, vertex_normals(lod_v, lod_f))
    pos, nrm, split_f, split_index, split_uv, fixed = agree_with_winding(
        lod_v[atlas.vertex_index], lod_n[atlas.vertex_index], atlas.faces, atlas.vertex_index, atlas.uv)
    tan = vertex_tangents(pos, nrm, split_uv, split_f)
    timings["tangents"] = time.perf_counter() - t

    t = time.perf_counter()
    raster = rasterise(split_uv, split_f, resolution)
    timings["rasterise"] = time.perf_counter() - t

    t = time.perf_counter()
    if max_distance == "auto":
        caster_lod = _cast.RayCaster(lod_v, lod_f, (caster_hi.variant,))
        distance = auto_max_distance(caster_lod, hi_v, hi_n, diagonal)
    else:
        distance = float(max_distance)
    timings["distance"] = time.perf_counter() - t

    t = time.perf_counter()
    targets, vd_source = None, "ray hit along the LOD normal"
    if given is not None and rest is not None and len(lod_f) == len(hi_f) and np.array_equal(lod_f, hi_f):
        targets = _corr.base_targets(split_f, np.arange(len(lod_f)), hi_v, hi_f)
        vd_source = "material correspondence (the LOD is the rest surface)"
    elif given is None and rest is not None:
        targets = _corr.simplified_targets(pos, nrm, split_f, caster_hi, hi_v, hi_f, rest, distance,
                                           (caster_hi.variant,))
        vd_source = "material correspondence (through the rest surface)"
    timings["correspondence"] = time.perf_counter() - t
    maps, part = bake_maps(raster, pos, nrm, tan, split_f, caster_hi, hi_f, hi_n, distance, padding,
                           targets=targets)
    timings.update(part)
    options = {**options, "vd_source": vd_source}

    t = time.perf_counter()
    settings = _settings(options, distance)
    paths = _write_maps(out, prefix, maps, pos, nrm, tan, split_f, split_uv, want_glb, glb_bits, options,
                        settings)
    timings["write"] = time.perf_counter() - t
    return BakeResult(paths, lod_v, lod_f, lod_n, split_index, split_f, split_uv, tan, maps,
                      distance, atlas.chart_count, caster_hi.variant, timings, split_normals=nrm,
                      winding_fixed_corners=fixed, winding_turned_normals=turned, settings=settings)


def _settings(options, distance):
    """The manifest's statement of axes, normal-map conventions and the displacement decode."""
    png_scale = float(2.0 * distance)
    return {
        "axes": axes_manifest(options["obj_up"]),
        "normal_map": {
            "space": "tangent, MikkTSpace (glTF TANGENT, w = bitangent sign)",
            "files": {"maps/normal.png": "OpenGL (+Y green up)", "maps/normal.exr": "OpenGL (+Y green up)",
                      **({"maps/normal_directx.png": "DirectX (green flipped: G' = 1 - G)"}
                         if options["directx"] else {})},
            "encoding": "PNG: (n + 1) / 2, linear (cICP transfer 8, gAMA 1.0); EXR: n in [-1, 1]",
        },
        "displacement": {
            "direction": "LOD unit vertex normal (interpolated, normalised); metres = (value - midlevel) * scale",
            "exr": {"midlevel": EXR_MIDLEVEL, "scale": EXR_SCALE, "units": "metres"},
            "png": {"midlevel": PNG_MIDLEVEL, "scale": png_scale, "units": "metres", "bits": 16},
        },
        "vector_displacement": {
            "tangent": "R, G, B = offset along (T, N, B): Blender's Vector Displacement node (tangent "
                       "space), Mudbox/ZBrush 'Y-up' tangent maps; T, N unit, B = w * cross(N, T)",
            "object": "R, G, B = offset along foldgen's (x, y, z) = Blender's object axes",
            "midlevel": 0.0, "scale": 1.0, "units": "metres",
            "target": options.get("vd_source", "ray hit along the LOD normal"),
        },
        "alpha": "no EXR or PNG has an alpha channel; the EXRs' channel 'coverage' is the chart mask (1 "
                 "inside a UV chart, 0 in gutters, which hold dilated values): not premultiplied alpha",
    }


def _write_maps(out, prefix, maps, pos, nrm, tan, split_f, split_uv, want_glb, glb_bits, options, settings):
    from concurrent.futures import ThreadPoolExecutor

    maps_dir = out / "maps" / prefix if prefix else out / "maps"
    maps_dir.mkdir(parents=True, exist_ok=True)
    stem = prefix or "lod"
    common = {"foldgen_uv_origin": "bottom-left (OpenGL); file row 0 is v = 1"}
    tangent_space = "tangent (MikkTSpace, +Y up / OpenGL, bitangent = w cross(N, T))"
    coverage_note = ("no alpha channel: channel 'coverage' = chart mask (1 in a chart, 0 in gutters, "
                     "which hold dilated values); not an alpha, nothing is premultiplied")
    n = maps.normal
    encoded = 0.5 * (n + np.float32(1.0))
    disp = settings["displacement"]
    png_scale = disp["png"]["scale"]
    rel_png = (maps_dir / "normal.png").relative_to(out)
    rel_disp = (maps_dir / "displacement.png").relative_to(out)
    material_extras = {"foldgen_displacement": {"texture": str(rel_disp), "midlevel": PNG_MIDLEVEL,
                                                "scale": png_scale, "units": "metres",
                                                "exr": str((maps_dir / "displacement.exr").relative_to(out)),
                                                "exr_midlevel": EXR_MIDLEVEL, "exr_scale": EXR_SCALE}}

    def glb():
        png = encode_png(encoded, bits=glb_bits)
        return write_glb(out / f"{stem}.glb", pos, nrm, tan, split_uv, split_f, png, name=stem,
                         extras={"foldgen_axes": settings["axes"]}, material_extras=material_extras)

    def obj():
        write_mtl(out / f"{stem}.mtl", "folded", str(rel_png), str(rel_disp), png_scale)
        return write_obj(out / f"{stem}.obj", pos, split_f, uv=split_uv, normals=nrm,
                         mtl_name=f"{stem}.mtl", material="folded", up=options["obj_up"])

    vd_t, vd_o = maps.vector_displacement, maps.vector_displacement_object
    jobs = {
        "normal_exr": lambda: write_exr(
            maps_dir / "normal.exr", {"R": n[..., 0], "G": n[..., 1], "B": n[..., 2], "coverage": maps.coverage},
            {**common, "foldgen_space": tangent_space, "foldgen_alpha": coverage_note,
             "foldgen_map": "normal: unit tangent-space vector, components in [-1, 1]"}),
        "displacement_exr": lambda: write_exr(
            maps_dir / "displacement.exr", {"Y": maps.displacement, "coverage": maps.coverage},
            {**common, "foldgen_space": "object: distance along the LOD's unit vertex normal",
             "foldgen_map": "displacement: metres = (Y - midlevel) * scale along the unit normal",
             "foldgen_midlevel": f"{EXR_MIDLEVEL:g}", "foldgen_scale": f"{EXR_SCALE:g}",
             "foldgen_units": "metres", "foldgen_alpha": coverage_note}),
        "vector_displacement_exr": lambda: write_exr(
            maps_dir / "vector_displacement.exr", {"R": vd_t[..., 0], "G": vd_t[..., 1], "B": vd_t[..., 2]},
            {**common, "foldgen_space": "tangent, Blender Vector Displacement node convention: "
                                        "offset = R T + G N + B (w cross(N, T)), T and N unit",
             "foldgen_map": "vector displacement: folded surface minus LOD point",
             "foldgen_midlevel": "0", "foldgen_scale": "1", "foldgen_units": "metres"}),
        "vector_displacement_object_exr": lambda: write_exr(
            maps_dir / "vector_displacement_object.exr",
            {"R": vd_o[..., 0], "G": vd_o[..., 1], "B": vd_o[..., 2]},
            {**common, "foldgen_space": "object: foldgen's (x, y, z), +Z up (Blender object axes)",
             "foldgen_map": "vector displacement: folded surface minus LOD point",
             "foldgen_midlevel": "0", "foldgen_scale": "1", "foldgen_units": "metres"}),
        "normal_png": lambda: write_png(maps_dir / "normal.png", encoded, bits=16),
        "displacement_png": lambda: write_png(
            maps_dir / "displacement.png", PNG_MIDLEVEL + maps.displacement / np.float32(png_scale), bits=16),
        "lod_obj": obj,
    }
    if options["directx"]:
        dx = encoded.copy()
        dx[..., 1] = 1.0 - dx[..., 1]
        jobs["normal_directx_png"] = lambda: write_png(maps_dir / "normal_directx.png", dx, bits=16)
    if want_glb:
        jobs["lod_glb"] = glb
    # zlib and the EXR encoder release the GIL: two writers overlap on two cores.
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {k: pool.submit(job) for k, job in jobs.items()}
        for future in futures.values():
            future.result()
    paths = {
        "normal_exr": maps_dir / "normal.exr",
        "displacement_exr": maps_dir / "displacement.exr",
        "displacement_png": maps_dir / "displacement.png",
        "vector_displacement_exr": maps_dir / "vector_displacement.exr",
        "vector_displacement_object_exr": maps_dir / "vector_displacement_object.exr",
        "normal_png": maps_dir / "normal.png",
        "lod_obj": out / f"{stem}.obj",
        "lod_mtl": out / f"{stem}.mtl",
    }
    if options["directx"]:
        paths["normal_directx_png"] = maps_dir / "normal_directx.png"
    if want_glb:
        paths["lod_glb"] = out / f"{stem}.glb"
    return paths
