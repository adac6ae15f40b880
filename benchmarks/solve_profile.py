"""Where a fold solve's time goes: a timer registry wrapped round the solver's steps
(``benchmarks/solve.py --profile``, issue #15).

While a :class:`SolveProfile` is entered, the numba kernels of foldgen.solver.kernels, the fold
filter (its factorisation and every solve), the force assembly, the step cap and colliders, the
constraint projection, the contact layers and the FIRE loop itself are replaced by timed
wrappers (module attributes and class methods, looked up at call time by the solver, so no
solver code changes); leaving it puts the originals back. Each call's own ("self") seconds are
its wall time less that of the timed calls inside it, so the self column adds up to the solve's
time; the rest of the solve (not inside any timed step) is the "untimed" row. Times are kept
per level (the mesh a relaxation runs on, by vertex count; "setup" before the first one).

A wrapper costs ~1 µs per call (two ``perf_counter`` calls and a stack push), about 15 calls
per iteration: ~1 % of an iteration at 10k vertices, less at 50k. A sampling profiler
(pyinstrument, cProfile) would also see inside the Python steps but not name the numba kernels
apart from their callers' lines, and cProfile's per-call cost on the ~30 small numpy calls of
an iteration is larger than this; neither is a dependency of the project.
"""
from __future__ import annotations

import importlib
import time
from collections import defaultdict
from typing import Any, Callable

# What is timed, one per line: group | module | attribute or Class.method | label. Groups:
# "kernel" (numba), "filter", "python" (Python-level steps: numpy glue between the kernels),
# "contact" (the contact layers, numba kernels and Python together: self_contact.py and its
# modules).
_TABLE = """
kernel  | foldgen.solver.kernels     | geometry_and_membrane        | geometry + membrane
kernel  | foldgen.solver.kernels     | assemble_total               | total force assembly
kernel  | foldgen.solver.kernels     | fire_power                   | FIRE power F·v, |v|², |a|²
kernel  | foldgen.solver.kernels     | fire_update                  | FIRE update v, x
kernel  | foldgen.solver.kernels     | max_norm_rows                | residual (max row norm)
kernel  | foldgen.solver.kernels     | membrane_only                | membrane force alone (settle)
kernel  | foldgen.solver.kernels     | cap_steps                    | step cap
kernel  | foldgen.solver.kernels     | face_stiffness               | filter element matrices
filter  | foldgen.solver.diffusion   | BandPassFilter.apply         | filter solve (LU)
filter  | foldgen.solver.diffusion   | BandPassFilter.__init__      | filter build + factorisation
python  | foldgen.solver.lbfgs       | relax                        | FIRE loop: step logic, checks
python  | foldgen.solver.relax       | StallTracker.update          | FIRE loop: stall tracker
python  | foldgen.solver.problem     | StageProblem.force           | force: glue (copies, contacts)
python  | foldgen.solver.problem     | StageProblem._update_mass    | force: FIRE masses
python  | foldgen.solver.problem     | StageProblem.after_step      | after step: step cap, colliders
python  | foldgen.solver.forces      | ForceModel.geometry          | force: geometry wrapper
python  | foldgen.solver.forces      | ForceModel.total             | force: total wrapper
python  | foldgen.solver.forces      | ForceModel.fold_drive        | force: fold drive S(κ*)
python  | foldgen.solver.constraints | Constraints.apply            | constraints: positions
python  | foldgen.solver.constraints | Constraints.project_velocity | constraints: force/velocity projection
python  | foldgen.solver.constraints | Constraints.hold_pins        | constraints: pins in place
python  | foldgen.solver.settle      | SettleBending.force          | settle bending force
contact | foldgen.solver.self_contact | SelfContact.force           | self-contact force
contact | foldgen.solver.self_contact | SelfContact._rebuild        | self-contact pair rebuild
contact | foldgen.solver.self_contact | SelfContact._rebuild_near   | self-contact pair update (near)
contact | foldgen.solver.cushion     | ColliderCushion.force        | collider cushion force
python  | foldgen.solver.schedule    | settle_stage                 | settle phase set-up
python  | foldgen.solver.schedule    | relax_stage                  | relax_stage (dispatch)
python  | foldgen.solver.solve       | run_schedule                 | schedule: stage set-up, prolongation
python  | foldgen.solver.level       | Level.build                  | setup: level (rest model, contact)
python  | foldgen.solver.solve       | build_hierarchy              | setup: hierarchy (unsubdivide)
"""
# (module, attribute or Class.method, label, group)
TARGETS = [(module, path, label, group) for group, module, path, label in
           (tuple(cell.strip() for cell in line.split("|", 3))
            for line in _TABLE.strip().splitlines())]
GROUP_NAMES = {"kernel": "numba kernels", "filter": "fold filter",
               "python": "Python-level steps", "contact": "contact layers",
               "untimed": "untimed"}


class SolveProfile:
    """Context manager: time the solver's steps while entered (module docstring).

    Attributes
    ----------
    seconds : dict of (label, level) -> float
        Self seconds per step and level (level: vertex count, or "setup").
    calls : dict of (label, level) -> int
    """

    def __init__(self) -> None:
        self.seconds: dict[tuple[str, Any], float] = defaultdict(float)
        self.calls: dict[tuple[str, Any], int] = defaultdict(int)
        self.groups = {label: group for _, _, label, group in TARGETS}
        self._stack: list[list[float]] = []
        self._level: Any = "setup"
        self._undo: list[tuple[Any, str, Any]] = []
        self.missing: list[str] = []

    def _wrap(self, fn: Callable, label: str, sets_level: bool) -> Callable:
        stack, seconds, calls = self._stack, self.seconds, self.calls

        def timed(*args, **kwargs):
            if sets_level:
                # relax(problem, x0, ...): the level is the mesh being relaxed
                self._level = len(args[1])
            key = (label, self._level)
            frame = [time.perf_counter(), 0.0]
            stack.append(frame)
            try:
                return fn(*args, **kwargs)
            finally:
                total = time.perf_counter() - frame[0]
                stack.pop()
                if stack:
                    stack[-1][1] += total
                seconds[key] += total - frame[1]
                calls[key] += 1

        timed.__wrapped__ = fn          # type: ignore[attr-defined]
        return timed

    def __enter__(self) -> SolveProfile:
        for module_name, path, label, _ in TARGETS:
            owner: Any = importlib.import_module(module_name)
            name = path
            if "." in path:
                cls_name, name = path.split(".", 1)
                owner = getattr(owner, cls_name, None)
            raw = None if owner is None else owner.__dict__.get(name)
            if raw is None:              # renamed or gone in this version: not timed, said so
                self.missing.append(f"{module_name}.{path}")
                continue
            fn = raw.__func__ if isinstance(raw, classmethod) else raw
            timed = self._wrap(fn, label, sets_level=path == "relax")
            setattr(owner, name, classmethod(timed) if isinstance(raw, classmethod) else timed)
            self._undo.append((owner, name, raw))
        return self

    def __exit__(self, *exc: object) -> None:
        for owner, name, raw in reversed(self._undo):
            setattr(owner, name, raw)
        self._undo.clear()

    def table(self, wall: float, result: Any = None) -> str:
        """Markdown table of the self seconds and milliseconds per call of each step per level,
        largest total first, with the share of ``wall`` (the solve's seconds) and the calls;
        then the totals per group and, from ``result`` (a SolveResult), the iterations and
        timed milliseconds per iteration of each level."""
        levels = sorted({lv for _, lv in self.seconds}, key=lambda lv: (lv != "setup",
                                                                        0 if lv == "setup"
                                                                        else lv))
        labels = sorted({lb for lb, _ in self.seconds},
                        key=lambda lb: -sum(self.seconds[(lb, lv)] for lv in levels))
        timed = sum(self.seconds.values())
        head = ["step", "group"]
        for lv in levels:
            head += [f"s @{lv}", f"ms/call @{lv}"]
        head += ["total s", "% of solve", "calls"]
        rows = ["| " + " | ".join(head) + " |", "|---|---|" + "---:|" * (len(head) - 2)]
        for lb in labels:
            cells = []
            for lv in levels:
                s, n = self.seconds.get((lb, lv), 0.0), self.calls.get((lb, lv), 0)
                cells += [f"{s:.2f}", f"{1e3 * s / n:.3f}" if n else ""]
            total = sum(self.seconds.get((lb, lv), 0.0) for lv in levels)
            n = sum(self.calls.get((lb, lv), 0) for lv in levels)
            rows.append(f"| {lb} | {GROUP_NAMES[self.groups[lb]]} | " + " | ".join(cells)
                        + f" | {total:.2f} | {100 * total / wall:.1f} | {n:,} |")
        blank = " | ".join("" for _ in range(2 * len(levels)))
        rows.append(f"| untimed | untimed | {blank} | {wall - timed:.2f} | "
                    f"{100 * (wall - timed) / wall:.1f} | |")
        group_s: dict[str, float] = defaultdict(float)
        for (lb, _), s in self.seconds.items():
            group_s[self.groups[lb]] += s
        group_s["untimed"] = wall - timed
        lines = ["", "\n".join(rows), "",
                 "by group: " + ", ".join(f"{GROUP_NAMES[g]} {s:.2f} s ({100 * s / wall:.0f} %)"
                                          for g, s in sorted(group_s.items(),
                                                             key=lambda kv: -kv[1]))]
        if self.missing:
            lines.append("not in this version, so not timed (their time is in the caller's "
                         "row): " + ", ".join(self.missing))
        if result is not None:
            its: dict[int, int] = defaultdict(int)
            for h in result.history:
                its[h.get("vertices", 0)] += h["iterations"]
            lines.append("per iteration: " + ", ".join(
                f"{n} vertices {its[n]:,} iterations, "
                f"{1e3 * sum(self.seconds.get((lb, n), 0.0) for lb in labels) / its[n]:.2f} "
                "ms (timed steps)" for n in sorted(its) if its[n]))
        return "\n".join(lines)
