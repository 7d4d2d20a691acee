"""Bad-missions fuzzer: generated and mutated mission files through ``gcs plan`` and ``gcs fly``.

Each case is a file (bytes) with what it must give:

- ``valid``: a mission the loader must accept (generated within every documented rule): ``gcs plan`` exits 0
  or refuses it as unplannable (exit 3, one message), and ``gcs fly`` agrees: where ``plan`` exits 0, ``fly``
  goes on to start the vehicle or connect to it (stopped there, see below); where ``plan`` exits 3, so does
  ``fly``;
- ``invalid``: a valid mission with one defect (wrong type, missing or unknown key, NaN / inf, a number
  out of range, duplicate points, reversed or too close times, a fence or corridor the waypoints leave,
  deep nesting, bad tags, binary junk, an empty file, a wrong encoding, ...): both commands exit 2 and
  list every problem as ``FILE:LINE:COLUMN: field: message`` (line and column >= 1); the defect's field is
  named, and ``gcs fly`` neither opens a socket, starts a process, nor writes a log;
- ``any``: random edits of the text (validity unknown): exit 0, 2 or 3, and exit 2 is located as above.

Never a traceback. The commands run in-process through :func:`gcs.cli.main.main`, with ``socket.socket``,
``socket.create_connection`` and ``subprocess.Popen`` replaced by stubs that record the attempt and stop the
command; warnings are errors, as in the test suite; each command is stopped after ``COMMAND_TIMEOUT_S``.
Valid plans longer than ``FLY_MAX_PLAN_S`` are not given to ``gcs fly`` (the "fly skip" column): it wants
disk room for the whole flight's logs before it starts, which the days-long plans that time scaling can
make of extreme valid missions do not get.

The table counts, per category, the exit codes of ``gcs plan`` and the outcomes of ``gcs fly`` (an exit
code, or "→proc" / "→sock": it reached the stubbed vehicle process or socket).

The large runs: ``scripts/fuzz_missions.py``; a bounded one: ``tests/unit/test_mission_fuzz.py``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import re
import signal
import socket
import subprocess
import tempfile
import time
import traceback
import warnings
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO
from unittest import mock

import yaml
from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis import strategies as st

from gcs.cli.main import main as gcs_main
from gcs.mission import parse_mission

MISSION_FILE = "mission.yaml"
METHODS = ("linear", "lspb", "cubic", "quintic", "septic", "global_poly", "min_accel", "min_jerk", "min_snap")
YAW_METHODS = tuple(m for m in METHODS if m != "global_poly")
MAX_COORD_M = 1.0e6

# Number fields: (low, high, low excluded, whole number). Paths with indices written "[]".
NUMBERS: dict[str, tuple[float, float, bool, bool]] = {
    "home.lat": (-90, 90, False, False),
    "home.lon": (-180, 180, False, False),
    "home.alt": (-500, 9000, False, False),
    "planner.speed": (1e-3, 100, False, False),
    "planner.min_segment_time": (0.01, 3600, False, False),
    "planner.time_weight": (1e-6, 1e6, False, False),
    "planner.limits.velocity": (1e-3, 100, False, False),
    "planner.limits.acceleration": (1e-3, 100, False, False),
    "planner.limits.jerk": (1e-3, 1e4, False, False),
    "planner.limits.tilt_deg": (0.1, 89, False, False),
    "planner.limits.body_rate_dps": (0.01, 3600, False, False),
    "planner.limits.yaw_rate_dps": (0.01, 3600, False, False),
    "planner.limits.thrust.min": (0, 1, False, False),
    "planner.limits.thrust.max": (0, 1, False, False),
    "planner.limits.rotor_speed.min": (0, 1e5, False, False),
    "planner.limits.rotor_speed.max": (0, 1e5, False, False),
    "planner.corridor.width": (0, MAX_COORD_M, True, False),
    "planner.corridor.samples": (1, 200, False, True),
    "planner.corridor.box.x[]": (-MAX_COORD_M, MAX_COORD_M, False, False),
    "planner.corridor.box.y[]": (-MAX_COORD_M, MAX_COORD_M, False, False),
    "planner.corridor.box.z[]": (-MAX_COORD_M, MAX_COORD_M, False, False),
    "planner.guide.weight": (0, 1e9, False, False),
    "planner.guide.samples": (1, 200, False, True),
    "fence.margin": (0, MAX_COORD_M, False, False),
    "fence.cylinder.radius": (0, MAX_COORD_M, True, False),
    "fence.cylinder.z[]": (-MAX_COORD_M, MAX_COORD_M, False, False),
    "fence.box.x[]": (-MAX_COORD_M, MAX_COORD_M, False, False),
    "fence.box.y[]": (-MAX_COORD_M, MAX_COORD_M, False, False),
    "fence.box.z[]": (-MAX_COORD_M, MAX_COORD_M, False, False),
    "waypoints[].x": (-MAX_COORD_M, MAX_COORD_M, False, False),
    "waypoints[].y": (-MAX_COORD_M, MAX_COORD_M, False, False),
    "waypoints[].z": (-MAX_COORD_M, MAX_COORD_M, False, False),
    "waypoints[].yaw_deg": (-1e5, 1e5, False, False),
    "waypoints[].t": (0, 1e6, False, False),
}
CHOICES = {
    "frame": ("enu", "ned"),
    "planner.method": METHODS,
    "planner.yaw_method": YAW_METHODS,
    "planner.time_allocation": ("trapezoid", "optimize"),
}
BOOLEANS = ("waypoints[].stop",)
STRINGS = ("name", "vehicle")
# Keys each mapping allows (an unknown key must be named), by normalised path.
ALLOWED = {
    "": ("name", "frame", "home", "vehicle", "planner", "fence", "waypoints"),
    "home": ("lat", "lon", "alt"),
    "planner": (
        "method",
        "yaw_method",
        "speed",
        "limits",
        "min_segment_time",
        "corridor",
        "guide",
        "time_allocation",
        "time_weight",
    ),
    "planner.limits": (
        "velocity",
        "acceleration",
        "jerk",
        "tilt_deg",
        "thrust",
        "body_rate_dps",
        "yaw_rate_dps",
        "rotor_speed",
    ),
    "planner.limits.thrust": ("min", "max"),
    "planner.limits.rotor_speed": ("min", "max"),
    "planner.corridor": ("width", "box", "samples"),
    "planner.corridor.box": ("x", "y", "z"),
    "planner.guide": ("weight", "samples"),
    "fence": ("box", "cylinder", "margin"),
    "fence.box": ("x", "y", "z"),
    "fence.cylinder": ("radius", "z"),
    "waypoints[]": ("x", "y", "z", "yaw_deg", "t", "stop", "corridor", "guide"),
}
REQUIRED = {
    "": ("waypoints",),
    "home": ("lat", "lon", "alt"),
    "fence.cylinder": ("radius",),
    "waypoints[]": ("x", "y", "z"),
}
# Words a message for each kind of defect must contain (it says what was expected).
SAYS = {
    "wrong_type": "expected",
    "bad_number": "expected",
    "missing_key": "missing required key",
    "duplicate_key": "duplicate key",
    "bad_tag": "expected",
}


def normalise(path: str) -> str:
    """``waypoints[3].corridor.box.x[0]`` → ``planner.corridor.box.x[]`` (the spec key of a field)."""
    p = re.sub(r"\[\d+\]", "[]", path)
    return re.sub(r"^waypoints\[\]\.(corridor|guide)", r"planner.\1", p)


def join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


# ----- valid missions ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One file to feed the CLI and what it must give (see the module docstring)."""

    category: str
    data: bytes
    expect: str  # "valid" | "invalid" | "any"
    fields: tuple[str, ...] = ()  # invalid: a problem must name one of these fields ("" = any)
    says: str = ""  # ... and its message contains this
    alt_m: float | None = None  # number literals: the home.alt the loader must read
    sidecars: tuple[tuple[str, bytes], ...] = ()  # other files beside the mission
    connect: bool = False  # gcs fly --connect (a socket) instead of the bundled vehicle (a process)


def finite(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def coordinate(extreme: bool) -> st.SearchStrategy[float | int]:
    """A coordinate in metres: ordinary, or (``extreme``) also the tiniest and largest the loader takes."""
    ordinary = st.one_of(finite(-50, 50), st.integers(-100, 100), st.sampled_from([0.0, -0.0, 0.1 + 0.2]))
    if not extreme:
        return ordinary
    return st.one_of(ordinary, st.sampled_from([1e-9, 5e-324, 1e-300, 123456.789, 999999.0, -1e6, 1e6]))


def in_range(key: str) -> st.SearchStrategy[float]:
    """Any value the field ``key`` of :data:`NUMBERS` takes, its ends included."""
    lo, hi, lo_open, _ = NUMBERS[key]
    return st.one_of(
        st.floats(lo, hi, exclude_min=lo_open, allow_nan=False),
        st.sampled_from([hi, math.nextafter(lo, math.inf) if lo_open else lo]),
    )


@st.composite
def limits(draw: st.DrawFn) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, hi in (
        ("velocity", 100.0),
        ("acceleration", 100.0),
        ("jerk", 1e4),
        ("tilt_deg", 89.0),
        ("body_rate_dps", 3600.0),
        ("yaw_rate_dps", 3600.0),
    ):
        if draw(st.booleans()):
            out[key] = draw(st.one_of(in_range(f"planner.limits.{key}"), finite(0.5, min(hi, 20.0))))
    for key, hi in (("thrust", 1.0), ("rotor_speed", 1e5)):
        if draw(st.integers(0, 3)) == 0:
            a, b = sorted(draw(st.lists(finite(0, hi), min_size=2, max_size=2, unique=True)))
            which = draw(st.sampled_from(["both", "min", "max"]))
            out[key] = {"both": {"min": a, "max": b}, "min": {"min": a}, "max": {"max": b}}[which]
    return out


def bbox(points: list[tuple[float, float, float]]) -> list[tuple[float, float]]:
    return [(min(p[k] for p in points), max(p[k] for p in points)) for k in range(3)]


def grow(lo: float, hi: float, by: float) -> list[float] | None:
    """``[lo - by, hi + by]`` when it stays a valid interval within ±1e6 m."""
    a, b = lo - by, hi + by
    if not (a < b and a >= -MAX_COORD_M and b <= MAX_COORD_M and a + by <= lo and b - by >= hi):
        return None
    return [a, b]


@st.composite
def box_around(
    draw: st.DrawFn, points: list[tuple[float, float, float]], margin: float
) -> dict[str, Any] | None:
    """A box holding ``points`` at least ``margin`` inside, some axes unbounded (at least one bounded)."""
    out: dict[str, Any] = {}
    for axis, (lo, hi) in zip("xyz", bbox(points), strict=True):
        if draw(st.booleans()):
            extra = draw(finite(0.1, 20.0)) + 1e-6 * max(abs(lo), abs(hi))
            interval = grow(lo, hi, margin + extra)
            if interval is not None:
                out[axis] = interval
    return out or None


@st.composite
def corridor(draw: st.DrawFn, points: list[tuple[float, float, float]]) -> dict[str, Any] | None:
    out: dict[str, Any]
    if draw(st.booleans()):
        out = {"width": draw(st.one_of(finite(0.05, 5.0), st.sampled_from([1e-3, 1e6])))}
    else:
        box = draw(box_around(points, 0.0))
        if box is None:
            return None
        out = {"box": box}
    if draw(st.booleans()):
        out["samples"] = draw(st.integers(1, 4))
    return out


@st.composite
def fence(draw: st.DrawFn, points: list[tuple[float, float, float]]) -> dict[str, Any] | None:
    margin = draw(st.sampled_from([0.0, 0.0, 0.1, 0.5]))
    out: dict[str, Any]
    if draw(st.booleans()):
        box = draw(box_around(points, margin))
        if box is None:
            return None
        out = {"box": box}
    else:
        reach = max(math.hypot(p[0], p[1]) for p in points)
        radius = reach + margin + draw(finite(0.1, 20.0)) + 1e-6 * reach
        if radius > MAX_COORD_M:
            return None
        cyl: dict[str, Any] = {"radius": radius}
        if draw(st.booleans()):
            lo, hi = bbox(points)[2]
            z = grow(lo, hi, margin + draw(finite(0.1, 20.0)) + 1e-6 * max(abs(lo), abs(hi)))
            if z is not None:
                cyl["z"] = z
        out = {"cylinder": cyl}
    if margin or draw(st.booleans()):
        out["margin"] = margin
    return out


NEAR_M = (0.0, 5e-324, 1e-300, 1e-12, 1e-9, 1e-7, 1e-6, 1e-3)  # offsets of a repeated waypoint


def same_frame(a: dict[str, Any], b: dict[str, Any], yaw_a_deg: float, yaw_b_deg: float) -> bool:
    """Whether two untimed waypoints are one frame to the loader: within 1 µm and 1 µrad of heading."""
    gap_m = math.dist([float(a[k]) for k in "xyz"], [float(b[k]) for k in "xyz"])
    turn_rad = abs(math.remainder(math.radians(yaw_b_deg) - math.radians(yaw_a_deg), 2.0 * math.pi))
    return gap_m < 1e-6 and turn_rad < 1e-6


@st.composite
def valid_mission(draw: st.DrawFn) -> dict[str, Any]:
    """A mission within every rule of docs/missions.md (plain data, to be dumped as YAML)."""
    n = draw(st.integers(2, 5))
    timed = draw(st.booleans())
    extreme = draw(st.integers(0, 4)) == 0  # a fifth of the missions go to the loader's limits
    wps: list[dict[str, Any]] = []
    t = 0.0
    yaw_prev = 0.0
    for i in range(n):
        wp: dict[str, Any] = {k: draw(coordinate(extreme)) for k in "xyz"}
        if i > 0 and draw(st.integers(0, 4)) == 0:  # the previous point again, or a hair from it
            wp = {k: wps[-1][k] for k in "xyz"}
            off = draw(st.sampled_from(NEAR_M))
            wp["x"] = float(wp["x"]) - off if float(wp["x"]) > 0 else float(wp["x"]) + off
            if abs(yaw_prev) < 9e4 and draw(st.booleans()):
                wp["yaw_deg"] = yaw_prev + draw(st.sampled_from([360.0, -720.0, 1e-9, 90.0, 180.0]))
        if "yaw_deg" not in wp and draw(st.booleans()):
            wp["yaw_deg"] = draw(st.one_of(finite(-720, 720), st.sampled_from([0, 360, 1e5, -1e5])))
        if timed:
            if i > 0:
                steps = [0.002, 1.0, 1e4] if extreme else [0.5, 1.0, 3.0]
                step = draw(st.one_of(finite(0.0011, 20.0), st.sampled_from(steps)))
                t_new = t + step
                if not t_new - t >= 1e-3:  # rounding at large t
                    t_new = t + 1.0
                t = t_new
            wp["t"] = t
        if draw(st.integers(0, 3)) == 0:
            wp["stop"] = draw(st.booleans())
        yaw = float(wp.get("yaw_deg", yaw_prev))
        if not timed and i > 0 and same_frame(wps[-1], wp, yaw_prev, yaw):
            wp["x"] = float(wp["x"]) + (-1.0 if float(wp["x"]) > 0 else 1.0)
        yaw_prev = yaw
        wps.append(wp)
    points = [(float(w["x"]), float(w["y"]), float(w["z"])) for w in wps]
    mission: dict[str, Any] = {}
    if draw(st.booleans()):
        mission["name"] = draw(
            st.text(st.characters(categories=("L", "N"), max_codepoint=0x2FFF), min_size=1, max_size=20)
        )
    if draw(st.booleans()):
        mission["frame"] = draw(st.sampled_from(["enu", "ned"]))
    if draw(st.booleans()):
        mission["home"] = {
            "lat": draw(finite(-90, 90)),
            "lon": draw(finite(-180, 180)),
            "alt": draw(finite(-500, 9000)),
        }
    if draw(st.integers(0, 5)) == 0:
        mission["vehicle"] = "default"
    if draw(st.booleans()):
        planner: dict[str, Any] = {}
        if draw(st.booleans()):
            planner["method"] = draw(st.sampled_from(METHODS))
        if draw(st.booleans()):
            planner["yaw_method"] = draw(st.sampled_from(YAW_METHODS))
        if draw(st.booleans()):
            planner["speed"] = draw(st.one_of(in_range("planner.speed"), finite(0.5, 10)))
        if draw(st.integers(0, 3)) == 0:
            planner["min_segment_time"] = draw(st.one_of(finite(0.01, 5.0), st.sampled_from([0.01, 3600])))
        if draw(st.integers(0, 3)) == 0:
            planner["time_allocation"] = draw(st.sampled_from(["trapezoid", "optimize"]))
        if draw(st.integers(0, 3)) == 0:
            planner["time_weight"] = draw(st.one_of(in_range("planner.time_weight"), finite(0.1, 10)))
        if draw(st.booleans()):
            planner["limits"] = draw(limits())
        if draw(st.integers(0, 4)) == 0:
            c = draw(corridor(points))
            if c is not None:
                planner["corridor"] = c
        if draw(st.integers(0, 4)) == 0:
            planner["guide"] = {"weight": draw(st.one_of(finite(0, 100), st.sampled_from([0, 1e9])))}
            if draw(st.booleans()):
                planner["guide"]["samples"] = draw(st.integers(1, 4))
        mission["planner"] = planner
    if n > 2 and draw(st.integers(0, 6)) == 0:  # a segment override (never on the first waypoint)
        i = draw(st.integers(1, n - 1))
        c = draw(corridor(points[i - 1 : i + 1]))
        if c is not None and "box" not in (mission.get("planner", {}).get("corridor") or {}):
            wps[i]["corridor"] = c
    if draw(st.integers(0, 2)) == 0:
        f = draw(fence(points))
        if f is not None:
            mission["fence"] = f
    mission["waypoints"] = wps
    return mission


@st.composite
def simple_mission(draw: st.DrawFn) -> dict[str, Any]:
    """A small, quickly planned mission, for cases about the file rather than the flight."""
    n = draw(st.integers(2, 4))
    wps = [
        {"x": i * draw(finite(0.5, 5)), "y": draw(finite(-5, 5)), "z": draw(finite(1, 3)), "t": 3.0 * i}
        for i in range(n)
    ]
    return {"frame": draw(st.sampled_from(["enu", "ned"])), "waypoints": wps}


def dump(mission: Any) -> str:
    return yaml.safe_dump(mission, default_flow_style=None, allow_unicode=True, sort_keys=False, width=100)


# ----- the places of a mission ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Site:
    """One value in a mission: where (keys from the root), its field path, and what it is."""

    keys: tuple[str | int, ...]
    path: str
    kind: str  # number | choice | bool | string | mapping | list | interval


def sites(node: Any, keys: tuple[str | int, ...] = (), path: str = "") -> Iterator[Site]:
    spec = normalise(path)
    if isinstance(node, dict):
        yield Site(keys, path, "mapping")
        for k, v in node.items():
            yield from sites(v, (*keys, k), join(path, k))
    elif isinstance(node, list):
        yield Site(keys, path, "interval" if spec.endswith(("x", "y", "z")) and path != "" else "list")
        for i, v in enumerate(node):
            yield from sites(v, (*keys, i), join(path, i))
    elif spec in NUMBERS:
        yield Site(keys, path, "number")
    elif spec in CHOICES:
        yield Site(keys, path, "choice")
    elif spec in BOOLEANS:
        yield Site(keys, path, "bool")
    elif spec in STRINGS:
        yield Site(keys, path, "string")


def get(mission: Any, keys: tuple[str | int, ...]) -> Any:
    for k in keys:
        mission = mission[k]
    return mission


def put(mission: Any, keys: tuple[str | int, ...], value: Any) -> None:
    get(mission, keys[:-1])[keys[-1]] = value


# ----- defects ----------------------------------------------------------------------------------------------
WRONG_FOR: dict[str, list[Any]] = {
    "number": ["abc", "3 m", "", "1,5", True, False, None, [1, 2], {"value": 1}, "3", "0x", "1e", "-"],
    "choice": [3, None, True, [1], {"a": 1}, "MIN_SNAP", "min-snap", "", "enu ned"],
    "bool": [1, 0, "yes please", None, [True], {"a": 1}, "true"],
    "string": [123, 1.5, True, None, ["a"], {"a": 1}],
    "mapping": [1, "text", None, True, [1, 2, 3], []],
    "list": [1, "text", None, {"a": 1}],
    "interval": [1, "text", None, {"min": 1}, [1], [1, 2, 3], []],
}


@st.composite
def structural_defect(draw: st.DrawFn) -> Case:
    """A valid mission with one defect at a known field."""
    mission = draw(valid_mission())
    all_sites = list(sites(mission))
    kind = draw(st.sampled_from(["wrong_type", "bad_number", "missing_key", "unknown_key", "relation"]))
    if kind == "wrong_type":
        site = draw(st.sampled_from([s for s in all_sites if s.path]))
        value = draw(st.sampled_from(WRONG_FOR[site.kind]))
        put(mission, site.keys, value)
        says = "" if site.kind in ("mapping", "list", "interval") else "expected"
        return Case("wrong_type", dump(mission).encode(), "invalid", (site.path,), says)
    if kind == "bad_number":
        numbers = [s for s in all_sites if s.kind == "number"]
        site = draw(st.sampled_from(numbers))
        lo, hi, lo_open, whole = NUMBERS[normalise(site.path)]
        choices: list[Any] = [math.nan, math.inf, -math.inf, hi * 10 + 1, 1e308, -1e308, lo - 1, 10**400]
        if lo_open:
            choices.append(lo)
        if lo > 0:
            choices += [lo / 2, 5e-324, 0.0]
        if whole:
            choices.append(lo + 0.5)
        value = draw(st.sampled_from(choices))
        put(mission, site.keys, value)
        return Case("bad_number", dump(mission).encode(), "invalid", (site.path,), "expected")
    if kind == "missing_key":
        options = [
            (s, k)
            for s in all_sites
            if s.kind == "mapping"
            for k in REQUIRED.get(normalise(s.path), ())
            if k in get(mission, s.keys)
        ]
        site, key = draw(st.sampled_from(options))
        del get(mission, site.keys)[key]
        return Case(
            "missing_key", dump(mission).encode(), "invalid", (join(site.path, key),), "missing required key"
        )
    if kind == "unknown_key":
        site = draw(st.sampled_from([s for s in all_sites if s.kind == "mapping"]))
        allowed = ALLOWED.get(normalise(site.path), ())
        key = draw(
            st.text("abcdefghijklmnopqrstuvwxyz_0123456789-", min_size=1, max_size=12).filter(
                lambda k: k not in allowed
            )
        )
        get(mission, site.keys)[key] = draw(st.one_of(st.integers(), st.text(max_size=5), st.none()))
        # keys YAML reads as numbers, booleans or null are refused as "not plain names" at the mapping
        return Case("unknown_key", dump(mission).encode(), "invalid", (join(site.path, key), site.path))
    return draw(relation_defect(mission))


@st.composite
def relation_defect(draw: st.DrawFn, mission: dict[str, Any]) -> Case:
    """A defect between values: times, duplicates, fences and corridors the waypoints leave, ..."""
    wps: list[dict[str, Any]] = mission["waypoints"]
    n = len(wps)
    timed = "t" in wps[0]
    options = [
        "duplicate_point",
        "too_few",
        "fence_out",
        "fence_shape",
        "corridor",
        "name",
        "vehicle",
        "yaw_method",
    ]
    if timed:
        options += ["reversed_times", "swapped_times", "close_times", "first_time", "mixed_times"]
    what = draw(st.sampled_from(options))
    fields: tuple[str, ...]
    sidecars: tuple[tuple[str, bytes], ...] = ()
    if what == "duplicate_point":
        i = draw(st.integers(0, n - 1))
        dup = {k: v for k, v in wps[i].items() if k not in ("corridor", "guide")}
        if not timed and draw(st.booleans()):  # the same frame to within 1 µm, or a full turn around
            off = draw(st.sampled_from([5e-324, 1e-300, 1e-9, 5e-7]))
            dup["x"] = float(dup["x"]) - off if float(dup["x"]) > 0 else float(dup["x"]) + off
            if "yaw_deg" in dup and draw(st.booleans()):
                dup["yaw_deg"] = float(dup["yaw_deg"]) + 360.0
        wps.insert(i + 1, dup)
        fields = (f"waypoints[{i + 1}]", f"waypoints[{i + 1}].t")
    elif what == "too_few":
        del wps[draw(st.integers(0, 1)) :]
        fields = ("waypoints",)
    elif what in ("reversed_times", "swapped_times", "close_times", "first_time", "mixed_times"):
        times = [w["t"] for w in wps]
        if what == "reversed_times":
            for w, t in zip(wps, reversed(times), strict=True):
                w["t"] = t
            fields = ("waypoints[0].t",)
        elif what == "swapped_times":
            i = draw(st.integers(1, n - 2)) if n > 2 else 0
            wps[i]["t"], wps[i + 1]["t"] = times[i + 1], times[i]
            fields = (f"waypoints[{max(i, 1)}].t", f"waypoints[{i + 1}].t", "waypoints[0].t")
        elif what == "close_times":
            i = draw(st.integers(0, n - 2))
            wps[i + 1]["t"] = times[i] + draw(st.sampled_from([0.0, 1e-4, 5e-324, 1e-9]))
            fields = (f"waypoints[{i + 1}].t",)
        elif what == "first_time":
            wps[0]["t"] = draw(st.sampled_from([1e-9, 0.5, -0.0 + 1e-300]))
            fields = ("waypoints[0].t", "waypoints[1].t")
        else:
            i = draw(st.integers(0, n - 1))
            del wps[i]["t"]
            fields = tuple(f"waypoints[{k}].t" for k in range(n))
    elif what == "fence_out":
        j = draw(st.integers(0, n - 1))
        p = (float(wps[j]["x"]), float(wps[j]["y"]), float(wps[j]["z"]))
        if draw(st.booleans()):
            axis = draw(st.integers(0, 2))
            lo, hi = p[axis] - draw(finite(0.5, 50)), p[axis] - draw(finite(1e-3, 0.4))
            if not lo < hi:
                lo, hi = p[axis] - 2.0, p[axis] - 1.0
            mission["fence"] = {"box": {"xyz"[axis]: [lo, hi]}}
        else:
            r = math.hypot(p[0], p[1])
            if r < 1e-2:
                mission["fence"] = {"cylinder": {"radius": 10.0, "z": [p[2] + 0.5, p[2] + 10.0]}}
            else:
                mission["fence"] = {"cylinder": {"radius": r * draw(finite(0.01, 0.99))}}
        fields = tuple(f"waypoints[{k}]" for k in range(n)) + tuple(
            f"fence.{s}.{a}" for s in ("box", "cylinder") for a in "xyz"
        )
        fields = (*fields, "fence.cylinder.radius")
    elif what == "fence_shape":
        shapes: list[Any] = [
            {},
            {"box": {"x": [-1e3, 1e3]}, "cylinder": {"radius": 1e3}},
            {"box": {}},
            {"box": {"x": [5, -5]}},
            {"cylinder": {"z": [0, 10]}},
            {"cylinder": {"radius": 10, "z": [10, 0]}},
            {"box": {"x": [-1e3, 1e3]}, "margin": 1000.0},
            {"cylinder": {"radius": 100}, "margin": 100.0},
            {"cylinder": {"radius": 0}},
            {"box": {"w": [0, 1]}},
        ]
        mission["fence"] = draw(st.sampled_from(shapes))
        fields = (
            "fence",
            "fence.box",
            "fence.box.x",
            "fence.cylinder",
            "fence.cylinder.radius",
            "fence.cylinder.z",
            "fence.margin",
            "fence.box.w",
        )
    elif what == "corridor":
        bad: list[Any] = [
            {},
            {"width": 1.0, "box": {"x": [0, 1]}},
            {"width": 0},
            {"box": {"x": [3, 3]}},
            {"width": 1.0, "samples": 0},
            {"width": 1.0, "samples": 2.5},
        ]
        planner = mission.setdefault("planner", {})
        if draw(st.booleans()):
            planner["corridor"] = draw(st.sampled_from(bad))
            fields = (
                "planner.corridor",
                "planner.corridor.width",
                "planner.corridor.box.x",
                "planner.corridor.samples",
            )
        else:
            wps[0]["corridor"] = {"width": 1.0}
            fields = ("waypoints[0].corridor",)
    elif what == "name":
        mission["name"] = draw(
            st.sampled_from(
                ["a/b", "..", "", "   ", "x" * 101, "tab\there", "\x07", "a\\b", "../../etc/passwd", "\u2028"]
            )
        )
        fields = ("name",)
    elif what == "vehicle":
        choice = draw(st.sampled_from(["missing", "nul", "long", "self", "directory", "junk"]))
        mission["vehicle"] = {
            "missing": "no-such-vehicle.yaml",
            "nul": "veh\x00icle.yaml",
            "long": "v" * 5000,
            "self": MISSION_FILE,
            "directory": ".",
            "junk": "junk.yaml",
        }[choice]
        if choice == "junk":
            sidecars = (("junk.yaml", draw(st.binary(max_size=64)) + b"\xff: [\n"),)
        fields = ("vehicle",) if choice in ("missing", "nul", "long", "directory") else ("",)
    else:
        mission.setdefault("planner", {})["yaw_method"] = "global_poly"
        fields = ("planner.yaw_method",)
    return Case(f"relation:{what}", dump(mission).encode(), "invalid", fields, sidecars=sidecars)


# ----- text and bytes ---------------------------------------------------------------------------------------
PLACEHOLDER = "ZZPLACEHOLDERZZ"
# (literal, the value YAML 1.2 gives it or None when it is not a number); for home.alt in [-500, 9000]
NUMBER_LITERALS: tuple[tuple[str, float | None], ...] = (
    ("017", 17.0),
    ("-017", -17.0),
    ("0x1F", 31.0),
    ("+3", 3.0),
    ("3.", 3.0),
    (".5", 0.5),
    ("1e3", 1000.0),
    ("1E+3", 1000.0),
    ("-1.5e-3", -1.5e-3),
    ("0", 0.0),
    ("-0", 0.0),
    ("1:30", None),
    ("1:30.5", None),
    (".nan", None),
    (".NaN", None),
    (".inf", None),
    ("-.Inf", None),
    ("1e999", None),
    ("9" * 5000, None),
    ("0o17", 15.0),
    ("-0o17", -15.0),
    ("0o", None),
    ("1_0", 10.0),
    ("0b101", 5.0),
    ("'3'", None),
    ('"3"', None),
    ("!!float '3'", 3.0),
    ("!!int '3'", 3.0),
    ("!!float abc", None),
    ("!!int 1.5", None),
    ("!!bool maybe", None),
    ("~", None),
    ("!custom 3", None),
    ("1e4", None),
    ("12e2", 1200.0),
    ("0.0000001e10", 1000.0),
)
TAG_JUNK = (
    "!!float abc",
    "!!int 1.5",
    "!!int 9x",
    "!!bool maybe",
    "!!binary AAAA",
    "!custom 3",
    "!!timestamp 2001-01-01",
    "'3'",
    '"3"',
    "1:30",
    "9" * 5000,
    "-" + "9" * 400,
    "9e999",
    ".NaN",
    "!!null ''",
    "&anchor",
    "!!map {}",
    "!!seq []",
    "!!python/object:os.system ls",
)


@st.composite
def number_literal(draw: st.DrawFn) -> Case:
    """``home.alt`` written as a YAML number literal: read as YAML 1.2 reads it, or refused."""
    mission = draw(simple_mission())
    mission["home"] = {"lat": 1.0, "lon": 2.0, "alt": PLACEHOLDER}
    literal, value = draw(st.sampled_from(NUMBER_LITERALS))
    text = dump(mission).replace(PLACEHOLDER, literal)
    if value is None:
        return Case("text:number_literal", text.encode(), "invalid", ("home.alt",), "expected")
    return Case("text:number_literal", text.encode(), "valid", alt_m=value)


@st.composite
def bad_tag(draw: st.DrawFn) -> Case:
    """A number field replaced by a tagged, quoted or malformed scalar, or an undefined alias."""
    mission = draw(valid_mission())
    site = draw(st.sampled_from([s for s in sites(mission) if s.kind == "number"]))
    put(mission, site.keys, PLACEHOLDER)
    junk = draw(st.sampled_from((*TAG_JUNK, "*undefined")))
    text = dump(mission).replace(PLACEHOLDER, junk)
    if junk == "*undefined":
        return Case("text:bad_tag", text.encode(), "invalid", ("",))
    return Case("text:bad_tag", text.encode(), "invalid", (site.path,), "expected")


@st.composite
def deep_nesting(draw: st.DrawFn) -> Case:
    """A value nested in ``depth`` lists or mappings, or a whole document of nothing but nesting."""
    depth = draw(st.one_of(st.integers(1, 40), st.sampled_from([100, 1000, 20000])))
    open_, close = draw(st.sampled_from([("[", "]"), ("{a: ", "}"), ("- ", "")]))
    if draw(st.booleans()) or open_ == "- ":
        body = (open_ * depth + "1" + close * depth) if open_ != "- " else "- " * depth + "1"
        prefix = draw(st.sampled_from(["", "waypoints: ", "name: "]))
        if prefix and open_ == "- ":
            body = "\n  " + body
        return Case(
            "text:deep_nesting", (prefix + body + "\n").encode(), "invalid", ("", "waypoints", "name")
        )
    mission = draw(valid_mission())
    site = draw(st.sampled_from([s for s in sites(mission) if s.kind == "number"]))
    put(mission, site.keys, PLACEHOLDER)
    text = dump(mission).replace(PLACEHOLDER, open_ * depth + "1" + close * depth)
    return Case("text:deep_nesting", text.encode(), "invalid", (site.path, ""))


@st.composite
def duplicate_key(draw: st.DrawFn) -> Case:
    mission = draw(valid_mission())
    key = draw(st.sampled_from(list(mission)))
    text = dump(mission) + f"{key}: 0\n"
    return Case("text:duplicate_key", text.encode(), "invalid", (key,), "duplicate key")


@st.composite
def empty(draw: st.DrawFn) -> Case:
    data = draw(
        st.sampled_from(
            [
                b"",
                b"\n",
                b"   \n\t\n",
                b"# only a comment\n",
                b"---\n",
                b"...\n",
                b"~\n",
                b"null\n",
                b"--- # x\n...\n",
                b"\xef\xbb\xbf",
                b"\xff\xfe",
                b"{}\n",
                b"[]\n",
                b"waypoints:\n",
                b"waypoints: ~\n",
            ]
        )
    )
    return Case("bytes:empty", data, "invalid", ("", "waypoints"))


@st.composite
def binary_junk(draw: st.DrawFn) -> Case:
    """Random bytes, or a valid mission with bytes inserted (NUL, invalid UTF-8, control characters)."""
    if draw(st.booleans()):
        return Case("bytes:random", draw(st.binary(max_size=300)), "invalid", ("", "waypoints"))
    data = dump(draw(valid_mission())).encode()
    junk = draw(
        st.sampled_from([b"\x00", b"\xff", b"\xc3", b"\xed\xa0\x80", b"\x07", b"\x1b[31m", b"\x80\x81"])
    )
    at = draw(st.integers(0, len(data)))
    return Case("bytes:junk_inserted", data[:at] + junk + data[at:], "invalid", ("",))


@st.composite
def encoding(draw: st.DrawFn) -> Case:
    """A mission in another encoding: UTF-8/16/32 with a byte-order mark are read; others are refused."""
    mission = draw(simple_mission())
    mission["name"] = draw(st.sampled_from(["Zürich", "Ålesund", "São Paulo", "Øresund", "Málaga"]))
    text = dump(mission)
    enc = draw(
        st.sampled_from(
            ["utf-8", "utf-8-sig", "utf-16", "utf-32", "latin-1", "cp1252", "utf-16-le", "utf-16-be"]
        )
    )
    data = text.encode(enc)
    if enc in ("utf-8", "utf-8-sig", "utf-16", "utf-32"):
        return Case(f"bytes:encoding_{enc}", data, "valid")
    return Case(f"bytes:encoding_{enc}", data, "invalid", ("",))


@st.composite
def alias_bomb(draw: st.DrawFn) -> Case:
    """Aliases that multiply work: many unknown keys in a mapping reused as every waypoint."""
    keys = draw(st.integers(1, 300))
    items = draw(st.integers(2, 3000))
    anchor = "{" + ", ".join(f"k{i}: {i}" for i in range(keys)) + ", x: 0, y: 0, z: 0}"
    text = f"base: &w {anchor}\nwaypoints: [{', '.join(['*w'] * items)}]\n"
    if draw(st.booleans()):  # the classic: nine levels of ten aliases, under a key the reader does not walk
        lol = ['a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
        for i, name in enumerate("bcdefghi"):
            prev = "abcdefghi"[i]
            lol.append(f"{name}: &{name} [" + ", ".join([f"*{prev}"] * 10) + "]")
        text = "lol:\n" + "".join(f"  {line}\n" for line in lol) + "name: *i\n" + text
    return Case("text:alias_bomb", text.encode(), "invalid", ("", "base", "lol", "name"))


@st.composite
def garbage(draw: st.DrawFn) -> Case:
    """Random edits of a valid mission's text: what they give is unknown, but never a traceback."""
    text = dump(draw(valid_mission()))
    for _ in range(draw(st.integers(1, 4))):
        at = draw(st.integers(0, len(text)))
        op = draw(st.sampled_from(["insert", "delete", "truncate", "duplicate"]))
        if op == "insert":
            bit = draw(
                st.one_of(
                    st.sampled_from(
                        [
                            "{",
                            "}",
                            "[",
                            "]",
                            ":",
                            "- ",
                            "\t",
                            "&a ",
                            "*a",
                            "!!",
                            "%YAML 1.1\n",
                            "---\n",
                            "? ",
                            "|",
                            ">",
                            "#",
                            "'",
                            '"',
                            "\n  ",
                            ",",
                            "<<: *a",
                            "@",
                            "`",
                            "\\",
                        ]
                    ),
                    st.text(max_size=8),
                )
            )
            text = text[:at] + bit + text[at:]
        elif op == "delete":
            text = text[:at] + text[at + draw(st.integers(1, 20)) :]
        elif op == "truncate":
            text = text[:at]
        else:
            end = min(len(text), at + draw(st.integers(1, 40)))
            text = text[:end] + text[at:end] + text[end:]
    return Case("text:garbage", text.encode("utf-8", errors="surrogatepass"), "any")


@st.composite
def valid(draw: st.DrawFn) -> Case:
    return Case("valid", dump(draw(valid_mission())).encode(), "valid")


def cases() -> st.SearchStrategy[Case]:
    """Every kind of case, valid ones about a quarter of the time; fly connects or starts the vehicle."""
    kinds = st.one_of(
        valid(),
        valid(),
        structural_defect(),
        structural_defect(),
        structural_defect(),
        number_literal(),
        bad_tag(),
        deep_nesting(),
        duplicate_key(),
        empty(),
        binary_junk(),
        encoding(),
        alias_bomb(),
        garbage(),
    )

    @st.composite
    def with_mode(draw: st.DrawFn) -> Case:
        return dataclasses.replace(draw(kinds), connect=draw(st.booleans()))

    return with_mode()


# ----- running the CLI --------------------------------------------------------------------------------------
class Blocked(Exception):
    """Raised by the socket and process stubs: the command went on to reach a vehicle."""


class Hung(Exception):
    """Raised by the alarm when one command runs longer than ``COMMAND_TIMEOUT_S``."""


COMMAND_TIMEOUT_S = 60.0
# gcs fly wants disk room for its logs before it starts (240 kB per second of plan, with a 2x margin), so a
# valid mission that time scaling stretches to days (up to the 1e6 s a plan may last) is refused for disk
# space, not flown: the fuzzer flies only plans up to 10 minutes.
FLY_MAX_PLAN_S = 600.0


@dataclass
class Run:
    """What one in-process ``gcs`` command did."""

    code: int | None  # None: stopped at a stub (``reached`` says which)
    stdout: str
    stderr: str
    error: str = ""  # the traceback of an exception that escaped main()
    reached: list[str] = field(default_factory=list)
    skipped: str = ""  # why the command was not run


def run_cli(argv: list[str]) -> Run:
    """``gcs ARGV`` in-process with sockets and processes stubbed out, output captured, warnings as errors."""
    reached: list[str] = []

    def stub(what: str) -> Callable[..., Any]:
        def refuse(*args: object, **kwargs: object) -> Any:
            reached.append(what)
            raise Blocked(what)

        return refuse

    def hang(signum: int, frame: object) -> None:
        raise Hung(f"gcs {' '.join(argv)} ran longer than {COMMAND_TIMEOUT_S:g} s")

    out, err = io.StringIO(), io.StringIO()
    sigterm = signal.getsignal(signal.SIGTERM)
    sigalrm = signal.signal(signal.SIGALRM, hang)
    signal.setitimer(signal.ITIMER_REAL, COMMAND_TIMEOUT_S)
    code: int | None = None
    error = ""
    with contextlib.ExitStack() as stack:
        stack.enter_context(mock.patch.object(socket, "socket", stub("socket")))
        stack.enter_context(mock.patch.object(socket, "create_connection", stub("socket")))
        stack.enter_context(mock.patch.object(subprocess, "Popen", stub("subprocess")))
        stack.enter_context(contextlib.redirect_stdout(out))
        stack.enter_context(contextlib.redirect_stderr(err))
        stack.enter_context(warnings.catch_warnings())
        warnings.simplefilter("error")
        try:
            code = gcs_main(argv)
        except Blocked:
            pass
        except KeyboardInterrupt:
            raise
        except SystemExit as exc:  # argparse
            code = exc.code if isinstance(exc.code, int) else 1
        except BaseException:
            error = traceback.format_exc()
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, sigalrm)
            signal.signal(signal.SIGTERM, sigterm)
    return Run(code, out.getvalue(), err.getvalue(), error, reached)


@dataclass
class Result:
    """A case's outcome: both runs and every broken property."""

    case: Case
    plan: Run
    fly: Run
    problems: list[str]
    seconds: float

    @property
    def fly_outcome(self) -> str:
        if self.fly.error:
            return "traceback"
        if self.fly.skipped:
            return "skipped"
        return "reached " + "+".join(self.fly.reached) if self.fly.code is None else str(self.fly.code)


LOCATED = re.compile(r"^  (?P<file>.+?):(?P<line>\d+):(?P<col>\d+): (?P<rest>\S.*)$")


def names(rest: str, field: str) -> bool:
    """Whether an issue (``field: message`` after its location) is about ``field`` or a part of it."""
    return field == "" or any(rest.startswith(field + c) for c in (": ", "[", "."))


def located_problems(run: Run, command: str, path: str, case: Case) -> list[str]:
    """Exit 2 output: the header, then one located line per issue (in the mission's folder: the mission or
    its vehicle file); the case's field named, if it has one."""
    bad: list[str] = []
    lines = run.stderr.splitlines()
    head = re.fullmatch(rf"gcs {command}: invalid mission \((\d+) problems?\):", lines[0] if lines else "")
    if head is None:
        return [f"{command}: exit 2 without the invalid-mission header: {run.stderr[:300]!r}"]
    issues = lines[1:]
    if len(issues) != int(head.group(1)):
        bad.append(f"{command}: header says {head.group(1)} problems, {len(issues)} listed")
    rests = []
    for line in issues:
        m = LOCATED.match(line)
        if (
            m is None
            or Path(m["file"]).parent != Path(path).parent
            or int(m["line"]) < 1
            or int(m["col"]) < 1
        ):
            bad.append(f"{command}: not located as {path}:LINE:COL: {line[:300]!r}")
        else:
            rests.append(m["rest"])
    if case.expect == "invalid" and case.fields:
        named = [r for r in rests if any(names(r, f) for f in case.fields)]
        if not named:
            bad.append(f"{command}: no problem names any of {case.fields[:6]}: {issues[:4]}")
        elif case.says and not any(case.says in r for r in named):
            bad.append(f"{command}: the problem at {case.fields[0]} does not say {case.says!r}: {named[:3]}")
    return bad


def check(case: Case, plan: Run, fly: Run, path: str, leftovers: list[str]) -> list[str]:
    """Every property of the module docstring that ``case`` breaks."""
    bad: list[str] = []
    for name, run in (("plan", plan), ("fly", fly)):
        if run.error:
            bad.append(f"{name}: traceback\n{run.error}")
        if "Traceback" in run.stdout + run.stderr:
            bad.append(f"{name}: a traceback in the output")
    if bad:
        return bad
    if case.expect == "invalid" and plan.code != 2:
        bad.append(f"plan: expected exit 2 for an invalid mission, got {plan.code}: {plan.stderr[:300]!r}")
    if case.expect == "valid" and plan.code not in (0, 3):
        bad.append(f"plan: expected exit 0 or 3 for a valid mission, got {plan.code}: {plan.stderr[:500]!r}")
    if plan.code not in (0, 2, 3):
        bad.append(f"plan: exit {plan.code}: {plan.stderr[:300]!r}")
    if plan.code == 2:
        bad += located_problems(plan, "plan", path, case)
        if fly.code != 2:
            bad.append(f"fly: plan exits 2 but fly {fly.code} (reached {fly.reached})")
        else:
            bad += located_problems(fly, "fly", path, case)
        if fly.reached:
            bad.append(f"fly: reached {fly.reached} for an invalid mission")
        if leftovers:
            bad.append(f"fly: wrote {leftovers} for an invalid mission")
    if plan.code == 3:
        msg = plan.stderr.strip().splitlines()
        if not msg or not msg[-1].startswith("gcs plan: ") or len(msg[-1]) < 20:
            bad.append(f"plan: exit 3 without a reason: {plan.stderr[:300]!r}")
        if fly.code != 3:
            bad.append(f"fly: plan exits 3 but fly {fly.code} (reached {fly.reached}): {fly.stderr[:300]!r}")
    if plan.code == 0 and not fly.skipped:
        if fly.code is not None:
            bad.append(
                f"fly: plan exits 0 but fly {fly.code} without reaching the vehicle: {fly.stderr[:300]!r}"
            )
        elif fly.reached != ["socket"]:  # --connect's link; the bundled vehicle's lockstep link is bound
            bad.append(f"fly: reached {fly.reached}")  # before its process starts (nothing it says is lost)
    if case.alt_m is not None and plan.code in (0, 3):
        home = parse_mission(case.data.decode("utf-8"), source=path).home
        if home is None or home.alt_m != case.alt_m:
            bad.append(f"home.alt read as {home.alt_m if home else None}, YAML 1.2 says {case.alt_m}")
    return bad


def run_case(case: Case) -> Result:
    """Write ``case`` to a fresh folder, run ``gcs plan`` and ``gcs fly`` on it, check the properties."""
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="gcs-fuzz-") as tmp:
        folder = Path(tmp)
        path = folder / MISSION_FILE
        path.write_bytes(case.data)
        for name, data in case.sidecars:
            (folder / name).write_bytes(data)
        before = {p.name for p in folder.iterdir()}
        plan = run_cli(["plan", str(path), "--json"])
        fly_args = ["fly", str(path), "--log", str(folder / "flight.mcap")]
        if case.connect:
            fly_args += ["--connect", "udpin:127.0.0.1:14999"]
        duration_s = json.loads(plan.stdout)["total_time_s"] if plan.code == 0 and not plan.error else 0.0
        if duration_s > FLY_MAX_PLAN_S:
            fly = Run(None, "", "", skipped=f"the plan lasts {duration_s:.3g} s")
        else:
            fly = run_cli(fly_args)
        leftovers = sorted({p.name for p in folder.iterdir()} - before)
        problems = check(case, plan, fly, str(path), leftovers)
    return Result(case, plan, fly, problems, time.perf_counter() - started)


# ----- the 10,000-case run ----------------------------------------------------------------------------------
@dataclass
class Stats:
    results: list[Result] = field(default_factory=list)

    def table(self) -> str:
        by_cat: dict[str, Counter[str]] = {}
        for r in self.results:
            c = by_cat.setdefault(r.case.category, Counter())
            c["cases"] += 1
            c[f"plan {r.plan.code if not r.plan.error else 'traceback'}"] += 1
            c[f"fly {r.fly_outcome}"] += 1
            c["failures"] += bool(r.problems)
        cols = [
            "cases",
            "plan 0",
            "plan 2",
            "plan 3",
            "fly 2",
            "fly 3",
            "fly reached subprocess",
            "fly reached socket",
            "fly skipped",
            "failures",
        ]
        short = [
            "cases",
            "plan 0",
            "plan 2",
            "plan 3",
            "fly 2",
            "fly 3",
            "fly→proc",
            "fly→sock",
            "fly skip",
            "failures",
        ]
        width = max(len(k) for k in by_cat) + 2
        lines = ["category".ljust(width) + "".join(f"{s:>10}" for s in short)]
        total: Counter[str] = Counter()
        for cat in sorted(by_cat):
            total.update(by_cat[cat])
            lines.append(cat.ljust(width) + "".join(f"{by_cat[cat][c]:>10}" for c in cols))
        lines.append("total".ljust(width) + "".join(f"{total[c]:>10}" for c in cols))
        other = sorted(k for k in total if k not in cols)
        if other:
            lines.append("other outcomes: " + ", ".join(f"{k} {total[k]}" for k in other))
        return "\n".join(lines)


def run_fuzz(n: int, seed_value: int, progress: TextIO | None = None) -> Stats:
    """``n`` cases from ``seed_value`` through :func:`run_case` (hypothesis generates, nothing shrinks)."""
    stats = Stats()
    started = time.perf_counter()

    @settings(
        max_examples=n,
        database=None,
        deadline=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    @seed(seed_value)
    @given(cases())
    def one(case: Case) -> None:
        stats.results.append(run_case(case))
        done = len(stats.results)
        if progress is not None and done % 500 == 0:
            failing = sum(bool(r.problems) for r in stats.results)
            progress.write(f"{done} cases, {time.perf_counter() - started:.0f} s, {failing} failing\n")
            progress.flush()

    one()
    return stats
