"""Run one xatlas ``Generate`` and destroy its atlas without xatlas's shutdown deadlock.

Why this exists: xatlas (jpcy/xatlas at f700c77, vendored by the ``xatlas`` 0.0.11 wheel)
gives every ``Atlas`` a task scheduler with ``hardware_concurrency() - 1`` worker threads. Its
destructor sets each worker's ``wakeup`` flag and calls ``notify_one`` *without holding the
worker's mutex*, then joins the thread. A worker that has just finished its last task checks
the flag (false) and then blocks in ``pthread_cond_wait``; a notify that lands between that
check and the block is lost, and the join waits forever while holding the GIL. We saw it once
in CI: an xdist worker stuck in ``Atlas`` teardown inside ``unwrap`` for nine minutes, futex
waits on every thread, no CPU used.

The window only exists while a worker is still on its way back to sleep. So before dropping an
atlas we wait until every thread xatlas started for it is asleep in the kernel (state ``S`` in
``/proc/self/task/<tid>/stat``): a thread asleep on the condition variable is woken by the
destructor's notify, mutex or not. If that cannot be confirmed within ``SETTLE_TIMEOUT`` we
keep the atlas alive (a parked thread and its memory) rather than risk the hang, and count it
in ``leaked_atlases()``. Without ``/proc`` (not Linux) the check is skipped.
"""
from __future__ import annotations

import os
import time
from typing import Any

SETTLE_TIMEOUT = 2.0      # seconds; a worker goes back to sleep within microseconds
_POLL = 0.0002

_KEPT: list[Any] = []     # atlases whose workers never showed asleep (never destroyed)


def _tasks() -> set[str] | None:
    try:
        return set(os.listdir("/proc/self/task"))
    except OSError:
        return None


def thread_state(tid: str) -> str | None:
    """The kernel's one-letter state of thread ``tid`` of this process (``None``: gone)."""
    try:
        with open(f"/proc/self/task/{tid}/stat", "rb") as fh:
            stat = fh.read().decode("ascii", "replace")
    except OSError:
        return None
    # the name in parentheses may hold spaces or ')' itself: the state follows the last ')'
    return stat.rsplit(")", 1)[1].split()[0]


def wait_asleep(tids: set[str], timeout: float = SETTLE_TIMEOUT) -> bool:
    """Wait until every thread in ``tids`` is asleep (``S``) or gone; False on timeout."""
    deadline = time.monotonic() + timeout
    while True:
        states = [thread_state(t) for t in tids]
        if all(s in (None, "S") for s in states):
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(_POLL)


def release(atlas: Any, workers: set[str] | None, timeout: float = SETTLE_TIMEOUT) -> None:
    """Drop the caller's last reference only after ``atlas``'s workers sleep; else keep it.

    The caller must hold no other reference to ``atlas`` after this call.
    """
    if workers and not wait_asleep(workers, timeout):
        _KEPT.append(atlas)


def leaked_atlases() -> int:
    """How many atlases were kept alive because their workers never showed asleep."""
    return len(_KEPT)


def generate(vertices: Any, faces: Any, chart_options: Any, pack_options: Any
             ) -> tuple[int, int, int, tuple[Any, Any, Any]]:
    """One xatlas run on one mesh.

    Parameters
    ----------
    vertices : (n, 3) float32
    faces : (m, 3) uint32
    chart_options, pack_options : xatlas.ChartOptions, xatlas.PackOptions

    Returns
    -------
    (width, height, chart_count, (vmap, indices, uv))
        The atlas's size in texels, its chart count and ``Atlas.get_mesh(0)``.
    """
    import xatlas

    before = _tasks()
    atlas = xatlas.Atlas()
    after = _tasks()
    workers = None if before is None or after is None else after - before
    try:
        atlas.add_mesh(vertices, faces)
        atlas.generate(chart_options=chart_options, pack_options=pack_options)
        result = (int(atlas.width), int(atlas.height), int(atlas.chart_count), atlas.get_mesh(0))
    finally:
        release(atlas, workers)
        del atlas
    return result
