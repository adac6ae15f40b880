#!/usr/bin/env python3
"""The import graph inside foldgen and its floors, read from the source with ``ast``.

Nothing of foldgen is imported, so the check runs in a fraction of a second and works on a tree
that does not import. Only the standard library is used (no pydeps): the graph we need is small
and its rules (floors, shim exceptions) are ours.

Edges
-----
Every ``import foldgen.x`` and ``from foldgen.x import y`` (relative imports too) in
``foldgen/**/*.py`` is an edge from the importing module to the imported one, wherever it is:
module level, inside a function (marked ``lazy``: it still ties the two modules together) or
under ``if TYPE_CHECKING`` (marked ``typing``). ``from x import y`` points at ``x.y`` when that
is a module, else at ``x``; ``importlib.import_module("foldgen.x")`` with a literal name counts.
The parent packages that Python runs on the way (``foldgen.bake`` for ``foldgen.bake.cast``) are
not edges: every package would then be a cycle with its own modules.

Checks
------
(a) the package graph: each module folded into its top-level part of foldgen
    (``foldgen.bake.cast`` -> ``bake``, ``foldgen.textures`` -> ``textures``; ``foldgen`` is
    the package's own ``__init__``), with the number of module edges behind each arrow;
(b) cycles: strongly connected components (Tarjan) of more than one module, and of more than
    one package once the allowed exceptions are left out;
(c) upward edges: an edge from a package to one on a higher floor of :data:`FLOORS`, or from
    floor 0 to any other package (floor 0 imports nothing else of foldgen). The re-export shims
    kept for old import paths are allowed in :data:`EXCEPTIONS`, each with its reason.

Exit status 1 when there is a module cycle, a package cycle or an upward edge that is not an
allowed exception; tests/test_layers.py runs :func:`check` in-process, so ``make test`` enforces
the floors.

    .venv/bin/python scripts/import_graph.py              # the tables and the findings
    .venv/bin/python scripts/import_graph.py --packages   # the package graph alone
    .venv/bin/python scripts/import_graph.py --write-doc  # ... into docs/architecture.md
    .venv/bin/python scripts/import_graph.py --dot > graph.dot   # Graphviz, packages by floor
    .venv/bin/python scripts/import_graph.py --edges foldgen.io  # edges out of these modules
    .venv/bin/python scripts/import_graph.py --modules foldgen.remesh.geometry  # only these
"""
from __future__ import annotations

import argparse
import ast
import re
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "foldgen"

# Floors, lowest first: a package may import its own floor or lower ones, never a higher one,
# and the "one-way imports between stages" rule of the brief follows. Declared here only.
FLOORS = (
    # 0: imported by everything, import nothing else of foldgen
    ("errors", "settings"),
    # 1: file formats, one reader and one writer of each
    ("io",),
    # 2: the base surface and the image maps that selections and fields sample
    ("surface", "textures"),
    # 3: Mitsuba/drjit glue for bake and render (its mesh conversion uses surface normals); the
    #    package __init__ and _llvm, which run its LLVM set-up before anything imports drjit
    ("mitsuba", "_llvm", PACKAGE),
    # 4: the stage cores that compute on a surface, and measurement (+ its old module names)
    ("analysis", "expansion", "remesh", "solver",
     "metrics", "analysis_coherence", "analysis_world", "_heightfield", "_intersect"),
    # 5: the stages that turn a folded surface into files and pictures (render reads the
    #    bake's maps, never the other way)
    ("bake", "render"),
    # 6: recipes: TOML, extends, variants, the schema built from settings; above the stages so
    #    that no stage core can import it
    ("recipe",),
    # 7: one variant end to end: contracts, cached stages, manifest
    ("pipeline",),
    # 8: drivers: many variants, the command line, the robustness matrix
    ("batch", "cli", "robustness"),
)

# (importer module, imported module) -> why the upward edge is allowed. Only re-export shims
# kept for old import paths belong here; an entry that no longer matches is reported as stale.
EXCEPTIONS: dict[tuple[str, str], str] = {}


@dataclass(frozen=True)
class Edge:
    """One import statement's edge: ``importer`` imports ``imported`` at ``path:line``."""

    importer: str
    imported: str
    path: str
    line: int
    kind: str  # "top" (module level), "lazy" (inside a function) or "typing"

    def where(self):
        return f"{self.path}:{self.line}"


@dataclass
class Report:
    """What :func:`check` found; every list is sorted."""

    modules: dict  # module name -> source file
    trees: dict  # module name -> ast tree
    edges: list
    package_edges: dict = field(default_factory=dict)  # (pkg, pkg) -> [Edge]
    module_cycles: list = field(default_factory=list)  # [[module, ...]]
    package_cycles: list = field(default_factory=list)  # [[pkg, ...]]
    upward: list = field(default_factory=list)  # [Edge] not excepted
    allowed: list = field(default_factory=list)  # [(Edge, reason)]
    stale: list = field(default_factory=list)  # [(importer, imported)] in EXCEPTIONS, no edge
    unplaced: list = field(default_factory=list)  # packages on no floor
    shims: dict = field(default_factory=dict)  # re-export module -> [modules it re-exports]

    @property
    def ok(self):
        return not (self.module_cycles or self.package_cycles or self.upward or self.unplaced)


def floor_of(package, floors=FLOORS):
    """Index of the floor that ``package`` is on, None if it is on none."""
    for level, names in enumerate(floors):
        if package in names:
            return level
    return None


def module_files(root=ROOT):
    """Module name -> source file, for every module of the package."""
    out = {}
    for path in sorted((root / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def package_of(module):
    """The top-level part of foldgen a module belongs to (``PACKAGE`` for the root)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else PACKAGE


def _resolve(module, is_package, node):
    """Absolute base name of an ``ImportFrom`` (relative levels resolved)."""
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _known(name, modules):
    """The longest prefix of a dotted name that is a module of ours, or None."""
    parts = name.split(".")
    while parts and ".".join(parts) not in modules:
        parts.pop()
    return ".".join(parts) if parts and parts[0] == PACKAGE else None


def _targets(node, module, is_package, modules):
    """Modules of ours that one import statement (or import_module call) names."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if isinstance(node, ast.ImportFrom):
        base = _resolve(module, is_package, node)
        return [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                for a in node.names]
    if (isinstance(node, ast.Call) and node.args
            and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
            and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"):
        return [node.args[0].value]
    return []


_BODIES = ("body", "orelse", "finalbody", "handlers", "cases")


def _statements(body, kind="top"):
    """(statement, kind) for every statement, nested ones too; kind is "top", "lazy" (inside a
    function) or "typing" (under ``if TYPE_CHECKING``). Imports are statements, so expressions
    are not walked: that halves the time of the check."""
    for node in body:
        yield node, kind
        inner = kind
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            inner = "lazy"
        for name in _BODIES:
            sub = getattr(node, name, None)
            if not sub:
                continue
            typing = (name == "body" and isinstance(node, ast.If) and kind == "top"
                      and "TYPE_CHECKING" in ast.unparse(node.test))
            yield from _statements(sub, "typing" if typing else inner)


def _calls(node):
    """The calls in a statement's own expressions (not in its nested statements)."""
    for name, value in ast.iter_fields(node):
        if name in _BODIES:
            continue
        for item in value if isinstance(value, list) else [value]:
            if isinstance(item, ast.AST):
                yield from (n for n in ast.walk(item) if isinstance(n, ast.Call))


def is_shim(tree):
    """True for a re-export module: nothing but a docstring, imports and ``__all__``."""
    body = [n for n in tree.body
            if not (isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant))]
    return bool(body) and all(
        isinstance(n, (ast.Import, ast.ImportFrom))
        or (isinstance(n, ast.Assign) and [ast.unparse(t) for t in n.targets] == ["__all__"])
        for n in body)


def parse_modules(modules):
    """Module name -> its ``ast`` tree, each file parsed once."""
    return {m: ast.parse(path.read_text(), filename=str(path)) for m, path in modules.items()}


def import_edges(modules, trees, root=ROOT):
    """Every :class:`Edge` between modules of ours, one per import statement and target."""
    edges = set()
    for module, path in modules.items():
        tree = trees[module]
        is_package = path.name == "__init__.py"
        dynamic = "import_module(" in path.read_text()
        rel = path.relative_to(root).as_posix()
        for statement, kind in _statements(tree.body):
            nodes = [statement] + (list(_calls(statement)) if dynamic else [])
            for node in nodes:
                for target in _targets(node, module, is_package, modules):
                    known = _known(target, modules)
                    if known and known != module:
                        edges.add(Edge(module, known, rel, node.lineno, kind))
    return sorted(edges, key=lambda e: (e.importer, e.imported, e.line))


def strongly_connected(nodes, edges):
    """Tarjan's strongly connected components of a directed graph (iterative).

    Parameters
    ----------
    nodes : iterable of str
    edges : iterable of (str, str)
        Endpoints not in ``nodes`` are added.

    Returns
    -------
    list of list of str
        Every component, each sorted, in the order Tarjan closes them (sinks first).
    """
    succ = {n: [] for n in nodes}
    for a, b in edges:
        succ.setdefault(a, []).append(b)
        succ.setdefault(b, [])
    index, low, on_stack, stack, out = {}, {}, set(), [], []
    for start in sorted(succ):
        if start in index:
            continue
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        work = [(start, iter(sorted(succ[start])))]
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(succ[child]))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    out.append(sorted(component))
    return out


def check(root=ROOT, floors=FLOORS, exceptions=None):
    """Read the tree under ``root`` and return the :class:`Report` of its import graph."""
    exceptions = EXCEPTIONS if exceptions is None else exceptions
    modules = module_files(root)
    trees = parse_modules(modules)
    edges = import_edges(modules, trees, root)
    report = Report(modules=modules, trees=trees, edges=edges)
    pairs = {(e.importer, e.imported) for e in edges}
    report.module_cycles = [c for c in strongly_connected(modules, pairs) if len(c) > 1]
    report.module_cycles.sort()
    kept = set()
    for e in edges:
        a, b = package_of(e.importer), package_of(e.imported)
        if a == b:
            continue
        report.package_edges.setdefault((a, b), []).append(e)
        fa, fb = floor_of(a, floors), floor_of(b, floors)
        if fa is None or fb is None:
            continue
        reason = exceptions.get((e.importer, e.imported))
        if fb > fa or fa == 0:
            if reason is None:
                report.upward.append(e)
            else:
                report.allowed.append((e, reason))
                continue
        kept.add((a, b))
    packages = {package_of(m) for m in modules}
    report.package_cycles = sorted(c for c in strongly_connected(packages, kept) if len(c) > 1)
    report.unplaced = sorted(p for p in packages if floor_of(p, floors) is None)
    report.stale = sorted(set(exceptions) - pairs)
    report.shims = {m: sorted({e.imported for e in edges if e.importer == m})
                    for m in sorted(modules)
                    if modules[m].name != "__init__.py" and is_shim(trees[m])}
    return report


def _edge_line(e, floors=FLOORS):
    a, b = package_of(e.importer), package_of(e.imported)
    tag = "" if e.kind == "top" else f"  ({e.kind})"
    return (f"  {e.where()}: {e.importer} ({a}, floor {floor_of(a, floors)}) -> "
            f"{e.imported} ({b}, floor {floor_of(b, floors)}){tag}")


def format_packages(report, floors=FLOORS):
    """The package graph, one line per importer, lowest floor first: ``[floor] package ->
    imported (number of module edges), ...`` (docs/architecture.md shows it)."""
    by_importer = defaultdict(list)
    for (a, b), es in sorted(report.package_edges.items()):
        by_importer[a].append(f"{b} ({len(es)})")
    order = sorted(by_importer, key=lambda p: (floor_of(p, floors) or 0, p))
    width = max((len(p) for p in order), default=0)
    return [f"[{floor_of(a, floors)}] {a:<{width}} -> {', '.join(by_importer[a])}"
            for a in order]


DOC = ROOT / "docs" / "architecture.md"
# The package graph in the doc: the first ```text block whose first line is a floor.
DOC_BLOCK = re.compile(r"(```text\n)(\[\d\].*?)(```)", flags=re.S)


def write_doc(report, path=DOC):
    """Replace the package graph block of docs/architecture.md with the code's."""
    text = path.read_text()
    if not DOC_BLOCK.search(text):
        raise SystemExit(f"{path}: no ```text block starting with '[<floor>]' to replace; "
                         f"expected the package graph block")
    block = "\n".join(format_packages(report)) + "\n"
    path.write_text(DOC_BLOCK.sub(lambda m: m.group(1) + block + m.group(3), text, count=1))


def format_report(report, floors=FLOORS, watch=None):
    """The readable tables: floors, package graph, cycles, upward edges, exceptions."""
    lines = []
    lazy = sum(e.kind == "lazy" for e in report.edges)
    lines.append(f"{len(report.modules)} modules, {len(report.edges)} import statements "
                 f"between them ({lazy} inside functions)")
    lines.append("\nfloors (a package imports its own floor or lower ones; floor 0 nothing):")
    for level, names in enumerate(floors):
        lines.append(f"  {level}  {', '.join(names)}")
    lines.append("\npackage graph: importer -> imported (module edges)")
    lines.extend("  " + line for line in format_packages(report, floors))
    cycles = [c for c in report.module_cycles if watch is None or watch & set(c)]
    lines.append(f"\nmodule cycles: {len(cycles)}")
    for cycle in cycles:
        lines.append("  " + " <-> ".join(cycle))
        members = set(cycle)
        lines.extend("  " + _edge_line(e, floors) for e in report.edges
                     if e.importer in members and e.imported in members)
    lines.append(f"\npackage cycles (allowed exceptions left out): {len(report.package_cycles)}")
    for cycle in report.package_cycles:
        inside = [f"{a} -> {b} ({len(es)})" for (a, b), es in sorted(report.package_edges.items())
                  if a in cycle and b in cycle]
        lines.append(f"  {' <-> '.join(cycle)}: {'; '.join(inside)}")
    upward = [e for e in report.upward if watch is None or e.importer in watch]
    lines.append(f"\nupward edges: {len(upward)}")
    lines.extend(_edge_line(e, floors) for e in upward)
    lines.append(f"\nallowed exceptions (scripts/import_graph.py EXCEPTIONS): {len(report.allowed)}")
    for e, reason in report.allowed:
        lines.append(_edge_line(e, floors) + f"\n      allowed: {reason}")
    for a, b in report.stale:
        lines.append(f"  stale exception, no such edge any more: {a} -> {b}")
    lines.append(f"\nre-export shims (old import paths kept, code elsewhere): {len(report.shims)}")
    lines.extend(f"  {m} -> {', '.join(t)}" for m, t in report.shims.items())
    for p in report.unplaced:
        lines.append(f"\npackage on no floor (add it to FLOORS): {p}")
    return "\n".join(lines)


def format_dot(report, floors=FLOORS):
    """Graphviz text of the package graph: one rank per floor, upward edges red."""
    bad = {(package_of(e.importer), package_of(e.imported)) for e in report.upward}
    out = ["digraph foldgen {", "  rankdir=BT; node [shape=box, fontname=Helvetica];"]
    packages = sorted({package_of(m) for m in report.modules})
    for level, names in enumerate(floors):
        present = [f'"{n}"' for n in names if n in packages]
        if present:
            out.append(f"  {{ rank=same; {'; '.join(present)}; }}  // floor {level}")
    for (a, b), es in sorted(report.package_edges.items()):
        style = ', color=red, fontcolor=red' if (a, b) in bad else ""
        out.append(f'  "{a}" -> "{b}" [label="{len(es)}"{style}];')
    out.append("}")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dot", nargs="?", const="-", metavar="FILE",
                    help="write the package graph as Graphviz text (to FILE, '-' = stdout)")
    ap.add_argument("--packages", action="store_true",
                    help="print only the package graph (the block in docs/architecture.md)")
    ap.add_argument("--write-doc", action="store_true",
                    help="write the package graph into docs/architecture.md")
    ap.add_argument("--edges", nargs="*", metavar="PREFIX",
                    help="also print the edges out of modules starting with these prefixes")
    ap.add_argument("--modules", nargs="*", metavar="MODULE",
                    help="report module cycles and upward edges touching these modules only")
    args = ap.parse_args(argv)
    report = check()
    watch = None
    if args.modules:
        watch = set(args.modules)
        unknown = watch - set(report.modules)
        if unknown:
            raise SystemExit(f"not modules of {PACKAGE}: {', '.join(sorted(unknown))}; "
                             f"expected dotted names such as foldgen.bake.cast")
    if args.dot is not None:
        text = format_dot(report) + "\n"
        if args.dot == "-":
            sys.stdout.write(text)
        else:
            Path(args.dot).write_text(text)
    if args.write_doc:
        write_doc(report)
    if args.packages:
        print("\n".join(format_packages(report)))
    elif args.dot != "-":
        for e in report.edges:
            if args.edges and any(e.importer == p or e.importer.startswith(p + ".")
                                  for p in args.edges):
                print(f"{e.where()}: {e.importer} -> {e.imported}"
                      + ("" if e.kind == "top" else f"  ({e.kind})"))
        print(format_report(report, watch=watch))
    if watch is not None:
        failing = ([c for c in report.module_cycles if watch & set(c)]
                   + [e for e in report.upward if e.importer in watch])
        return 1 if failing else 0
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
