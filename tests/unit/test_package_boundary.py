"""What the product is made of: gcs/ and sim/ import none of the repository's other folders (rig/, tests/,
scripts/, benchmarks/), tests import no scripts, only gcs and sim are installed, and gcs's modules import
each other without circles (none at all in gcs.planning).

The import graph is static (the AST): every ``import`` and ``from ... import`` of a gcs module, at module
level or inside a function (a lazy import still closes a circle), except under ``if TYPE_CHECKING:``
(never run). ``from package import name`` is an edge to the submodule ``package.name`` when there is one,
else to the package.
"""

from __future__ import annotations

import ast
import fnmatch
import tomllib
from collections.abc import Iterator
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
NOT_PRODUCT = ("rig", "tests", "scripts", "benchmarks")
# Known circles: none (FlightAborted lives in gcs.offboard.aborted, so the flight's steps raise it without
# importing the flight). A new circle anywhere fails the test below.
KNOWN_CYCLES: list[set[str]] = []
_DYNAMIC_IMPORTS = ("import_module", "__import__")


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST) -> Iterator[ast.Import | ast.ImportFrom]:
    """Every import statement that can run: anywhere in the tree but under ``if TYPE_CHECKING:``."""
    stack: list[ast.AST] = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))


def _modules(root: Path, package: str) -> dict[str, Path]:
    """Dotted module name → file, for every module of ``package`` under ``root``."""
    out = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _imported_names(module: str, path: Path, node: ast.Import | ast.ImportFrom) -> list[tuple[str, str]]:
    """(imported module, name or "") pairs of one statement, relative imports resolved."""
    if isinstance(node, ast.Import):
        return [(a.name, "") for a in node.names]
    base = node.module or ""
    if node.level:
        pkg = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
        pkg = pkg[: len(pkg) - (node.level - 1)]
        base = ".".join([*pkg, *([node.module] if node.module else [])])
    return [(base, a.name) for a in node.names]


def import_graph(root: Path, package: str) -> dict[str, set[str]]:
    """Module → the modules of ``package`` it imports (static, see the module docstring)."""
    modules = _modules(root, package)
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        edges = set()
        for node in _imports(ast.parse(path.read_text(), filename=str(path))):
            for target, name in _imported_names(module, path, node):
                if f"{target}.{name}" in modules:
                    edges.add(f"{target}.{name}")
                elif target in modules:
                    edges.add(target)
        edges.discard(module)
        graph[module] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[set[str]] = []
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[v] = min(low[v], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(comp)
    return found


def _offenders(folder: str, forbidden: tuple[str, ...]) -> list[str]:
    out = []
    for path in sorted((REPO / folder).rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            elif (  # importlib.import_module("rig.x") and __import__("rig")
                isinstance(node, ast.Call)
                and getattr(node.func, "attr", getattr(node.func, "id", ""))
                in ("import_module", "__import__")
                and node.args
                and isinstance(node.args[0], ast.Constant)
                and isinstance(node.args[0].value, str)
            ):
                names = [node.args[0].value]
            where = f"{path.relative_to(REPO)}:{getattr(node, 'lineno', '?')}"
            out += [f"{where} imports {n}" for n in names if n.split(".")[0] in forbidden]
    return out


def test_the_product_imports_no_rig_tests_scripts_or_benchmarks() -> None:
    for folder in ("gcs", "sim"):
        assert len(list((REPO / folder).rglob("*.py"))) > 10  # the walk saw the package
        assert not _offenders(folder, NOT_PRODUCT)


def test_tests_import_no_scripts() -> None:
    """Scripts are command lines; what tests share with them lives in rig/."""
    assert not _offenders("tests", ("scripts",))
    assert _offenders("tests", ("rig",))  # the walk does see imports (tests do use the rigs)


def test_only_gcs_and_sim_are_installed() -> None:
    find = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    include, exclude = find.get("include", ["*"]), find.get("exclude", [])

    def shipped(name: str) -> bool:
        return any(fnmatch.fnmatch(name, p) for p in include) and not any(
            fnmatch.fnmatch(name, p) for p in exclude
        )

    assert shipped("gcs")
    assert shipped("gcs.planning")
    assert shipped("sim")
    for folder in NOT_PRODUCT:
        assert not shipped(folder), folder
        assert not shipped(f"{folder}.x"), folder


def test_gcs_planning_has_no_import_cycles() -> None:
    graph = import_graph(REPO, "gcs")
    assert len(graph) > 50
    assert "gcs.planning.timeopt" in graph["gcs.planning.planner"]  # lazy imports are edges
    planning = [c for c in cycles(graph) if any(m.startswith("gcs.planning") for m in c)]
    assert not planning, planning


def test_gcs_has_no_import_cycles_but_the_known_ones() -> None:
    new = [c for c in cycles(import_graph(REPO, "gcs")) if not any(c <= k for k in KNOWN_CYCLES)]
    assert not new, new


def test_the_cycle_finder_finds_lazy_and_relative_cycles_and_skips_type_checking(tmp_path: Path) -> None:
    pkg = tmp_path / "p"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from p import b\n")
    (pkg / "b.py").write_text("def f():\n    from . import a\n")  # lazy and relative: still a circle
    (pkg / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from p import d\n")
    (pkg / "d.py").write_text("import p.c\n")
    graph = import_graph(tmp_path, "p")
    assert graph["p.b"] == {"p.a"}
    assert graph["p.c"] == set()
    assert cycles(graph) == [{"p.a", "p.b"}]
