"""Time of one full remeshing pass over a 100k-triangle surface (target: under 1 s here).

Three cases on a 1 m × 1 m grid of about 100k triangles (rest metric = 3D metric × 1.2):
- ``steady``: the sizing field the mesh already satisfies (what the solver pays on most calls);
- ``adapt``: a fold band asking for edges half as long in 10 % of the area and twice as long
  around it (tens of thousands of splits and collapses, then flips and sliver removal);
- ``folded``: the adapted mesh after a wavy displacement (amplitude 3 mm, λ = 5 cm across x),
  its rest lengths set to the new 3D lengths (near-isometric, as at equilibrium) and its sizing
  refined for curvature by ``sizing_field``: curvature splits, collapses and flips.

With ``--solve``, also the end-to-end solve of a tarp that grows ×1.5 in a central band
(λ = 0.03 m): from a coarse 0.1 m grid refined by the pipeline where it grows, against a
uniformly fine grid at the same fold resolution (λ/8) — vertices, seconds, measured λ.

Run: ``.venv/bin/python benchmarks/remesh.py`` (add ``--repeat 3``, ``--solve``).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from foldgen.remesh import RemeshParams, RemeshState, edge_measure, remesh_pass, sizing_field
from foldgen.surface.primitives import grid
from foldgen.surface.topology import mesh_edges


def make_state(edge_length=0.0045, scale=1.2):
    g = grid(edge_length)
    e, _ = mesh_edges(g.faces)
    length = np.linalg.norm(g.vertices[e[:, 0]] - g.vertices[e[:, 1]], axis=1)
    return RemeshState(g.vertices, g.faces, scale * length, corner_uv=g.corner_uv,
                       vertex_data=dict(g.vertex_groups))


def case_sizing(state, base):
    x = state.vertex_position
    band = np.abs(x[:, 0]) < 0.05
    return np.where(band, 0.5 * base, 2.0 * base)


def run(repeat):
    params = RemeshParams()
    s = make_state()
    base = float(edge_measure(s).mean())
    # Warm-up on a small mesh compiles (or loads) the numba kernels.
    small = make_state(0.05)
    remesh_pass(small, np.full(small.n_vertices, base * 8), params)
    results = {}
    steady = np.full(s.n_vertices, 1.2 * float(edge_measure(s).max()) / 1.3)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out, st = remesh_pass(s, steady, params)
        times.append(time.perf_counter() - t)
    results["steady"] = (min(times), s.n_faces, st)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        adapted, st = remesh_pass(s, case_sizing(s, base), params)
        times.append(time.perf_counter() - t)
    results["adapt"] = (min(times), s.n_faces, st)
    x = adapted.vertex_position.copy()
    x[:, 2] = 0.003 * np.sin(2 * np.pi * x[:, 0] / 0.05) * np.cos(2 * np.pi * x[:, 1] / 0.3)
    e = adapted.topology.edges
    # Near equilibrium the folded surface is close to isometric to its rest state.
    rest = np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)
    folded = RemeshState(x, adapted.faces, rest, corner_uv=adapted.corner_uv,
                         vertex_data=adapted.vertex_data)
    size = sizing_field(x, folded.faces, max_length=float(st["vertex_size"].max()),
                        normal_angle=params.normal_angle, edge_rest_length=rest)
    size = np.minimum(size, st["vertex_size"])
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        _, st = remesh_pass(folded, size, params)
        times.append(time.perf_counter() - t)
    results["folded"] = (min(times), folded.n_faces, st)
    for name, (sec, m, st) in results.items():
        q = st["min_angle_fraction"]
        print(f"{name:7s} {m:7d} faces -> {st['faces']:7d}: {sec:.3f} s  "
              f"(splits {st['splits']}, collapses {st['collapses']}, flips {st['flips']}, "
              f"slivers {st['sliver_collapses']}+{st['sliver_splits']}, rounds {st['rounds']}; "
              f"faces with smallest angle >= {params.min_angle:g} deg: {100 * q:.2f} %)")
    return results


BAND_TARP = Path(__file__).resolve().parent.parent / "tests" / "data" / "recipes" / "band-tarp.toml"


def solve_comparison():
    """Coarse start refined where it grows vs a uniformly fine mesh, solved end to end."""
    import tempfile

    from foldgen.pipeline import run_variant
    from foldgen.recipe import expand_variants, load_recipe

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, edge, remesh in (("coarse start, refined", 0.1, "true"),
                                    ("uniformly fine", 0.03 / 8, "false")):
            recipe = load_recipe(BAND_TARP, [f"surface.edge_length={edge}",
                                             f"remesh.enabled={remesh}", "remesh.strict=false",
                                             "bake.enabled=false", "render.enabled=false"])
            variant = expand_variants(recipe)[0]
            t0 = time.perf_counter()
            res = run_variant(variant, Path(tmp) / "out", progress=False)
            manifest = __import__("json").loads((res.folder / "manifest.json").read_text())
            rows.append((label, manifest["surface"]["vertices"], time.perf_counter() - t0,
                         manifest["solver"]["iterations"], res.metrics.get("wavelength")))
    print(f"\n{'tarp (band growth, λ = 0.03 m)':<28} {'vertices':>9} {'seconds':>8} "
          f"{'iterations':>10} {'λ measured':>11}")
    for label, n, sec, it, lam in rows:
        print(f"{label:<28} {n:>9} {sec:>8.1f} {it:>10} {lam if lam is None else round(lam, 4)!s:>11}")
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--solve", action="store_true", help="also the end-to-end tarp solves")
    args = ap.parse_args()
    run(args.repeat)
    if args.solve:
        solve_comparison()
