"""Comparison sheet: base | folded high-res | LOD + normal map | LOD displaced, one camera.

All panels share one normalisation (the folded surface's bounds), one ground height, the
same scene, material, camera and seed, so differences between panels are the geometry's and
the maps' alone. The LOD's MikkTSpace normal map is re-expressed in Mitsuba's frame
(:mod:`foldgen.render.normalmap`); the displaced panel tessellates the LOD and moves each new
vertex along its interpolated normal by the displacement map (Mitsuba has no displacement
shader).

The image-difference figures compare renders "at a distance": the panels' camera with the
film ``distance`` times smaller in each direction, which is how the asset looks from
``distance`` times further away through the same lens and sensor (up to the slight change of
perspective), as in a game or a wide shot. They need many samples per pixel, since at a few
tens of samples the sampling noise of the studio lights is as large as the differences being
measured: either renders of their own at ``difference_spp`` (the function's default, 256), or
(``difference_spp=0``, what the pipeline does by default) the panels' own plain renders
averaged over ``distance`` x ``distance`` pixels, which with the studio's box pixel filter is
the same film with ``distance²`` times the panels' samples per pixel, at no render cost. The figure is the RMS difference
of sRGB values in [0, 1] over the pixels that either render's asset covers, between the
high-res surface and, in turn, the LOD with its normal map, the bare LOD (no map) and the
displaced LOD; ``noise_floor`` is the same figure between two renders of the high-res surface
that differ only in their sampler seed.

With ``denoise`` the panels (for looking at) are denoised (:mod:`foldgen.render.denoise`), the
difference renders never are: the denoiser is a non-linear filter guided by each render's own
normals and albedo, so it would smooth the high-res folds and the normal map's differently and
take the sampling noise out of the noise floor while leaving its own bias in the differences;
the figures would measure the filter. At ``difference_spp`` the plain renders need none.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from foldgen.errors import MeshError, RenderError
from foldgen.io.arrays import check_mesh as check_mesh_arrays
from foldgen.render import reuse
from foldgen.render.denoise import finish_view, finishing_pool, render_passes
from foldgen.render.normalmap import load_normal_map, mikk_to_mitsuba
from foldgen.render.preview import atomic_save_png, composite_srgb, contact_sheet
from foldgen.render.scenes import Asset, LookdevScene
from foldgen.surface.topology import vertex_normals

PANEL_LABELS = ("base surface", "folded high-res", "LOD + normal map", "LOD displaced (tessellated)")
PANEL_KEYS = ("base", "folded", "lod_normal_map", "lod_displaced")
#: The renders the image differences are measured on (the bare LOD has no panel).
FAR_KEYS = ("folded", "lod_normal_map", "lod_bare", "lod_displaced")
LOD_KEYS = ("vertices", "faces", "uv", "tangents")


def welded_normals(vertices, faces):
    """Vertex normals of a mesh split at UV seams, computed as if welded by position.

    A split LOD has several vertices per position; their normals must agree or seams show.
    Returns (k, 3) float64 unit normals (per split vertex).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    _, first, inverse = np.unique(v, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    welded = vertex_normals(v[first], inverse[f])
    return welded[inverse]


def barycentric_grid(level):
    """Barycentric points and sub-triangles splitting a triangle into ``level²`` ones.

    Returns
    -------
    bary : ((L+1)(L+2)/2, 3) float64
    tris : (L², 3) int64
        Counter-clockwise like the parent triangle.
    """
    L = int(level)
    index = {}
    pts = []
    for i in range(L + 1):
        for j in range(L + 1 - i):
            index[i, j] = len(pts)
            pts.append(((L - i - j) / L, i / L, j / L))
    tris = []
    for i in range(L):
        for j in range(L - i):
            tris.append((index[i, j], index[i + 1, j], index[i, j + 1]))
            if i + j <= L - 2:
                tris.append((index[i + 1, j], index[i + 1, j + 1], index[i, j + 1]))
    return np.array(pts, dtype=np.float64), np.array(tris, dtype=np.int64)


def displaced_lod(vertices, faces, uv, normals, displacement, level):
    """Tessellate a LOD ``level²``-fold and move each new vertex along its normal.

    Parameters
    ----------
    vertices : (k, 3) float
    faces : (l, 3) int
    uv : (k, 2) float
    normals : (k, 3) float
        Unit vertex normals, equal at coincident (seam) vertices.
    displacement : callable
        ``displacement(uv (p, 2)) -> (p,)`` signed distances, metres.
    level : int
        Subdivisions per edge.

    Returns
    -------
    vertices : (q, 3) float64, faces : (l level², 3) int32
        Welded by position, so seams do not crack where the two sides' displacements differ
        (each position gets their mean).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    bary, tris = barycentric_grid(max(1, int(level)))
    corners = f[:, None, :]  # (l, 1, 3)
    pos = np.einsum("pk,lkj->lpj", bary, v[f]).reshape(-1, 3)
    nrm = np.einsum("pk,lkj->lpj", bary, np.asarray(normals, float)[f]).reshape(-1, 3)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    tex = np.einsum("pk,lkj->lpj", bary, np.asarray(uv, float)[f]).reshape(-1, 2)
    del corners
    d = np.asarray(displacement(tex), dtype=np.float64).reshape(-1)
    moved = pos + d[:, None] * nrm
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) or 1.0
    key = np.round(pos / (1e-7 * diag)).astype(np.int64)
    _, inverse = np.unique(key, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    count = np.bincount(inverse)
    out = np.stack([np.bincount(inverse, weights=moved[:, a]) for a in range(3)], axis=1)
    out /= count[:, None]
    n_sub = len(bary)
    new_faces = (np.arange(len(f))[:, None, None] * n_sub + tris[None]).reshape(-1, 3)
    return out, inverse[new_faces].astype(np.int32)


def image_difference(a, b, mask):
    """RMS and mean absolute difference of two sRGB images (uint8) over ``mask``, in [0, 1]."""
    x = np.asarray(a, dtype=np.float64) / 255.0
    y = np.asarray(b, dtype=np.float64) / 255.0
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        raise RenderError("image difference over an empty mask: neither render shows the asset")
    d = (x - y)[m]
    return {"rms": float(np.sqrt(np.mean(d ** 2))), "mean_abs": float(np.mean(np.abs(d))),
            "pixels": int(m.sum())}


def _lod_arrays(lod):
    missing = [k for k in LOD_KEYS if k not in lod]
    if missing:
        raise RenderError(f"lod needs keys {', '.join(LOD_KEYS)} plus a normal map "
                          f"(normal_map_path or normal_map); missing {', '.join(missing)}")
    v, f = check_mesh_arrays(lod["vertices"], lod["faces"])
    uv = np.asarray(lod["uv"], dtype=np.float64)
    tan = np.asarray(lod["tangents"], dtype=np.float64)
    if uv.shape != (len(v), 2) or tan.shape != (len(v), 4):
        raise MeshError(f"lod uv must be ({len(v)}, 2) and tangents ({len(v)}, 4); got "
                        f"{uv.shape} and {tan.shape}")
    normals = lod.get("normals")
    normals = welded_normals(v, f) if normals is None else np.asarray(normals, dtype=np.float64)
    return v, f, uv, tan, normals


def _normal_map(lod):
    if lod.get("normal_map") is not None:
        return np.asarray(lod["normal_map"], dtype=np.float64)
    path = lod.get("normal_map_path")
    if path is None:
        raise RenderError("lod needs normal_map_path (EXR or PNG) or a normal_map array")
    return load_normal_map(path)


def _displacement(lod):
    """A callable uv -> displacement (metres), or None when the LOD has no displacement map."""
    from foldgen.errors import FieldError
    from foldgen.textures import load_texture, sample_texture, texture_from_array

    if lod.get("displacement") is not None:
        tex = texture_from_array(np.asarray(lod["displacement"], float), top_row_first=False)
    elif lod.get("displacement_map_path") is not None:
        try:
            tex = load_texture(lod["displacement_map_path"])
        except FieldError as exc:
            raise RenderError(f"displacement map: {exc}") from None
    else:
        return None
    return lambda uv: sample_texture(tex, uv, channel="r", wrap="clamp")


def _panel_factor(width, height, distance, difference_spp):
    """The integer ``f`` by which the panels are averaged into the difference images, or 0
    where the differences need renders of their own (``difference_spp`` given, or a
    ``distance`` that is not an integer dividing both film sides)."""
    if difference_spp:
        return 0
    f = int(round(float(distance)))
    if f < 1 or abs(f - float(distance)) > 1e-9 or width % f or height % f:
        raise RenderError(f"the difference images are the panels averaged over distance x "
                          f"distance pixels, so distance must be an integer dividing the panel "
                          f"size {width}x{height}; got distance {distance!r} (or pass "
                          f"difference_spp for renders of their own)")
    return f


def _downsampled_srgb(rgba, factor, background):
    """(h, w, 4) linear premultiplied render → (h/f, w/f, 3) uint8 sRGB: the mean of each
    f x f block (what a box-filtered film f times smaller records), over ``background``."""
    h, w = rgba.shape[0] // factor, rgba.shape[1] // factor
    block = np.asarray(rgba, np.float64)[:h * factor, :w * factor]
    mean = block.reshape(h, factor, w, factor, -1).mean(axis=(1, 3))
    return composite_srgb(mean, background)


def _far_images(scene, rgba, factor, far_size, far_spp, seed, *, second=False):
    """A scene's image at a distance, its asset mask there, and (``second``) the same image
    with the next sampler seed (the noise floor's), or None.

    ``factor``: the images are ``rgba`` (the panel's plain render; rendered here when None)
    averaged over factor x factor pixels, the second one from a panel-size render; 0: renders
    of their own at ``far_size`` and ``far_spp``. Leaves the scene's film at ``far_size``.
    Returns ((h, w, 3) uint8, (h, w) bool, (h, w, 3) uint8 or None)."""
    other = None
    if factor:
        if rgba is None:
            rgba = scene.render_linear(seed=seed)
        image = _downsampled_srgb(rgba, factor, scene.background)
        if second:
            other = _downsampled_srgb(scene.render_linear(seed=seed + 1), factor,
                                      scene.background)
        scene.set_resolution(*far_size)  # the mask: the far film's centre rays
    else:
        scene.set_resolution(*far_size)
        scene.spp = far_spp
        image = scene.render_srgb(seed=seed)
        if second:
            other = scene.render_srgb(seed=seed + 1)
    return image, scene.asset_mask(), other


def render_comparison(base, folded, lod, out_png, *, resolution=(384, 384), spp=32,
                      scene="studio", material="cloth", elevation=25.0, fov=35.0, variant=None,
                      overrides=None, tessellation=None, distance=3.0, difference_spp=256,
                      seed=0, panels_dir=None, denoise=False):
    """Render the four-panel comparison sheet and the image-difference figures.

    Parameters
    ----------
    base, folded : ((n, 3) float, (m, 3) int)
        The unfolded base surface and the folded high-res surface.
    lod : dict
        ``vertices (k,3)``, ``faces (l,3)``, ``uv (k,2)`` (OpenGL), ``tangents (k,4)``
        (MikkTSpace) of the split LOD the maps were baked for; ``normal_map_path`` (EXR/PNG) or
        ``normal_map`` (H,W,3 array, row 0 at v = 0); ``displacement_map_path`` or
        ``displacement`` (H,W array); optional ``normals (k,3)`` (default: welded normals).
    out_png : str or Path
        The sheet.
    resolution, spp, scene, material, elevation, fov, variant, overrides
        As for :func:`~foldgen.render.turntable.render_turntable`.
    tessellation : int, optional
        Subdivisions per LOD edge for the displaced panel (default: enough to match the
        high-res face count, at most 16).
    distance : float
        The difference images' film is ``resolution / distance``.
    difference_spp : int or None
        Samples per pixel of separate difference renders; 0 or None: no separate renders,
        the difference images are the panels' own plain (not denoised) renders averaged over
        ``distance`` x ``distance`` pixels (``distance`` must then be an integer dividing
        both film sides), i.e. ``spp * distance²`` samples per difference pixel, for one
        extra render (the bare LOD) and the noise floor's second seed. With a box pixel
        filter (the studio's) the average is exactly what a film ``distance`` times smaller
        records; with the clay and backlit scenes' Gaussian it is a little sharper than such
        a film (every image of the figures is made alike, so they compare like with like).
    seed : int
    panels_dir : str or Path, optional
        Where the single panels go (default ``<out_png stem>_panels/`` beside the sheet).
    denoise : bool
        Denoise the panels (not the difference renders; see the module docstring).

    Returns
    -------
    dict
        ``path`` (sheet), ``panels`` (list of str), ``labels``, ``variant``, ``seconds``,
        ``tessellation``, ``difference``: ``{"distance": d, "spp": s (samples per pixel of
        the difference images), "source": "panels" or "renders", "metric": ...,
        "lod_normal_map": {rms, mean_abs, pixels}, "lod_bare": {...}, "lod_displaced": {...} or
        None, "noise_floor": {...}}``; ``noise_floor`` compares two renders of the high-res
        surface that differ only in their sampler seed (the smallest difference to expect);
        ``denoised`` (the panels; bool) and ``denoise`` (the first panel's record of
        :func:`~foldgen.render.denoise.render_denoised`).
    """
    start = time.perf_counter()
    bv, bf = check_mesh_arrays(*base)
    hv, hf = check_mesh_arrays(*folded)
    lv, lf, luv, ltan, lnrm = _lod_arrays(lod)
    mikk = _normal_map(lod)
    if mikk.ndim != 3 or mikk.shape[2] != 3:
        raise RenderError(f"normal map must have shape (H, W, 3); got {mikk.shape}")
    disp = _displacement(lod)
    if tessellation is None:
        tessellation = int(np.clip(math.ceil(math.sqrt(len(hf) / max(len(lf), 1))), 1, 16))
    level = int(tessellation)
    if level < 1:
        raise RenderError(f"tessellation must be at least 1; got {tessellation!r}")
    assets = {
        "base": Asset(bv, bf),
        "folded": Asset(hv, hf),
        "lod_normal_map": None,  # once its re-expressed normal map is ready
        "lod_bare": Asset(lv, lf, normals=lnrm),
    }
    if disp is not None:
        dv, df = displaced_lod(lv, lf, luv, lnrm, disp, level)
        assets["lod_displaced"] = Asset(dv, df)
    bounds = (hv.min(axis=0), hv.max(axis=0))
    ground = min(float(v[:, 2].min()) for v in (bv, hv, lv, *(
        [assets["lod_displaced"].vertices] if disp is not None else [])))
    common = dict(scene=scene, material=material, resolution=resolution, spp=spp,
                  elevation=elevation, fov=fov, variant=variant, overrides=overrides,
                  frame_bounds=bounds, ground_z=ground)
    out = Path(out_png)
    folder = Path(panels_dir) if panels_dir is not None else out.parent / f"{out.stem}_panels"
    if not float(distance) >= 1.0:
        raise RenderError(f"distance must be at least 1 (a film that many times smaller); "
                          f"got {distance!r}")
    try:
        width, height = (int(n) for n in resolution)
    except (TypeError, ValueError):
        raise RenderError(f"resolution must be (width, height); got {resolution!r}") from None
    factor = _panel_factor(width, height, distance, difference_spp)
    far_size = [max(8, int(round(n / float(distance)))) for n in (width, height)]
    far_spp = int(spp) * factor * factor if factor else int(difference_spp)
    panel_labels = dict(zip(PANEL_KEYS, PANEL_LABELS))
    jobs, labels, far, variant_used = [], [], {}, None

    def finish_panel(key, view):
        # In the worker: OIDN, the sRGB encoding and the PNG, while the next panel renders.
        pixels, record, _ = view if isinstance(view, tuple) else finish_view(view)
        return record, str(atomic_save_png(pixels, folder / f"{key}.png"))

    # One worker thread: first the normal map's re-expression (numpy, 0.4 s on the demo's
    # 1024² map), which only the third panel needs, then each panel's denoising and PNG, so
    # that this thread keeps Mitsuba busy (render_turntable's reasoning).
    with finishing_pool("compare") as pool:
        normal_map = pool.submit(mikk_to_mitsuba, mikk, lv, lf, luv, lnrm, ltan)
        # One scene at a time, each dropped before the next is built: with all five alive the
        # render kernels took 310 more operations in some processes and not in others (each
        # such kernel a new 2-s LLVM build for a warm run).
        for key in (*PANEL_KEYS, "lod_bare"):
            if key not in assets:
                continue
            asset = assets[key] or Asset(lv, lf, normals=lnrm, uv=luv,
                                         normal_map=normal_map.result())
            sc = LookdevScene([asset], **common)
            variant_used = variant_used or sc.variant
            rgba = None
            if key in panel_labels:
                # The folded panel is the turntable's frame 0 when the recipe's film, spp and
                # ground are the sheet's (the demo): reuse.lookup finds it by the scene's digest.
                view = reuse.lookup(sc, seed=seed, denoise=denoise) or render_passes(
                    sc, seed=seed, denoise=denoise)
                rgba = view[2] if isinstance(view, tuple) else view["rgba"]
                jobs.append(pool.submit(finish_panel, key, view))
                labels.append(panel_labels[key])
            if key in FAR_KEYS:
                far[key] = _far_images(sc, rgba, factor, far_size, far_spp, seed,
                                       second=key == "folded")
                atomic_save_png(far[key][0], folder / f"far_{key}.png")
            del sc
        records, panel_paths = (list(x) for x in zip(*(job.result() for job in jobs)))
    sheet = contact_sheet(panel_paths, out, labels, columns=len(panel_paths))

    diff = {"distance": float(distance), "spp": far_spp,
            "resolution": far_size, "denoised": False,
            "source": "panels" if factor else "renders",
            "metric": "RMS of sRGB [0,1] differences from the high-res render, over pixels "
                      "covered by either asset, film resolution / distance"}
    hi_img, hi_mask, second = far["folded"]
    for key in ("lod_normal_map", "lod_bare", "lod_displaced"):
        if key in far:
            img, mask, _ = far[key]
            diff[key] = image_difference(hi_img, img, hi_mask | mask)
        else:
            diff[key] = None
    diff["noise_floor"] = image_difference(hi_img, second, hi_mask)
    return {"path": str(sheet), "panels": panel_paths, "labels": labels, "variant": variant_used,
            "seconds": time.perf_counter() - start, "tessellation": level, "difference": diff,
            "denoised": all(r["denoised"] for r in records), "denoise": records[0]}
