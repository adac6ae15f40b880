"""Fold wavelength in the world (folded) frame, next to the material-frame one of metrics.py.

``foldgen.metrics`` reads every height at its *base* position (material coordinates): that is
the wavelength the solver was asked for, in the material the growth was painted on. A viewer
sees the folded sheet, which may also have slid or stretched in its plane (pinned edges, free
rims): a crest spacing of λ in the material can be λ·stretch on screen (issue #12: crests
0.075 m apart at the centre, 0.127 m near one pin). This module measures the same height in the
world frame:

- :func:`world_wavelength` (flat base): the height along the base normal, placed at the folded
  vertex's projection on the base plane (``height_field(frame="world")``), the peak of the
  spectrum of profiles along the growth direction (the same estimator as the material frame,
  ``metrics.FoldSpectrum``), plus the spread of the local crest spacing along those profiles
  (:func:`crest_spacing`: distance between successive up-crossings of the mean height).
- :func:`wavenumber_wavelength` (any base, no UVs needed): 2π · rms|∇h| / rms|Δ_s h| over the
  folded region, the gradient and surface Laplacian taken with the base metric (material) or
  with the metric of the base carried by the sheet's smoothed in-plane motion
  (:func:`smoothed_world_positions`, world). For one sinusoid of wavelength λ it returns λ;
  for a band, a weighted mean wavelength. It is what a curved mesh without UVs (the teapot,
  Suzanne) can be measured with.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import ndimage, sparse
from scipy.spatial import cKDTree

from foldgen.metrics import FoldSpectrum, height_field
from foldgen.surface.topology import face_normals_and_areas, vertex_normals

__all__ = ["world_wavelength", "crest_spacing", "wavenumber_wavelength",
           "smoothed_world_positions", "project_onto_base"]


def world_wavelength(base_vertices, faces, folded_vertices, direction=None):
    """World-frame fold measures of a folded surface over a flat base.

    Returns a dict: ``wavelength`` (spectral peak along ``direction``, radial without it),
    ``wavelength_radial``, ``crest_median``, ``crest_p10``, ``crest_p90`` (local crest
    spacings along the growth direction; None without a direction) and ``crest_count``.
    Values are None where they cannot be read (flat heights, no crossings).
    """
    field = height_field(base_vertices, faces, folded_vertices, frame="world")
    spec = FoldSpectrum(field)
    out = {"wavelength": _num(spec.dominant_wavelength(direction)),
           "wavelength_radial": _num(spec.dominant_wavelength()),
           "crest_median": None, "crest_p10": None, "crest_p90": None, "crest_count": 0}
    if direction is not None and not spec.flat:
        d = spec.grid_direction(direction)
        spacings = crest_spacing(field, d)
        if len(spacings):
            out.update(crest_median=float(np.median(spacings)),
                       crest_p10=float(np.percentile(spacings, 10)),
                       crest_p90=float(np.percentile(spacings, 90)),
                       crest_count=int(len(spacings)))
    return out


def crest_spacing(field, direction, *, line_spacing=None, smooth_px=1.0):
    """Local wavelengths along profiles of ``field`` parallel to ``direction`` (grid 2-vector).

    Profiles are sampled every pixel along lines ``line_spacing`` apart (default 4 pixels);
    each profile's mean is removed and the distance between successive up-crossings of zero is
    one local wavelength. Only crossings fully inside the covered pixels count.
    """
    d = np.asarray(direction, float)[:2]
    d = d / np.linalg.norm(d)
    n = np.array([-d[1], d[0]])
    h, valid, s = field.height, field.valid, field.spacing
    z = ndimage.gaussian_filter(np.where(valid, h, 0.0), smooth_px)
    w = ndimage.gaussian_filter(valid.astype(float), smooth_px)
    z = np.where(w > 1e-6, z / np.maximum(w, 1e-6), 0.0)
    ny, nx = h.shape
    centre = np.array([(nx - 1) / 2.0, (ny - 1) / 2.0])      # pixel coordinates (col, row)
    half = 0.5 * math.hypot(nx, ny)
    step = line_spacing / s if line_spacing else 4.0
    t = np.arange(-half, half, 1.0)
    out = []
    for offset in np.arange(-half, half, step):
        p = centre[None, :] + offset * n[None, :] + t[:, None] * d[None, :]
        inside = (p[:, 0] >= 0) & (p[:, 0] <= nx - 1) & (p[:, 1] >= 0) & (p[:, 1] <= ny - 1)
        if inside.sum() < 8:
            continue
        p = p[inside]
        ok = ndimage.map_coordinates(valid.astype(float), [p[:, 1], p[:, 0]], order=0) > 0.5
        prof = ndimage.map_coordinates(z, [p[:, 1], p[:, 0]], order=1)
        # the longest covered run of the line
        runs = np.flatnonzero(np.diff(np.r_[0, ok.astype(int), 0]))
        if len(runs) < 2:
            continue
        lengths = runs[1::2] - runs[0::2]
        k = int(np.argmax(lengths))
        a, b = runs[2 * k], runs[2 * k + 1]
        prof = prof[a:b]
        if len(prof) < 8:
            continue
        prof = prof - prof.mean()
        up = np.flatnonzero((prof[:-1] < 0) & (prof[1:] >= 0))
        if len(up) < 2:
            continue
        frac = prof[up] / (prof[up] - prof[up + 1])       # sub-pixel crossing
        x = (up + frac) * s
        out.extend(np.diff(x).tolist())
    return np.asarray(out, float)


def project_onto_base(base_vertices, faces, points, *, candidates=12):
    """Closest points on the base triangles (approximate: among the ``candidates`` triangles
    with the nearest centroids). Returns (closest (n, 3), face index (n,), signed distance (n,)
    along that face's normal)."""
    v = np.asarray(base_vertices, float)
    f = np.asarray(faces)
    p = np.asarray(points, float)
    tri = v[f]
    tree = cKDTree(tri.mean(axis=1))
    k = min(candidates, len(f))
    _, idx = tree.query(p, k=k)
    idx = np.asarray(idx).reshape(len(p), k)
    best_d = np.full(len(p), np.inf)
    best_q = np.zeros_like(p)
    best_f = np.zeros(len(p), int)
    for j in range(k):
        q = _closest_on_triangles(p, tri[idx[:, j]])
        dist = np.linalg.norm(p - q, axis=1)
        better = dist < best_d
        best_d[better], best_q[better], best_f[better] = dist[better], q[better], idx[better, j]
    normal = face_normals_and_areas(v, f)[0][best_f]
    signed = np.einsum("ij,ij->i", p - best_q, normal)
    return best_q, best_f, signed


def _closest_on_triangles(p, tri):
    """Closest point of each triangle (n, 3, 3) to each point (n, 3) (Ericson's regions)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    denom = np.where(np.abs(denom) < 1e-300, 1e-300, denom)
    v_ = vb / denom
    w_ = vc / denom
    out = a + ab * v_[:, None] + ac * w_[:, None]            # inside the face
    # edge regions
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = np.clip(d1 / (d1 - d3), 0, 1)
        t_ac = np.clip(d2 / (d2 - d6), 0, 1)
        t_bc = np.clip((d4 - d3) / ((d4 - d3) + (d5 - d6)), 0, 1)
    e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    e_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    out = np.where(e_ab[:, None], a + ab * np.nan_to_num(t_ab)[:, None], out)
    out = np.where(e_ac[:, None], a + ac * np.nan_to_num(t_ac)[:, None], out)
    out = np.where(e_bc[:, None], b + (c - b) * np.nan_to_num(t_bc)[:, None], out)
    # vertex regions
    out = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, out)
    out = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, out)
    out = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, out)
    return out


def _dot(x, y):
    return np.einsum("ij,ij->i", x, y)


def _cotan_laplacian(x, f):
    """Cotangent stiffness K (n, n) and lumped (barycentric) areas (n,) of positions ``x``."""
    n = len(x)
    rows, cols, vals = [], [], []
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        u = x[f[:, i]] - x[f[:, k]]
        w = x[f[:, j]] - x[f[:, k]]
        cot = _dot(u, w) / np.maximum(np.linalg.norm(np.cross(u, w), axis=1), 1e-300)
        rows += [f[:, i], f[:, j]]
        cols += [f[:, j], f[:, i]]
        vals += [0.5 * cot, 0.5 * cot]
    w = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(n, n))
    lap = sparse.diags(np.asarray(w.sum(axis=1)).ravel()) - w
    area = face_normals_and_areas(x, f)[1]
    lumped = np.bincount(f.ravel(), weights=np.repeat(area / 3.0, 3), minlength=n)
    return lap, lumped


def smoothed_world_positions(base_vertices, faces, folded_vertices, wavelength):
    """Base positions carried by the folded sheet's in-plane motion at scales above λ.

    The displacement of every vertex from its base position, low-passed by one implicit heat
    step (M + t K) u_s = M u, t = 10 ν², ν = λ/2π (gain 1/11 at the fold wavenumber, 0.7 at
    5 λ), with its component along the base normal removed: where the sheet has slid sideways
    as a whole, without the fold-scale flanks (projected, those are near-vertical and their
    triangles flip, so the world metric cannot be read off the folded positions directly).
    """
    from scipy.sparse.linalg import splu

    base = np.asarray(base_vertices, float)
    f = np.asarray(faces)
    u = np.asarray(folded_vertices, float) - base
    lap, area = _cotan_laplacian(base, f)
    nu = float(np.median(np.atleast_1d(wavelength))) / (2 * math.pi)
    a = (sparse.diags(area) + 10.0 * nu * nu * lap).tocsc()
    us = splu(a).solve(area[:, None] * u)
    normal = vertex_normals(base, f)
    us -= np.einsum("ij,ij->i", us, normal)[:, None] * normal
    return base + us


def wavenumber_wavelength(base_vertices, faces, folded_vertices, *, frame="base",
                          wavelength=None, region=None, free_mask=None):
    """UV-free mean fold wavelength 2π · sqrt(∫|∇h|² / ∫(Δh)²) over the folded region.

    ``h`` is the displacement along the base normal. For one sinusoid of wavelength λ this is
    λ; for a band, a mean weighted towards the shorter wavelengths; the sheet-scale sag
    weighs little (its Δh is small). ``frame="base"`` takes gradients with the base metric
    (material frame); ``frame="world"`` with the metric of
    :func:`smoothed_world_positions` (needs ``wavelength``, the requested λ). ``region`` (n,)
    bool restricts the sums (default: vertices with |h| above 10 % of its maximum and their
    one-ring); boundary vertices and those not in ``free_mask`` are left out. None when flat.
    """
    base = np.asarray(base_vertices, float)
    f = np.asarray(faces)
    folded = np.asarray(folded_vertices, float)
    normal = vertex_normals(base, f)
    h = np.einsum("ij,ij->i", folded - base, normal)
    if frame == "world":
        if wavelength is None:
            raise ValueError("frame='world' needs the wavelength (the smoothing scale)")
        x = smoothed_world_positions(base, f, folded, wavelength)
        n0, a0 = face_normals_and_areas(base, f)
        n1, a1 = face_normals_and_areas(x, f)
        if np.any(np.einsum("ij,ij->i", n0, n1) <= 0) or np.any(a1 < 0.1 * a0):
            return None        # the smoothed motion still folds over: no world metric
    elif frame == "base":
        x = base
    else:
        raise ValueError(f"frame: expected 'base' or 'world', got {frame!r}")
    if not np.any(np.abs(h) > 0):
        return None
    lap, area = _cotan_laplacian(x, f)
    lh = (lap @ h) / np.maximum(area, 1e-300)                 # −Δh at vertices
    n = len(base)
    if region is None:
        big = np.abs(h) > 0.1 * np.abs(h).max()
        adj = sparse.csr_matrix((np.ones(3 * len(f)), (np.repeat(np.arange(len(f)), 3),
                                                       f.ravel())), shape=(len(f), n))
        region = big | (adj.T @ (adj @ big.astype(float)) > 0)
    from foldgen.surface.topology import boundary_vertex_mask

    inner = np.asarray(region, bool) & ~boundary_vertex_mask(f, n)
    if free_mask is not None:
        inner &= np.asarray(free_mask, bool)
    if inner.sum() < 8:
        return None
    # ∫|∇h|² on the edges with both ends inside: Σ w_ij (h_i − h_j)², w_ij = −K_ij
    coo = sparse.triu(lap, k=1).tocoo()
    keep = inner[coo.row] & inner[coo.col]
    g2 = float(np.sum(-coo.data[keep] * (h[coo.row[keep]] - h[coo.col[keep]]) ** 2))
    l2 = float(np.sum(area[inner] * lh[inner] ** 2))
    if not (g2 > 0 and l2 > 0):
        return None
    return float(2 * math.pi * math.sqrt(g2 / l2))


def _num(x):
    return None if x is None or not np.isfinite(x) else float(x)
