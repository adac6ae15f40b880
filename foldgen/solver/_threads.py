"""Single-threaded BLAS while the solver runs.

SuperLU's triangular solves (the fold filter) and numpy's dot products call OpenBLAS, whose
worker threads spin for a while after each call. Between the numba kernels that spinning takes a
core from the main thread: measured on the shared 2-core machine, a 12.7k-vertex solve spent
6 ms per call in ``fold_drive`` (0.09 ms alone) and 9 ms per filter solve (2.3 ms alone).
The calls made in the loop are small; one thread loses nothing.
"""
from __future__ import annotations

import contextlib
import ctypes

_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
            "openblas_set_num_threads64_", "openblas_set_num_threads")


def _openblas_libraries():
    """(set, get) function pairs of every OpenBLAS loaded in this process (Linux), else []."""
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({line.split()[-1] for line in fh
                            if "openblas" in line.split()[-1].lower()
                            and ".so" in line.split()[-1]})
    except OSError:
        return []
    found = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _SETTERS:
            getter = name.replace("set_num_threads", "get_num_threads")
            if hasattr(lib, name) and hasattr(lib, getter):
                found.append((getattr(lib, name), getattr(lib, getter)))
                break
    return found


@contextlib.contextmanager
def single_threaded_blas():
    """Run the body with every loaded OpenBLAS at one thread; restores the previous counts."""
    import numpy  # noqa: F401  (make sure numpy's and scipy's BLAS are loaded)
    import scipy.sparse.linalg  # noqa: F401

    libs = _openblas_libraries()
    previous = []
    for setter, getter in libs:
        previous.append(int(getter()))
        setter(1)
    try:
        yield
    finally:
        for (setter, _), n in zip(libs, previous):
            setter(n)
