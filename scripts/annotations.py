#!/usr/bin/env python3
"""How many public functions of foldgen carry full type annotations, package by package.

Read from the source with ``ast`` (nothing of foldgen is imported). A function is *public*
when its name and every part of its module path do not start with ``_``: module-level
functions, and methods (properties included) of public module-level classes. It is *fully
annotated* when every parameter but a method's ``self``/``cls`` has an annotation and the
return has one (``__init__`` needs no return annotation); *partly* when some but not all of
those are there. Nested functions are not counted.

    .venv/bin/python scripts/annotations.py                    # the table, core packages first
    .venv/bin/python scripts/annotations.py --missing remesh   # what is left in a package
    .venv/bin/python scripts/annotations.py --check surface    # exit 1 unless all are annotated
"""
from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "foldgen"
# The packages issue #14 asks to be annotated, in its order.
CORE = ("surface", "expansion", "remesh", "solver", "bake", "analysis", "io", "settings")


def _part(path: Path) -> str:
    """The top-level part of foldgen a file belongs to (``foldgen`` for top-level modules)."""
    rel = path.relative_to(PACKAGE)
    return rel.parts[0] if len(rel.parts) > 1 else "foldgen"


def _is_public(path: Path) -> bool:
    rel = path.relative_to(PACKAGE).with_suffix("")
    return not any(p.startswith("_") and p != "__init__" for p in rel.parts)


def _state(fn: ast.FunctionDef | ast.AsyncFunctionDef, method: bool) -> tuple[int, int]:
    """(annotations present, annotations wanted) of one function."""
    a = fn.args
    params = [*a.posonlyargs, *a.args, *a.kwonlyargs]
    if method and params and not any(isinstance(d, ast.Name) and d.id == "staticmethod"
                                     for d in fn.decorator_list):
        params = params[1:]
    params += [p for p in (a.vararg, a.kwarg) if p is not None]
    have = sum(p.annotation is not None for p in params)
    want = len(params)
    if fn.name != "__init__":
        have += fn.returns is not None
        want += 1
    return have, want


def functions(path: Path):
    """(qualified name, line, present, wanted) of every public function in ``path``."""
    tree = ast.parse(path.read_text(), str(path))
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not node.name.startswith("_"):
            yield (node.name, node.lineno, *_state(node, False))
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for item in node.body:
                if (isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef))
                        and (not item.name.startswith("_") or item.name == "__init__")):
                    yield (f"{node.name}.{item.name}", item.lineno, *_state(item, True))


def survey():
    """{part: [(file, name, line, present, wanted)]} over foldgen's public modules."""
    out: dict[str, list[tuple[str, str, int, int, int]]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        if not _is_public(path):
            continue
        rel = str(path.relative_to(ROOT))
        for name, line, have, want in functions(path):
            out.setdefault(_part(path), []).append((rel, name, line, have, want))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--missing", nargs="*", metavar="PART",
                    help="list the functions not fully annotated in these parts (all: none given)")
    ap.add_argument("--check", nargs="+", metavar="PART",
                    help="exit 1 unless every public function of these parts is annotated")
    args = ap.parse_args(argv)
    found = survey()
    order = [p for p in CORE if p in found] + sorted(p for p in found if p not in CORE)
    print(f"{'part':<12} {'public':>6} {'full':>5} {'partly':>6} {'none':>5}  core")
    totals = [0, 0, 0, 0]
    for part in order:
        rows = found[part]
        full = sum(h == w for *_, h, w in rows)
        none = sum(h == 0 and w > 0 for *_, h, w in rows)
        partly = len(rows) - full - none
        print(f"{part:<12} {len(rows):>6} {full:>5} {partly:>6} {none:>5}  "
              f"{'yes' if part in CORE else ''}")
        if part in CORE:
            totals = [t + x for t, x in zip(totals, (len(rows), full, partly, none))]
    print(f"{'core total':<12} {totals[0]:>6} {totals[1]:>5} {totals[2]:>6} {totals[3]:>5}")
    if args.missing is not None:
        for part in args.missing or order:
            for rel, name, line, have, want in found.get(part, []):
                if have < want:
                    print(f"  {rel}:{line}: {name} ({have}/{want})")
    if args.check:
        left = [r for p in args.check for r in found.get(p, []) if r[3] < r[4]]
        if left:
            print(f"{len(left)} public functions of {', '.join(args.check)} are not fully "
                  f"annotated; expected none", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
