"""Derived copies of ../shared/meshes/{teapot,suzanne}.obj that foldgen can load.

foldgen.surface.io.load_mesh refuses both originals (and does not repair them):
- teapot.obj: "1 non-manifold vertex where separate fans of faces touch (bow-ties) at
  vertex ids 373";
- suzanne.obj: "1 non-manifold edge shared by more than two faces (up to 3) at vertex ids
  70, 138" (and, that face dropped, two bow-tie vertices).
The copies are triangulated, welded as foldgen welds (1e-9 of the diagonal), faces beyond the
second on an edge dropped, and each extra fan at a bow-tie given its own vertex moved 2 % of
the way to the fan's centroid (a copy in place would be merged back on load).
Only positions and faces are written (the originals have no UVs). Run from the repository
root:  .venv/bin/python tests/data/robustness/make_fixed_meshes.py
"""
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SRC = HERE.parents[2].parent / "shared" / "meshes"


def read_obj(path):
    v, f = [], []
    for line in path.read_text().splitlines():
        t = line.split()
        if not t:
            continue
        if t[0] == "v":
            v.append([float(x) for x in t[1:4]])
        elif t[0] == "f":
            idx = [int(x.split("/")[0]) - 1 for x in t[1:]]
            for k in range(1, len(idx) - 1):           # fan triangulation
                f.append([idx[0], idx[k], idx[k + 1]])
    return np.array(v), np.array(f)


def write_obj(path, v, f, note):
    lines = [f"# {note}"] + [f"v {a:.9g} {b:.9g} {c:.9g}" for a, b, c in v]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    path.write_text("\n".join(lines) + "\n")


def weld(v, f):
    """Merge vertices at the same position (as foldgen's load does, 1e-9 of the diagonal)."""
    tol = 1e-9 * np.linalg.norm(v.max(0) - v.min(0))
    key = np.round(v / tol).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return v[first], inverse.ravel()[f]


def drop_extra_faces(f):
    """Faces beyond the second on any edge are dropped (the later ones in file order)."""
    seen, keep = {}, np.ones(len(f), bool)
    for i, t in enumerate(f):
        es = [tuple(sorted((t[k], t[(k + 1) % 3]))) for k in range(3)]
        if any(seen.get(e, 0) >= 2 for e in es):
            keep[i] = False
            continue
        for e in es:
            seen[e] = seen.get(e, 0) + 1
    return f[keep], int((~keep).sum())


def split_bowties(v, f):
    """Give every fan of faces round a bow-tie vertex but the first its own copy, moved 2 %
    of the way to that fan's centroid (a copy at the same position would be merged back)."""
    v, f = v.copy(), f.copy()
    n_split = 0
    for vid in range(len(v)):
        around = np.flatnonzero((f == vid).any(axis=1))
        if len(around) < 2:
            continue
        fans, left = [], set(around.tolist())
        while left:
            stack, fan = [left.pop()], set()
            while stack:
                i = stack.pop()
                fan.add(i)
                others = set(f[i].tolist()) - {vid}
                for j in list(left):
                    if others & (set(f[j].tolist()) - {vid}):
                        left.discard(j)
                        stack.append(j)
            fans.append(sorted(fan))
        for fan in fans[1:]:
            centroid = v[f[fan]].reshape(-1, 3).mean(axis=0)
            v = np.vstack([v, v[vid] + 0.02 * (centroid - v[vid])])
            for i in fan:
                f[i][f[i] == vid] = len(v) - 1
            n_split += 1
    return v, f, n_split


def fix(v, f):
    v, f = weld(v, f)
    f, dropped = drop_extra_faces(f)
    v, f, split = split_bowties(v, f)
    return v, f, f"welded, {dropped} face(s) beyond two on an edge dropped, {split} bow-tie fan(s) split"


def main():
    for name in ("teapot", "suzanne"):
        v, f = read_obj(SRC / f"{name}.obj")
        v2, f2, note = fix(v, f)
        write_obj(HERE / f"{name}-fixed.obj", v2, f2,
                  f"{name}.obj (common-3d-test-models) triangulated, {note} "
                  "(tests/data/robustness/make_fixed_meshes.py)")
        print(name, note)


if __name__ == "__main__":
    main()
