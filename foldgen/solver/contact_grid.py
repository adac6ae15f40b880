"""A hashed grid of boxes kept between the self-contact layer's partial updates (#12).

The partial updates of the pair list (self_contact.SelfContact._rebuild_near) scan the pairs of
the vertices that moved past half their skin at the *references*, the positions where each
vertex's pairs were last listed; the references of the other vertices do not change. So the
broad phase need not be built again for each update: this grid holds every item (edge, vertex
or triangle) by its box at the references, grown by the item's own part of a pair's reach, and
an update moves only the items of the moved vertices (:func:`_grid_move`). Before, each
partial update binned every edge and vertex again in a grid whose cells were one (largest
reach + half the longest edge) wide, 53 mm on the quick Suzanne for a median edge of 15 mm: the
1,413 query edges of an update visited 800 candidates each (docs/benchmarks.md, "Quick
suzanne-gradient"); a fine grid built for each update cost more to build than it saved.

Cells are cubes ``1 / inv_c`` wide at integer coordinates floor(x · inv_c), hashed into a
power-of-two table of buckets (no bounds: the sheet may grow anywhere; two cells sharing a
bucket only add candidates, which the box tests drop). An item is entered in every cell its
grown box touches, so two items whose grown boxes overlap share a cell: a query visits the
cells of its own grown box, and finds every item whose box comes within the two reaches. Each
bucket's slots are consecutive and hold the item's index and its box data (7 floats, what the
box tests read), so a query reads contiguous memory; buckets keep spare slots for the moved
items, and a bucket that runs out asks for the grid to be built again.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

# Spare slots per bucket when the grid is built: this fraction of its entries (a moved item
# re-enters the cells near its old ones, so the counts change little); a bucket that runs out
# moves to the arena at the end of the slots with twice its room, and the grid is built again
# only when the arena is used up (RESERVE_FRACTION of the entries, at least RESERVE_MIN).
SPARE_FRACTION = 0.25
RESERVE_FRACTION = 0.5
RESERVE_MIN = 1024


@njit(cache=True, fastmath=False, inline="always")
def _bucket(i, j, k, mask):
    """The bucket of cell (i, j, k) (any integers) in a table of ``mask + 1`` buckets."""
    return ((i * 73856093) ^ (j * 19349663) ^ (k * 83492791)) & mask


@njit(cache=True, fastmath=False, inline="always")
def _cell(value, inv_c):
    """The integer cell coordinate of ``value``."""
    return int(math.floor(value * inv_c))


@njit(cache=True, fastmath=False)
def _grid_build(lo, hi, data, inv_c, mask):
    """Every item r of the grown boxes ``lo``, ``hi`` (N,3) entered in the cells they touch,
    with its box data ``data`` (N,7); returns (cells (N,6): each item's cell range, table
    (B,3): each bucket's first slot, room and count, sid (S,): the slots' items, -1 where
    free, sdat (S,7): their data, top (1,): the arena's first free slot), B = ``mask + 1``."""
    n = lo.shape[0]
    nb = mask + 1
    cells = np.empty((n, 6), np.int64)
    table = np.zeros((nb, 3), np.int64)
    entries = 0
    for r in range(n):
        for k in range(3):
            cells[r, k] = _cell(lo[r, k], inv_c)
            cells[r, 3 + k] = _cell(hi[r, k], inv_c)
        for i in range(cells[r, 0], cells[r, 3] + 1):
            for j in range(cells[r, 1], cells[r, 4] + 1):
                for k in range(cells[r, 2], cells[r, 5] + 1):
                    table[_bucket(i, j, k, mask), 2] += 1
                    entries += 1
    total = 0
    for b in range(nb):
        c = table[b, 2]
        table[b, 0] = total
        table[b, 1] = c + int(SPARE_FRACTION * c) + (1 if c else 0)
        total += table[b, 1]
        table[b, 2] = 0
    top = np.array([total], np.int64)
    total += max(int(RESERVE_FRACTION * entries), RESERVE_MIN)
    sid = np.full(total, -1, np.int64)
    sdat = np.zeros((total, 7))
    for r in range(n):
        for i in range(cells[r, 0], cells[r, 3] + 1):
            for j in range(cells[r, 1], cells[r, 4] + 1):
                for k in range(cells[r, 2], cells[r, 5] + 1):
                    b = _bucket(i, j, k, mask)
                    s = table[b, 0] + table[b, 2]
                    sid[s] = r
                    for c in range(7):
                        sdat[s, c] = data[r, c]
                    table[b, 2] += 1
    return cells, table, sid, sdat, top


@njit(cache=True, fastmath=False)
def _grid_move(items, lo, hi, data, cells, table, sid, sdat, top, inv_c, mask):
    """The ``items`` (M,) taken out of their cells and entered again by their new grown boxes
    ``lo``, ``hi`` (M,3) and data (M,7) (row q for item ``items[q]``); False where the arena
    ran out (the grid is then inconsistent and must be built again)."""
    # an item that stays in its cells (most: a moved vertex moves a fraction of a cell) has
    # its data written over in place; the others leave their cells and enter their new ones
    stay = np.zeros(items.shape[0], np.bool_)
    for q in range(items.shape[0]):
        r = items[q]
        stay[q] = True
        for k in range(3):
            if (cells[r, k] != _cell(lo[q, k], inv_c)
                    or cells[r, 3 + k] != _cell(hi[q, k], inv_c)):
                stay[q] = False
        if not stay[q]:
            continue
        for i in range(cells[r, 0], cells[r, 3] + 1):
            for j in range(cells[r, 1], cells[r, 4] + 1):
                for k in range(cells[r, 2], cells[r, 5] + 1):
                    b = _bucket(i, j, k, mask)
                    for s in range(table[b, 0], table[b, 0] + table[b, 2]):
                        if sid[s] == r:
                            for c in range(7):
                                sdat[s, c] = data[q, c]
                            break
    for q in range(items.shape[0]):
        r = items[q]
        if stay[q]:
            continue
        for i in range(cells[r, 0], cells[r, 3] + 1):
            for j in range(cells[r, 1], cells[r, 4] + 1):
                for k in range(cells[r, 2], cells[r, 5] + 1):
                    b = _bucket(i, j, k, mask)
                    first = table[b, 0]
                    last = first + table[b, 2] - 1
                    for s in range(first, last + 1):
                        if sid[s] == r:     # the bucket holds the item once per cell
                            sid[s] = sid[last]
                            for c in range(7):
                                sdat[s, c] = sdat[last, c]
                            sid[last] = -1
                            table[b, 2] -= 1
                            break
    for q in range(items.shape[0]):
        r = items[q]
        if stay[q]:
            continue
        for k in range(3):
            cells[r, k] = _cell(lo[q, k], inv_c)
            cells[r, 3 + k] = _cell(hi[q, k], inv_c)
        for i in range(cells[r, 0], cells[r, 3] + 1):
            for j in range(cells[r, 1], cells[r, 4] + 1):
                for k in range(cells[r, 2], cells[r, 5] + 1):
                    b = _bucket(i, j, k, mask)
                    if table[b, 2] == table[b, 1]:
                        # full: the bucket moves to the arena with twice the room
                        room = 2 * table[b, 1] + 2
                        if top[0] + room > sid.shape[0]:
                            return False
                        for s in range(table[b, 2]):
                            sid[top[0] + s] = sid[table[b, 0] + s]
                            sid[table[b, 0] + s] = -1
                            for c in range(7):
                                sdat[top[0] + s, c] = sdat[table[b, 0] + s, c]
                        table[b, 0] = top[0]
                        table[b, 1] = room
                        top[0] += room
                    s = table[b, 0] + table[b, 2]
                    sid[s] = r
                    for c in range(7):
                        sdat[s, c] = data[q, c]
                    table[b, 2] += 1
    return True


def table_mask(entries: int) -> int:
    """The bucket mask (a power of two minus one) for about ``entries`` entries: at least as
    many buckets, so that few cells share one."""
    return (1 << max(int(np.ceil(np.log2(max(entries, 16)))), 4)) - 1


@njit(cache=True, fastmath=False)
def _frame(pmin, pmax, n, pad):
    """The uniform grid that contact_edges._grid builds for ``n`` points spanning ``pmin`` …
    ``pmax`` (3,) for scans ``pad`` wide: (lo (3,), cell, dims (3,)). The partial scans order
    their pairs by it, as the scans over that grid listed them."""
    lo = np.empty(3)
    span = np.empty(3)
    for k in range(3):
        lo[k] = pmin[k] - pad
        span[k] = pmax[k] + pad - lo[k]
    cell = max(pad, 1e-12)
    dims = np.empty(3, np.int64)
    while True:
        for k in range(3):
            dims[k] = int(span[k] / cell) + 1
        if dims[0] * dims[1] * dims[2] <= 8 * n + 4096:
            break
        cell *= 1.25
    return lo, cell, dims


@njit(cache=True, fastmath=False, inline="always")
def _frame_key(lo, cell, dims, p0, p1, p2):
    """The cell key of the point (p0, p1, p2) in the grid (lo, cell, dims) of :func:`_frame`."""
    i = min(int((p0 - lo[0]) / cell), dims[0] - 1)
    j = min(int((p1 - lo[1]) / cell), dims[1] - 1)
    k = min(int((p2 - lo[2]) / cell), dims[2] - 1)
    return i + dims[0] * (j + dims[1] * k)
