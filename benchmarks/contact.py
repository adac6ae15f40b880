"""Where the self-contact layer's time goes, and how many of its pairs are idle (#12, #15).

    .venv/bin/python benchmarks/contact.py --cases REGEX [--quick] [--wall 120]
                                           [--profile 25] [--rest] [--set KEY=VALUE]
                                           [--seeds 0-7] [--rule NAME=VALUE]

Runs robustness-matrix cases (foldgen.robustness.run_case, CPU-time cap) with timers around
every self-contact kernel and method (process CPU time, inclusive), and prints per case:
the case's figures (iterations, CPU seconds, status, λ and area error, self-intersections),
the CPU seconds and calls of each timed part, the pair-list updates (full and partial), and
the mean listed / active pairs per force evaluation. ``--profile N`` also prints cProfile's
top N functions by total time. An untimed quick case runs first (numba's compilation). ``--rest`` only
builds the first stage's problem: the pairs listed at the base positions, how many are active
there, and the contact part of the FIRE masses against the membrane's (the idle pairs'
cost), then stops the solve.

The partial updates' scans (``BroadPhase.move``, ``edge_pairs``, ``vertex_pairs``) are timed
too; ``--rule BROAD_PHASE=false`` scans over grids built for each update (the same lists),
``--rule SKIN_SPACING=thickness`` gives each vertex the skin before #12's skin change,
``--rule SCAN=frame`` the edge scans before session s24 on every mesh (``SCAN=cells`` the
median-cell ones, contact_scan.py, timed as ``_edge_scan`` / ``_edge_scan_of``).

``--seeds A-B`` (or ``A,B,…``) runs each case once per recipe seed (the random side bias) and
prints one line per seed instead of the timers: the case's figures and verdict, each fold
phase's outcome (converged, or stalled and the iteration whose state it handed over), and on
a flat sheet the wavevector angle (degrees from the base x axis) of the height field's power at
|k| = 2π/λ after FOLD_PROBE_STEPS steps. Quick angle45-lr-refon fails for some seeds under every
contact rule and with contact off; the seeds whose first folds point at the pinned axis
converge their fold phases, the others stall (docs/benchmarks.md, "one ridge"). ``--rule``
sets a constant of foldgen.solver.self_contact for the run (THICKNESS_SPACING=mean,
REST_CAP=1, MASS_REACH=inf: the rules before #12's contact-cost change).
"""
from __future__ import annotations

import argparse
import cProfile
import dataclasses
import functools
import io
import os
import pstats
import sys
import time
from collections import defaultdict

import numpy as np

from foldgen import robustness as R
from foldgen.solver import problem as P
from foldgen.solver import self_contact as SC

KERNELS = ("_contact", "_edge_contact", "_candidates", "_candidates_among", "_edge_candidates",
           "_edge_candidates_of", "_stiffness_diag", "_kept", "_moved_parts", "_rest_gap",
           "_pair_stats")
# the median-cell edge scans (SCAN "cells", contact_scan.py), reached through their module
SCAN_KERNELS = ("_edge_scan", "_edge_scan_of")
METHODS = ("update", "_rebuild", "_rebuild_near", "_evaluate", "_set_diag",
           "_evaluate_weighed")
# the partial updates' scans over the grids kept between them (contact_partial.BroadPhase)
BROAD_METHODS = ("move", "edge_pairs", "vertex_pairs")


# FIRE steps of the solve (from its start, over its relaxations) after which --seeds reads the
# first folds' orientation.
FOLD_PROBE_STEPS = 100


class _Stop(Exception):
    pass


class Timers:
    """CPU seconds and calls per name, and per-evaluation pair counts."""

    def __init__(self):
        self.seconds = defaultdict(float)
        self.calls = defaultdict(int)
        self.listed_vt = self.listed_ee = self.active = self.evals = self.dirty = 0
        self.layers = []
        self.rest = None

    def wrap(self, owner, name):
        fn = getattr(owner, name, None)
        if fn is None:
            return
        timers = self

        @functools.wraps(fn)
        def timed(*a, **k):
            t = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                timers.seconds[name] += time.process_time() - t
                timers.calls[name] += 1
        setattr(owner, name, timed)
        return fn


def install(timers, rest_only):
    """Wrap the kernels and methods; returns a function that restores them."""
    saved = []
    for name in KERNELS:
        if hasattr(SC, name):
            saved.append((SC, name, timers.wrap(SC, name)))
    for name in SCAN_KERNELS:
        saved.append((SC.contact_scan, name, timers.wrap(SC.contact_scan, name)))
    for name in METHODS:
        saved.append((SC.SelfContact, name, timers.wrap(SC.SelfContact, name)))
    for name in BROAD_METHODS:
        saved.append((SC.BroadPhase, name, timers.wrap(SC.BroadPhase, name)))
    init = SC.SelfContact.__init__
    evaluate = SC.SelfContact._evaluate

    def record_init(self, *a, **k):
        init(self, *a, **k)
        timers.layers.append(self)

    def count(self, x, out, add):
        e = evaluate(self, x, out, add)
        timers.evals += 1
        timers.listed_vt += len(self.pair_vertex)
        timers.listed_ee += len(self.pair_edge)
        timers.active += self.active
        return e
    near = SC.SelfContact._rebuild_near

    def record_near(self, x, dirty):
        timers.dirty += int(np.count_nonzero(dirty))
        return near(self, x, dirty)
    SC.SelfContact.__init__ = record_init
    SC.SelfContact._rebuild_near = record_near
    saved.append((SC.SelfContact, "_rebuild_near", near))
    SC.SelfContact._evaluate = count
    saved += [(SC.SelfContact, "__init__", init), (SC.SelfContact, "_evaluate", evaluate)]
    update_mass = P.StageProblem._update_mass

    def mass(self, geom):
        update_mass(self, geom)
        layer = self.level.self_contact
        if (layer is not None and timers.rest is None and geom.weight_sum is not None
                and layer._x_built is not None):
            free = self.level.free
            ratio = layer.diag[free] / self._membrane_diag[free]
            x = layer._x_built
            timers.rest = {
                "vertices": layer.n, "vt listed": len(layer.pair_vertex),
                "ee listed": len(layer.pair_edge),
                "active": layer.active if hasattr(layer, "active") else None,
                "contact/membrane mass median": float(np.median(ratio)),
                "p90": float(np.percentile(ratio, 90)),
                "max": float(ratio.max()),
                "thickness min/median/max mm": tuple(
                    1e3 * np.percentile(layer.vertex_thickness, [0, 50, 100])),
                "at": "base" if x is not None and np.allclose(x, layer.rest_vertices) else "?"}
            if rest_only:
                raise _Stop()
    P.StageProblem._update_mass = mass
    saved.append((P.StageProblem, "_update_mass", update_mass))

    def restore():
        for owner, name, fn in reversed(saved):
            if fn is not None:
                setattr(owner, name, fn)
    return restore


def report(case, r, timers, total):
    print(f"\n## {case.id}: {r.vertices} vertices, {r.iterations} iterations, "
          f"{r.seconds:.1f} CPU s, {r.status}, λ err {R._f(r.lambda_error, '+.1%')}, "
          f"area err {R._f(r.area_error, '+.1%')}, self-int. {r.self_intersections}")
    print(f"   (this process: {total:.1f} CPU s; load {os.getloadavg()[0]:.1f})")
    for name in METHODS + BROAD_METHODS + KERNELS:
        if timers.calls.get(name):
            s = timers.seconds[name]
            print(f"   {name:22s} {s:7.2f} s  {timers.calls[name]:7d} calls  "
                  f"{1e3 * s / timers.calls[name]:7.2f} ms")
    for layer in timers.layers:
        trial = getattr(layer, "_trial", {})
        scans = ", ".join(f"{len(v)} over {'kept' if k else 'per-update'} grids"
                          for k, v in trial.items() if v)
        print(f"   layer n={layer.n}: updates {layer.builds} (partial {layer.partial_builds}, "
              f"{timers.dirty / max(layer.partial_builds, 1):.0f} vertices moved each; "
              f"since the last full one: {scans or 'none'})")
    if timers.evals:
        print(f"   per evaluation: vt listed {timers.listed_vt / timers.evals:.0f}, ee listed "
              f"{timers.listed_ee / timers.evals:.0f}, active {timers.active / timers.evals:.1f}"
              f" ({timers.evals} evaluations)")


def wavevector_angle(base, heights, wavelength, step_deg=5):
    """Angle (degrees, [0, 180), from the x axis) of the wavevector of most power at |k| =
    2π/``wavelength`` in the height field ``heights`` (n,) over the flat base ``base`` (n,3)."""
    h = heights - heights.mean()
    k = 2.0 * np.pi / wavelength
    theta = np.radians(np.arange(0, 180, step_deg))
    phase = k * (np.outer(np.cos(theta), base[:, 0]) + np.outer(np.sin(theta), base[:, 1]))
    power = np.abs(np.exp(-1j * phase) @ h) ** 2
    return float(np.degrees(theta[int(np.argmax(power))]))


def run_seeds(case, seeds, args):
    """One line per seed (see the module docstring)."""
    from foldgen.solver import schedule

    for seed in seeds:
        records, probe = [], {}
        record, after = schedule._record, P.StageProblem.after_step

        def keep(outcome, **kw):
            out = record(outcome, **kw)
            records.append(out)
            return out

        def step(self, x, v):
            x = after(self, x, v)
            probe["steps"] = probe.get("steps", 0) + 1
            base = self.level.vertices
            if probe["steps"] == FOLD_PROBE_STEPS and np.ptp(base[:, 2]) < 1e-9:
                probe["angle"] = wavevector_angle(base, x[:, 2] - base[:, 2],
                                                  float(np.median(self.level.wavelength)))
            return x
        schedule._record, P.StageProblem.after_step = keep, step
        try:
            c = dataclasses.replace(case, overrides=case.overrides + (f"seed={seed}",))
            r = R.run_case(c, quick=args.quick, wall_s=args.wall, clock="cpu")
        finally:
            schedule._record, P.StageProblem.after_step = record, after
        folds = ", ".join(
            f"stage {h['stage']} " + (f"converged in {h['iterations']}" if h["converged"] else
                                     f"stalled at {h['iterations']} (handed over "
                                     f"{h['best_iteration']})" if h["stalled"] else
                                     f"unconverged at {h['iterations']}")
            for h in records if h["phase"] == "fold" and h["level"] == 0)
        angle = f"{probe['angle']:.0f}°" if "angle" in probe else "—"
        print(f"{case.id} seed {seed}: {r.iterations:,} it., {r.seconds:.1f} CPU s, λ "
              f"{R._f(r.lambda_error, '+.1%')}, area {R._f(r.area_error, '+.1%')}, "
              f"{'pass' if r.passed else 'FAIL: ' + '; '.join(r.failures)}; fold phases: "
              f"{folds}; first folds' wavevector {angle}", flush=True)


def seed_list(text):
    """'0-7' or '0,3,5' as a list of ints."""
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(t) for t in text.split(",")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", required=True, help="regular expression on case ids")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--wall", type=float, default=120.0, help="CPU-second cap per case")
    ap.add_argument("--profile", type=int, default=0, help="print cProfile's top N")
    ap.add_argument("--rest", action="store_true", help="pairs at the base positions only")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--no-warmup", action="store_true", help="skip the untimed warm-up case")
    ap.add_argument("--seeds", default=None, metavar="A-B|A,B,...",
                    help="one run per recipe seed, one line each (fold phases, orientation)")
    ap.add_argument("--rule", action="append", default=[], metavar="NAME=VALUE",
                    help="a foldgen.solver.self_contact constant for this run")
    args = ap.parse_args(argv)
    for rule in args.rule:
        name, value = rule.split("=", 1)
        if not hasattr(SC, name):
            raise SystemExit(f"--rule: expected a constant of foldgen.solver.self_contact "
                             f"(e.g. THICKNESS_SPACING, REST_CAP, MASS_REACH), got {name!r}")
        if value.lower() in ("true", "false"):
            value = value.lower() == "true"
        elif not isinstance(getattr(SC, name), str):
            value = float(value)
        setattr(SC, name, value)
    cases = [dataclasses.replace(c, overrides=c.overrides + tuple(args.set))
             for c in R.select(R.matrix(), args.cases)]
    if not args.no_warmup:
        # numba compiles (or loads) the kernels on the first solve of a process: not timed
        R.run_case(R.select(R.matrix(), "^angle45-bnd-refon$")[0], quick=True,
                   measure_world=False)
    for case in cases:
        if args.seeds:
            run_seeds(case, seed_list(args.seeds), args)
            continue
        timers = Timers()
        restore = install(timers, args.rest)
        prof = cProfile.Profile() if args.profile else None
        t = time.process_time()
        try:
            if prof:
                prof.enable()
            try:
                r = R.run_case(case, quick=args.quick, wall_s=args.wall, clock="cpu",
                               measure_world=False)
            except _Stop:
                r = None
            if prof:
                prof.disable()
        finally:
            restore()
        if args.rest:
            print(f"{case.id}: {timers.rest}")
            continue
        report(case, r, timers, time.process_time() - t)
        if prof:
            s = io.StringIO()
            pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(args.profile)
            print("\n".join(s.getvalue().splitlines()[6:6 + args.profile + 3]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
