"""Quick studio previews of a surface: auto-framed camera, grazing key light, clay or colours.

The look: a two-sided diffuse material (grey clay, or the mesh's per-vertex colours), one
directional key light low over the surface from the camera's side — grazing light is what makes
folds read, each ridge lit on one flank and shadowed on the other — plus a dim constant
environment so shadowed flanks keep some shape (the path tracer turns it into ambient
occlusion). Emitters are hidden from the camera, so the film's alpha is the asset's coverage
and the background colour is composited afterwards, in linear light.

:class:`PreviewScene` holds a loaded scene and re-renders it from other viewpoints by moving the
sensor (and the camera-relative key light) through ``mi.traverse`` — what a turntable needs;
:func:`render_preview` is the one-shot form. Coordinates: z is up; ``azimuth`` is measured in
the xy-plane from +x towards +y, ``elevation`` from the xy-plane towards +z, both in degrees.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from foldgen.errors import MeshError, RenderError
from foldgen.io.arrays import check_mesh as check_mesh_arrays
from foldgen.mitsuba.mesh import VERTEX_COLOR_ATTRIBUTE, to_mitsuba_mesh
from foldgen.mitsuba.variants import variant_scope
from foldgen.render.colormap import DIVERGING_NAMES, colormap, srgb_to_linear
from foldgen.render.composite import check_color as _check_color
from foldgen.render.composite import composite_srgb  # re-export: moved to break a cycle with denoise
from foldgen.render.denoise import render_denoised
from foldgen.render.pngs import atomic_save_png, contact_sheet  # re-export: moved in #15

#: The film's pixel filter. Box: each sample lands in its own pixel, so pixels are independent
#: and the accumulation is deterministic. The Gaussian used before (radius 2 px) splats every
#: sample into 16 pixels through atomic adds whose order changes from run to run (two renders
#: of the same scene and seed differed in a few pixels by 1/255), cost 1.52 + 0.38 CPU-s
#: (beauty + AOV pass, folded tarp, 512², 16 spp) against 0.92 + 0.08, and left its
#: pixel-to-pixel correlated noise in the denoised image as grain OIDN keeps (it expects
#: independent pixel noise): denoised RMS against a 256-spp render of the same filter 0.0072
#: against 0.0068, and visibly grainy (docs/lookdev.md, "Previews").
PIXEL_FILTER = "box"
CLAY_COLOR = (0.72, 0.72, 0.70)  # sRGB; a warm light grey that keeps highlights off the clip
#: The bounds of a unit-framed asset (bounding sphere of radius 1 about the origin) as a box.
UNIT_BOUNDS = (np.full(3, -1.0 / math.sqrt(3.0)), np.full(3, 1.0 / math.sqrt(3.0)))


@dataclass(frozen=True)
class Lighting:
    """Studio light rig; directions are relative to the camera so every view reads the same.

    ``key_azimuth`` is degrees from the camera direction around the up axis (positive: to the
    camera's left), ``key_elevation`` degrees above the horizontal plane (low = grazing).
    ``key_irradiance`` and ``ambient`` are linear RGB intensities (``ambient`` is the constant
    environment's radiance).
    """

    key_azimuth: float = 80.0
    key_elevation: float = 20.0
    key_irradiance: float = 3.4
    ambient: float = 0.35
    max_depth: int = 3


# Colour-mapped fields need their hues to stay readable, so less grazing contrast: the key
# comes from higher and nearer the camera and the ambient is stronger.
FIELD_LIGHTING = Lighting(key_azimuth=40.0, key_elevation=45.0, key_irradiance=2.2, ambient=0.6)


@dataclass(frozen=True)
class CameraPose:
    """A perspective camera looking at ``target``; ``distance`` and clip planes in metres."""

    origin: tuple
    target: tuple
    up: tuple
    fov: float
    near_clip: float
    far_clip: float


def _direction(elevation, azimuth):
    el, az = math.radians(elevation), math.radians(azimuth)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def _up_for(view_dir):
    # The z axis is up unless we look (almost) straight along it.
    return (0.0, 0.0, 1.0) if abs(view_dir[2]) < 0.999 else (0.0, 1.0, 0.0)


def frame_camera(bbox_min, bbox_max, *, elevation=30.0, azimuth=-60.0, fov=35.0):
    """Pose a camera at the bounding box centre's sphere so the bounding sphere fills the view.

    Parameters
    ----------
    bbox_min, bbox_max : (3,) float
        Axis-aligned bounds of the asset.
    elevation, azimuth : float
        Degrees; see the module docstring.
    fov : float
        Full field of view in degrees along the image's smaller side.

    Returns
    -------
    CameraPose
        At distance ``r / sin(fov / 2)`` from the centre, ``r`` the bounding sphere's radius, so
        the sphere is tangent to the frame's shorter edges.
    """
    lo = np.asarray(bbox_min, dtype=np.float64)
    hi = np.asarray(bbox_max, dtype=np.float64)
    radius = 0.5 * float(np.linalg.norm(hi - lo))
    if not radius > 0.0:
        raise MeshError(f"cannot frame a mesh of zero extent (bounds {lo.tolist()} .. {hi.tolist()})")
    if not 0.0 < fov < 180.0:
        raise RenderError(f"fov must be in (0, 180) degrees; got {fov}")
    centre = 0.5 * (lo + hi)
    view = _direction(elevation, azimuth)
    distance = radius / math.sin(math.radians(0.5 * fov))
    origin = centre + distance * view
    return CameraPose(
        origin=tuple(origin.tolist()),
        target=tuple(centre.tolist()),
        up=_up_for(view),
        fov=float(fov),
        near_clip=0.5 * (distance - radius),
        far_clip=2.0 * (distance + radius),
    )


def _key_direction(elevation, azimuth, lighting):
    """Unit direction the key light travels (from the light towards the scene)."""
    towards_light = _direction(lighting.key_elevation, azimuth + lighting.key_azimuth)
    return -towards_light


def _sampler_for(spp):
    # Low-discrepancy samples halve the pixel noise of the ambient occlusion at 16 spp
    # (measured rms 0.018 vs 0.035 for independent), but Mitsuba rounds ldsampler up to powers
    # of four (at least 4) and stratified to squares; keep the asked count exact otherwise.
    root = math.isqrt(spp)
    if root * root == spp:
        return "ldsampler" if spp >= 4 and spp & (spp - 1) == 0 else "stratified"
    return "independent"


def _check_resolution(resolution, spp):
    try:
        width, height = (int(r) for r in resolution)
    except (TypeError, ValueError):
        raise RenderError(f"resolution must be (width, height); got {resolution!r}") from None
    if width < 1 or height < 1:
        raise RenderError(f"resolution must be positive; got {resolution!r}")
    if int(spp) < 1:
        raise RenderError(f"spp must be at least 1; got {spp!r}")
    return width, height


class PreviewScene:
    """A loaded preview scene that renders the asset from any (elevation, azimuth).

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    vertex_color : (n, 3) float, optional
        sRGB display colours in [0, 1] (what :func:`~foldgen.render.colormap.colormap`
        returns); converted to linear reflectance. Default: grey clay.
    resolution : (width, height)
    spp : int
        Samples per pixel.
    fov : float
        Degrees along the image's smaller side.
    variant : str, optional
        Mitsuba variant; default :func:`~foldgen.render.variants.choose_variant`.
    background : (3,) float
        sRGB colour behind the asset.
    lighting : Lighting
    """

    def __init__(self, vertices, faces, *, vertex_color=None, resolution=(512, 512), spp=16,
                 fov=35.0, variant=None, background=(1.0, 1.0, 1.0), lighting=Lighting()):
        self.vertices, self.faces = check_mesh_arrays(vertices, faces)
        self.width, self.height = _check_resolution(resolution, spp)
        self.spp = int(spp)
        self.fov = float(fov)
        self.background = _check_color("background", background)
        self.lighting = lighting
        self.bbox_min = self.vertices.min(axis=0)
        self.bbox_max = self.vertices.max(axis=0)
        frame_camera(self.bbox_min, self.bbox_max, fov=self.fov)  # fail early on bad extent/fov
        # The scene is built in a unit frame (bounding box centred on the origin, bounding
        # sphere radius 1), as the look-dev scenes are: Mitsuba compiles the scene's placement
        # (its bounding sphere, which the environment and the directional key sample with, and
        # the camera's clip planes) into the render kernel as constants, so a surface framed in
        # its own units built new kernels (0.5-0.7 s each, measured) whenever it moved by 1 cm
        # or changed size. The picture is the same up to rounding: camera, lights and asset
        # move and scale together.
        self.centre = 0.5 * (self.bbox_min + self.bbox_max)
        self.scale = 1.0 / (0.5 * float(np.linalg.norm(self.bbox_max - self.bbox_min)))
        if vertex_color is not None:
            vc = np.asarray(vertex_color, dtype=np.float64)
            if vc.shape != (len(self.vertices), 3) or not np.all(np.isfinite(vc)):
                raise MeshError(
                    f"vertex_color must be finite with shape ({len(self.vertices)}, 3); "
                    f"got shape {vc.shape}"
                )
            self.vertex_albedo = srgb_to_linear(vc)
        else:
            self.vertex_albedo = None
        with variant_scope(variant) as name:
            self.variant = name
            self._scene = self._build_scene()
            self._params = None

    def _build_scene(self):
        import mitsuba as mi

        if self.vertex_albedo is not None:
            reflectance = {"type": "mesh_attribute", "name": VERTEX_COLOR_ATTRIBUTE}
        else:
            reflectance = {"type": "rgb", "value": srgb_to_linear(CLAY_COLOR).tolist()}
        bsdf = mi.load_dict({"type": "twosided",
                             "material": {"type": "diffuse", "reflectance": reflectance}})
        unit = (self.vertices - self.centre) * self.scale
        mesh = to_mitsuba_mesh(unit, self.faces, vertex_color=self.vertex_albedo,
                               name="asset", bsdf=bsdf)
        pose = frame_camera(*UNIT_BOUNDS, fov=self.fov)
        light = self.lighting
        return mi.load_dict({
            "type": "scene",
            "integrator": {"type": "path", "max_depth": int(light.max_depth),
                           "hide_emitters": True},
            "sensor": {
                "type": "perspective",
                "fov": pose.fov,
                "fov_axis": "smaller",
                "near_clip": pose.near_clip,
                "far_clip": pose.far_clip,
                "to_world": mi.ScalarTransform4f().look_at(
                    origin=pose.origin, target=pose.target, up=pose.up),
                "film": {"type": "hdrfilm", "width": self.width, "height": self.height,
                         "pixel_format": "rgba", "rfilter": {"type": PIXEL_FILTER}},
                "sampler": {"type": _sampler_for(self.spp), "sample_count": self.spp},
            },
            "environment": {"type": "constant",
                            "radiance": {"type": "rgb", "value": float(light.ambient)}},
            "key": {"type": "directional",
                    "direction": _key_direction(30.0, -60.0, light).tolist(),
                    "irradiance": {"type": "rgb", "value": float(light.key_irradiance)}},
            "asset": mesh,
        })

    def _pose(self, elevation, azimuth):
        import mitsuba as mi

        if self._params is None:
            self._params = mi.traverse(self._scene)
        pose = frame_camera(*UNIT_BOUNDS, elevation=elevation, azimuth=azimuth, fov=self.fov)
        key = _key_direction(elevation, azimuth, self.lighting)
        self._params["sensor.to_world"] = mi.ScalarTransform4f().look_at(
            origin=pose.origin, target=pose.target, up=pose.up)
        # look_at maps local +z onto (target - origin): the direction the key light travels.
        self._params["key.to_world"] = mi.ScalarTransform4f().look_at(
            origin=[0.0, 0.0, 0.0], target=key.tolist(), up=list(_up_for(key)))
        self._params.update()

    def render_linear(self, *, elevation=30.0, azimuth=-60.0, seed=0, integrator=None, spp=None):
        """Render one view; returns (height, width, 4) float32: linear RGB and coverage alpha,
        or the channels of ``integrator`` (:mod:`foldgen.render.denoise`'s AOVs) at ``spp``."""
        import mitsuba as mi

        with variant_scope(self.variant):
            self._pose(elevation, azimuth)
            image = mi.render(self._scene, spp=int(spp or self.spp), seed=int(seed),
                              integrator=integrator)
            return np.array(image, dtype=np.float32)

    def render_srgb(self, *, elevation=30.0, azimuth=-60.0, seed=0):
        """Render one view composited over the background; (height, width, 3) uint8 sRGB."""
        rgba = self.render_linear(elevation=elevation, azimuth=azimuth, seed=seed)
        return composite_srgb(rgba, self.background)

    def render_png(self, out_png, *, elevation=30.0, azimuth=-60.0, seed=0, denoise=False):
        """Render one view to an 8-bit sRGB PNG (written atomically); returns a summary dict
        with the denoiser's record (:func:`foldgen.render.denoise.render_denoised`)."""
        start = time.perf_counter()
        pixels, record = render_denoised(self, elevation=elevation, azimuth=azimuth, seed=seed,
                                         denoise=denoise)
        path = atomic_save_png(pixels, out_png)
        return {"variant": self.variant, "seconds": time.perf_counter() - start,
                "path": str(path), **record}


def render_preview(vertices, faces, out_png, *, vertex_color=None, resolution=(512, 512), spp=16,
                   elevation=30.0, azimuth=-60.0, fov=35.0, variant=None,
                   background=(1.0, 1.0, 1.0), lighting=Lighting(), seed=0, denoise=False):
    """Render a studio preview of a mesh to an 8-bit sRGB PNG.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    out_png : str or Path
        Written through a temporary file in the same folder, renamed into place.
    vertex_color : (n, 3) float, optional
        sRGB colours in [0, 1]; default grey clay.
    resolution : (width, height)
    spp : int
    elevation, azimuth : float
        Camera direction from the bounding-box centre, degrees (z up).
    fov : float
        Degrees along the smaller image side; the bounding sphere fits it.
    variant : str, optional
        Mitsuba variant; default the first of cuda_ad_rgb, llvm_ad_rgb, scalar_rgb that loads.
        The previously active variant is restored afterwards.
    background : (3,) float
        sRGB.
    lighting : Lighting
    seed : int
    denoise : bool
        Denoise with Open Image Denoise (:mod:`foldgen.render.denoise`; the plain render, with a
        warning, when it cannot load).

    Returns
    -------
    dict
        ``variant`` (str), ``seconds`` (scene build + render + write), ``path`` (str),
        ``denoised`` (bool), ``spp`` (and the denoiser's record, see
        :func:`~foldgen.render.denoise.render_denoised`).
    """
    start = time.perf_counter()
    scene = PreviewScene(vertices, faces, vertex_color=vertex_color, resolution=resolution,
                         spp=spp, fov=fov, variant=variant, background=background,
                         lighting=lighting)
    info = scene.render_png(out_png, elevation=elevation, azimuth=azimuth, seed=seed,
                            denoise=denoise)
    info["seconds"] = time.perf_counter() - start
    return info


def render_field_preview(vertices, faces, values, out_png, *, vmin=None, vmax=None,
                         cmap="viridis", center=None, **kw):
    """Preview with a per-vertex scalar colour-mapped over the surface.

    Parameters
    ----------
    values : (n,) float
        E.g. the expansion factor per vertex.
    vmin, vmax : float, optional
        Colour range (default the data range).
    cmap : str
        A map name from :mod:`foldgen.render.colormap`; with ``"diverging"`` the scale is
        symmetric about ``center`` (default 0).
    **kw
        Passed to :func:`render_preview` (``lighting`` defaults to :data:`FIELD_LIGHTING`).

    Returns
    -------
    dict
        :func:`render_preview`'s, plus ``vmin`` and ``vmax`` used.
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    n = len(np.asarray(vertices))
    if v.shape != (n,):
        raise MeshError(f"values must have one entry per vertex ({n}); got shape {np.shape(values)}")
    finite = v[np.isfinite(v)]
    if cmap in DIVERGING_NAMES:
        c = 0.0 if center is None else float(center)
        if vmin is None and vmax is None:
            limit = float(np.abs(finite - c).max()) if finite.size else 0.0
        else:
            limit = max(abs(float(x) - c) for x in (vmin, vmax) if x is not None)
        lo, hi = c - limit, c + limit
    else:
        lo = float(vmin) if vmin is not None else (float(finite.min()) if finite.size else 0.0)
        hi = float(vmax) if vmax is not None else (float(finite.max()) if finite.size else 1.0)
    colors = colormap(v, vmin=lo, vmax=hi, name=cmap)
    kw.setdefault("lighting", FIELD_LIGHTING)
    info = render_preview(vertices, faces, out_png, vertex_color=colors, **kw)
    info.update(vmin=float(lo), vmax=float(hi))
    return info


def render_height_preview(vertices, faces, out_png, *, axis=2, cmap="viridis", **kw):
    """Preview coloured by the coordinate along ``axis`` (0, 1 or 2; default z, the height)."""
    if axis not in (0, 1, 2):
        raise RenderError(f"axis must be 0, 1 or 2; got {axis!r}")
    height = np.asarray(vertices, dtype=np.float64)[:, axis]
    return render_field_preview(vertices, faces, height, out_png, cmap=cmap, **kw)
