"""Synthetic folded surfaces for the bake's and the look-dev tests and benchmarks (no solver).

Both have analytic folds of a given wavelength and amplitude, so the bake can be checked before
(and independently of) the solver's output. Test data, not part of foldgen: benchmarks/bake.py
and benchmarks/render.py import it from here too (moved from foldgen/bake/synthetic.py, #14).
"""
from __future__ import annotations

import numpy as np


def grid_faces(rows, cols, wrap_cols=False, wrap_rows=False):
    """Two triangles per cell of a rows x cols vertex grid (counter-clockwise seen from +z)."""
    r = np.arange(rows if wrap_rows else rows - 1)
    c = np.arange(cols if wrap_cols else cols - 1)
    rr, cc = np.meshgrid(r, c, indexing="ij")
    a = rr * cols + cc
    b = rr * cols + (cc + 1) % cols
    d = ((rr + 1) % rows) * cols + cc
    e = ((rr + 1) % rows) * cols + (cc + 1) % cols
    return np.concatenate([np.stack([a, b, e], -1).reshape(-1, 3),
                           np.stack([a, e, d], -1).reshape(-1, 3)]).astype(np.int32)


def folded_sheet(n=160, size=1.0, wavelength=0.05, amplitude=0.01):
    """A ``size`` x ``size`` sheet in z = 0 with folds of ``wavelength`` along x.

    Heights ``amplitude * sin(2 pi x / wavelength) * cos(2 pi y / (7 wavelength))``: parallel folds
    whose crests wander, so the surface is not a developable ruled one.

    Returns
    -------
    folded : (n², 3) float64, base : (n², 3) float64, faces : (2 (n-1)², 3) int32,
    corner_uv : (2 (n-1)², 3, 2) float64
        The folded and the flat sheet share faces; UVs map the sheet onto [0, 1]².
    """
    t = np.linspace(-size / 2, size / 2, n)
    x, y = np.meshgrid(t, t)
    z = amplitude * np.sin(2 * np.pi * x / wavelength) * np.cos(2 * np.pi * y / (7 * wavelength))
    base = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], 1)
    folded = base.copy()
    folded[:, 2] = z.ravel()
    faces = grid_faces(n, n)
    uv = base[:, :2] / size + 0.5
    return folded, base, faces, uv[faces]


def folded_torus(n_major=400, n_minor=64, major_radius=0.5, minor_radius=0.15, wavelength=0.05,
                 amplitude=0.008):
    """A closed torus whose tube is folded radially with crests across the tube.

    Returns
    -------
    vertices : (n_major n_minor, 3) float64, faces : (2 n_major n_minor, 3) int32
    """
    th = np.linspace(0, 2 * np.pi, n_major, endpoint=False)
    ph = np.linspace(0, 2 * np.pi, n_minor, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    waves = max(1, round(2 * np.pi * major_radius / wavelength))
    r = minor_radius + amplitude * np.sin(waves * T) * np.cos(3 * P)
    ring = major_radius + r * np.cos(P)
    v = np.stack([ring * np.cos(T), ring * np.sin(T), r * np.sin(P)], -1).reshape(-1, 3)
    # Reversed so that normals point out of the tube.
    return v, np.ascontiguousarray(grid_faces(n_major, n_minor, wrap_cols=True, wrap_rows=True)[:, ::-1])
