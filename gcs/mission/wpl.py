"""Read a ``QGC WPL 110`` waypoint file (``.waypoints``, what Mission Planner writes) into a :class:`Mission`.

The first line is ``QGC WPL 110``; each next one is an item, its 12 fields separated by tabs (or spaces):
index, current, frame, command, p1, p2, p3, p4, lat, lon, alt, autocontinue. Item 0 is the home (its
altitude AMSL); items 1.. are the mission, with the commands and frames of :mod:`gcs.mission.items`. A
yaw (p4) of 0 is "unset" here (Mission Planner writes 0 for it): give 360 for north. Problems are located
``file:line:col`` at the offending field.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from gcs.errors import Location, MissionError, MissionIssue
from gcs.mission.items import Item, Where, build_mission

if TYPE_CHECKING:
    from gcs.mission.model import Mission

HEADER = "QGC WPL 110"
FIELDS = ("index", "current", "frame", "command", "p1", "p2", "p3", "p4", "lat", "lon", "alt", "autocontinue")
MAX_ITEMS = 100_000


def load_wpl(path: str | Path) -> Mission:
    from gcs.mission.loader import read_source

    return parse_wpl(read_source(path), source=str(path))


def _fields(line: str) -> list[tuple[int, str]]:
    """(1-based column, text) of each whitespace-separated field of ``line``."""
    out: list[tuple[int, str]] = []
    i = 0
    while i < len(line):
        if line[i] in " \t\r":
            i += 1
            continue
        j = i
        while j < len(line) and line[j] not in " \t\r":
            j += 1
        out.append((i + 1, line[i:j]))
        i = j
    return out


def parse_wpl(text: str, *, source: str = "<waypoints>") -> Mission:
    """Validate ``QGC WPL 110`` ``text``; ``source`` names it in messages."""
    issues: list[MissionIssue] = []

    def fail(line: int, col: int, label: str, message: str) -> None:
        issues.append(MissionIssue(Location(source, line, col, label), message))

    lines = text.split("\n")
    if lines[0].strip() != HEADER:
        fail(1, 1, "", f"expected the first line '{HEADER}' (a Mission Planner waypoint file), "
                       f"got {lines[0].strip()[:40]!r}")  # fmt: skip
        raise MissionError(issues)
    home: tuple[float, float, float] | None = None
    home_where = Where(1, 1, "home (item 0)")
    items: list[Item] = []
    expected_index = 0
    for n, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = _fields(line)
        label = f"item {expected_index}"
        if len(fields) != len(FIELDS):
            fail(n, 1, label, f"expected {len(FIELDS)} fields ({', '.join(FIELDS)}), got {len(fields)}")
            break
        values: list[float] = []
        for (col, raw), name in zip(fields, FIELDS, strict=True):
            try:
                value = float(raw)
            except ValueError:
                value = None
            if (
                value is None
                or (math.isinf(value))
                or (math.isnan(value) and name not in ("p1", "p2", "p3", "p4"))
            ):
                fail(n, col, f"{label}.{name}", f"expected a number, got {raw[:40]!r}")
                break
            if name in ("index", "current", "frame", "command", "autocontinue") and value != int(value):
                fail(n, col, f"{label}.{name}", f"expected a whole number, got {raw[:40]!r}")
                break
            values.append(value)
        else:
            index = int(values[0])
            if index != expected_index:
                fail(n, fields[0][0], label, f"expected item index {expected_index}, got {index}")
                break
            if index == 0:
                home = (values[8], values[9], values[10])
                home_where = Where(n, 1, "home (item 0)")
            else:
                p1, p2, p3, p4, lat, lon, alt = values[4:11]
                items.append(Item(int(values[3]), int(values[2]), (p1, p2, p3, p4, lat, lon, alt),
                                  values[11] != 0, Where(n, 1, label)))  # fmt: skip
            expected_index += 1
            if expected_index > MAX_ITEMS:
                fail(n, 1, label, f"expected at most {MAX_ITEMS} items")
                break
            continue
        break
    if issues:
        raise MissionError(issues)
    return build_mission(
        items, home=home, home_where=home_where, source=source, whole=Where(1, 1, ""), yaw_zero_is_unset=True
    )
