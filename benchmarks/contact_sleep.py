"""The self-contact layer asleep and awake on one recipe's solve, back to back (#15, s26).

    .venv/bin/python benchmarks/contact_sleep.py [--recipe recipes/tarp.toml] [--repeat 2]
                                                 [--set KEY=VALUE ...]

Solves the recipe (the demo's by default) with ``contact_dormant.DORMANT`` off and on, in
turn, ``--repeat`` times each, in this process (numba's caches warm after the first), and
prints a table: process CPU seconds of the solve, of the layer's pair-list updates (full and
partial, timed around SelfContact._rebuild and _rebuild_near), the updates, the evaluations the
layer slept through and after how many it woke, and the solve's figures (iterations, residual,
λ error, area gain, self-intersections), which should be the same where the awake layer lists
no pair while the other sleeps (docs/solver.md, "A layer that sleeps on flat sheets").
"""
from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def solve_once(recipe_path: Path, overrides: list[str], dormant: bool) -> dict:
    from foldgen.pipeline.contracts import SolveInput
    from foldgen.pipeline.stages import prepare_solve
    from foldgen.recipe import load_recipe
    from foldgen.solver import contact_dormant
    from foldgen.solver import self_contact as SC
    from foldgen.solver.solve import solve

    contact_dormant.DORMANT = dormant
    timing = {"lists": 0.0, "full": 0, "partial": 0}
    full, near = SC.SelfContact._rebuild, SC.SelfContact._rebuild_near

    def timed(method, key):
        def run(self, *args):
            t = time.process_time()
            try:
                return method(self, *args)
            finally:
                if not self.dormant:        # asleep, the rebuilds keep references only
                    timing["lists"] += time.process_time() - t
                timing[key] += 1
        return run

    SC.SelfContact._rebuild = timed(full, "full")
    SC.SelfContact._rebuild_near = timed(near, "partial")
    try:
        recipe = load_recipe(recipe_path, overrides)
        prep = prepare_solve(SolveInput.of(recipe.model))
        t = time.process_time()
        res = solve(prep.surface.vertices, prep.surface.faces, prep.edge_rest_length,
                    **prep.solve_kwargs())
        seconds = time.process_time() - t
    finally:
        SC.SelfContact._rebuild, SC.SelfContact._rebuild_near = full, near
    from foldgen.analysis.intersect import intersecting_pairs

    asleep = (res.self_contact or {}).get("asleep", [])
    return {"dormant": dormant, "seconds": seconds, "lists": timing["lists"],
            "full": timing["full"], "partial": timing["partial"],
            "asleep": sum(a["evaluations_asleep"] for a in asleep),
            "woke": [a["woke_after"] for a in asleep],
            "iterations": int(res.iterations), "residual": float(res.residual),
            "self_intersections": len(intersecting_pairs(res.vertex_position,
                                                         prep.surface.faces))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recipe", type=Path, default=ROOT / "recipes" / "tarp.toml")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a recipe override (repeatable)")
    args = ap.parse_args(argv)
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load {load}, "
          f"python {platform.python_version()}, {args.recipe.name}")
    print("| layer | solve CPU s | list updates CPU s | full / partial updates | "
          "evaluations asleep | woke after | iterations | residual | self-int. |")
    print("|---|---:|---:|---|---:|---|---:|---:|---:|")
    for _ in range(args.repeat):
        for dormant in (False, True):
            r = solve_once(args.recipe, args.set, dormant)
            print(f"| {'may sleep' if dormant else 'awake'} | {r['seconds']:.2f} | "
                  f"{r['lists']:.2f} | {r['full']} / {r['partial']} | {r['asleep']} | "
                  f"{r['woke']} | {r['iterations']} | {r['residual']:.6g} | "
                  f"{r['self_intersections']} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
