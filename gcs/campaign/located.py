"""A YAML file read with the line and column of every key and item, for located messages.

``ReadYaml.where(("scenarios", 1, "wind"))`` is ``"sweep.yaml:6:5: scenarios[1].wind"``: the position of
the deepest part of the path that is in the file (a key's own position, a sequence item's start).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from gcs.campaign.errors import CampaignError

Key = tuple[str | int, ...]


def dotted(path: Sequence[str | int]) -> str:
    """("scenarios", 1, "wind") → "scenarios[1].wind"."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


@dataclass(frozen=True)
class ReadYaml:
    """A file's data (``yaml.safe_load``) and the 1-based (line, column) of every key path."""

    source: str
    data: Any
    marks: dict[Key, tuple[int, int]] = field(default_factory=dict)

    def where(self, path: Sequence[str | int]) -> str:
        """``file:line:column: path`` (the position of the longest prefix of ``path`` that is marked)."""
        key = tuple(path)
        for n in range(len(key), 0, -1):
            mark = self.marks.get(key[:n])
            if mark is not None:
                return f"{self.source}:{mark[0]}:{mark[1]}: {dotted(key)}"
        return f"{self.source}: {dotted(key)}" if key else self.source

    def error(self, path: Sequence[str | int], message: str) -> CampaignError:
        return CampaignError(f"{self.where(path)}: {message}")


def read_yaml(path: Path) -> ReadYaml:
    """Read and parse ``path``; an unreadable file or invalid YAML is a located :class:`CampaignError`."""
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CampaignError(f"{source}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CampaignError(f"{source}: cannot read: {exc}") from None
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark is not None else source
        raise CampaignError(f"{where}: not valid YAML: {exc.problem or exc.context or exc}") from None
    except yaml.YAMLError as exc:
        raise CampaignError(f"{source}: not valid YAML: {exc}") from None
    marks: dict[Key, tuple[int, int]] = {}
    if root is not None:
        _walk(root, (), marks, source)
    return ReadYaml(source, data, marks)


def _walk(node: yaml.Node, prefix: Key, marks: dict[Key, tuple[int, int]], source: str) -> None:
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            path = (*prefix, str(key.value))
            mark = (key.start_mark.line + 1, key.start_mark.column + 1)
            if path in marks:
                raise CampaignError(f"{source}:{mark[0]}:{mark[1]}: {dotted(path)}: given twice")
            marks[path] = mark
            _walk(value, path, marks, source)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            path = (*prefix, i)
            marks[path] = (item.start_mark.line + 1, item.start_mark.column + 1)
            _walk(item, path, marks, source)
