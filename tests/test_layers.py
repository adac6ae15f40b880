"""The import layering of foldgen (issue #14): no import circle, no import up a floor.

The checker is ``scripts/import_graph.py`` (floors and allowed exceptions are declared there);
these tests run it in-process, so ``make test`` enforces the layering, and check that every
path and module that docs/architecture.md names exists.
"""
import ast
import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "import_graph.py"


def _load_checker():
    spec = importlib.util.spec_from_file_location("import_graph", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    # dataclasses look their module up in sys.modules while the class is built.
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


graph = _load_checker()


@pytest.fixture(scope="module")
def report():
    return graph.check(ROOT)


def test_no_import_cycles(report):
    if report.module_cycles or report.package_cycles:
        pytest.fail("import cycles in foldgen (break each, e.g. by moving the shared code into "
                    "a module both import):\n" + graph.format_report(report), pytrace=False)


def test_no_import_runs_up_a_floor(report):
    if report.upward or report.unplaced:
        pytest.fail("imports that run up a floor of scripts/import_graph.py FLOORS (move the code "
                    "down, or list a re-export shim in EXCEPTIONS with its reason):\n"
                    + graph.format_report(report), pytrace=False)


def test_the_graph_is_read_in_full(report):
    # A parse that silently found nothing would pass the two tests above.
    assert len(report.modules) > 100 and len(report.edges) > 300
    assert ("solver", "surface") in report.package_edges
    assert any(e.kind == "lazy" for e in report.edges)


def test_cycle_finder_on_a_synthetic_graph():
    edges = [("a", "b"), ("b", "c"), ("c", "a"),  # a 3-cycle
             ("c", "d"), ("d", "e"), ("e", "d"),  # a 2-cycle reached from it
             ("e", "f"), ("g", "g")]  # a sink and a self-loop (size 1: not a cycle)
    components = graph.strongly_connected("abcdefgh", edges)
    assert sorted(c for c in components if len(c) > 1) == [["a", "b", "c"], ["d", "e"]]
    assert sorted(sum(components, [])) == list("abcdefgh")
    # Iterative, not recursive: a chain far deeper than Python's recursion limit, closed.
    n = 5 * sys.getrecursionlimit()
    chain = [(i, i + 1) for i in range(n)] + [(n, 0)]
    assert [len(c) for c in graph.strongly_connected(range(n + 1), chain)] == [n + 1]


def test_edges_from_source(tmp_path):
    pkg = tmp_path / "foldgen"
    (pkg / "low").mkdir(parents=True)
    (pkg / "high").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "low" / "__init__.py").write_text("")
    (pkg / "low" / "core.py").write_text(
        "def late():\n    from foldgen.high import stage  # a submodule: edge to high.stage\n")
    (pkg / "high" / "__init__.py").write_text("from .stage import run\n")
    (pkg / "high" / "stage.py").write_text("from foldgen.low import core\nrun = core\n")
    floors = (("low",), ("high", "foldgen"))
    found = graph.check(tmp_path, floors=floors, exceptions={})
    assert [(e.importer, e.imported, e.kind) for e in found.edges] == [
        ("foldgen.high", "foldgen.high.stage", "top"),
        ("foldgen.high.stage", "foldgen.low.core", "top"),
        ("foldgen.low.core", "foldgen.high.stage", "lazy")]
    assert found.module_cycles == [["foldgen.high.stage", "foldgen.low.core"]]
    assert [e.where() for e in found.upward] == ["foldgen/low/core.py:2"]
    allowed = graph.check(tmp_path, floors=floors,
                          exceptions={("foldgen.low.core", "foldgen.high.stage"): "test"})
    assert not allowed.upward and not allowed.package_cycles
    assert [reason for _, reason in allowed.allowed] == ["test"]


# Backticked names in docs/architecture.md that must exist: repository files and folders, and
# the bare identifiers (`SolveInput`, `prepare_solve`, `BakeOutput.load`) a newcomer will grep
# for. Dotted foldgen names are imported by tests/test_docs.py, for every doc.
_TOP = ("foldgen/", "docs/", "tests/", "scripts/", "recipes/", "benchmarks/", "scenes/")
_ROOT_FILES = ("Makefile", "README.md", "pyproject.toml")


def _doc_names():
    text = re.sub(r"```.*?```", "", graph.DOC.read_text(), flags=re.S)  # code blocks aside
    return sorted(set(re.findall(r"`([^`\s]+)`", text)))


def _bound_names(tree):
    out = set()
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            out.update(t.id for t in targets if isinstance(t, ast.Name))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            out.update((a.asname or a.name).split(".")[0] for a in node.names)
    return out


def _definitions(report):
    """Names defined at module level or in a class body anywhere in foldgen (and the checker),
    module names, and each class's members."""
    names, members = set(), {}
    for tree in list(report.trees.values()) + [ast.parse(SCRIPT.read_text())]:
        for node, _ in graph._statements(tree.body):
            if isinstance(node, ast.ClassDef):
                inner = set()
                for item in node.body:
                    if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                        inner.add(item.name)
                    elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
                        inner.add(item.target.id)
                    elif isinstance(item, ast.Assign):
                        inner.update(t.id for t in item.targets if isinstance(t, ast.Name))
                members.setdefault(node.name, set()).update(inner)
                names.update(inner)
        names |= _bound_names(tree)
    leaves = {m.rsplit(".", 1)[-1] for m in report.modules}  # `glb_read` in a list of io's modules
    return names | set(members) | leaves, members


_IDENTIFIER = re.compile(r"[A-Z]\w*[a-z]\w*|[A-Z][A-Z0-9_]+|[a-z]\w*_\w*")


def _missing(name, definitions):
    """Why a backticked name does not exist, or None."""
    name = re.sub(r"\(\w*\)$", "", name.rstrip(".,;:"))
    if name.startswith(_TOP) or name in _ROOT_FILES:
        path = re.sub(r":\d+$", "", name.split("::")[0])
        return None if (ROOT / path).exists() else f"{name}: no such file or folder"
    if re.fullmatch(r"foldgen(\.\w+)+", name):
        return None  # tests/test_docs.py imports these, in every doc
    names, members = definitions
    if re.fullmatch(r"[A-Z]\w*\.\w+", name):
        cls, member = name.split(".")
        return None if member in members.get(cls, ()) else f"{name}: no class {cls} with {member}"
    if _IDENTIFIER.fullmatch(name) and name not in names:
        return f"{name}: defined nowhere in foldgen"
    return None


def test_architecture_doc_shows_the_package_graph(report):
    shown = graph.DOC_BLOCK.search(graph.DOC.read_text()).group(2)

    # Arrows and floors must be the code's; the counts of module edges behind them may drift.
    def arrows(lines):
        return [re.sub(r" \(\d+\)", "", " ".join(line.split())) for line in lines if line]

    assert arrows(shown.splitlines()) == arrows(graph.format_packages(report)), (
        "the package graph in docs/architecture.md is not the code's: "
        "`.venv/bin/python scripts/import_graph.py --write-doc` rewrites it")


def test_architecture_doc_names_exist(report):
    definitions = _definitions(report)
    names = _doc_names()
    assert any(n.startswith("foldgen/") for n in names)
    problems = [p for p in (_missing(n, definitions) for n in names) if p]
    assert not problems, "docs/architecture.md names what does not exist:\n" + "\n".join(problems)
