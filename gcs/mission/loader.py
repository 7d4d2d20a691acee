"""Read a mission YAML file into a :class:`~gcs.mission.model.Mission`, with located errors.

The file is composed into a YAML node tree (which keeps line and column of every value) and walked
against the schema by hand, so every problem names file, line, column and field path
(``waypoints[3].t``) and says what was expected. All problems found are reported together.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import yaml

from gcs.errors import Location, MissionError, MissionIssue
from gcs.mission import polygon as poly
from gcs.mission.model import (
    DEFAULT_CORRIDOR_SAMPLES,
    METHODS,
    BoxBounds,
    Corridor,
    Fence,
    Frame,
    Guide,
    Home,
    Limits,
    Method,
    Mission,
    PlannerConfig,
    Waypoint,
)

_INT_TAG = "tag:yaml.org,2002:int"
_FLOAT_TAG = "tag:yaml.org,2002:float"
_BOOL_TAG = "tag:yaml.org,2002:bool"
_STR_TAG = "tag:yaml.org,2002:str"
_NULL_TAG = "tag:yaml.org,2002:null"

# Magnitudes beyond these are typos, not missions: a local frame spans kilometres, a flight hours.
MAX_COORD_M = 1.0e6
MAX_TIME_S = 1.0e6
MAX_SPEED_MPS = 100.0
MAX_ACCEL_MPS2 = 100.0
MIN_SPEED_MPS = 1.0e-3  # below these (down to 5e-324, which YAML reads) time allocation overflows
MIN_ACCEL_MPS2 = 1.0e-3
MAX_YAW_DEG = 1.0e5
MAX_HOLD_S = 3600.0  # a waypoint's wait: an hour is a long hover for a multirotor
MAX_WAYPOINTS = 100_000
MAX_DEPTH = 32  # YAML nesting levels (a mission uses 6)
MAX_ISSUES = 100  # problems listed before the reader stops
MAX_NAME_CHARS = 100
MIN_TIME_STEP_S = 1.0e-3  # given waypoint times must be at least this far apart
MIN_GAP_M = 1.0e-6  # untimed consecutive waypoints closer than this, and
MIN_TURN_RAD = 1.0e-6  # ... turning less than this, are the same frame

_TOP_KEYS = ("name", "frame", "home", "alt_frame", "vehicle", "planner", "fence", "waypoints")
_HOME_KEYS = ("lat", "lon", "alt")
_PLANNER_KEYS = (
    "method",
    "yaw_method",
    "speed",
    "limits",
    "min_segment_time",
    "corridor",
    "guide",
    "time_allocation",
    "time_weight",
)
_CORRIDOR_KEYS = ("width", "box", "samples")
_BOX_KEYS = ("x", "y", "z")
_GUIDE_KEYS = ("weight", "samples")
_FENCE_KEYS = ("box", "cylinder", "polygon", "margin")
_CYLINDER_KEYS = ("radius", "z")
_POLYGON_KEYS = ("vertices", "z")
MAX_FENCE_VERTICES = 1000  # MAVLink fence lists are far smaller; this bounds the O(n²) simplicity check
MAX_SAMPLES = 200
MAX_GUIDE_WEIGHT = 1.0e9
_LIMIT_KEYS = (
    "velocity",
    "acceleration",
    "jerk",
    "tilt_deg",
    "thrust",
    "body_rate_dps",
    "yaw_rate_dps",
    "rotor_speed",
)
_WAYPOINT_KEYS = (
    "x",
    "y",
    "z",
    "lat",
    "lon",
    "alt",
    "alt_frame",
    "yaw_deg",
    "t",
    "stop",
    "corridor",
    "guide",
    "speed",
    "hold_s",
)
_LOCAL_KEYS = ("x", "y", "z")
_GEODETIC_KEYS = ("lat", "lon", "alt")
ALT_FRAMES = ("relative", "amsl")  # relative: metres above the home's altitude (QGC's default)
MAX_GEODETIC_ALT_M = 1.0e5  # altitudes in a mission (amsl or relative), metres


def load_yaml_mission(path: str | Path) -> Mission:
    """Read and validate the mission YAML file at ``path`` (any file type: :func:`gcs.mission.load_mission`).

    Raises :class:`~gcs.errors.MissionError` listing every problem found, each located.
    """
    return parse_mission(read_source(path), source=str(path))


class _DepthLimit(yaml.composer.Composer):
    """PyYAML's composer with a nesting limit: its recursion would otherwise end in RecursionError."""

    _depth = 0

    def compose_node(self, parent: yaml.Node | None, index: int) -> yaml.Node | None:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark  # type: ignore[attr-defined]  # the parser's
                raise yaml.composer.ComposerError(
                    None, None, f"nesting deeper than {MAX_DEPTH} levels (a mission needs 6)", mark
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


class _DepthLimitedLoader(_DepthLimit, yaml.SafeLoader):
    """PyYAML's safe loader, all in Python, with the nesting limit: the one that words every error."""


def _compose_fast(text: str) -> yaml.Node | None:
    """The node tree through libyaml's scanner and parser (C, iterative) under PyYAML's composer with the
    nesting limit: the same tree as :class:`_DepthLimitedLoader`, several times faster on a long mission.
    Raises a YAMLError on anything wrong, for the Python loader to word."""
    from yaml._yaml import CParser

    class _FastDepthLimitedLoader(_DepthLimit, CParser, yaml.resolver.Resolver):
        def __init__(self, stream: str) -> None:
            CParser.__init__(self, stream)
            yaml.composer.Composer.__init__(self)
            yaml.resolver.Resolver.__init__(self)

        def compose_scalar_node(self, anchor: Any) -> yaml.ScalarNode:
            node = super().compose_scalar_node(anchor)
            if node.style == "":  # libyaml's plain style; PyYAML's is None
                node.style = None
            return node

    yaml.reader.Reader(text)  # the characters PyYAML refuses (ReaderError), before libyaml sees them
    loader = _FastDepthLimitedLoader(text)
    try:
        return loader.get_single_node()
    finally:
        loader.dispose()


def compose_located(text: str, source: str) -> yaml.Node | None:
    """YAML node tree of ``text`` (nodes keep line and column); a syntax error is a located MissionError."""
    if yaml.__with_libyaml__:
        try:
            return _compose_fast(text)
        except yaml.YAMLError:
            pass  # the pure-Python loader below finds it again and says where and what, as it always has
    loader: _DepthLimitedLoader | None = None
    try:
        loader = _DepthLimitedLoader(text)  # checks every character first
        return loader.get_single_node()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark else 1
        col = mark.column + 1 if mark else 1
        what = exc.problem or exc.context or "invalid YAML"
        raise MissionError([_issue_at(source, line, col, "", f"YAML syntax error: {what}")]) from None
    except yaml.reader.ReaderError as exc:
        # A character YAML does not allow (control characters, NUL): located by its offset in the text.
        line, col = _line_col(text, exc.position)
        code = exc.character if isinstance(exc.character, int) else ord(str(exc.character)[:1] or "\0")
        what = f"character U+{code:04X} is not allowed in YAML (control characters and NUL are not text)"
        raise MissionError([_issue_at(source, line, col, "", what)]) from None
    except yaml.YAMLError as exc:
        raise MissionError([_issue_at(source, 1, 1, "", f"YAML error: {_short(str(exc))}")]) from None
    finally:
        if loader is not None:
            loader.dispose()


def read_source(path: str | Path) -> str:
    """The text of a YAML input file; a missing, unreadable or undecodable file is a located MissionError.

    UTF-8 (with or without a byte-order mark), or UTF-16 / UTF-32 with one, as YAML allows.
    """
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise MissionError([_issue_at(str(path), 0, 0, "", "file not found")]) from None
    except (OSError, ValueError) as exc:
        raise MissionError([_issue_at(str(path), 0, 0, "", f"cannot read file: {exc}")]) from None
    return decode_source(data, str(path))


_BOMS = (  # longest first: the UTF-32 LE mark starts with the UTF-16 LE one
    (b"\xff\xfe\x00\x00", "utf-32-le"),
    (b"\x00\x00\xfe\xff", "utf-32-be"),
    (b"\xef\xbb\xbf", "utf-8"),
    (b"\xff\xfe", "utf-16-le"),
    (b"\xfe\xff", "utf-16-be"),
)


def decode_source(data: bytes, source: str) -> str:
    """``data`` as text (see :func:`read_source`); a byte that does not decode is located (line, column)."""
    encoding, start = "utf-8", 0
    for bom, name in _BOMS:
        if data.startswith(bom):
            encoding, start = name, len(bom)
            break
    body = data[start:]
    try:
        return body.decode(encoding)
    except UnicodeDecodeError as exc:
        # Locate the bad byte in the text decoded so far (the part before it is valid).
        before = body[: exc.start].decode(encoding, errors="replace")
        line, col = _line_col(before, len(before))
        bad = body[exc.start : exc.start + 4].hex(" ")
        what = f"not {encoding.upper()} text: cannot decode byte(s) {bad} ({exc.reason})"
        if encoding == "utf-8":
            what += "; save the file as UTF-8"
        raise MissionError([_issue_at(source, line, col, "", what)]) from None


def _line_col(text: str, offset: int) -> tuple[int, int]:
    """1-based line and column of character ``offset`` of ``text``."""
    offset = max(0, min(offset, len(text)))
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


def parse_mission(text: str, *, source: str = "<string>") -> Mission:
    """Validate mission YAML ``text``; ``source`` names it in messages.

    A long list of one-line waypoints is read by :func:`fast_parse` when the whole mission is
    valid (the same Mission); anything else, and every problem, by the node walk below.
    """
    mission = fast_parse(text, source)
    if mission is not None:
        return mission
    return parse_mission_node(compose_located(text, source), source=source)


def parse_mission_node(root: yaml.Node | None, *, source: str) -> Mission:
    """Validate a mission composed elsewhere (a YAML node tree): a mission written inside another file
    (a fleet's vehicle, :mod:`gcs.fleet.loader`) is located in that file. Raises MissionError."""
    reader = _Reader(source)
    mission = reader.mission(root)
    if reader.issues or mission is None:
        raise MissionError(reader.issues or [_issue_at(source, 1, 1, "", "empty mission")])
    return mission


def issue_at(file: str, line: int, column: int, field: str, message: str) -> MissionIssue:
    """A located issue (1-based line and column; 0: the file as a whole)."""
    return _issue_at(file, line, column, field, message)


def _issue_at(file: str, line: int, column: int, field: str, message: str) -> MissionIssue:
    return MissionIssue(Location(file, line, column, field), message)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


class _Reader:
    """Walks the node tree, collecting issues; each method returns ``None`` where it found one."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.issues: list[MissionIssue] = []

    # -- reporting -------------------------------------------------------------------------------
    def fail(self, node: yaml.Node | None, field: str, message: str) -> None:
        if node is None:
            self.issues.append(_issue_at(self.source, 1, 1, field, message))
        else:
            mark = node.start_mark
            self.issues.append(_issue_at(self.source, mark.line + 1, mark.column + 1, field, message))
        if len(self.issues) >= MAX_ISSUES:
            # A file this wrong is not a mission; stop before a crafted one (aliases) costs minutes.
            last = self.issues[-1].location
            stop = _issue_at(self.source, last.line, last.column, "", f"stopped after {MAX_ISSUES} problems")
            raise MissionError([*self.issues, stop])

    # -- generic shapes --------------------------------------------------------------------------
    def mapping(
        self,
        node: yaml.Node,
        path: str,
        allowed: tuple[str, ...],
        required: tuple[str, ...] = (),
    ) -> dict[str, yaml.Node] | None:
        if not isinstance(node, yaml.MappingNode):
            self.fail(node, path, f"expected a mapping with keys {', '.join(allowed)}, got {_kind(node)}")
            return None
        out: dict[str, yaml.Node] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag != _STR_TAG:
                self.fail(key_node, path, f"keys must be plain names, got {_kind(key_node)}")
                continue
            key = str(key_node.value)
            if key in out:
                self.fail(key_node, _join(path, key), "duplicate key")
                continue
            if key not in allowed:
                hint = difflib.get_close_matches(key[:100], allowed, n=1, cutoff=0.6)
                suggestion = f"; did you mean '{hint[0]}'?" if hint else ""
                self.fail(
                    key_node,
                    _join(path, _short(key)),
                    f"unknown key '{_short(key)}'{suggestion} (allowed: {', '.join(allowed)})",
                )
                continue
            out[key] = value_node
        for key in required:
            if key not in out:
                self.fail(node, _join(path, key), f"missing required key '{key}'")
        return out

    def number(
        self,
        node: yaml.Node,
        path: str,
        *,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        least: float | None = None,
        what: str = "a number",
    ) -> float | None:
        """A finite number in [lo, hi] (``lo_open``: above lo); ``least``: a practical floor of positives."""
        plain = _yaml12_number(node)
        if plain is not None:
            # PyYAML follows YAML 1.1, where `1e9` (no dot) and `0o17` are strings; YAML 1.2 says numbers.
            value = plain
        elif not isinstance(node, yaml.ScalarNode) or node.tag not in (_INT_TAG, _FLOAT_TAG):
            self.fail(node, path, f"expected {what}, got {_kind(node)}")
            return None
        elif ":" in str(node.value):
            # YAML 1.1 base 60 (`1:30` is 90): YAML 1.2 dropped it, and a time written so is a mistake.
            self.fail(
                node, path, f"expected {what}, got '{_short(node.value)}' (base-60 numbers are not read)"
            )
            return None
        elif _YAML11_OCTAL.match(str(node.value)):
            # YAML 1.1 reads `010` as octal 8; YAML 1.2 (and anyone writing x: 010) means ten.
            value = float(str(node.value).replace("_", ""))
        else:
            try:
                value = float(_construct(node))
            except OverflowError:  # an integer beyond the largest float
                value = math.inf
            except ValueError:  # `!!float abc`, or an integer of more digits than Python converts
                digits = str(node.value).lstrip("+-").replace("_", "")
                if not digits.isdigit():
                    self.fail(node, path, f"expected {what}, got '{_short(node.value)}' tagged {node.tag}")
                    return None
                value = math.inf
        if not math.isfinite(value):
            self.fail(node, path, f"expected a finite number, got {_short(node.value)}")
            return None
        if lo is not None and (value < lo or (lo_open and value == lo)):
            bound = f"> {lo:g}" if lo_open else f">= {lo:g}"
            self.fail(node, path, f"expected a value {bound}, got {value:g}")
            return None
        if least is not None and value < least:
            self.fail(
                node, path, f"expected a value >= {least:g} (tinier ones overflow the plan), got {value:g}"
            )
            return None
        if hi is not None and value > hi:
            self.fail(node, path, f"expected a value <= {hi:g}, got {value:g}")
            return None
        return value

    def boolean(self, node: yaml.Node, path: str) -> bool | None:
        if isinstance(node, yaml.ScalarNode) and node.tag == _BOOL_TAG:
            try:
                return bool(_construct(node))
            except (KeyError, ValueError):  # `!!bool maybe`
                pass
        self.fail(node, path, f"expected true or false, got {_kind(node)}")
        return None

    def string(self, node: yaml.Node, path: str) -> str | None:
        if not isinstance(node, yaml.ScalarNode) or node.tag != _STR_TAG:
            self.fail(node, path, f"expected a string, got {_kind(node)}")
            return None
        return str(node.value)

    def choice(self, node: yaml.Node, path: str, choices: tuple[str, ...]) -> str | None:
        value = self.string(node, path)
        if value is None:
            return None
        if value not in choices:
            hint = difflib.get_close_matches(value[:100], choices, n=1, cutoff=0.6)
            suggestion = f"; did you mean '{hint[0]}'?" if hint else ""
            self.fail(node, path, f"expected one of {', '.join(choices)}, got '{_short(value)}'{suggestion}")
            return None
        return value

    def optional(
        self,
        fields: dict[str, yaml.Node],
        key: str,
        path: str,
        read: Callable[[yaml.Node, str], Any],
        default: Any,
    ) -> Any:
        node = fields.get(key)
        if node is None:
            return default
        return read(node, _join(path, key))

    # -- the mission -----------------------------------------------------------------------------
    def mission(self, root: yaml.Node | None) -> Mission | None:
        if root is None:
            self.fail(None, "", "the file is empty; expected a mission mapping with 'waypoints'")
            return None
        top = self.mapping(root, "", _TOP_KEYS, required=("waypoints",))
        if top is None:
            return None
        name = self.optional(top, "name", "", self.name, None)
        vehicle_path = self.vehicle(top["vehicle"]) if "vehicle" in top else ""
        if vehicle_path is None:
            return None
        frame = self.optional(top, "frame", "", lambda n, p: self.choice(n, p, ("enu", "ned")), "enu")
        home = self.home(top["home"]) if "home" in top else None
        alt_frame = self.optional(
            top, "alt_frame", "", lambda n, p: self.choice(n, p, ALT_FRAMES), "relative"
        )
        planner = self.planner(top["planner"]) if "planner" in top else PlannerConfig()
        fence = self.fence(top["fence"]) if "fence" in top else None
        frame_value: Frame = "ned" if frame == "ned" else "enu"
        geo = _Geodetic(home, frame_value, alt_frame or "relative", top.get("home"))
        waypoints = self.waypoints(top["waypoints"], geo) if "waypoints" in top else None
        if self.issues or waypoints is None or planner is None or frame is None or alt_frame is None:
            return None
        if ("home" in top and home is None) or ("fence" in top and fence is None):
            return None
        if name is None:
            name = Path(self.source).stem if self.source and not self.source.startswith("<") else "mission"
        mission = Mission(
            name=name,
            waypoints=waypoints,
            frame=frame_value,
            home=home,
            planner=planner,
            source=self.source,
            vehicle_path=vehicle_path or None,
            fence=fence,
        )
        if not self.boxes_hold_their_waypoints(mission, top["waypoints"]):
            return None
        if not self.waypoints_in_fence(mission, top["waypoints"]):
            return None
        return mission

    def name(self, node: yaml.Node, path: str) -> str | None:
        """The mission's name: it names the flight log file, so no path separators or control characters."""
        value = self.string(node, path)
        if value is None:
            return None
        bad = [c for c in value if c in "/\\" or not c.isprintable()]
        if not value.strip() or value.strip(".") == "" or len(value) > MAX_NAME_CHARS or bad:
            why = f"got {_kind(node)}"
            if bad:
                why += f" (contains {bad[0]!r})"
            self.fail(node, path, f"expected a name of 1 to {MAX_NAME_CHARS} printable characters without "
                                  f"'/' or '\\' (it names the flight log), {why}")  # fmt: skip
            return None
        return value

    def vehicle(self, node: yaml.Node) -> str | None:
        """``vehicle: default`` or a vehicle file relative to the mission's folder → resolved path or ''."""
        value = self.string(node, "vehicle")
        if value is None:
            return None
        if value == "default":
            return ""
        base = Path(self.source).parent if not self.source.startswith("<") else Path.cwd()
        try:
            path = (base / value).resolve()
            exists = path.is_file()
        except (OSError, ValueError) as exc:  # NUL in the name, a name too long for the file system
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            self.fail(node, "vehicle", f"expected 'default' or a vehicle file, got {_kind(node)}: {why}")
            return None
        if not exists:
            self.fail(
                node, "vehicle", f"expected 'default' or a vehicle file; {_short(path, 200)} does not exist"
            )
            return None
        return str(path)

    def home(self, node: yaml.Node) -> Home | None:
        fields = self.mapping(node, "home", _HOME_KEYS, required=_HOME_KEYS)
        if fields is None:
            return None
        lat = self.optional(fields, "lat", "home", lambda n, p: self.number(n, p, lo=-90, hi=90), None)
        lon = self.optional(fields, "lon", "home", lambda n, p: self.number(n, p, lo=-180, hi=180), None)
        alt = self.optional(fields, "alt", "home", lambda n, p: self.number(n, p, lo=-500, hi=9000), None)
        if lat is None or lon is None or alt is None:
            return None
        return Home(lat_deg=lat, lon_deg=lon, alt_m=alt)

    def planner(self, node: yaml.Node) -> PlannerConfig | None:
        fields = self.mapping(node, "planner", _PLANNER_KEYS)
        if fields is None:
            return None
        defaults = PlannerConfig()

        def method(n: yaml.Node, p: str) -> str | None:
            return self.choice(n, p, METHODS)

        values = {
            "method": self.optional(fields, "method", "planner", method, defaults.method),
            "yaw_method": self.optional(fields, "yaw_method", "planner", method, defaults.yaw_method),
            "speed": self.optional(
                fields,
                "speed",
                "planner",
                lambda n, p: self.number(n, p, lo=0, lo_open=True, least=MIN_SPEED_MPS, hi=MAX_SPEED_MPS),
                defaults.speed_mps,
            ),
            "min_segment_time": self.optional(
                fields,
                "min_segment_time",
                "planner",
                lambda n, p: self.number(n, p, lo=0.01, hi=3600),
                defaults.min_segment_time_s,
            ),
            "limits": self.limits(fields["limits"]) if "limits" in fields else defaults.limits,
        }
        allocation = self.optional(
            fields, "time_allocation", "planner", lambda n, p: self.choice(n, p, ("trapezoid", "optimize")),
            "trapezoid",
        )  # fmt: skip
        time_weight = self.optional(
            fields,
            "time_weight",
            "planner",
            lambda n, p: self.number(n, p, lo=0, lo_open=True, least=1e-6, hi=1e6),
            1.0,
        )
        if allocation is None or time_weight is None:
            return None
        corridor = self.corridor(fields["corridor"], "planner.corridor") if "corridor" in fields else None
        guide = self.guide(fields["guide"], "planner.guide") if "guide" in fields else None
        if ("corridor" in fields and corridor is None) or ("guide" in fields and guide is None):
            return None
        if any(v is None for v in values.values()):
            return None
        chosen_method: Method = values["method"]
        chosen_yaw: Method = values["yaw_method"]
        if chosen_yaw == "global_poly":
            self.fail(
                fields["yaw_method"],
                "planner.yaw_method",
                "global_poly is a demonstration of Runge's phenomenon, not a yaw method; "
                f"expected one of {', '.join(m for m in METHODS if m != 'global_poly')}",
            )
            return None
        return PlannerConfig(
            method=chosen_method,
            yaw_method=chosen_yaw,
            speed_mps=values["speed"],
            limits=values["limits"],
            min_segment_time_s=values["min_segment_time"],
            corridor=corridor,
            guide=guide,
            time_allocation="optimize" if allocation == "optimize" else "trapezoid",
            time_weight=time_weight,
        )

    def limits(self, node: yaml.Node) -> Limits | None:
        path = "planner.limits"
        fields = self.mapping(node, path, _LIMIT_KEYS)
        if fields is None:
            return None
        positive = {  # key: (lower bound, upper bound, what); tinier limits overflow the time allocation
            "velocity": (MIN_SPEED_MPS, MAX_SPEED_MPS, "a speed in m/s"),
            "acceleration": (MIN_ACCEL_MPS2, MAX_ACCEL_MPS2, "an acceleration in m/s²"),
            "jerk": (1.0e-3, 1.0e4, "a jerk in m/s³"),
            "tilt_deg": (0.1, 89.0, "an angle in degrees"),
            "body_rate_dps": (0.01, 3600.0, "a rate in deg/s"),
            "yaw_rate_dps": (0.01, 3600.0, "a rate in deg/s"),
        }
        values: dict[str, float | None] = {}
        ok = True
        for key, (lo, hi, what) in positive.items():
            if key in fields:
                values[key] = self.number(
                    fields[key], _join(path, key), lo=0, lo_open=True, least=lo, hi=hi, what=what
                )
                ok = ok and values[key] is not None
        thrust_ok, thrust = self.range_of(
            fields, "thrust", path, lo=0.0, hi=1.0, what="a fraction of max thrust"
        )
        rotor_ok, rotor = self.range_of(
            fields, "rotor_speed", path, lo=0.0, hi=1.0e5, what="a speed in rad/s"
        )
        if not (ok and thrust_ok and rotor_ok):
            return None
        rad = math.radians

        def opt(key: str, convert: Callable[[float], float] = float) -> float | None:
            v = values.get(key)
            return convert(v) if v is not None else None

        return Limits(
            velocity_mps=opt("velocity"),
            acceleration_mps2=opt("acceleration"),
            jerk_mps3=opt("jerk"),
            tilt_rad=opt("tilt_deg", rad),
            thrust_min_frac=thrust[0] if thrust else None,
            thrust_max_frac=thrust[1] if thrust else None,
            body_rate_radps=opt("body_rate_dps", rad),
            yaw_rate_radps=opt("yaw_rate_dps", rad),
            rotor_speed_min_radps=rotor[0] if rotor else None,
            rotor_speed_max_radps=rotor[1] if rotor else None,
        )

    def range_of(
        self, fields: dict[str, yaml.Node], key: str, path: str, *, lo: float, hi: float, what: str
    ) -> tuple[bool, tuple[float | None, float | None] | None]:
        """``{min: a, max: b}`` (either optional) → (valid, (a, b) or None when absent)."""
        if key not in fields:
            return True, None
        sub = _join(path, key)
        rf = self.mapping(fields[key], sub, ("min", "max"))
        if rf is None:
            return False, None
        if not rf:
            self.fail(fields[key], sub, "expected at least one of min, max")
            return False, None
        got: dict[str, float | None] = {}
        for bound in ("min", "max"):
            if bound in rf:
                got[bound] = self.number(rf[bound], _join(sub, bound), lo=lo, hi=hi, what=what)
                if got[bound] is None:
                    return False, None
        low, high = got.get("min"), got.get("max")
        if low is not None and high is not None and not low < high:
            self.fail(fields[key], sub, f"expected min < max, got min {low:g}, max {high:g}")
            return False, None
        return True, (low, high)

    def samples(self, fields: dict[str, yaml.Node], path: str) -> int | None:
        node = fields.get("samples")
        if node is None:
            return DEFAULT_CORRIDOR_SAMPLES
        value = self.number(node, _join(path, "samples"), lo=1, hi=MAX_SAMPLES, what="a whole number")
        if value is None:
            return None
        if value != int(value):
            self.fail(node, _join(path, "samples"), f"expected a whole number, got {value:g}")
            return None
        return int(value)

    def corridor(self, node: yaml.Node, path: str) -> Corridor | None:
        fields = self.mapping(node, path, _CORRIDOR_KEYS)
        if fields is None:
            return None
        samples = self.samples(fields, path)
        if ("width" in fields) == ("box" in fields):
            self.fail(node, path, "expected exactly one of 'width' (a tube) or 'box' (axis bounds)")
            return None
        if "width" in fields:
            width = self.number(
                fields["width"], _join(path, "width"), lo=0, lo_open=True, hi=MAX_COORD_M, what="a width in m"
            )
            if width is None or samples is None:
                return None
            return Corridor(width_m=width, samples=samples)
        box = self.box(fields["box"], _join(path, "box"))
        if box is None or samples is None:
            return None
        return Corridor(box=box, samples=samples)

    def box(self, node: yaml.Node, path: str) -> BoxBounds | None:
        """``{x: [min, max], y: ..., z: ...}``, at least one axis; an axis left out is unbounded."""
        box_fields = self.mapping(node, path, _BOX_KEYS)
        if box_fields is None:
            return None
        if not box_fields:
            self.fail(node, path, "expected bounds for at least one of x, y, z")
            return None
        bounds: list[tuple[float, float] | None] = []
        ok = True
        for axis in _BOX_KEYS:
            if axis not in box_fields:
                bounds.append(None)
                continue
            pair = self.interval(box_fields[axis], _join(path, axis))
            ok = ok and pair is not None
            bounds.append(pair)
        if not ok:
            return None
        return (bounds[0], bounds[1], bounds[2])

    def fence(self, node: yaml.Node) -> Fence | None:
        """``fence: {box: {x: [a, b], ..}}``, ``{cylinder: {radius: R, z: [a, b]}}`` or
        ``{polygon: {vertices: [[x, y], ..], z: [a, b]}}``, and ``margin``."""
        fields = self.mapping(node, "fence", _FENCE_KEYS)
        if fields is None:
            return None
        margin = self.optional(
            fields, "margin", "fence",
            lambda n, p: self.number(n, p, lo=0, hi=MAX_COORD_M, what="a distance in m"), 0.0,
        )  # fmt: skip
        if sum(shape in fields for shape in ("box", "cylinder", "polygon")) != 1:
            self.fail(node, "fence", "expected exactly one of 'box' (axis bounds), 'cylinder' (radius "
                                     "about the origin, optional z bounds) or 'polygon' (vertices, optional "
                                     "z bounds)")  # fmt: skip
            return None
        if "box" in fields:
            box = self.box(fields["box"], "fence.box")
            if box is None or margin is None:
                return None
            fence = Fence(box=box, margin_m=margin)
        else:
            shaped = (
                self.cylinder_fence(fields["cylinder"], margin)
                if "cylinder" in fields
                else self.polygon_fence(fields["polygon"], margin)
            )
            if shaped is None or margin is None:
                return None
            fence = shaped
        extents = [(f"{a} extent", b[1] - b[0]) for a, b in zip("xyz", fence.axis_bounds(), strict=True) if b]
        if fence.radius_m is not None:
            extents.append(("diameter", 2.0 * fence.radius_m))
        if fence.polygon is not None:
            extents += self.polygon_sizes(fence.polygon)
        what, narrowest = min(extents, key=lambda e: e[1])
        if not 2.0 * margin < narrowest:
            self.fail(fields["margin"], "fence.margin",
                      f"expected less than half the fence's narrowest size ({what} {narrowest:g} m), "
                      f"got {margin:g}")  # fmt: skip
            return None
        return fence

    def cylinder_fence(self, node: yaml.Node, margin: float | None) -> Fence | None:
        """``{radius: R, z: [a, b]}``: a vertical cylinder about the origin."""
        cyl = self.mapping(node, "fence.cylinder", _CYLINDER_KEYS, required=("radius",))
        if cyl is None or "radius" not in cyl:
            return None
        radius = self.number(
            cyl["radius"], "fence.cylinder.radius", lo=0, lo_open=True, hi=MAX_COORD_M, what="a radius in m"
        )
        z = self.interval(cyl["z"], "fence.cylinder.z") if "z" in cyl else None
        if radius is None or ("z" in cyl and z is None):
            return None
        return Fence(radius_m=radius, z_m=z, margin_m=margin or 0.0)

    def polygon_fence(self, node: yaml.Node, margin: float | None) -> Fence | None:
        """``{vertices: [[x, y], ..], z: [a, b]}``: a simple polygon, stored counter-clockwise."""
        fields = self.mapping(node, "fence.polygon", _POLYGON_KEYS, required=("vertices",))
        if fields is None or "vertices" not in fields:
            return None
        z = self.interval(fields["z"], "fence.polygon.z") if "z" in fields else None
        vertices = self.polygon_vertices(fields["vertices"], "fence.polygon.vertices")
        if vertices is None or ("z" in fields and z is None):
            return None
        return Fence(polygon=poly.counter_clockwise(vertices), z_m=z, margin_m=margin or 0.0)

    def polygon_vertices(self, node: yaml.Node, path: str) -> list[poly.Point] | None:
        """At least 3 and at most MAX_FENCE_VERTICES ``[x, y]``, no vertex repeating the one before, a simple
        polygon (no two edges meeting but at a shared vertex) of non-zero area."""
        if not isinstance(node, yaml.SequenceNode) or not 3 <= len(node.value) <= MAX_FENCE_VERTICES:
            got = f"{len(node.value)} vertices" if isinstance(node, yaml.SequenceNode) else _kind(node)
            self.fail(node, path, f"expected a list of 3 to {MAX_FENCE_VERTICES} vertices [x, y], got {got}")
            return None
        items: list[yaml.Node] = node.value
        vertices: list[poly.Point] = []
        for k, item in enumerate(items):
            if not isinstance(item, yaml.SequenceNode) or len(item.value) != 2:
                self.fail(item, f"{path}[{k}]", f"expected a vertex [x, y], got {_kind(item)}")
                continue
            xy = [self.number(c, f"{path}[{k}][{a}]", lo=-MAX_COORD_M, hi=MAX_COORD_M)
                  for a, c in enumerate(item.value)]  # fmt: skip
            if xy[0] is not None and xy[1] is not None:
                vertices.append((xy[0], xy[1]))
        if len(vertices) != len(items):
            return None
        n = len(vertices)
        for k in range(1, n):
            if math.dist(vertices[k], vertices[k - 1]) < MIN_GAP_M:
                self.fail(items[k], f"{path}[{k}]", f"expected a vertex other than [{k - 1}] before it")
                return None
        if math.dist(vertices[0], vertices[-1]) < MIN_GAP_M:
            closing = "expected a vertex other than [0]: the closing edge back to the first is implied"
            self.fail(items[-1], f"{path}[{n - 1}]", closing)
            return None
        crossing = poly.crossing_edges(vertices)
        if crossing is not None:
            i, j = crossing
            self.fail(items[i], f"{path}[{i}]",
                      f"edge {i} ([{i}]→[{(i + 1) % n}]) meets edge {j} ([{j}]→[{(j + 1) % n}]): expected a "
                      "simple polygon, no edge crossing or touching another")  # fmt: skip
            return None
        area = abs(poly.signed_area_m2(vertices))
        if not area > MIN_GAP_M:
            self.fail(node, path, f"expected a polygon of non-zero area, got {area:g} m²")
            return None
        return vertices

    @staticmethod
    def polygon_sizes(vertices: poly.Polygon) -> list[tuple[str, float]]:
        """Sizes no inscribed disc can exceed (its diameter): the polygon's narrowest width across an edge
        normal, and the diameter of the disc of the polygon's area."""
        area = abs(poly.signed_area_m2(vertices))
        return [("polygon width", poly.narrowest_width_m(vertices)),
                ("polygon area's disc diameter", 2.0 * math.sqrt(area / math.pi))]  # fmt: skip

    def waypoints_in_fence(self, mission: Mission, node: yaml.Node) -> bool:
        """Every waypoint inside the fence (less its margin): the trajectory passes through them all."""
        fence = mission.fence
        if fence is None:
            return True
        items = node.value if isinstance(node, yaml.SequenceNode) else []
        ok = True
        for j, wp in enumerate(mission.waypoints):
            excess, face = fence.excess_m(wp.pos_m)
            if excess > 0.0:
                less = " less its margin" if fence.margin_m else ""
                self.fail(
                    items[j] if j < len(items) else node,
                    f"waypoints[{j}]",
                    f"({wp.x_m:g}, {wp.y_m:g}, {wp.z_m:g}) lies {excess:.3g} m outside the fence{less} "
                    f"(beyond its {face}); expected inside the {fence.describe()}",
                )
                ok = False
        return ok

    def interval(self, node: yaml.Node, path: str) -> tuple[float, float] | None:
        if not isinstance(node, yaml.SequenceNode) or len(node.value) != 2:
            self.fail(node, path, f"expected [min, max], got {_kind(node)}")
            return None
        lo = self.number(node.value[0], f"{path}[0]", lo=-MAX_COORD_M, hi=MAX_COORD_M)
        hi = self.number(node.value[1], f"{path}[1]", lo=-MAX_COORD_M, hi=MAX_COORD_M)
        if lo is None or hi is None:
            return None
        if not lo < hi:
            self.fail(node, path, f"expected min < max, got [{lo:g}, {hi:g}]")
            return None
        return (lo, hi)

    def guide(self, node: yaml.Node, path: str) -> Guide | None:
        fields = self.mapping(node, path, _GUIDE_KEYS, required=("weight",))
        if fields is None or "weight" not in fields:
            return None
        weight = self.number(fields["weight"], _join(path, "weight"), lo=0, hi=MAX_GUIDE_WEIGHT)
        samples = self.samples(fields, path)
        if weight is None or samples is None:
            return None
        return Guide(weight=weight, samples=samples)

    def speed(self, node: yaml.Node, path: str) -> float | None:
        """A cruise speed (m/s), in the range of ``planner.speed``."""
        return self.number(node, path, lo=0, lo_open=True, least=MIN_SPEED_MPS, hi=MAX_SPEED_MPS,
                           what="a speed in m/s")  # fmt: skip

    def hold(self, node: yaml.Node, path: str) -> float | None:
        """A hold time (s), in (0, MAX_HOLD_S]."""
        return self.number(node, path, lo=0, lo_open=True, hi=MAX_HOLD_S, what="a hold time in s")

    def waypoints(self, node: yaml.Node, geo: _Geodetic | None = None) -> tuple[Waypoint, ...] | None:
        if not isinstance(node, yaml.SequenceNode):
            self.fail(node, "waypoints", f"expected a list of waypoints, got {_kind(node)}")
            return None
        items = node.value
        if len(items) < 2:
            self.fail(node, "waypoints", f"expected at least 2 waypoints, got {len(items)}")
            return None
        if len(items) > MAX_WAYPOINTS:
            self.fail(node, "waypoints", f"expected at most {MAX_WAYPOINTS} waypoints, got {len(items)}")
            return None
        out: list[Waypoint] = []
        nodes: list[yaml.Node] = []
        ok = True
        yaw_deg_prev = 0.0
        for i, item in enumerate(items):
            path = f"waypoints[{i}]"
            fields = self.mapping(item, path, _WAYPOINT_KEYS)
            if fields is None:
                ok = False
                continue
            position = self.position(item, fields, path, geo)
            if position is None:
                ok = False
                continue
            x, y, z = position
            yaw_deg = self.optional(
                fields,
                "yaw_deg",
                path,
                lambda n, p: self.number(n, p, lo=-MAX_YAW_DEG, hi=MAX_YAW_DEG, what="an angle in degrees"),
                yaw_deg_prev,
            )
            t = self.optional(
                fields,
                "t",
                path,
                lambda n, p: self.number(n, p, lo=0, hi=MAX_TIME_S, what="a time in s"),
                None,
            )
            stop = self.optional(fields, "stop", path, self.boolean, False)
            speed = self.optional(fields, "speed", path, self.speed, None)
            hold = self.optional(fields, "hold_s", path, self.hold, None)
            if ("speed" in fields and speed is None) or ("hold_s" in fields and hold is None):
                ok = False
                continue
            if hold is not None and "stop" in fields and stop is False:
                self.fail(fields["stop"], f"{path}.stop", "a waypoint with 'hold_s' comes to rest there; "
                                                          "expected 'stop: true' or no 'stop'")  # fmt: skip
                ok = False
                continue
            corridor = self.corridor(fields["corridor"], f"{path}.corridor") if "corridor" in fields else None
            guide = self.guide(fields["guide"], f"{path}.guide") if "guide" in fields else None
            if yaw_deg is None or stop is None:
                ok = False
                continue
            if ("corridor" in fields and corridor is None) or ("guide" in fields and guide is None):
                ok = False
                continue
            if i == 0 and (corridor is not None or guide is not None):
                key = "corridor" if corridor is not None else "guide"
                self.fail(
                    fields[key],
                    f"{path}.{key}",
                    "a waypoint's corridor or guide applies to the segment that ends there; "
                    "the first waypoint ends no segment (use planner.corridor / planner.guide)",
                )
                ok = False
                continue
            if "t" in fields and t is None:
                ok = False
                continue
            yaw_deg_prev = yaw_deg
            out.append(
                Waypoint(
                    x_m=x,
                    y_m=y,
                    z_m=z,
                    yaw_rad=math.radians(yaw_deg),
                    t_s=t,
                    stop=stop or hold is not None,
                    corridor=corridor,
                    guide=guide,
                    line=item.start_mark.line + 1,
                    speed_mps=speed,
                    hold_s=hold,
                )
            )
            nodes.append(item)
        if not ok:
            return None
        if not self.timing(out, nodes):
            return None
        return tuple(out)

    def position(
        self, item: yaml.Node, fields: dict[str, yaml.Node], path: str, geo: _Geodetic | None
    ) -> tuple[float, float, float] | None:
        """The waypoint's position in the mission frame: ``x, y, z`` (m) or ``lat, lon, alt`` via the home."""
        local = [k for k in _LOCAL_KEYS if k in fields]
        geodetic = [k for k in (*_GEODETIC_KEYS, "alt_frame") if k in fields]
        if local and geodetic:
            self.fail(fields[geodetic[0]], _join(path, geodetic[0]),
                      f"a waypoint is either local (x, y, z) or geodetic (lat, lon, alt), not both; "
                      f"got {', '.join(local + geodetic)}")  # fmt: skip
            return None
        if not geodetic:
            for key in _LOCAL_KEYS:
                if key not in fields:
                    self.fail(item, _join(path, key), f"missing required key '{key}' "
                                                      "(or give lat, lon, alt)")  # fmt: skip
            if len(local) < 3:
                return None

            def coord(n: yaml.Node, p: str) -> float | None:
                return self.number(n, p, lo=-MAX_COORD_M, hi=MAX_COORD_M, what="a coordinate in metres")

            x, y, z = (coord(fields[k], _join(path, k)) for k in _LOCAL_KEYS)
            if x is None or y is None or z is None:
                return None
            return (x, y, z)
        missing = [k for k in _GEODETIC_KEYS if k not in fields]
        for key in missing:
            self.fail(item, _join(path, key), f"missing required key '{key}' of a geodetic waypoint")
        if missing:
            return None
        lat = self.number(fields["lat"], _join(path, "lat"), lo=-90, hi=90, what="a latitude in degrees")
        lon = self.number(fields["lon"], _join(path, "lon"), lo=-180, hi=180, what="a longitude in degrees")
        alt = self.number(fields["alt"], _join(path, "alt"), lo=-MAX_GEODETIC_ALT_M, hi=MAX_GEODETIC_ALT_M,
                          what="an altitude in m")  # fmt: skip
        alt_frame = self.optional(
            fields, "alt_frame", path, lambda n, p: self.choice(n, p, ALT_FRAMES),
            geo.alt_frame if geo is not None else "relative",
        )  # fmt: skip
        if lat is None or lon is None or alt is None or alt_frame is None:
            return None
        if geo is None or geo.home is None:
            where = "" if geo is None or geo.home_node is None else " (it is invalid)"
            self.fail(fields["lat"], path, f"a geodetic waypoint (lat, lon, alt) needs the mission's home "
                                           f"{{lat, lon, alt}}{where}: the local frame's origin")  # fmt: skip
            return None
        pos = geodetic_to_local(lat, lon, alt, alt_frame, geo.home, geo.frame)
        if not all(abs(v) <= MAX_COORD_M for v in pos):
            self.fail(fields["lat"], path, f"lies {max(abs(v) for v in pos) / 1e3:.0f} km from home; "
                                           f"expected within {MAX_COORD_M / 1e3:g} km")  # fmt: skip
            return None
        return pos

    def boxes_hold_their_waypoints(self, mission: Mission, node: yaml.Node) -> bool:
        """Each box corridor must contain both waypoints of its segment (else no trajectory can exist)."""
        planned = mission.planner.corridor
        if (planned is None or planned.box is None) and all(w.corridor is None for w in mission.waypoints):
            return True  # no segment has a box (20,000 segments took 13 ms to find none)
        items = node.value if isinstance(node, yaml.SequenceNode) else []
        for i in range(len(mission.waypoints) - 1):
            corridor = mission.segment_corridor(i)
            if corridor is None or corridor.box is None:
                continue
            for j in (i, i + 1):
                wp = mission.waypoints[j]
                for axis, bounds, value in zip("xyz", corridor.box, wp.pos_m, strict=True):
                    if bounds is not None and not bounds[0] <= value <= bounds[1]:
                        self.fail(
                            items[j] if j < len(items) else node,
                            f"waypoints[{j}].{axis}",
                            f"{axis}={value:g} lies outside the corridor box of segment {i} "
                            f"(waypoints[{i}] to waypoints[{i + 1}]): "
                            f"{axis} in [{bounds[0]:g}, {bounds[1]:g}]",
                        )
                        return False
        return True

    def untimed_keys_absent(self, wps: list[Waypoint], nodes: list[yaml.Node]) -> bool:
        """``speed`` and ``hold_s`` shape the times the planner allocates: a timed mission has its own."""
        instead = {"speed": "the times set the speeds",
                   "hold_s": "for a hold, give two waypoints at one place and heading, their times apart "
                             "by the hold"}  # fmt: skip
        if all(wp.speed_mps is None and wp.hold_s is None for wp in wps):
            return True
        for i, (wp, node) in enumerate(zip(wps, nodes, strict=True)):
            for key, value in (("speed", wp.speed_mps), ("hold_s", wp.hold_s)):
                if value is not None:
                    self.fail(_field_node(node, key), f"waypoints[{i}].{key}",
                              f"'{key}' applies to missions whose times the planner allocates; this one "
                              f"gives times ('t'): {instead[key]}")  # fmt: skip
                    return False
        return True

    def timing(self, wps: list[Waypoint], nodes: list[yaml.Node]) -> bool:
        """Either every waypoint has ``t`` (0 first, strictly increasing) or none does."""
        timed = [w.t_s is not None for w in wps]
        if any(timed) and not all(timed):
            first_missing = timed.index(False)
            first_timed = timed.index(True)
            culprit = first_missing if timed[0] else first_timed
            self.fail(
                nodes[culprit],
                f"waypoints[{culprit}].t",
                "either every waypoint has 't' or none does "
                f"(waypoints[{first_timed}] has one, waypoints[{first_missing}] has none)",
            )
            return False
        if all(timed):
            if not self.untimed_keys_absent(wps, nodes):
                return False
            t0 = wps[0].t_s
            if t0 != 0.0:
                self.fail(nodes[0], "waypoints[0].t", f"expected the first waypoint at t: 0, got {t0:g}")
                return False
            for i in range(1, len(wps)):
                prev, cur = wps[i - 1].t_s, wps[i].t_s
                assert prev is not None
                assert cur is not None
                if cur <= prev:
                    self.fail(
                        _field_node(nodes[i], "t"),
                        f"waypoints[{i}].t",
                        f"times must increase strictly: expected > {prev:g} "
                        f"(waypoints[{i - 1}].t), got {cur:g}",
                    )
                    return False
                if cur - prev < MIN_TIME_STEP_S:
                    self.fail(
                        _field_node(nodes[i], "t"),
                        f"waypoints[{i}].t",
                        f"expected at least {MIN_TIME_STEP_S:g} s after waypoints[{i - 1}].t = {prev:.17g}, "
                        f"got {cur:.17g} (a segment of {cur - prev:.3g} s)",
                    )
                    return False
            return True
        for i in range(1, len(wps)):
            a, b = wps[i - 1], wps[i]
            # Yaw is flown along the shortest arc, so 0° then 360° is no turn; and a 1e-253 m step is no
            # move: such a segment is allocated no duration worth the name (time scaling then shrank it
            # to nothing, and the plan to NaN).
            gap_m = math.dist(a.pos_m, b.pos_m)
            turn_rad = abs(math.remainder(b.yaw_rad - a.yaw_rad, 2.0 * math.pi))
            if gap_m < MIN_GAP_M and turn_rad < MIN_TURN_RAD:
                within = f" (within {MIN_GAP_M:g} m)" if gap_m else ""
                heading = " heading" if b.yaw_rad != a.yaw_rad else " yaw"
                self.fail(
                    nodes[i],
                    f"waypoints[{i}]",
                    f"same position{within} and{heading} as waypoints[{i - 1}] and no times given, so the "
                    "segment between them has no length and no duration; remove one or give times ('t')",
                )
                return False
        return True


@dataclass(frozen=True)
class _Geodetic:
    """What a geodetic waypoint is converted through: the home, the mission frame, the default alt frame."""

    home: Home | None
    frame: Frame
    alt_frame: str
    home_node: yaml.Node | None  # the home given (None: no home in the file)


def geodetic_to_local(
    lat_deg: float, lon_deg: float, alt_m: float, alt_frame: str, home: Home, frame: Frame
) -> tuple[float, float, float]:
    """WGS-84 ``lat, lon`` (degrees) and ``alt`` (m; ``amsl``, or ``relative`` to the home's altitude) →
    the mission frame (m) about ``home``: ENU or NED, by pymap3d (ellipsoidal: the earth's curvature counts).

    Heights are taken in the home's datum (both AMSL): the geoid's slope across a mission is negligible.
    """
    import pymap3d

    h = alt_m if alt_frame == "amsl" else home.alt_m + alt_m
    convert = pymap3d.geodetic2ned if frame == "ned" else pymap3d.geodetic2enu
    a, b, c = convert(lat_deg, lon_deg, h, home.lat_deg, home.lon_deg, home.alt_m)
    return (float(a), float(b), float(c))


def local_to_geodetic(
    pos_m: tuple[float, float, float], home: Home, frame: Frame
) -> tuple[float, float, float]:
    """The inverse of :func:`geodetic_to_local` with ``amsl`` altitude: (lat deg, lon deg, alt m AMSL)."""
    import pymap3d

    convert = pymap3d.ned2geodetic if frame == "ned" else pymap3d.enu2geodetic
    lat, lon, h = convert(pos_m[0], pos_m[1], pos_m[2], home.lat_deg, home.lon_deg, home.alt_m)
    return (float(lat), float(lon), float(h))


def _field_node(mapping: yaml.Node, key: str) -> yaml.Node:
    if isinstance(mapping, yaml.MappingNode):
        for k, v in mapping.value:
            if isinstance(k, yaml.ScalarNode) and k.value == key:
                return v
    return mapping


_YAML12_FLOAT = re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?$")
_YAML12_OCTAL = re.compile(r"^[-+]?0o[0-7]+$")
_YAML11_OCTAL = re.compile(r"^[-+]?0[0-9_]+$")  # PyYAML resolves these as octal integers


def _yaml12_number(node: yaml.Node) -> float | None:
    """The value of a plain scalar that YAML 1.2 reads as a number but PyYAML (YAML 1.1) as a string."""
    if not (isinstance(node, yaml.ScalarNode) and node.tag == _STR_TAG and node.style is None):
        return None
    text = str(node.value)
    if _YAML12_FLOAT.match(text):
        return float(text)
    if _YAML12_OCTAL.match(text):
        sign = -1.0 if text.startswith("-") else 1.0
        try:
            return sign * float(int(text.lstrip("+-")[2:], 8))
        except OverflowError:
            return sign * math.inf
    return None


def _construct(node: yaml.ScalarNode) -> Any:
    """The Python value of a resolved scalar (int, float, bool, null or str)."""
    # A bare constructor: building a whole SafeLoader per scalar (its reader, scanner, parser) was most of
    # the time a long mission took to read.
    return yaml.constructor.SafeConstructor().construct_object(node)


def _kind(node: yaml.Node | None) -> str:
    if node is None:
        return "nothing"
    if isinstance(node, yaml.MappingNode):
        return "a mapping"
    if isinstance(node, yaml.SequenceNode):
        return "a list"
    names = {
        _INT_TAG: "an integer",
        _FLOAT_TAG: "a number",
        _BOOL_TAG: "a boolean",
        _NULL_TAG: "nothing (null)",
        _STR_TAG: "a string",
    }
    what = names.get(node.tag, f"a value tagged {_short(node.tag)}")
    if node.tag in (_STR_TAG, _INT_TAG, _FLOAT_TAG, _BOOL_TAG):
        return f"{what} '{_short(node.value)}'"
    return what


def _short(value: object, limit: int = 40) -> str:
    """``value`` as text for a message, cut to ``limit`` characters (a scalar can be megabytes)."""
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(value)[: 4 * limit])
    if len(text) > limit:
        return f"{text[: limit - 12]}… ({len(str(value))} characters)"
    return text


# ----- the fast path ----------------------------------------------------------------------------------------
# A fast path for the common shape of a long mission: a block list of one-line flow mappings of numbers.
#
# ``waypoints:`` at column 0 followed by lines such as ``  - {x: 1.5, y: 0, z: 2, yaw_deg: 90, t: 3.25}``
# (keys among x, y, z, yaw_deg, t, stop, speed, hold_s; plain numbers, or a plain boolean for ``stop``) is
# read by one regular expression per line instead of a YAML node per scalar. The rest of the document (the
# *header*: every other line, the waypoint lines left empty so that every line keeps its number) goes through
# the loader's own composer and reader, unchanged.
#
# The fast path only ever *accepts*: it returns the :class:`~gcs.mission.model.Mission` the loader would
# return, or ``None`` the moment anything is not the common shape or not valid — then the loader reads the
# whole text as it always has, and words and locates every problem itself. Why the two agree:
#
# * YAML is parsed left to right. The header and the full text are the same up to the end of the
#   ``waypoints:`` line; if the header's top level is a block mapping whose ``waypoints`` key sits on that
#   line at column 0 with an empty value, the parser stands after that key in both. There the waypoint lines
#   (same indentation, ``- {`` then ``key: value`` pairs of the characters above only) are a block sequence
#   of flow mappings of plain scalars, nothing else; after them the parser stands where the header's blank
#   lines leave it. Blank and comment lines among them are left in the header (and so checked there).
# * A plain scalar matching ``_NUM`` is read by :meth:`_Reader.number` as ``float`` of its
#   text, whichever way YAML 1.1 resolves it (int, octal, float, or a string YAML 1.2 reads as a number),
#   except ``-0``: an integer zero, so ``+0.0`` (:func:`plain_number`; tested against the reader).
# * Every check the reader makes on such a waypoint is made here with the same bounds; the timing rules
#   and the mission-level checks (corridor boxes, the fence) are the reader's own methods.
#
# ``\r\n`` is read as ``\n`` (YAML reads both as one line break); other line breaks (a lone ``\r``, NEL,
# LS, PS) turn the fast path off: line numbers would need YAML's own counting.

_NUM = r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"  # _YAML12_FLOAT
_BOOLS = {  # PyYAML's (YAML 1.1) plain booleans
    **dict.fromkeys(("yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"), True),
    **dict.fromkeys(("no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"), False),
}
_KEYS = ("x", "y", "z", "yaw_deg", "t", "stop", "speed", "hold_s")
_PAIR = rf" *({'|'.join(_KEYS)}): +({_NUM}|{'|'.join(_BOOLS)}) *"
_ITEM = re.compile(rf"( *)- \{{{_PAIR}" + rf"(?:,{_PAIR})?" * (len(_KEYS) - 1) + r"\} *")
_OTHER = re.compile(r" *(?:#.*)?")  # a blank or comment line among the waypoints: left in the header
_START = re.compile(r"^waypoints: *$", re.MULTILINE)
_OTHER_BREAKS = ("\r", "\x85", "\u2028", "\u2029")  # YAML's line breaks besides \n (and \r\n, one break)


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


def _layout(keys: tuple[str, ...]) -> tuple[int, ...]:
    """Where each of ``_KEYS`` has its value in a line's groups (0: absent; group 0 is the indentation)."""
    given = [k for k in keys if k is not None]
    if len(set(given)) != len(given) or not {"x", "y", "z"} <= set(given):
        raise _GiveUp  # a duplicate key, a coordinate missing
    return tuple(2 + 2 * keys.index(k) if k in given else 0 for k in _KEYS)


def _split(text: str) -> tuple[str, list[Waypoint], int]:
    """(the header, the waypoints, the 0-based line of ``waypoints:``)."""
    start = _START.search(text)
    if start is None:
        raise _GiveUp
    first = text.count("\n", 0, start.start())  # the line of `waypoints:`
    lines = text.split("\n")
    indent: str | None = None
    waypoints: list[Waypoint] = []
    yaw_deg = 0.0  # until a waypoint gives one; then each carries the one before
    item, other = _ITEM.fullmatch, _OTHER.fullmatch
    layouts: dict[tuple[str, ...], tuple[int, ...]] = {}
    num, radians, lo, hi = _number, math.radians, -MAX_COORD_M, MAX_COORD_M
    for end in range(first + 1, len(lines)):
        m = item(lines[end])
        if m is None:
            if other(lines[end]):
                continue
            break
        g = cast("tuple[str, ...]", m.groups())  # None where a pair is absent: never read
        if indent is None:
            indent = g[0]
        elif g[0] != indent:
            raise _GiveUp
        keys = g[1::2]
        layout = layouts.get(keys)
        if layout is None:
            layout = layouts[keys] = _layout(keys)
        xi, yi, zi, yaw_i, t_i, stop_i, speed_i, hold_i = layout
        if yaw_i:
            yaw_deg = num(g[yaw_i], -MAX_YAW_DEG, MAX_YAW_DEG)
        stop = False
        if stop_i:
            stop_text = g[stop_i]
            if stop_text not in _BOOLS:
                raise _GiveUp
            stop = _BOOLS[stop_text]
        hold_s = _positive(g[hold_i], 0.0, MAX_HOLD_S) if hold_i else None
        if hold_s is not None and stop_i and not stop:
            raise _GiveUp
        waypoints.append(
            Waypoint(
                x_m=num(g[xi], lo, hi),
                y_m=num(g[yi], lo, hi),
                z_m=num(g[zi], lo, hi),
                yaw_rad=radians(yaw_deg),
                t_s=num(g[t_i], 0.0, MAX_TIME_S) if t_i else None,
                stop=stop or hold_s is not None,
                line=end + 1,
                speed_mps=_positive(g[speed_i], MIN_SPEED_MPS, MAX_SPEED_MPS) if speed_i else None,
                hold_s=hold_s,
            )
        )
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
    """The mission :func:`parse_mission` reads from ``text``, or None: not the common
    shape, or anything wrong (the loader then reads ``text`` itself)."""
    if "\r\n" in text:
        # One line break to YAML, wherever it is (in a scalar it reads as \n): the same lines, columns
        # and values as with \n.
        text = text.replace("\r\n", "\n")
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


# The node walker, for files that embed missions or share their conventions (gcs.fleet.loader): its generic
# shapes (mapping, number, string, choice, home, name) report located issues exactly as a mission's do.
NodeReader = _Reader
