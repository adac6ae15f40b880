"""Look-dev scenes: Mitsuba XML templates in ``scenes/`` plus foldgen's meshes, one scene load.

A template (``scenes/studio.xml``, ``clay.xml``, ``backlit.xml``) holds the integrator, the sensor
with its film and sampler, the environment, the lights and any props (the studio's ground);
a material template (``scenes/materials/clay.xml``, ``cloth.xml``, ``plastic.xml``) holds one
BSDF. Both take Mitsuba ``$params`` declared by their ``<default>`` tags; a recipe overrides them
by name. The asset is not in the XML: it is built from arrays (:func:`~foldgen.render.mesh.
to_mitsuba_mesh`) and added to the template's objects in a new scene.

The scene frame: every asset is moved by one similarity (``normalization``) so that the bounding
box of the framed geometry is centred on the origin with bounding-sphere radius 1, z up; the
templates are written in these units, so one rig fits any asset size. The rig is written for a
camera at azimuth -90 degrees (on -y, looking towards +y). For a view from azimuth ``a`` the
sensor is placed by :func:`~foldgen.render.preview.frame_camera` and every other shape and
emitter of the template is turned about z by ``a + 90`` degrees, so that all views are lit alike:
a camera orbit with this rig is exactly the asset turning on a turntable under fixed lights.
"""
from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from foldgen.errors import MeshError, RenderError
from foldgen.io.arrays import check_mesh as check_mesh_arrays
from foldgen.mitsuba.mesh import to_mitsuba_mesh
from foldgen.mitsuba.variants import DEFAULT_PREFERENCES, choose_variant, use_variant, variant_scope
from foldgen.render.preview import _sampler_for, composite_srgb, frame_camera
from foldgen.render.templates import (  # re-export: moved to render/templates.py in #15
    CAMERA_KEYS, FOLDGEN_PARAMS, MANAGED_PARAMS, MATERIALS, OVERRIDE_KEYS, SCENES, check_overrides,
    format_param, load_template, resolve_material, resolve_scene, scenes_dir, template_defaults)

RIG_AZIMUTH = -90.0  # the camera azimuth the templates' lights are written for


@dataclass(frozen=True, eq=False)
class Asset:
    """A mesh to render: arrays in the caller's units (the scene normalises them).

    ``normals (n,3)`` default to area-weighted vertex normals; ``uv (n,2)`` and
    ``normal_map (H,W,3)`` (unit vectors in Mitsuba's per-triangle frame, row 0 at v = 0, see
    :mod:`foldgen.render.normalmap`) go together.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None
    uv: np.ndarray | None = None
    normal_map: np.ndarray | None = None
    name: str = "asset"


def normalization(bbox_min, bbox_max):
    """``(centre (3,), scale)`` taking the box to the scene frame: ``(x - centre) * scale``."""
    lo, hi = np.asarray(bbox_min, float), np.asarray(bbox_max, float)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    if not radius > 0.0:
        raise MeshError(f"cannot frame a mesh of zero extent (bounds {lo.tolist()} .. {hi.tolist()})")
    return 0.5 * (lo + hi), 1.0 / radius


def _rot_z(degrees):
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    return m


def pick_variant(variant):
    """Activate ``variant``: None (default preferences), a name, or a preference list."""
    if variant is None:
        return choose_variant(DEFAULT_PREFERENCES)
    if isinstance(variant, str):
        return use_variant(variant)
    return choose_variant(tuple(variant))


class LookdevScene:
    """One loaded look-dev scene with its assets; renders from any azimuth without reloading.

    Parameters
    ----------
    assets : sequence of Asset
    scene : str or Path
        Built-in scene name or XML file.
    material : str or Path
        Built-in material name or XML file (shared by all assets).
    resolution : (width, height)
    spp : int
    elevation, fov : float
        Degrees; ``overrides["camera"]`` wins over them.
    variant : str, sequence of str or None
        A variant name, or a preference list (default
        :data:`foldgen.settings.render.MITSUBA_VARIANTS`).
    overrides : dict, optional
        ``scene`` / ``lights``: template parameters; ``material``: material parameters;
        ``camera``: ``azimuth``, ``elevation``, ``fov``, ``distance`` (multiple of the framing
        distance); ``background``: sRGB triple.
    frame_bounds : ((3,), (3,)), optional
        Box that fixes the normalisation and the framing (default the assets' bounds), so that
        several scenes (a comparison's panels) share the camera exactly.
    ground_z : float, optional
        Ground height in the caller's units (default the lowest asset vertex).
    """

    def __init__(self, assets, *, scene="studio", material="cloth", resolution=(512, 512), spp=64,
                 elevation=25.0, fov=35.0, variant=None, overrides=None, frame_bounds=None,
                 ground_z=None):
        self.assets = list(assets)
        if not self.assets:
            raise RenderError("a look-dev scene needs at least one mesh; got none")
        checked = [check_mesh_arrays(a.vertices, a.faces) for a in self.assets]
        ov = check_overrides(overrides)
        self.overrides = ov
        self.scene_path = resolve_scene(scene)
        self.material_path = resolve_material(material)
        try:
            self.width, self.height = (int(r) for r in resolution)
        except (TypeError, ValueError):
            raise RenderError(f"resolution must be (width, height); got {resolution!r}") from None
        if self.width < 1 or self.height < 1 or int(spp) < 1:
            raise RenderError(f"resolution and spp must be positive; got {resolution!r}, {spp!r}")
        self.spp = int(spp)
        cam = ov["camera"]
        self.elevation = float(cam.get("elevation", elevation))
        self.fov = float(cam.get("fov", fov))
        self.azimuth = float(cam.get("azimuth", -60.0))
        self.distance = float(cam.get("distance", 1.0))
        if not self.distance > 0:
            raise RenderError(f"camera distance must be > 0 (a multiple of the framing distance); "
                              f"got {self.distance}")
        if frame_bounds is None:
            lo = np.min([v.min(axis=0) for v, _ in checked], axis=0)
            hi = np.max([v.max(axis=0) for v, _ in checked], axis=0)
        else:
            lo, hi = (np.asarray(b, float) for b in frame_bounds)
        self.centre, self.scale = normalization(lo, hi)
        frame_camera(*self._bounds(), fov=self.fov)  # fail early on a bad fov
        low = min(float(v[:, 2].min()) for v, _ in checked) if ground_z is None else float(ground_z)
        self.ground_z = (low - self.centre[2]) * self.scale - 1e-3

        self.scene_defaults = template_defaults(self.scene_path)
        params = dict(ov["scene"])
        params.update(ov["lights"])
        for name in params:
            if name in MANAGED_PARAMS:
                raise RenderError(f"scene parameter {name!r} is set by foldgen (from resolution, spp, "
                                  f"fov and the asset's bounds); set those instead")
        bg = ov["background"]
        if bg is None:
            bg = params.get("background", self.scene_defaults.get("background", "1, 1, 1"))
        self.background = _parse_rgb("background", bg)
        managed = dict(width=self.width, height=self.height, spp=self.spp,
                       sampler=_sampler_for(self.spp), fov=self.fov, ground_z=self.ground_z)
        # Mitsuba refuses a parameter its file never uses, so pass only the declared ones.
        params.update({k: v for k, v in managed.items() if k in self.scene_defaults})
        self._scene_params = params
        with variant_scope(pick_variant(variant)) as name:
            self.variant = name
            self._build(checked)

    def _bounds(self):
        return np.full(3, -1.0) / math.sqrt(3.0), np.full(3, 1.0) / math.sqrt(3.0)

    def _build(self, checked):
        import mitsuba as mi

        rig = load_template(self.scene_path, self._scene_params)
        if not isinstance(rig, mi.Scene):
            raise RenderError(f"{self.scene_path} is not a scene (its root element must be <scene>)")
        material = load_template(self.material_path, self.overrides["material"])
        if not isinstance(material, mi.BSDF):
            raise RenderError(f"{self.material_path} is not a material (its root element must be <bsdf>)")
        sensors = rig.sensors()
        if len(sensors) != 1:
            raise RenderError(f"{self.scene_path} must define exactly one sensor; it has {len(sensors)}")
        parts = {"type": "scene", "integrator": rig.integrator(), "sensor": sensors[0]}
        rig_ids = []
        for k, shape in enumerate(rig_shapes(rig, self.scene_path)):
            key = shape.id() or f"_shape{k}"
            parts[key] = shape
            rig_ids.append(key)
        environments = [e for e in rig.emitters() if e.is_environment()]
        for k, emitter in enumerate(environments):
            key = emitter.id() or f"_emitter{k}"
            parts[key] = emitter
            rig_ids.append(key)
        self.asset_ids = []
        self._masks_meshes = []
        for k, (asset, (v, f)) in enumerate(zip(self.assets, checked)):
            key = asset.name if asset.name not in parts else f"{asset.name}{k}"
            nv = (v - self.centre) * self.scale
            bsdf = material
            if asset.normal_map is not None:
                if asset.uv is None:
                    raise RenderError(f"asset {asset.name!r} has a normal map but no UVs")
                bsdf = mi.load_dict({"type": "normalmap", "bsdf": material,
                                     "normalmap": normal_map_texture(asset.normal_map)})
            parts[key] = to_mitsuba_mesh(nv, f, normals=asset.normals, uv=asset.uv, name=key,
                                         bsdf=bsdf)
            self.asset_ids.append(key)
            self._masks_meshes.append((nv, f))
        self._scene = mi.load_dict(parts)
        for emitter in environments:
            emitter.set_scene(self._scene)  # bounds of the new scene, not of the bare rig
        self._params = mi.traverse(self._scene)
        self._rig_transforms = {}
        for key in rig_ids:
            name = f"{key}.to_world"
            if name in self._params.keys():
                self._rig_transforms[name] = _matrix(self._params[name])
        self._mask_scene = None
        self._static_key = None
        self._view_set = None  # (azimuth, pose) the sensor and rig were last set to

    def set_resolution(self, width, height):
        """Change the film size without reloading the scene."""
        w, h = int(width), int(height)
        if w < 1 or h < 1:
            raise RenderError(f"resolution must be positive; got {(width, height)!r}")
        with variant_scope(self.variant):
            self._params["sensor.film.size"] = [w, h]
            self._params.update()
        self.width, self.height = w, h

    def pose(self, azimuth=None, elevation=None):
        """The camera pose (:class:`~foldgen.render.preview.CameraPose`) for a view."""
        az = self.azimuth if azimuth is None else float(azimuth)
        el = self.elevation if elevation is None else float(elevation)
        pose = frame_camera(*self._bounds(), elevation=el, azimuth=az, fov=self.fov)
        if self.distance != 1.0:
            target = np.asarray(pose.target)
            origin = target + self.distance * (np.asarray(pose.origin) - target)
            pose = type(pose)(tuple(origin.tolist()), pose.target, pose.up, pose.fov,
                              pose.near_clip * self.distance, pose.far_clip * self.distance)
        return pose

    def _set_view(self, azimuth, elevation):
        import drjit as dr
        import mitsuba as mi

        az = self.azimuth if azimuth is None else float(azimuth)
        pose = self.pose(az, elevation)
        if self._view_set == (az, pose):
            # The view is set already (the AOV pass after its beauty render, the noise floor's
            # second seed): updating the four rig transforms again launched ~300 tiny kernels,
            # 0.025 CPU-s a render.
            return pose
        self._params["sensor.to_world"] = mi.ScalarTransform4f().look_at(
            origin=pose.origin, target=pose.target, up=pose.up)
        turn = _rot_z(az - RIG_AZIMUTH)
        for name, base in self._rig_transforms.items():
            matrix = mi.Matrix4f((turn @ base).tolist())
            # A rectangle emitter keeps its to_world as given and samples points with it, so a
            # literal matrix is baked into the render kernel: every new azimuth then compiled a
            # new kernel (0.25 s a frame, measured). Opaque entries keep one kernel for all views.
            if dr.is_jit_v(mi.Float):
                dr.make_opaque(matrix)
            self._params[name] = mi.Transform4f(matrix)
        self._params.update()
        self._view_set = (az, pose)
        return pose

    def view_key(self, azimuth=None, elevation=None, seed=0, **extra):
        """A digest of everything a render of this view depends on (str, sha256 hex).

        The rig and material files' bytes and parameters, the assets' arrays as the scene
        holds them (normalised), the film size and spp (as they are now), the ground, the
        background, the variant, the camera pose and the seed, and ``extra`` (e.g. the denoise
        settings). Two scenes give the same key only if they render the same image, so a render
        made for one may stand for the other (:mod:`foldgen.render.reuse`).
        """
        if self._static_key is None:
            h = hashlib.sha256()
            for path in (self.scene_path, self.material_path):
                h.update(str(Path(path).resolve()).encode())
                h.update(Path(path).read_bytes())
            # The ground height as Mitsuba holds it (float32, in the rig's transforms), not as
            # computed: the comparison's ground, the lowest point of all its meshes, is the
            # folded surface's less 2e-9 (the LOD's float32 rounding), the same float32.
            h.update(repr((sorted((k, format_param(k, v)) for k, v in self._scene_params.items()
                                  if k not in FOLDGEN_PARAMS and k != "ground_z"),
                           sorted((k, format_param(k, v))
                                  for k, v in self.overrides["material"].items()),
                           sorted((k, m.tolist()) for k, m in self._rig_transforms.items()),
                           float(np.float32(self.ground_z)), self.variant,
                           self.background.tolist(), self.centre.tolist(),
                           float(self.scale))).encode())
            for asset, (nv, f) in zip(self.assets, self._masks_meshes):
                h.update(asset.name.encode())
                for arr in (nv, f, asset.normals, asset.uv, asset.normal_map):
                    h.update(b"-" if arr is None else
                             repr((np.asarray(arr).dtype.str, np.shape(arr))).encode()
                             + np.ascontiguousarray(arr).tobytes())
            self._static_key = h.hexdigest()
        pose = self.pose(azimuth, elevation)
        az = self.azimuth if azimuth is None else float(azimuth)
        view = (self._static_key, self.width, self.height, self.spp, az, pose, int(seed),
                sorted(extra.items()))
        return hashlib.sha256(repr(view).encode()).hexdigest()

    def render_linear(self, azimuth=None, elevation=None, seed=0, integrator=None, spp=None):
        """(height, width, 4) float32: linear RGB (premultiplied) and alpha, or the channels of
        ``integrator`` (:mod:`foldgen.render.denoise`'s AOVs) at ``spp`` (default the scene's)."""
        import mitsuba as mi

        with variant_scope(self.variant):
            self._set_view(azimuth, elevation)
            image = mi.render(self._scene, spp=int(spp or self.spp), seed=int(seed), integrator=integrator)
            return np.array(image, dtype=np.float32)

    def render_srgb(self, azimuth=None, elevation=None, seed=0):
        """(height, width, 3) uint8 sRGB, composited over the background."""
        return composite_srgb(self.render_linear(azimuth, elevation, seed), self.background)

    def asset_mask(self, azimuth=None, elevation=None):
        """(height, width) bool: pixels whose centre ray hits an asset (rig props ignored).

        Cast with a vectorised variant (the scene's, or llvm/cuda when the scene renders in
        ``scalar_*``), from a perspective camera posed like the scene's (fov along the smaller
        side, as in the built-in templates); a per-pixel loop only when no vectorised variant
        loads.
        """
        pose = self.pose(azimuth, elevation)
        w, h = self.width, self.height
        variant = self.variant if not self.variant.startswith("scalar") else _vector_variant()
        with variant_scope(variant or self.variant):
            import drjit as dr
            import mitsuba as mi

            key = mi.variant()
            if self._mask_scene is None or self._mask_scene[0] != key:
                parts = {"type": "scene"}
                for k, (v, f) in enumerate(self._masks_meshes):
                    parts[f"m{k}"] = to_mitsuba_mesh(v, f, name=f"m{k}")
                self._mask_scene = (key, mi.load_dict(parts))
            scene = self._mask_scene[1]
            sensor = mi.load_dict({
                "type": "perspective", "fov": pose.fov, "fov_axis": "smaller",
                "near_clip": pose.near_clip, "far_clip": pose.far_clip,
                "to_world": mi.ScalarTransform4f().look_at(origin=pose.origin, target=pose.target,
                                                           up=pose.up),
                "film": {"type": "hdrfilm", "width": w, "height": h}})
            jj, ii = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
            px = ((ii.ravel() + 0.5) / w).astype(np.float32)
            py = ((jj.ravel() + 0.5) / h).astype(np.float32)
            if variant is None:  # scalar only: one ray at a time
                hit = np.zeros(w * h, dtype=bool)
                for k in range(w * h):
                    ray, _ = sensor.sample_ray(0.0, 0.0, mi.Point2f(px[k], py[k]), mi.Point2f(0.5, 0.5))
                    hit[k] = bool(scene.ray_intersect_preliminary(ray).is_valid())
                return hit.reshape(h, w)
            zero = dr.zeros(mi.Float, w * h)
            ray, _ = sensor.sample_ray(zero, zero, mi.Point2f(px, py), mi.Point2f(0.5, 0.5))
            hit = scene.ray_intersect_preliminary(ray).is_valid()
            return np.array(hit, dtype=bool).reshape(h, w)


def rig_shapes(rig, path):
    """The template's shapes in a fixed order: the reverse of the file's, shapes without an id
    after those with one.

    Mitsuba's XML loader lists a scene's shapes in an order that changes from one process to
    the next (measured on the studio: 10 loads in 12 gave ground, rim, fill, key, two gave
    another order, with ``parallel=False`` too), and that order becomes the new scene's shape
    and emitter tables: the render kernels changed (a warm demo rebuilt its comparison panels'
    kernels, 2 s each, 14 s in one run) and so did every pixel's sampling noise, which moved
    the comparison's image differences between runs of the same inputs. The reverse file order
    is the loader's usual one, so renders keep the noise most earlier runs had.
    """
    root = ET.parse(Path(path)).getroot()
    order = [el.get("id") for el in root if el.tag == "shape" and el.get("id")]
    rank = {name: len(order) - k for k, name in enumerate(order)}
    shapes = list(rig.shapes())
    return sorted(shapes, key=lambda s: (rank.get(s.id(), len(order) + 1), shapes.index(s)))


def _vector_variant():
    """A loadable vectorised variant for ray casting, or None."""
    from foldgen.mitsuba.cast import VECTOR_PREFIXES
    from foldgen.mitsuba.variants import available_variants
    from foldgen.settings.render import MITSUBA_VARIANTS

    for name in MITSUBA_VARIANTS:
        if name.startswith(VECTOR_PREFIXES) and name in available_variants():
            try:
                with variant_scope(name):
                    return name
            except RenderError:
                continue
    return None


def _matrix(transform):
    m = np.array(transform.matrix, dtype=np.float64)
    return m.reshape(4, 4)


def _parse_rgb(name, value):
    if isinstance(value, str):
        parts = [p for p in value.replace(",", " ").split() if p]
    else:
        parts = list(np.atleast_1d(value))
    try:
        rgb = np.array([float(p) for p in parts], dtype=np.float64)
    except (TypeError, ValueError):
        raise RenderError(f"{name} must be three sRGB values in [0, 1]; got {value!r}") from None
    if rgb.shape == (1,):
        rgb = np.repeat(rgb, 3)
    if rgb.shape != (3,) or not np.all((rgb >= 0) & (rgb <= 1)):
        raise RenderError(f"{name} must be three sRGB values in [0, 1]; got {value!r}")
    return rgb


def normal_map_texture(normal_map):
    """Mitsuba bitmap dict for a normal map of unit vectors (H, W, 3), row 0 at v = 0.

    Mitsuba's bitmap puts v = 0 at its data's first row, which is the bake's array order, so no
    flip; values are stored as ``(n + 1) / 2``, raw (no sRGB decoding), as ``normalmap`` expects.
    """
    import mitsuba as mi

    nm = np.asarray(normal_map, dtype=np.float32)
    if nm.ndim != 3 or nm.shape[2] != 3:
        raise RenderError(f"normal map must have shape (H, W, 3); got {nm.shape}")
    encoded = np.ascontiguousarray(0.5 * (nm + 1.0), dtype=np.float32)
    return {"type": "bitmap", "data": mi.TensorXf(encoded), "raw": True,
            "filter_type": "bilinear", "wrap_mode": "clamp"}
