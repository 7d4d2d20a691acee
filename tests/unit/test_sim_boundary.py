"""The bundled vehicle stands in for hardware: nothing in ``sim`` may import ``gcs`` (both may import the
neutral ``wire``, which imports neither)."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

SIM = Path(__file__).resolve().parents[2] / "sim"
WIRE = SIM.parent / "wire"
STDLIB = ("collections", "math", "pathlib", "stat", "time", "typing")


def _imports(package: Path) -> Iterator[tuple[str, str]]:
    """(where, module) of every absolute import in a package's files."""
    for path in sorted(package.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            for name in names:
                yield f"{path.relative_to(package.parent)}:{node.lineno}", name


def test_sim_imports_nothing_from_gcs() -> None:
    offenders = [f"{where} imports {n}" for where, n in _imports(SIM) if n.split(".")[0] == "gcs"]
    assert not offenders, offenders
    assert len(list(SIM.rglob("*.py"))) >= 2  # the walk saw the package


def test_wire_imports_neither_side() -> None:
    """The neutral package both sides share depends on the standard library only."""
    allowed = ("wire", "__future__", *STDLIB)
    offenders = [f"{where} imports {n}" for where, n in _imports(WIRE) if n.split(".")[0] not in allowed]
    assert not offenders, offenders
    assert len(list(WIRE.rglob("*.py"))) >= 4
