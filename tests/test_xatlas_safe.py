"""xatlas teardown without its shutdown deadlock (foldgen/bake/_xatlas_safe.py)."""
from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from foldgen.bake import _xatlas_safe as xs

linux = pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs /proc (Linux)")


def _grid(k=6):
    xs_, ys = np.meshgrid(np.linspace(0, 1, k), np.linspace(0, 1, k))
    v = np.stack([xs_.ravel(), ys.ravel(), 0.1 * np.sin(3 * xs_.ravel())], 1).astype(np.float32)
    f = []
    for j in range(k - 1):
        for i in range(k - 1):
            a = j * k + i
            f += [[a, a + 1, a + k], [a + 1, a + k + 1, a + k]]
    return v, np.array(f, np.uint32)


@linux
def test_thread_state_reads_sleeping_and_running_threads():
    gate = threading.Event()
    started = threading.Event()

    def sleeper():
        started.set()
        gate.wait()

    t = threading.Thread(target=sleeper)
    t.start()
    started.wait()
    try:
        tid = str(t.native_id)
        assert xs.wait_asleep({tid}, timeout=2.0)
        assert xs.thread_state(tid) == "S"
        # this thread is running while it reads its own state
        me = str(threading.get_native_id())
        assert xs.thread_state(me) == "R"
        assert not xs.wait_asleep({me}, timeout=0.02)
    finally:
        gate.set()
        t.join()
    # join returns when the thread's exit is signalled; the kernel drops its /proc entry a
    # moment later (seen once in a clean-clone run: state R right after the join)
    deadline = time.monotonic() + 2.0
    while xs.thread_state(tid) is not None and time.monotonic() < deadline:
        time.sleep(0.001)
    assert xs.thread_state(tid) is None          # gone counts as safe
    assert xs.wait_asleep({tid}, timeout=0.0)


@linux
def test_release_keeps_an_atlas_whose_worker_is_not_asleep():
    kept = xs.leaked_atlases()
    token = object()
    xs.release(token, {str(threading.get_native_id())}, timeout=0.02)
    assert xs.leaked_atlases() == kept + 1 and xs._KEPT[-1] is token
    xs._KEPT.pop()
    xs.release(token, set(), timeout=0.02)        # no workers: nothing kept
    assert xs.leaked_atlases() == kept


@linux
def test_many_generates_join_their_workers_and_match_plain_xatlas():
    import xatlas

    v, f = _grid()
    threads = len(os.listdir("/proc/self/task"))
    kept = xs.leaked_atlases()
    first = None
    for _ in range(150):
        w, h, charts, (vmap, idx, uv) = xs.generate(v, f, xatlas.ChartOptions(), xatlas.PackOptions())
        assert w > 0 and h > 0 and charts >= 1
        if first is None:
            first = (w, h, charts, vmap.copy(), idx.copy(), uv.copy())
    assert len(os.listdir("/proc/self/task")) == threads   # every worker joined
    assert xs.leaked_atlases() == kept
    before = set(os.listdir("/proc/self/task"))
    plain = xatlas.Atlas()
    workers = set(os.listdir("/proc/self/task")) - before
    assert workers                      # xatlas starts its own threads (the ones that can hang)
    plain.add_mesh(v, f)
    plain.generate(chart_options=xatlas.ChartOptions(), pack_options=xatlas.PackOptions())
    pv, pi, pu = plain.get_mesh(0)
    assert (plain.width, plain.height, plain.chart_count) == first[:3]
    assert np.array_equal(pv, first[3]) and np.array_equal(pi, first[4]) and np.array_equal(pu, first[5])
    # dropped only once its workers sleep, as the module does
    assert xs.wait_asleep(workers)
    del plain
