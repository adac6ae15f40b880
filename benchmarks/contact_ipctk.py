"""The IPC Toolkit (``ipctk``) against foldgen's own contact search (#12 item 2: "evaluate it
against the grid you have").

    PYTHONPATH=/path/to/ipctk .venv/bin/python benchmarks/contact_ipctk.py RUN_DIR [RUN_DIR ...]
                                           [--repeat 5] [--threads 1]

Each RUN_DIR is a foldgen variant folder (``rest.ply`` and ``folded.ply``: e.g. ``foldgen run
recipes/robustness/mesh.toml`` with a robustness case's ``--set`` overrides). For each, at the
folded positions, it prints CPU milliseconds per call (best of ``--repeat``) and what each
finds:

- **broad phase**: foldgen's full pair listing (``SelfContact.update`` on a fresh layer:
  uniform-grid scan plus exact vertex–triangle and edge–edge distances, the pairs within each
  pair's own reach) against ``ipctk.Candidates.build`` with its broad phases (HashGrid,
  SweepAndPrune, LBVH, BruteForce on small meshes), boxes inflated by the largest reach of
  foldgen's lists so that ipctk's candidates include every pair foldgen lists (its candidates
  are box overlaps, not distances: the count column shows how many more it hands on);
- **continuous collision detection**: ``ipctk.compute_collision_free_stepsize`` for a step of
  half the contact thickness per vertex in a random direction from the folded positions (the
  size of a FIRE step under foldgen's step cap), the ingredient a line search that never
  creates an intersection would call once per trial step, and ``is_step_collision_free``;
- **intersection test**: ``ipctk.has_intersections`` against
  ``foldgen.analysis.intersect.intersecting_pairs`` (which lists them).

ipctk is not a foldgen dependency: this only measures whether it should become one. It is
run with ``--threads`` TBB threads (1 by default: foldgen's kernels are single-threaded).
CCD assumes the start is free of intersections; on a mesh that crosses itself at rest (the
teapot) the step size is reported but means little, and the row says so.
"""
from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _best(fn, repeat):
    """(best CPU ms of ``repeat`` calls, last result)."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return 1000.0 * best, out


def _load(run):
    import trimesh

    rest = trimesh.load(Path(run) / "rest.ply", process=False)
    folded = trimesh.load(Path(run) / "folded.ply", process=False)
    return (np.asarray(rest.vertices, np.float64), np.asarray(folded.vertices, np.float64),
            np.asarray(rest.faces, np.int64))


def evaluate(run, repeat=5):
    """Rows ``(what, method, ms, found)`` for one run folder."""
    import ipctk

    from foldgen.analysis.intersect import intersecting_pairs
    from foldgen.solver.self_contact import SelfContact

    base, x, faces = _load(run)
    rows = []

    def foldgen_lists():
        layer = SelfContact(base, faces, stiffness=1.0, thickness=0.5)
        layer.update(x)
        return layer

    ms, layer = _best(foldgen_lists, repeat)
    rows.append(("broad phase", "foldgen grid + exact distances", ms,
                 f"{len(layer.pair_vertex):,} vertex–triangle + {len(layer.pair_edge):,} "
                 "edge–edge pairs"))
    # the largest reach of a listed pair: two sides' ½ thickness + skin
    reach = float(2.0 * layer.reach.max())
    edges = ipctk.edges(faces)
    mesh = ipctk.CollisionMesh(base, edges, faces)
    xf = np.asfortranarray(x)
    phases = [("HashGrid", ipctk.HashGrid), ("SweepAndPrune", ipctk.SweepAndPrune),
              ("LBVH", ipctk.LBVH)]
    if len(x) <= 3000:
        phases.append(("BruteForce", ipctk.BruteForce))
    for name, cls in phases:
        def build(cls=cls):
            c = ipctk.Candidates()
            c.build(mesh, xf, reach, broad_phase=cls())
            return c
        ms, cand = _best(build, repeat)
        rows.append(("broad phase", f"ipctk {name}, inflation {reach * 1000:.2f} mm", ms,
                     f"{len(cand.fv_candidates):,} face–vertex, {len(cand.ee_candidates):,} "
                     "edge–edge box overlaps"))
    crossing = intersecting_pairs(x, faces)
    rng = np.random.default_rng(0)
    step = rng.normal(size=x.shape)
    step *= (0.5 * layer.vertex_thickness / np.linalg.norm(step, axis=1))[:, None]
    x1 = np.asfortranarray(x + step)
    note = "" if not len(crossing) else " (the start crosses itself: not meaningful)"
    ms, alpha = _best(lambda: ipctk.compute_collision_free_stepsize(
        mesh, xf, x1, broad_phase=ipctk.HashGrid()), max(1, repeat // 2))
    rows.append(("CCD", "ipctk compute_collision_free_stepsize (HashGrid, TightInclusion)", ms,
                 f"step {alpha:.3g}{note}"))
    ms, free = _best(lambda: ipctk.is_step_collision_free(mesh, xf, x1,
                                                          broad_phase=ipctk.HashGrid()),
                     max(1, repeat // 2))
    rows.append(("CCD", "ipctk is_step_collision_free", ms, f"{free}{note}"))
    ms, pairs = _best(lambda: intersecting_pairs(x, faces), repeat)
    rows.append(("intersections", "foldgen intersecting_pairs (lists them)", ms,
                 f"{len(pairs):,} pairs"))
    ms, hit = _best(lambda: ipctk.has_intersections(mesh, xf, broad_phase=ipctk.HashGrid()),
                    repeat)
    rows.append(("intersections", "ipctk has_intersections (yes/no)", ms, str(hit)))
    return len(x), len(faces), reach, rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="foldgen variant folders with rest.ply, folded.ply")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1, help="ipctk's TBB threads")
    args = ap.parse_args(argv)
    try:
        import ipctk
    except ImportError:
        print("ipctk is not importable: pip install ipctk (it is not a foldgen dependency)")
        return 2
    ipctk.set_num_threads(args.threads)
    import os

    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}, python {platform.python_version()}, "
          f"ipctk {getattr(ipctk, '__version__', '?')} on {args.threads} thread(s); CPU ms per "
          f"call, best of {args.repeat}")
    for run in args.runs:
        n, m, reach, rows = evaluate(run, args.repeat)
        print(f"\n{run}: {n:,} vertices, {m:,} faces, largest pair reach {reach * 1000:.2f} mm\n")
        print("| part | method | CPU ms | found |\n|---|---|---:|---|")
        for what, method, ms, found in rows:
            print(f"| {what} | {method} | {ms:.1f} | {found} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
