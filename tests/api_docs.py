"""The python examples of docs/api.md, for the tests that run them (unit: the ones that do not fly)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
DOC = REPO / "docs" / "api.md"
FLIES = "<!-- api-doc: flies -->"  # the line before an example that flies the bundled vehicle


@dataclass(frozen=True)
class Example:
    line: int  # of its ```python fence in docs/api.md
    code: str
    flies: bool

    @property
    def name(self) -> str:
        return f"api.md:{self.line}"


def examples() -> list[Example]:
    """Every ```python block of docs/api.md, in order."""
    out: list[Example] = []
    lines = DOC.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        if lines[i].strip() == "```python":
            start = i
            flies = start > 0 and lines[start - 1].strip() == FLIES
            i += 1
            body: list[str] = []
            while lines[i].strip() != "```":
                body.append(lines[i])
                i += 1
            out.append(Example(start + 1, "\n".join(body) + "\n", flies))
        i += 1
    return out


def run(example: Example, workdir: Path) -> dict[str, Any]:
    """Run one example as a reader would, from a folder that has the repository's missions; returns its
    globals."""
    (workdir / "missions").symlink_to(REPO / "missions")
    before = Path.cwd()
    os.chdir(workdir)
    try:
        namespace: dict[str, Any] = {"__name__": "__main__"}
        exec(compile(example.code, str(DOC) + f":{example.line}", "exec"), namespace)
        return namespace
    finally:
        os.chdir(before)
