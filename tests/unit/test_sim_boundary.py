"""The bundled vehicle stands in for hardware: nothing in ``sim`` may import ``gcs`` (both may import the
neutral ``wire``, which imports neither)."""

from __future__ import annotations

import ast
from pathlib import Path

SIM = Path(__file__).resolve().parents[2] / "sim"


def test_sim_imports_nothing_from_gcs() -> None:
    offenders = []
    for path in sorted(SIM.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            offenders += [f"{path.relative_to(SIM.parent)}:{node.lineno} imports {n}" for n in names
                          if n == "gcs" or n.startswith("gcs.")]  # fmt: skip
    assert not offenders, offenders
    assert len(list(SIM.rglob("*.py"))) >= 2  # the walk saw the package


def test_wire_imports_neither_side() -> None:
    """The neutral package both sides share depends on the standard library only."""
    wire = SIM.parent / "wire"
    offenders = []
    for path in sorted(wire.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            offenders += [f"{path.name}:{node.lineno} imports {n}" for n in names
                          if n.split(".")[0] not in ("wire", "__future__", *STDLIB)]  # fmt: skip
    assert not offenders, offenders
    assert len(list(wire.rglob("*.py"))) >= 4


STDLIB = ("collections", "math", "pathlib", "stat", "time", "typing")
