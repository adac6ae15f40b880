"""Plain, slow numpy references of each solver force, and small test meshes.

Written triangle by triangle from the equations (paper 4.1–4.6, Desbrun 1999), independently of
foldgen/solver/forces.py and kernels.py, so the fast versions can be checked against them.
"""
from __future__ import annotations

import numpy as np


# ------------------------------------------------------------------------------ meshes
def grid_mesh(nx, ny, size=(1.0, 1.0)):
    """Grid in z = 0 centred at the origin, diagonals alternating (checkerboard).

    Returns vertices (nx*ny, 3), faces int32 (counter-clockwise seen from +z).
    """
    xs = np.linspace(-size[0] / 2, size[0] / 2, nx)
    ys = np.linspace(-size[1] / 2, size[1] / 2, ny)
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    vertices = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    faces = []
    for j in range(ny - 1):
        for i in range(nx - 1):
            a = j * nx + i
            b, c, d = a + 1, a + nx + 1, a + nx
            if (i + j) % 2 == 0:
                faces += [(a, b, c), (a, c, d)]
            else:
                faces += [(a, b, d), (b, c, d)]
    return vertices, np.asarray(faces, dtype=np.int32)


def icosphere(subdivisions, radius=1.0):
    """Geodesic sphere (outward counter-clockwise faces)."""
    t = (1 + 5 ** 0.5) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
         (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    faces = list(f)
    for _ in range(subdivisions):
        cache = {}

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                p = verts[a] + verts[b]
                verts.append(p / np.linalg.norm(p))
                cache[key] = len(verts) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return np.array(verts) * radius, np.asarray(faces, dtype=np.int32)


# --------------------------------------------------------------------------- references
def rest_triangle_gradients(l01, l12, l20):
    """Basis gradients (3,2) and area of a 2D triangle with the given side lengths."""
    x = (l01**2 + l20**2 - l12**2) / (2 * l01)
    y = np.sqrt(l20**2 - x**2)
    p = np.array([[0.0, 0.0], [l01, 0.0], [x, y]])
    area = 0.5 * abs((p[1] - p[0])[0] * (p[2] - p[0])[1] - (p[1] - p[0])[1] * (p[2] - p[0])[0])
    grads = np.zeros((3, 2))
    for j in range(3):
        # ∇φ_j is perpendicular to the opposite edge, pointing to corner j, of length 1/h_j.
        a, b = p[(j + 1) % 3], p[(j + 2) % 3]
        e = b - a
        nrm = np.array([-e[1], e[0]])
        if np.dot(nrm, p[j] - a) < 0:
            nrm = -nrm
        grads[j] = nrm / (2 * area)
    return grads, area


def membrane_reference(x, faces, face_rest_lengths, lam, mu):
    """Unprojected membrane force (n,3) and energy from eqs. 4.1–4.3, one triangle at a time.

    ``face_rest_lengths`` (m,3): rest lengths of edges (0,1), (1,2), (2,0) of each face.
    """
    force = np.zeros_like(x)
    energy = 0.0
    for f, tri in enumerate(faces):
        grads, a0 = rest_triangle_gradients(*face_rest_lengths[f])
        F = sum(np.outer(x[tri[j]], grads[j]) for j in range(3))
        eps = F.T @ F - np.eye(2)                 # paper's strain (4.1), no ½
        sigma = lam * np.trace(eps) * np.eye(2) + 2 * mu * eps
        for i in range(3):
            acc = np.zeros(3)
            for j in range(3):
                acc += x[tri[j]] * (grads[i] @ sigma @ grads[j])
            force[tri[i]] += -(a0 / 2) * acc      # (4.3)
        E = 0.5 * eps
        energy += a0 * (lam / 2 * np.trace(E) ** 2 + mu * np.sum(E * E))
    return force, energy


def mean_curvature_reference(x, faces):
    """Interior cotangent mean curvature κ = ½ K·N, K = (1/2A) Σ (cot α + cot β)(x_i − x_j),
    A = mixed Voronoi area (Meyer 2003), N = area-weighted normal. Returns kappa, normal."""
    n = len(x)
    K = np.zeros((n, 3))
    A = np.zeros(n)
    N = np.zeros((n, 3))
    for tri in faces:
        p = x[tri]
        c = np.cross(p[1] - p[0], p[2] - p[0])
        area = 0.5 * np.linalg.norm(c)
        cots = []
        for k in range(3):
            u, w = p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]
            cots.append(np.dot(u, w) / np.linalg.norm(np.cross(u, w)))
        for k in range(3):
            P, Q, R = p[k], p[(k + 1) % 3], p[(k + 2) % 3]
            if min(cots) >= 0:
                A[tri[k]] += (np.sum((P - R) ** 2) * cots[(k + 1) % 3]
                              + np.sum((P - Q) ** 2) * cots[(k + 2) % 3]) / 8
            else:
                A[tri[k]] += area / 2 if cots[k] < 0 else area / 4
        for k in range(3):
            N[tri[k]] += c
            i, j = tri[(k + 1) % 3], tri[(k + 2) % 3]
            u, w = x[i] - x[tri[k]], x[j] - x[tri[k]]
            cot = np.dot(u, w) / np.linalg.norm(np.cross(u, w))
            K[i] += cot * (x[i] - x[j])
            K[j] += cot * (x[j] - x[i])
    N /= np.linalg.norm(N, axis=1)[:, None]
    K /= (2 * A)[:, None]
    return 0.5 * np.einsum("nc,nc->n", K, N), N


def areal_compression_reference(x, faces, face_rest_area):
    """C_a per vertex (4.6) by explicit loops over each vertex's triangles."""
    n = len(x)
    out = np.zeros(n)
    for v in range(n):
        a0 = a = 0.0
        for f, tri in enumerate(faces):
            if v in tri:
                p = x[tri]
                a += 0.5 * np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0]))
                a0 += face_rest_area[f]
        out[v] = (a0 - a) / a0 if a0 > 0 else 0.0
    return out


def tarp_problem(wavelength=0.1, per_wavelength=8, factor=1.5, angle_deg=0.0, size=1.0):
    """The paper's tarp (Fig. 6 left): square grid in z = 0, left/right edges to pin,
    unidirectional growth ×``factor`` along the direction at ``angle_deg`` from x.

    Returns vertices, faces, edge_rest_length, vertex_direction (n,3), pin mask (n,).
    """
    from foldgen.surface.topology import mesh_edges

    h = wavelength / per_wavelength
    n = int(round(size / h)) + 1
    v, f = grid_mesh(n, n, size=(size, size))
    edges, _ = mesh_edges(f)
    d = np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg)), 0.0])
    e = v[edges[:, 1]] - v[edges[:, 0]]
    length = np.linalg.norm(e, axis=1)
    cos = (e @ d) / length
    rest = length * np.sqrt(1.0 + (factor**2 - 1.0) * cos**2)
    pins = np.isclose(np.abs(v[:, 0]), size / 2)
    return v, f, rest, np.tile(d, (len(v), 1)), pins
