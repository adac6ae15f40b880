"""Figure measures of crest order on a sphere and of ridges out of painted lines.

Split out of :mod:`foldgen.analysis.figures` (which re-exports every name here) to keep both
modules under 500 lines:

- Fig. 10 left (recipes/brain.toml): a labyrinth of gyri, not parallel stripes, on a sphere.
  :func:`sphere_crest_order` gives the correlation of the crest directions against distance
  and its 1/e length (stripes: several λ; a random labyrinth: about λ).
- Fig. 6 right (recipes/gathers.toml): ridges that run out of painted lines into the fabric.
  :func:`gather_profile` gives the amplitude and the ridge correlation against the distance
  from the lines.

:func:`raster_heights`, the heights rasterised on the mesh's own triangles (linear in each),
lives here because both this module and :mod:`foldgen.analysis.figures` sample on its grid;
figures imports it from here, so the two import one way. scipy is used for the Gaussian
smoothing along the rows (``ndimage``) and the k-d trees of the sphere's neighbourhoods
(``spatial``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.ndimage import gaussian_filter

__all__ = ["raster_heights", "CrestOrder", "sphere_crest_order", "GatherProfile",
           "gather_profile", "INV_E"]

INV_E = float(np.exp(-1.0))   # the level at which a correlation counts as lost


def raster_heights(points: npt.ArrayLike, faces: npt.ArrayLike, h: npt.ArrayLike,
                   lo: npt.ArrayLike, hi: npt.ArrayLike, size: int) -> np.ndarray:
    """Heights interpolated linearly in each triangle, on a square-pixel grid.

    Parameters
    ----------
    points : (n, 2) float
        Where the vertices lie in the plane.
    faces : (m, 3) int
    h : (n,) float
        Height per vertex.
    lo, hi : (2,) float
        Corners of the grid; pixel (i, j) is at ``lo + (j, i) · step``.
    size : int
        Pixels along the longer side.

    Returns
    -------
    (rows, cols) float64
        NaN where no triangle covers a pixel; where several do (a fold leaning over, seen from
        above) the last face in ``faces`` order wins.
    """
    p = np.asarray(points, np.float64)
    f = np.asarray(faces, np.int64)
    hv = np.asarray(h, np.float64)
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    step = float(np.max(hi - lo)) / (size - 1)
    cols, rows = (np.floor((hi - lo) / step).astype(int) + 1)
    out = np.full((rows, cols), np.nan)
    tri = (p[f] - lo) / step                                     # (m, 3, 2) in pixels
    first = np.maximum(np.ceil(tri.min(axis=1)).astype(int), 0)
    last = np.minimum(np.floor(tri.max(axis=1)).astype(int), [cols - 1, rows - 1])
    span = int(np.max(last - first + 1, initial=1))
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    ok = np.abs(det) > 1e-12
    for dj in range(span):                  # one pass per pixel offset in the triangles' boxes
        for di in range(span):
            j, i = first[:, 0] + dj, first[:, 1] + di
            use = ok & (j <= last[:, 0]) & (i <= last[:, 1])
            px, py = j - a[:, 0], i - a[:, 1]
            u = (px * (c[:, 1] - a[:, 1]) - py * (c[:, 0] - a[:, 0])) / np.where(ok, det, 1.0)
            w = (py * (b[:, 0] - a[:, 0]) - px * (b[:, 1] - a[:, 1])) / np.where(ok, det, 1.0)
            use &= (u >= -1e-9) & (w >= -1e-9) & (u + w <= 1 + 1e-9)
            k = np.flatnonzero(use)
            hk = hv[f[k]]
            out[i[k], j[k]] = (1 - u[k] - w[k]) * hk[:, 0] + u[k] * hk[:, 1] + w[k] * hk[:, 2]
    return out


@dataclass(frozen=True)
class CrestOrder:
    """What :func:`sphere_crest_order` read.

    Attributes
    ----------
    distance : (k,) float
        Centres of the geodesic distance bins (m).
    correlation : (k,) float
        Crest orientation correlation per bin: the weighted mean of cos 2Δθ between the crest
        directions of vertex pairs that far apart (1: parallel crests, 0: unrelated).
    length : float
        Orientation coherence length: the first distance where ``correlation`` falls below
        1/e (linearly interpolated); the largest distance measured when it never does.
    saturated : bool
        True when ``correlation`` stays above 1/e over every bin (``length`` is then a lower
        bound).
    coherence : float
        Weighted mean coherence of the smoothed structure tensor (0 isotropic ... 1 one
        direction): low where crests branch and end within the smoothing radius.
    """

    distance: np.ndarray
    correlation: np.ndarray
    length: float
    saturated: bool
    coherence: float


def sphere_crest_order(points: npt.ArrayLike, faces: npt.ArrayLike, wavelength: float, *,
                       max_distance: float | None = None, bins: int = 24, pairs: int = 200_000,
                       seed: int = 0) -> CrestOrder:
    """Orientation order of the fold crests on a closed, roughly spherical surface.

    Stripes (gyri running side by side over the sphere) keep one crest direction over many
    wavelengths; a labyrinth's gyri turn, branch and end within about one. The heights are the
    radial distance from the centroid; the crest direction at a vertex is the minor eigenvector
    of the structure tensor (outer product of the face height gradients) averaged over faces
    within λ/2. Two vertices' crest directions are compared after parallel transport along the
    great circle between them (the rotation that takes one radius to the other), with
    nematic symmetry (crests d ~ −d): cos 2Δθ = 2 (t_p'·t_q)² − 1.

    Parameters
    ----------
    points : (n, 3) float
        Vertex positions (the folded shape, the frame the viewer sees).
    faces : (m, 3) int
    wavelength : float
        λ (m): smoothing radius λ/2; bins of λ/4 by default out to ``max_distance``.
    max_distance : float, optional
        Largest geodesic distance measured (default: min(6 λ, π R / 2), R the mean radius).
    bins : int
        Distance bins over (0, max_distance].
    pairs : int
        Random vertex pairs sampled per bin at most (numpy ``default_rng(seed)``).
    seed : int

    Returns
    -------
    CrestOrder
        Pairs are weighted by the product of their vertices' tensor trace × coherence.
    """
    from scipy.spatial import cKDTree

    v = np.asarray(points, np.float64)
    f = np.asarray(faces, np.int64)
    c = v - v.mean(axis=0)
    r = np.linalg.norm(c, axis=1)
    radius = float(r.mean())
    u = c / r[:, None]                                  # unit radii: the sphere's normals
    h = r - radius
    p = u[f] * radius                                   # triangles on the mean sphere
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    n = np.cross(e1, e2)
    a2 = np.einsum("ij,ij->i", n, n)
    ok = a2 > 1e-30
    dh1, dh2 = h[f[:, 1]] - h[f[:, 0]], h[f[:, 2]] - h[f[:, 0]]
    # gradient of a linear function on a triangle: (dh1 (e2 × n) + dh2 (n × e1)) / |n|²
    g = (dh1[:, None] * np.cross(e2, n) + dh2[:, None] * np.cross(n, e1))
    g = np.where(ok[:, None], g / np.where(ok, a2, 1.0)[:, None], 0.0)
    area = 0.5 * np.sqrt(a2)
    J = area[:, None, None] * np.einsum("ma,mb->mab", g, g)
    centres = p.mean(axis=1)
    tree = cKDTree(centres)
    near = tree.query_ball_point(u * radius, 0.5 * wavelength)
    Jv = np.stack([J[idx].sum(axis=0) if idx else np.zeros((3, 3)) for idx in near])
    tangent = np.eye(3)[None] - np.einsum("na,nb->nab", u, u)
    Jv = tangent @ Jv @ tangent
    w_eig, vec = np.linalg.eigh(Jv)                     # ascending: [~0 (normal), minor, major]
    minor, major = w_eig[:, 1], w_eig[:, 2]
    trace = np.maximum(minor + major, 1e-300)
    coherence = np.clip((major - minor) / trace, 0.0, 1.0)
    crest = vec[:, :, 1]                                # along the crests (minor eigenvector)
    weight = trace * coherence
    dmax = min(6.0 * wavelength, 0.5 * np.pi * radius) if max_distance is None else max_distance
    edges = np.linspace(0.0, dmax, bins + 1)
    rng = np.random.default_rng(seed)
    count = len(v)
    i = rng.integers(0, count, 20 * pairs)
    j = rng.integers(0, count, 20 * pairs)
    cosang = np.clip(np.einsum("ij,ij->i", u[i], u[j]), -1.0, 1.0)
    dist = radius * np.arccos(cosang)
    keep = (dist > 0) & (dist <= dmax)
    # few random pairs are close: add every pair within dmax of a random subset of vertices
    sub = rng.choice(count, size=min(count, max(1, pairs // 50)), replace=False)
    extra = cKDTree(u * radius).query_ball_point(u[sub] * radius, 2 * radius * np.sin(
        0.5 * dmax / radius))
    ei = np.repeat(sub, [len(x) for x in extra])
    ej = np.concatenate([np.asarray(x, np.int64) for x in extra])
    i, j = np.concatenate([i[keep], ei]), np.concatenate([j[keep], ej])
    cosang = np.clip(np.einsum("ij,ij->i", u[i], u[j]), -1.0, 1.0)
    dist = radius * np.arccos(cosang)
    keep = (dist > 0) & (dist <= dmax)
    i, j, dist, cosang = i[keep], j[keep], dist[keep], cosang[keep]
    # parallel transport of t_i along the great circle from u_i to u_j (Rodrigues rotation)
    axis = np.cross(u[i], u[j])
    sin = np.linalg.norm(axis, axis=1)
    k = axis / np.maximum(sin, 1e-300)[:, None]
    t = crest[i]
    moved = (t * cosang[:, None] + np.cross(k, t) * sin[:, None]
             + k * np.einsum("ij,ij->i", k, t)[:, None] * (1 - cosang)[:, None])
    cos2 = 2.0 * np.einsum("ij,ij->i", moved, crest[j]) ** 2 - 1.0
    wp = weight[i] * weight[j]
    which = np.clip(np.digitize(dist, edges) - 1, 0, bins - 1)
    num = np.bincount(which, weights=wp * cos2, minlength=bins)
    den = np.bincount(which, weights=wp, minlength=bins)
    corr = np.where(den > 0, num / np.maximum(den, 1e-300), np.nan)
    centre = 0.5 * (edges[:-1] + edges[1:])
    length = _first_below(centre, corr, INV_E)
    saturated = bool(np.all(corr[np.isfinite(corr)] >= INV_E))
    return CrestOrder(centre, corr, length, saturated,
                      float(np.average(coherence, weights=trace)))



@dataclass(frozen=True)
class GatherProfile:
    """What :func:`gather_profile` read, per distance from the nearest gathering line.

    Attributes
    ----------
    distance : (k,) float
        Distance from the line's centre (m), across the line (along y).
    amplitude : (k,) float
        Fold amplitude: p90 − p10 of the detrended heights along x, averaged over the rows at
        that distance on both sides of every line (m).
    correlation : (k,) float
        Normalised correlation of the detrended height profile along x at that distance with
        the profile on the line itself: 1 where the same ridges cross, 0 where they have
        ended.
    ridge_length : float
        First distance where ``correlation`` falls below 1/e: how far the ridges run out of
        the line (each side); the largest distance when it never does.
    decay_length : float
        First distance where ``amplitude`` falls below 1/e of its value on the line.
    saturated : bool
        True when ``correlation`` never falls below 1/e (``ridge_length`` is then the largest
        distance measured, a lower bound).
    """

    distance: np.ndarray
    amplitude: np.ndarray
    correlation: np.ndarray
    ridge_length: float
    decay_length: float
    saturated: bool


def _first_below(x: np.ndarray, y: np.ndarray, level: float) -> float:
    below = np.flatnonzero(~(y >= level))
    if len(below) == 0:
        return float(x[-1])
    b = int(below[0])
    if b == 0 or not np.isfinite(y[b]):
        return float(x[b])
    return float(x[b - 1] + (y[b - 1] - level) / (y[b - 1] - y[b]) * (x[b] - x[b - 1]))


def gather_profile(points: npt.ArrayLike, faces: npt.ArrayLike, h: npt.ArrayLike,
                   lines_y: npt.ArrayLike, wavelength: float, *, max_distance: float | None = None,
                   margin: float = 0.05, size: int = 500) -> GatherProfile:
    """Gathers (paper Fig. 6 right): how far folds run out of gathering lines along x.

    Parameters
    ----------
    points : (n, 2) float
        Where the heights are (base xy: the material frame; folded xy: the world one).
    faces : (m, 3) int
    h : (n,) float
        Heights along the base normal.
    lines_y : (L,) float
        y of the lines' centres (they run along x).
    wavelength : float
        λ: the heights are detrended by subtracting their Gaussian mean along x over
        σ = λ (a bowed or tilted sheet is not a fold).
    max_distance : float, optional
        Largest distance measured (default: half the smallest gap between lines, or 0.25 m).
    margin : float
        Width (m) left out at the left and right ends of the rows.
    size : int
        Pixels of the height grid along its longer side.

    Returns
    -------
    GatherProfile
        Rows that fall outside the sheet (NaN) are left out.
    """
    p = np.asarray(points, np.float64)
    ys = np.sort(np.asarray(lines_y, np.float64).ravel())
    lo, hi = p.min(axis=0), p.max(axis=0)
    grid = raster_heights(p, faces, h, lo, hi, size)
    step = float(np.max(hi - lo)) / (size - 1)
    m = int(np.ceil(margin / step))
    grid = grid[:, m:grid.shape[1] - m]
    cover = np.isfinite(grid)
    z = np.nan_to_num(grid, nan=0.0)
    sigma = wavelength / step
    wsum = gaussian_filter(cover.astype(np.float64), (0, sigma), mode="nearest")
    trend = gaussian_filter(z, (0, sigma), mode="nearest") / np.maximum(wsum, 1e-12)
    z = np.where(cover, z - trend, np.nan)
    if max_distance is None:
        gaps = np.diff(ys)
        max_distance = 0.5 * float(gaps.min()) if len(gaps) else 0.25
    offsets = np.arange(0, int(max_distance / step) + 1)
    amp = np.full(len(offsets), np.nan)
    corr = np.full(len(offsets), np.nan)
    rows = z.shape[0]
    for k, off in enumerate(offsets):
        a_sum, a_n, num, den1, den2 = 0.0, 0, 0.0, 0.0, 0.0
        for y in ys:
            i0 = int(round((y - lo[1]) / step))
            if not 0 <= i0 < rows:
                continue
            for i in {i0 - off, i0 + off}:
                if not 0 <= i < rows:
                    continue
                both = np.isfinite(z[i]) & np.isfinite(z[i0])
                if both.sum() < 0.5 * z.shape[1]:
                    continue
                q10, q90 = np.percentile(z[i][both], [10, 90])
                a_sum, a_n = a_sum + (q90 - q10), a_n + 1
                num += float(np.dot(z[i][both], z[i0][both]))
                den1 += float(np.dot(z[i0][both], z[i0][both]))
                den2 += float(np.dot(z[i][both], z[i][both]))
        if a_n:
            amp[k] = a_sum / a_n
            corr[k] = num / np.sqrt(max(den1 * den2, 1e-300))
    distance = offsets * step
    return GatherProfile(distance, amp, corr, _first_below(distance, corr, INV_E),
                         _first_below(distance, amp, INV_E * amp[0]),
                         bool(np.all(corr[np.isfinite(corr)] >= INV_E)))
