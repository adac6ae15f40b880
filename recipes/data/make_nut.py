"""Write nut.obj and nut-core.obj: a coarse hexagonal nut (genus 1) for recipes/paint-strokes.toml.

nut.obj is the paint layer (paper Fig. 3); nut-core.obj is the same nut offset inward by
CORE_OFFSET, the rigid collider just inside the layer.

The surface is a periodic grid: 24 angles around z times a 12-point closed profile (outer wall,
top face, hole wall, bottom face), so it is welded, manifold and outward-oriented by
construction. foldgen refines it to the recipe's edge length when it loads it.
Run: python recipes/data/make_nut.py  (writes recipes/data/nut.obj beside this file)
"""
from pathlib import Path

import numpy as np

R_HEX, R_HOLE, HEIGHT = 0.3, 0.14, 0.25
CORE_OFFSET = 0.006
N_ANGLE, SEG = 24, 3


def hex_radius(theta, apothem):
    sector = np.mod(theta, np.pi / 3) - np.pi / 6
    return apothem / np.cos(sector)


def profile(theta, offset):
    """(P, 2) points (radius, z) of the closed cross-section profile, counter-clockwise."""
    ro, h = hex_radius(theta, R_HEX * np.cos(np.pi / 6) - offset), HEIGHT / 2 - offset
    r_hole = R_HOLE + offset
    t = np.arange(SEG) / SEG
    outer = np.stack([np.full(SEG, ro), -h + 2 * h * t], 1)          # up the outer wall
    top = np.stack([ro + (r_hole - ro) * t, np.full(SEG, h)], 1)      # inward over the top
    inner = np.stack([np.full(SEG, r_hole), h - 2 * h * t], 1)        # down the hole
    bottom = np.stack([r_hole + (ro - r_hole) * t, np.full(SEG, -h)], 1)
    return np.vstack([outer, top, inner, bottom])


def write_nut(out, offset):
    thetas = 2 * np.pi * np.arange(N_ANGLE) / N_ANGLE
    prof = np.stack([profile(t, offset) for t in thetas])                     # (A, P, 2)
    n_prof = prof.shape[1]
    verts = np.stack([prof[..., 0] * np.cos(thetas)[:, None],
                      prof[..., 0] * np.sin(thetas)[:, None], prof[..., 1]], -1).reshape(-1, 3)
    idx = lambda i, j: (i % N_ANGLE) * n_prof + (j % n_prof)
    uv_idx = lambda i, j: i * (n_prof + 1) + j                        # (A+1) x (P+1) UV grid
    uvs = [(i / N_ANGLE, j / n_prof) for i in range(N_ANGLE + 1) for j in range(n_prof + 1)]
    faces = []
    for i in range(N_ANGLE):
        for j in range(n_prof):
            a, b, c, d = (i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)
            # Going +theta then +profile: outward normal is (d/dtheta) x (d/dprofile).
            tris = [(a, b, c), (a, c, d)] if (i + j) % 2 == 0 else [(a, b, d), (b, c, d)]
            faces.extend(tris)
    with out.open("w") as fh:
        fh.write("# hexagonal nut for foldgen recipes/paint-strokes.toml (make_nut.py)\n")
        for v in verts:
            fh.write(f"v {v[0]:.6f} {v[1]:.6f} {v[2]:.6f}\n")
        for u, w in uvs:
            fh.write(f"vt {u:.6f} {w:.6f}\n")
        for tri in faces:
            fh.write("f " + " ".join(f"{idx(*p) + 1}/{uv_idx(*p) + 1}" for p in tri) + "\n")
    print(f"wrote {out}: {len(verts)} vertices, {len(faces)} faces")


def main():
    write_nut(Path(__file__).with_name("nut.obj"), 0.0)
    write_nut(Path(__file__).with_name("nut-core.obj"), CORE_OFFSET)


if __name__ == "__main__":
    main()
