"""Self-intersection search for triangle meshes (the manifest's ``self_intersections``).

Broad phase: a uniform grid of cubic cells about one median triangle extent wide; every
triangle is listed in each cell its bounding box touches, candidate pairs come from shared
cells, and a pair is kept only in the cell holding the lower corner of the two boxes' overlap,
so each pair is tested once without sorting the pair list. Narrow phase: an exact
separating-axis test (the two face planes, the nine edge-edge cross products and the six
in-plane edge normals, which settle coplanar pairs), vectorised over all candidate pairs.

Contact is not intersection: triangles that only touch (a vertex on the other's plane, two
coplanar triangles meeting along an edge) count as separate, within a relative tolerance of
1e-9 of the pair's size, so rounding on exactly-touching input does not flip the count.
"""
from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["intersecting_pairs", "self_intersections", "created_intersecting_pairs",
           "intersection_curves", "new_curve_pairs"]

_EPS = 1e-9
_MAX_ENTRIES = 40_000_000   # cell listings before the grid is coarsened
_PAIR_CHUNK = 2_000_000     # candidate pairs generated at once
_NARROW_CHUNK = 100_000     # pairs through the separating-axis test at once


def intersecting_pairs(vertices: npt.ArrayLike, faces: npt.ArrayLike) -> np.ndarray:
    """Pairs of non-adjacent triangles whose interiors intersect.

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array

    Returns
    -------
    pairs : (p, 2) int64
        Face indices ``i < j``, sorted; adjacent triangles (sharing a vertex) never appear.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    tri = v[f]                                   # (m, 3, 3)
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    cell, origin, cell_lo, cell_hi = _grid(lo, hi)
    entry_tri, entry_cell = _cell_entries(cell_lo, cell_hi)
    dims = cell_hi.max(axis=0) + 1
    key = entry_cell[:, 0] + dims[0] * (entry_cell[:, 1] + dims[1] * entry_cell[:, 2])
    order = np.argsort(key, kind="stable")
    key, entry_tri, entry_cell = key[order], entry_tri[order], entry_cell[order]

    found = []
    for a, b in _cell_pairs(key):
        ti, tj = entry_tri[a], entry_tri[b]
        # A pair belongs to the cell of its overlap box's lower corner (each pair tested once);
        # floor is monotone, so that cell is the larger of the two boxes' lower cells.
        keep = np.ones(len(a), dtype=bool)
        for k in range(3):
            keep &= np.maximum(cell_lo[ti, k], cell_lo[tj, k]) == entry_cell[a, k]
        ti, tj = ti[keep], tj[keep]
        keep = np.ones(len(ti), dtype=bool)
        for k in range(3):
            keep &= (lo[ti, k] <= hi[tj, k]) & (lo[tj, k] <= hi[ti, k])
        ti, tj = ti[keep], tj[keep]
        fi, fj = f[ti], f[tj]
        shared = np.zeros(len(ti), dtype=bool)
        for p in range(3):
            for q in range(3):
                shared |= fi[:, p] == fj[:, q]
        ti, tj = ti[~shared], tj[~shared]
        for s in range(0, len(ti), _NARROW_CHUNK):
            ci, cj = ti[s:s + _NARROW_CHUNK], tj[s:s + _NARROW_CHUNK]
            hit = _triangles_intersect(tri[ci], tri[cj])
            if hit.any():
                found.append(np.stack([ci[hit], cj[hit]], axis=1))
    if not found:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = np.sort(np.concatenate(found), axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def self_intersections(vertices: npt.ArrayLike, faces: npt.ArrayLike) -> int:
    """Number of intersecting pairs of non-adjacent triangles (sharing no vertex).

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (m, 3) int array

    Returns
    -------
    int
        Adjacent triangles are never counted: a fold squeezed through a single vertex is
        invisible to this count, a sheet passing through another part of itself is not.
    """
    return int(len(intersecting_pairs(vertices, faces)))


def created_intersecting_pairs(base_vertices: npt.ArrayLike, vertices: npt.ArrayLike,
                               faces: npt.ArrayLike, *, moved: np.ndarray | None = None,
                               rest: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Intersecting pairs of ``vertices`` that do not intersect in ``base_vertices``.

    An artist's mesh may cross itself before any growth (the teapot's lid and spout, Suzanne's
    eyes: 171-271 pairs at rest); those crossings are the input's, and a solver can only be
    held to the ones it makes. A pair that already crossed at rest and still does is not
    counted; one that crossed at rest and came apart is not either.

    Parameters
    ----------
    base_vertices : (n, 3) float array
        The rest (input) positions.
    vertices : (n, 3) float array
        The moved positions, same ``faces``.
    faces : (m, 3) int array
    moved : (q, 2) int array, optional
        :func:`intersecting_pairs` of ``vertices`` when the caller has it (not searched again).
    rest : (r, 2) int array, optional
        :func:`intersecting_pairs` of ``base_vertices``, likewise.

    Returns
    -------
    pairs : (p, 2) int64
        Face pairs ``i < j`` intersecting in ``vertices`` and not in ``base_vertices``.
    base_count : int
        Intersecting pairs at rest (0 skips the second search when the moved mesh has none).
    """
    if moved is None:
        moved = intersecting_pairs(vertices, faces)
    if not len(moved):
        return moved, 0
    if rest is None:
        rest = intersecting_pairs(base_vertices, faces)
    if not len(rest):
        return moved, 0
    n = np.int64(len(np.asarray(faces)))
    new = ~np.isin(moved[:, 0] * n + moved[:, 1], rest[:, 0] * n + rest[:, 1])
    return moved[new], int(len(rest))


def intersection_curves(pairs: npt.ArrayLike, faces: npt.ArrayLike) -> np.ndarray:
    """Label (p,) of the intersection curve each crossing face pair lies on.

    Where two sheets cross, the crossing is a curve, and it runs through a chain of face pairs:
    from (a, b) to (a', b), (a, b') or, through a vertex, (a', b'), a' a face touching a (sharing
    a vertex with it, or a itself) and b' one touching b. Two pairs are linked here when their
    faces touch that way, in either order, and the labels are the connected components of the
    links (0 … curves − 1, in the order of their first pair). A crumple that passes through
    itself makes a curve or a tangle of its own; the line where the teapot's spout pierces its
    body is one curve at rest and one, moved onto neighbouring faces, after the solve.

    Parameters
    ----------
    pairs : (p, 2) int array
        Crossing face pairs (:func:`intersecting_pairs`).
    faces : (m, 3) int array

    Returns
    -------
    (p,) int64
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    f = np.asarray(faces, dtype=np.int64)
    p = len(pairs)
    if not p:
        return np.zeros(0, np.int64)
    n = np.int64(f.max() + 1)
    # the 9 vertex pairs (u of one face, w of the other) of each face pair, in both orders:
    # two face pairs share one exactly when their faces touch side to side
    u = f[pairs[:, 0]][:, :, None]
    w = f[pairs[:, 1]][:, None, :]
    keys = np.concatenate([(u * n + w).reshape(p, 9), (w * n + u).reshape(p, 9)], axis=1)
    _, key_id = np.unique(keys.ravel(), return_inverse=True)
    rows = np.repeat(np.arange(p), 18)
    graph = coo_matrix((np.ones(len(rows)), (rows, p + key_id.ravel())),
                       shape=(p + key_id.max() + 1,) * 2)
    _, labels = connected_components(graph, directed=False)
    labels = labels[:p]
    # renumber in the order of the first pair of each curve
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank[inverse]


def new_curve_pairs(moved: npt.ArrayLike, rest: npt.ArrayLike, faces: npt.ArrayLike
                    ) -> tuple[np.ndarray, int]:
    """The pairs of ``moved`` on intersection curves that no pair of ``rest`` lies on.

    :func:`created_intersecting_pairs` counts a pair crossing after the solve and not at rest
    as created; but where the input crosses itself (the teapot's spout through its body), the
    crossing curve moves with the surface and slides onto neighbouring faces: its new pairs are
    the input's crossing, moved, not one the solve made. Here a curve of the folded surface
    (:func:`intersection_curves` of ``moved`` and ``rest`` together) counts as the input's when
    any pair on it crossed at rest; the pairs of every other curve are returned.

    Parameters
    ----------
    moved : (p, 2) int array
        Crossing pairs of the folded surface.
    rest : (q, 2) int array
        Crossing pairs at rest.
    faces : (m, 3) int array

    Returns
    -------
    pairs : (k, 2) int64
        The pairs of ``moved`` on curves with no pair of ``rest``.
    curves : int
        How many such curves.
    """
    moved = np.asarray(moved, dtype=np.int64).reshape(-1, 2)
    rest = np.asarray(rest, dtype=np.int64).reshape(-1, 2)
    if not len(moved):
        return moved, 0
    if not len(rest):
        return moved, int(intersection_curves(moved, faces).max()) + 1
    n = np.int64(len(np.asarray(faces)))
    key_m = moved[:, 0] * n + moved[:, 1]
    key_r = rest[:, 0] * n + rest[:, 1]
    both = np.concatenate([moved, rest[~np.isin(key_r, key_m)]])
    label = intersection_curves(both, faces)
    inputs = np.unique(label[len(moved):])
    # a moved pair that itself crossed at rest is the input's too
    inputs = np.union1d(inputs, label[:len(moved)][np.isin(key_m, key_r)])
    keep = ~np.isin(label[:len(moved)], inputs)
    return moved[keep], int(len(np.setdiff1d(np.unique(label[:len(moved)][keep]), inputs)))


def _grid(lo, hi):
    """Cell size, grid origin and the cell range of each triangle's box."""
    extent = (hi - lo).max(axis=1)
    span = float((hi.max(axis=0) - lo.min(axis=0)).max())
    cell = float(np.median(extent))
    # Keep the cell count per axis representable and the grid not absurdly fine.
    cell = max(cell, span / 2**20, np.finfo(float).tiny)
    origin = lo.min(axis=0)
    while True:
        cell_lo = np.floor((lo - origin) / cell).astype(np.int64)
        cell_hi = np.floor((hi - origin) / cell).astype(np.int64)
        count = np.prod(cell_hi - cell_lo + 1, axis=1)
        if count.sum() <= _MAX_ENTRIES:
            return cell, origin, cell_lo, cell_hi
        cell *= 2.0   # a few huge triangles would list themselves in too many cells


def _cell_entries(cell_lo, cell_hi):
    """One (triangle, cell) row for each cell a triangle's box touches."""
    size = cell_hi - cell_lo + 1
    count = np.prod(size, axis=1)
    entry_tri = np.repeat(np.arange(len(count)), count)
    local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    sx, sy = size[entry_tri, 0], size[entry_tri, 1]
    offset = np.stack([local % sx, (local // sx) % sy, local // (sx * sy)], axis=1)
    return entry_tri, cell_lo[entry_tri] + offset


def _cell_pairs(key):
    """Yield (first, second) entry indices of all pairs within each cell, in chunks."""
    n = len(key)
    start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    size = np.diff(np.r_[start, n])
    group_start = np.repeat(start, size)
    rank = np.arange(n) - group_start
    partners = np.repeat(size, size) - 1 - rank          # later entries in the same cell
    cum = np.cumsum(partners)
    first_entry = 0
    while first_entry < n:
        # Take whole entries until about _PAIR_CHUNK pairs.
        base = cum[first_entry] - partners[first_entry]
        last = int(np.searchsorted(cum, base + _PAIR_CHUNK, side="right"))
        last = max(last, first_entry + 1)
        sel = np.arange(first_entry, min(last, n))
        cnt = partners[sel]
        a = np.repeat(sel, cnt)
        b = a + 1 + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        if len(a):
            yield a, b
        first_entry = last


def _triangles_intersect(t1, t2):
    """Separating-axis test, shape (p,) bool, for triangle pairs t1, t2 of shape (p, 3, 3)."""
    t2 = t2 - t1[:, :1]            # work near the origin for precision
    t1 = t1 - t1[:, :1]
    scale = np.maximum(np.abs(t1).max(axis=(1, 2)), np.abs(t2).max(axis=(1, 2)))
    e1 = np.roll(t1, -1, axis=1) - t1              # (p, 3, 3) edge vectors
    e2 = np.roll(t2, -1, axis=1) - t2
    n1 = np.cross(e1[:, 0], e1[:, 1])
    n2 = np.cross(e2[:, 0], e2[:, 1])
    # Cheapest axes first, each stage on the pairs still undecided: the face planes reject
    # most non-coplanar candidates, the in-plane edge normals settle coplanar ones.
    live = np.flatnonzero(~(_plane_separates(n1, t1, t2, scale)
                            | _plane_separates(n2, t2, t1, scale)))
    axis_sets = [(n1, e1, j) for j in range(3)] + [(n2, e2, j) for j in range(3)]
    axis_sets += [(e1, e2, (i, j)) for i in range(3) for j in range(3)]
    for a, b, j in axis_sets:
        if not len(live):
            break
        if isinstance(j, tuple):
            u, w = a[live, j[0]], b[live, j[1]]
        else:
            u, w = a[live], b[live, j]
        axis = np.cross(u, w)
        sep = _axis_separates(axis, np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1),
                              t1[live], t2[live], scale[live])
        live = live[~sep]
    hit = np.zeros(len(t1), dtype=bool)
    hit[live] = True
    return hit


def _project(axis, tri):
    """Projections (3 arrays of shape (q,)) of a triangle's vertices on per-pair axes."""
    return [tri[:, k, 0] * axis[:, 0] + tri[:, k, 1] * axis[:, 1] + tri[:, k, 2] * axis[:, 2]
            for k in range(3)]


def _axis_separates(axis, ref_len, t1, t2, scale):
    """True where the projections on ``axis`` are disjoint or only touch."""
    axis_len = np.linalg.norm(axis, axis=1)
    # Parallel edges give a null axis: it proves nothing, so it must not "separate".
    usable = axis_len > 1e-7 * ref_len
    a0, a1, a2 = _project(axis, t1)
    b0, b1, b2 = _project(axis, t2)
    tol = _EPS * axis_len * scale
    a_lo, a_hi = np.minimum(np.minimum(a0, a1), a2), np.maximum(np.maximum(a0, a1), a2)
    b_lo, b_hi = np.minimum(np.minimum(b0, b1), b2), np.maximum(np.maximum(b0, b1), b2)
    # Both intervals flat: the axis is normal to coplanar triangles, which the in-plane axes
    # decide; "touching" along it would wrongly separate two overlapping coplanar triangles.
    usable &= (a_hi - a_lo > tol) | (b_hi - b_lo > tol)
    return usable & ((a_hi <= b_lo + tol) | (b_hi <= a_lo + tol))


def _plane_separates(normal, own, other, scale):
    """True where ``other`` lies on one side of ``own``'s plane (touching allowed, not coplanar)."""
    d0, d1, d2 = _project(normal, other - own[:, :1])
    tol = _EPS * np.linalg.norm(normal, axis=1) * scale
    lo, hi = np.minimum(np.minimum(d0, d1), d2), np.maximum(np.maximum(d0, d1), d2)
    above = (lo >= -tol) & (hi > tol)
    below = (hi <= tol) & (lo < -tol)
    return above | below
