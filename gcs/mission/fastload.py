"""A fast path for the common shape of a long mission: a block list of one-line flow mappings of numbers.

``waypoints:`` at column 0 followed by lines such as ``  - {x: 1.5, y: 0, z: 2, yaw_deg: 90, t: 3.25}``
(keys among x, y, z, yaw_deg, t, stop, speed, hold_s; plain numbers, or a plain boolean for ``stop``) is
read by one regular expression per line instead of a YAML node per scalar. The rest of the document (the
*header*: every other line, the waypoint lines left empty so that every line keeps its number) goes through
the loader's own composer and reader, unchanged.

The fast path only ever *accepts*: it returns the :class:`~gcs.mission.model.Mission` the loader would
return, or ``None`` the moment anything is not the common shape or not valid — then the loader reads the
whole text as it always has, and words and locates every problem itself. Why the two agree:

* YAML is parsed left to right. The header and the full text are the same up to the end of the
  ``waypoints:`` line; if the header's top level is a block mapping whose ``waypoints`` key sits on that
  line at column 0 with an empty value, the parser stands after that key in both. There the waypoint lines
  (same indentation, ``- {`` then ``key: value`` pairs of the characters above only) are a block sequence
  of flow mappings of plain scalars, nothing else; after them the parser stands where the header's blank
  lines leave it. Blank and comment lines among them are left in the header (and so checked there).
* A plain scalar matching ``_NUM`` is read by :meth:`gcs.mission.loader._Reader.number` as ``float`` of its
  text, whichever way YAML 1.1 resolves it (int, octal, float, or a string YAML 1.2 reads as a number),
  except ``-0``: an integer zero, so ``+0.0`` (:func:`plain_number`; tested against the reader).
* Every check the reader makes on such a waypoint is made here with the same bounds; the timing rules
  and the mission-level checks (corridor boxes, the fence) are the reader's own methods.

Line breaks other than ``\\n`` (``\\r``, NEL, LS, PS) turn the fast path off: line numbers would need
YAML's own counting.
"""

from __future__ import annotations

import math
import re
from typing import Any, cast

import yaml

from gcs.errors import MissionError
from gcs.mission.loader import (
    _NULL_TAG,
    _STR_TAG,
    MAX_COORD_M,
    MAX_HOLD_S,
    MAX_SPEED_MPS,
    MAX_TIME_S,
    MAX_WAYPOINTS,
    MAX_YAW_DEG,
    MIN_SPEED_MPS,
    _Reader,
    compose_located,
)
from gcs.mission.model import Mission, Waypoint

_NUM = r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"  # loader._YAML12_FLOAT
_BOOLS = {  # PyYAML's (YAML 1.1) plain booleans
    **dict.fromkeys(("yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"), True),
    **dict.fromkeys(("no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"), False),
}
_KEYS = ("x", "y", "z", "yaw_deg", "t", "stop", "speed", "hold_s")
_PAIR = rf" *({'|'.join(_KEYS)}): +({_NUM}|{'|'.join(_BOOLS)}) *"
_ITEM = re.compile(rf"( *)- \{{{_PAIR}" + rf"(?:,{_PAIR})?" * (len(_KEYS) - 1) + r"\} *")
_OTHER = re.compile(r" *(?:#.*)?")  # a blank or comment line among the waypoints: left in the header
_START = re.compile(r"^waypoints: *$", re.MULTILINE)
_OTHER_BREAKS = ("\r", "\x85", "\u2028", "\u2029")


class _GiveUp(Exception):
    """Not the common shape, or not valid: the loader reads the text its own way."""


def plain_number(text: str) -> float:
    """What the loader reads from a plain scalar ``text`` that matches ``_NUM`` (any finite-or-not value)."""
    return 0.0 if text == "-0" else float(text)


def _number(text: str, lo: float, hi: float) -> float:
    """A number in [lo, hi] from a value the line's regular expression matched (``_NUM`` or a boolean)."""
    if text in _BOOLS:
        raise _GiveUp
    value = 0.0 if text == "-0" else float(text)  # plain_number
    if not lo <= value <= hi:  # also every non-finite value
        raise _GiveUp
    return value


def _positive(text: str, least: float, hi: float) -> float:
    value = _number(text, least, hi)
    if not value > 0.0:
        raise _GiveUp
    return value


class _FastReader(_Reader):
    """The loader's reader with the waypoints already read, giving up on the first problem."""

    def __init__(self, source: str, waypoints: list[Waypoint]) -> None:
        super().__init__(source)
        self._waypoints = waypoints

    def fail(self, node: yaml.Node | None, field: str, message: str) -> None:
        raise _GiveUp

    def waypoints(self, node: yaml.Node, geo: Any = None) -> tuple[Waypoint, ...] | None:
        wps = self._waypoints
        if not self.timing(wps, cast("list[yaml.Node]", [None] * len(wps))):
            raise _GiveUp
        return tuple(wps)


def _waypoint(groups: tuple[str | None, ...], line: int, yaw_prev: float) -> tuple[Waypoint, float]:
    """One waypoint from the regular expression's groups (indent, then key, value pairs)."""
    keys = [k for k in groups[1::2] if k is not None]
    fields = cast("dict[str, str]", dict(zip(keys, groups[2::2], strict=False)))
    if len(fields) != len(keys):
        raise _GiveUp  # a duplicate key
    x, y, z = fields.get("x"), fields.get("y"), fields.get("z")
    if x is None or y is None or z is None:
        raise _GiveUp
    yaw = fields.get("yaw_deg")
    yaw_deg = _number(yaw, -MAX_YAW_DEG, MAX_YAW_DEG) if yaw is not None else yaw_prev
    t = fields.get("t")
    stop_text = fields.get("stop")
    stop = False
    if stop_text is not None:
        if stop_text not in _BOOLS:
            raise _GiveUp
        stop = _BOOLS[stop_text]
    speed = fields.get("speed")
    hold = fields.get("hold_s")
    hold_s = _positive(hold, 0.0, MAX_HOLD_S) if hold is not None else None
    if hold_s is not None and stop_text is not None and not stop:
        raise _GiveUp
    wp = Waypoint(
        x_m=_number(x, -MAX_COORD_M, MAX_COORD_M),
        y_m=_number(y, -MAX_COORD_M, MAX_COORD_M),
        z_m=_number(z, -MAX_COORD_M, MAX_COORD_M),
        yaw_rad=math.radians(yaw_deg),
        t_s=_number(t, 0.0, MAX_TIME_S) if t is not None else None,
        stop=stop or hold_s is not None,
        corridor=None,
        guide=None,
        line=line,
        speed_mps=_positive(speed, MIN_SPEED_MPS, MAX_SPEED_MPS) if speed is not None else None,
        hold_s=hold_s,
    )
    return wp, yaw_deg


def _split(text: str) -> tuple[str, list[Waypoint], int]:
    """(the header, the waypoints, the 0-based line of ``waypoints:``)."""
    start = _START.search(text)
    if start is None:
        raise _GiveUp
    first = text.count("\n", 0, start.start())  # the line of `waypoints:`
    lines = text.split("\n")
    indent: str | None = None
    waypoints: list[Waypoint] = []
    yaw_prev = 0.0
    item, other = _ITEM.fullmatch, _OTHER.fullmatch
    for end in range(first + 1, len(lines)):
        line = lines[end]
        m = item(line)
        if m is None:
            if other(line):
                continue
            break
        groups = m.groups()
        if indent is None:
            indent = groups[0]
        elif groups[0] != indent:
            raise _GiveUp
        wp, yaw_prev = _waypoint(groups, end + 1, yaw_prev)
        waypoints.append(wp)
        lines[end] = ""
        if len(waypoints) > MAX_WAYPOINTS:
            raise _GiveUp
    if len(waypoints) < 2:
        raise _GiveUp
    return "\n".join(lines), waypoints, first


def _waypoints_key_is_empty(root: yaml.Node | None, line: int) -> bool:
    """The header's top level is a block mapping whose ``waypoints`` key is on ``line``, column 0, and
    empty (the waypoint lines were blanked)."""
    if not isinstance(root, yaml.MappingNode) or root.flow_style:
        return False
    for key, value in root.value:
        if isinstance(key, yaml.ScalarNode) and key.tag == _STR_TAG and key.value == "waypoints":
            return (
                key.style is None
                and key.start_mark.line == line
                and key.start_mark.column == 0
                and isinstance(value, yaml.ScalarNode)
                and value.tag == _NULL_TAG
                and value.value == ""
                and value.style is None
            )
    return False


def fast_parse(text: str, source: str) -> Mission | None:
    """The mission :func:`gcs.mission.loader.parse_mission` reads from ``text``, or None: not the common
    shape, or anything wrong (the loader then reads ``text`` itself)."""
    if any(c in text for c in _OTHER_BREAKS):
        return None
    try:
        header, waypoints, line = _split(text)
        root = compose_located(header, source)
        if not _waypoints_key_is_empty(root, line):
            return None
        reader = _FastReader(source, waypoints)
        mission = reader.mission(root)
    except (_GiveUp, MissionError):
        return None
    if reader.issues or mission is None:
        return None
    return mission
