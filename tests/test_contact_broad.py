"""The broad phase kept between the self-contact layer's partial updates (#12).

contact_grid.py holds items by their grown boxes in a hashed grid that an update only moves
the moved items in; contact_partial.BroadPhase scans the partial updates' pairs over three such
grids. Here: the grid finds every item whose box overlaps a query's, after many moves (items
leaving their cells, buckets moving to the arena, the arena running out and the grid built
again), and a layer scanning over the kept grids lists exactly, to the bit and in the same
order, what the per-update grids list, update after update on an uneven crumpled mesh (so its
forces and its solve are the same).
"""
import numpy as np
import pytest

from foldgen.solver import self_contact as SC
from foldgen.solver.contact_grid import _bucket, _cell, _grid_build, _grid_move, table_mask
from foldgen.solver.self_contact import SelfContact

from test_self_contact_scan import uneven_crumpled_sheet


def _found(state, inv_c, mask, lo, hi):
    """The items in the cells of the box ``lo``, ``hi`` (3,) of a grid (set)."""
    cells, table, sid, sdat, top = state
    out = set()
    for i in range(_cell(lo[0], inv_c), _cell(hi[0], inv_c) + 1):
        for j in range(_cell(lo[1], inv_c), _cell(hi[1], inv_c) + 1):
            for k in range(_cell(lo[2], inv_c), _cell(hi[2], inv_c) + 1):
                b = _bucket(i, j, k, mask)
                out.update(sid[table[b, 0]:table[b, 0] + table[b, 2]].tolist())
    return out


def _boxes(rng, centres, size):
    half = rng.uniform(0.2, 1.0, size=centres.shape) * size
    return centres - half, centres + half


def test_the_grid_finds_every_overlapping_box_after_many_moves():
    rng = np.random.default_rng(3)
    n = 400
    centres = rng.uniform(-1.0, 1.0, size=(n, 3))
    lo, hi = _boxes(rng, centres, 0.08)
    data = np.zeros((n, 7))
    data[:, 0] = np.arange(n)                       # the data travels with the item
    inv_c = 1.0 / 0.1
    mask = table_mask(8 * n)
    state = _grid_build(lo, hi, data, inv_c, mask)
    builds = 1
    relocated = False
    for step in range(60):
        items = np.sort(rng.choice(n, 60, replace=False))
        # most move a little, some far (into other cells; the whole cloud drifts)
        move = rng.normal(scale=0.02, size=(60, 3)) + 0.01 * step
        move[::7] += rng.normal(scale=0.6, size=move[::7].shape)
        centres[items] += move
        lo[items], hi[items] = _boxes(rng, centres[items], 0.08)
        cells, table, sid, sdat, top = state
        top_before = int(top[0])
        if not _grid_move(items, lo[items], hi[items], data[items], cells, table, sid, sdat, top,
                          inv_c, mask):
            state = _grid_build(lo, hi, data, inv_c, mask)
            builds += 1
        else:
            relocated |= int(top[0]) > top_before
        cells, table, sid, sdat, top = state
        assert table[:, 2].sum() == np.count_nonzero(sid >= 0)      # no lost or stale slot
        # every slot's data is its item's
        used = sid >= 0
        assert np.array_equal(sdat[used, 0], sid[used].astype(float))
        for _ in range(10):
            q = rng.integers(n)
            found = _found(state, inv_c, mask, lo[q], hi[q])
            overlap = np.flatnonzero(np.all((lo <= hi[q]) & (hi >= lo[q]), axis=1))
            assert set(overlap.tolist()) <= found
    assert relocated and builds > 1         # both the arena and a new build were used


def _replay(broad, seed=2, steps=40):
    """Pair lists, diag, forces and energy after each of ``steps`` moves of an uneven crumpled
    sheet (a few vertices past their skin, all a little, the whole sheet drifting)."""
    rest, x, f = uneven_crumpled_sheet(seed=seed)
    old = SC.BROAD_PHASE, SC.SCAN
    # the kept grids are the frame scans' (SCAN "cells" scans without them)
    SC.BROAD_PHASE, SC.SCAN = broad, "frame"
    try:
        sc = SelfContact(rest, f, stiffness=3.0)
        rng = np.random.default_rng(7)
        skin = sc.vertex_skin[:, None]
        out = []
        for step in range(steps):
            x = x + rng.normal(scale=0.1, size=x.shape) * skin + [2e-4, -1e-4, 0.0]
            few = rng.choice(len(x), 12, replace=False)
            x[few] += rng.normal(scale=1.5, size=(12, 3)) * skin[few]
            e, force = sc.energy_and_force(x)
            out.append((sc.pair_vertex.copy(), sc.pair_triangle.copy(),
                        sc.pair_thickness.copy(), sc.pair_weight.copy(), sc.pair_edge.copy(),
                        sc.pair_edge_thickness.copy(), sc.pair_edge_weight.copy(),
                        sc.diag.copy(), force.copy(), e))
        return out, sc
    finally:
        SC.BROAD_PHASE, SC.SCAN = old


def test_kept_grids_list_exactly_what_the_per_update_grids_list():
    kept, sc = _replay(True)
    built, _ = _replay(False)
    assert sc.partial_builds >= 30 and sc._broad.edges.builds >= 1     # kept grids used
    assert len(kept[-1][0]) > 100 and len(kept[-1][4]) > 300     # pairs beyond the two-ring
    for step, (a, b) in enumerate(zip(kept, built)):
        for u, v in zip(a, b):
            assert np.array_equal(u, v), f"update {step} differs"


@pytest.mark.parametrize("spacing", ["thickness", "mean", "floor"])
def test_partial_updates_over_kept_grids_list_what_a_full_scan_lists(monkeypatch, spacing):
    # whatever the skin: after partial updates over the kept grids, the lists are those of a
    # full scan at the references
    monkeypatch.setattr(SC, "SKIN_SPACING", spacing)
    kept, sc = _replay(True, seed=4, steps=25)
    assert sc.partial_builds >= 15
    rest, _, f = uneven_crumpled_sheet(seed=4)
    full = SelfContact(rest, f, stiffness=3.0)
    full._rebuild(np.ascontiguousarray(sc._x_built))
    vt = set(zip(sc.pair_vertex.tolist(), sc.pair_triangle.tolist()))
    vt_full = set(zip(full.pair_vertex.tolist(), full.pair_triangle.tolist()))
    assert vt == vt_full
    assert set(map(tuple, sc.pair_edge.tolist())) == set(map(tuple, full.pair_edge.tolist()))
