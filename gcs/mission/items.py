"""MAVLink mission items (from a QGC ``.plan`` or a ``QGC WPL 110`` file) → a :class:`Mission`.

The readers (:mod:`gcs.mission.qgc_plan`, :mod:`gcs.mission.wpl`) turn their files into :class:`Item` s, a
home and optional speed and fence; this module maps the supported commands onto geodetic waypoints, writes
the mission YAML those make and validates it with the YAML loader (one set of rules), then puts each issue
back where it came from in the original file (``file:line:col: mission.items[4] ...``).

Supported (anything else is an error naming the item, never dropped):

========================  ===============================================================================
MAV_CMD_NAV_WAYPOINT 16   a waypoint; p1 hold time > 0 → ``hold_s`` (and ``stop``); p4 yaw (compass heading,
                          deg) when set
MAV_CMD_NAV_TAKEOFF 22    a waypoint at its altitude (at home when it gives no position); p4 yaw
MAV_CMD_NAV_LAND 21       the final waypoint, on the ground (altitude 0 above home); p4 yaw
MAV_CMD_NAV_RETURN_TO_    the last two waypoints: above home at the previous waypoint's altitude, then on the
LAUNCH 20                 ground at home (altitude 0 above home); the last navigation item
MAV_CMD_NAV_LOITER_TIME   a waypoint with ``stop``; p1 > 0 → ``hold_s``
19
MAV_CMD_DO_CHANGE_SPEED   p2 (m/s) → ``speed`` of the waypoint before it (the segments after that waypoint,
178                       as PX4 flies it), or ``planner.speed`` before any waypoint (p2 <= 0: no change)
========================  ===============================================================================

Frames: MAV_FRAME_GLOBAL (0) and GLOBAL_INT (5): altitude AMSL; GLOBAL_RELATIVE_ALT (3) and
GLOBAL_RELATIVE_ALT_INT (6): altitude above home. The mission is planned in ENU about the home.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from gcs.errors import Location, MissionError, MissionIssue

if TYPE_CHECKING:
    from gcs.mission.model import Home, Mission

NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF = 16, 19, 20, 21, 22
DO_CHANGE_SPEED = 178
SUPPORTED_COMMANDS = (
    NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH, NAV_LOITER_TIME, DO_CHANGE_SPEED
)  # fmt: skip
ALT_FRAMES = {0: "amsl", 5: "amsl", 3: "relative", 6: "relative"}  # MAV_FRAME → the altitude's reference
MISSION_FRAME = 2  # MAV_FRAME_MISSION: what QGC writes for commands without a position (DO_CHANGE_SPEED)
HOME_TOLERANCE_M = 0.5  # a geofence circle centred this close to home is the mission's cylinder
RECTANGLE_TOLERANCE_M = 0.05  # a polygon whose corners are this close to an axis-aligned rectangle is a box


@dataclass(frozen=True)
class Where:
    """Where an element sits in its file (1-based line and column) and what it is called there."""

    line: int
    column: int
    label: str


@dataclass(frozen=True)
class Item:
    """One MAVLink mission item: ``params`` p1..p7 (NaN where the file has none; p5 lat, p6 lon, p7 alt)."""

    command: int
    frame: int
    params: tuple[float, float, float, float, float, float, float]
    auto_continue: bool
    where: Where


@dataclass(frozen=True)
class GeoFence:
    """An inclusion fence: a circle (``center`` lat, lon; ``radius_m``) or a polygon (lat, lon vertices)."""

    where: Where
    center: tuple[float, float] | None = None
    radius_m: float | None = None
    polygon: tuple[tuple[float, float], ...] | None = None


def command_name(command: int) -> str:
    """``MAV_CMD_DO_SET_SERVO (183)``: the MAVLink name and number."""
    from pymavlink.dialects.v20 import common

    entry = common.enums["MAV_CMD"].get(command)
    name = entry.name if entry is not None and not entry.name.endswith("_ENUM_END") else "command"
    return f"{name} ({command})"


def frame_name(frame: int) -> str:
    from pymavlink.dialects.v20 import common

    entry = common.enums["MAV_FRAME"].get(frame)
    name = entry.name if entry is not None and not entry.name.endswith("_ENUM_END") else "frame"
    return f"{name} ({frame})"


def _supported_commands() -> str:
    return ", ".join(command_name(c) for c in SUPPORTED_COMMANDS)


def _supported_frames() -> str:
    return ", ".join(frame_name(f) for f in sorted(ALT_FRAMES))


def _set(value: float) -> bool:
    return math.isfinite(value)


class _Builder:
    def __init__(self, source: str) -> None:
        self.source = source
        self.issues: list[MissionIssue] = []

    def fail(self, where: Where, message: str) -> None:
        self.issues.append(
            MissionIssue(Location(self.source, where.line, where.column, where.label), message)
        )


def build_mission(
    items: Sequence[Item],
    *,
    home: tuple[float, float, float] | None,
    home_where: Where,
    source: str,
    speed_mps: float | None = None,
    speed_where: Where | None = None,
    fences: Sequence[GeoFence] = (),
    whole: Where,
    yaw_zero_is_unset: bool = False,
) -> Mission:
    """The :class:`Mission` of ``items`` about ``home`` (lat, lon deg, alt m AMSL); MissionError otherwise.

    ``yaw_zero_is_unset``: a yaw (p4) of 0 means "unchanged" (Mission Planner's files), as NaN always does.
    """
    from gcs.mission.loader import parse_mission
    from gcs.mission.model import Home

    b = _Builder(source)
    if home is None:
        b.fail(home_where, "the plan has no home position; expected one (the local frame's origin)")
        raise MissionError(b.issues)
    lat0, lon0, alt0 = home
    if not (-90 <= lat0 <= 90 and -180 <= lon0 <= 180 and math.isfinite(alt0)):
        b.fail(home_where, f"expected a home latitude in [-90, 90] and longitude in [-180, 180], "
                           f"got ({lat0:g}, {lon0:g}, {alt0:g})")  # fmt: skip
        raise MissionError(b.issues)
    waypoints: list[dict[str, object]] = []
    origins: list[Where] = []
    field_origins: dict[str, Where] = {}  # generated fields that come from another item than their waypoint
    speed_origin = speed_where
    landed: tuple[Item, Where] | None = None
    last_pos: tuple[float, float] = (lat0, lon0)
    for item in items:
        w = item.where
        if item.command not in SUPPORTED_COMMANDS:
            b.fail(w, f"{command_name(item.command)} is not supported; supported: {_supported_commands()}")
            continue
        if not item.auto_continue:
            b.fail(w, f"{command_name(item.command)} with autocontinue 0 (wait for the operator) is not "
                      "supported: gcs flies the mission as one trajectory")  # fmt: skip
            continue
        p1, p2, _p3, p4, lat, lon, alt = item.params
        if item.command == DO_CHANGE_SPEED:
            if _set(p2) and p2 > 0 and waypoints:
                waypoints[-1]["speed"] = p2  # PX4 changes speed when it reaches the waypoint before this
                field_origins[f"waypoints[{len(waypoints) - 1}].speed"] = w
            elif _set(p2) and p2 > 0:
                speed_mps, speed_origin = p2, w
            continue
        if landed is not None:
            b.fail(w, f"{command_name(item.command)} after {command_name(landed[0].command)} at "
                      f"{landed[1].label}: that is the mission's last navigation item")  # fmt: skip
            continue
        if item.command == NAV_RETURN_TO_LAUNCH:
            if not waypoints:
                b.fail(w, f"{command_name(item.command)} as the first position: expected a waypoint before "
                          "it (the return flies back at its altitude)")  # fmt: skip
                continue
            for wp_rtl in _return_to_launch(waypoints[-1], (lat0, lon0)):
                waypoints.append(wp_rtl)
                origins.append(w)
            landed, last_pos = (item, w), (lat0, lon0)
            continue
        if item.frame not in ALT_FRAMES:
            b.fail(w, f"{command_name(item.command)} in {frame_name(item.frame)} is not supported; "
                      f"supported frames: {_supported_frames()}")  # fmt: skip
            continue
        no_position = not (_set(lat) and _set(lon)) or (lat == 0.0 and lon == 0.0)
        if no_position:
            if item.command == NAV_TAKEOFF:
                lat, lon = lat0, lon0
            elif item.command == NAV_LAND:
                lat, lon = last_pos
            else:
                b.fail(w, f"{command_name(item.command)} has no position (latitude, longitude "
                          f"{_num(lat)}, {_num(lon)}); expected one")  # fmt: skip
                continue
        alt_frame = ALT_FRAMES[item.frame]
        if item.command == NAV_LAND:
            alt, alt_frame = 0.0, "relative"
        elif not _set(alt):
            b.fail(w, f"{command_name(item.command)} has no altitude; expected one")
            continue
        wp: dict[str, object] = {"lat": lat, "lon": lon, "alt": alt, "alt_frame": alt_frame}
        yaw_given = _set(p4) and not (yaw_zero_is_unset and p4 == 0.0)
        if item.command in (NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND) and yaw_given:
            wp["yaw_deg"] = math.remainder(90.0 - p4, 360.0)  # compass heading → ENU yaw
        if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME) and _set(p1) and p1 > 0:
            wp["hold_s"] = p1
        if "hold_s" in wp or item.command == NAV_LOITER_TIME:
            wp["stop"] = True
        if item.command == NAV_LAND:
            landed = (item, w)
        waypoints.append(wp)
        origins.append(w)
        last_pos = (lat, lon)
    fence_doc, fence_where = _fence(b, fences, Home(lat0, lon0, alt0))
    if b.issues:
        raise MissionError(b.issues)
    if len(waypoints) < 2:
        b.fail(
            whole, f"expected at least 2 positions (waypoints, take-off, loiter, land), got {len(waypoints)}"
        )
        raise MissionError(b.issues)
    doc: dict[str, object] = {"frame": "enu", "home": {"lat": lat0, "lon": lon0, "alt": alt0}}
    if speed_mps is not None:
        doc["planner"] = {"speed": speed_mps}
    if fence_doc is not None:
        doc["fence"] = fence_doc
    lines = [f"{key}: {json.dumps(value)}" for key, value in doc.items()]
    lines.append("waypoints:")
    lines += [f"  - {json.dumps(wp)}" for wp in waypoints]
    text = "\n".join(lines) + "\n"
    origin_of = {"home": home_where, "planner": speed_origin or whole, "fence": fence_where or whole}
    try:
        mission = parse_mission(text, source=source)
    except MissionError as exc:
        raise MissionError(
            [_relocate(i, origins, origin_of, whole, field_origins) for i in exc.issues]
        ) from None
    moved = tuple(replace(wp, line=origins[i].line) for i, wp in enumerate(mission.waypoints))
    return replace(mission, waypoints=moved)


def _return_to_launch(previous: dict[str, object], home: tuple[float, float]) -> list[dict[str, object]]:
    """The waypoints of a return to launch after ``previous``: over home at its altitude (a level flight
    back), then down to the ground at home; a point ``previous`` already is, is left out."""
    above = {"lat": home[0], "lon": home[1], "alt": previous["alt"], "alt_frame": previous["alt_frame"]}
    ground = {"lat": home[0], "lon": home[1], "alt": 0.0, "alt_frame": "relative"}
    at_home = previous["lat"] == home[0] and previous["lon"] == home[1]
    return [ground] if at_home else [above, ground]


_WAYPOINT_FIELD = re.compile(r"^waypoints\[(\d+)\]")


def _relocate(
    issue: MissionIssue,
    origins: list[Where],
    origin_of: dict[str, Where],
    whole: Where,
    field_origins: dict[str, Where] | None = None,
) -> MissionIssue:
    """An issue of the generated YAML, put where its element is in the original file (``field_origins``:
    fields of a waypoint that another item gave, as a DO_CHANGE_SPEED its ``speed``)."""
    field = issue.location.field
    match = _WAYPOINT_FIELD.match(field)
    if field_origins and field in field_origins:
        where = field_origins[field]
    elif match and int(match.group(1)) < len(origins):
        where = origins[int(match.group(1))]
    else:
        where = origin_of.get(field.split(".")[0].split("[")[0], whole)
    message = f"(as {field}) {issue.message}" if field else issue.message
    return MissionIssue(Location(issue.location.file, where.line, where.column, where.label), message)


def _fence(
    b: _Builder, fences: Sequence[GeoFence], home: Home
) -> tuple[dict[str, object] | None, Where | None]:
    """The mission's fence from the plan's geofence: a circle about home → cylinder; an east-north aligned
    rectangle → box; any other polygon → polygon (its vertices east, north of home)."""
    import pymap3d

    if not fences:
        return None, None
    if len(fences) > 1:
        b.fail(fences[1].where, f"{len(fences)} geofences; gcs keeps one fence per mission (a circle about "
                                "home, or a polygon)")  # fmt: skip
        return None, None
    fence = fences[0]

    def local(lat: float, lon: float) -> tuple[float, float]:
        e, n, _ = pymap3d.geodetic2enu(lat, lon, home.alt_m, home.lat_deg, home.lon_deg, home.alt_m)
        return float(e), float(n)

    if fence.center is not None and fence.radius_m is not None:
        e, n = local(*fence.center)
        off = math.hypot(e, n)
        if off > HOME_TOLERANCE_M:
            b.fail(fence.where, f"a geofence circle centred {off:.1f} m from home; gcs's cylinder fence is "
                                f"centred at home (expected within {HOME_TOLERANCE_M:g} m)")  # fmt: skip
            return None, None
        return {"cylinder": {"radius": fence.radius_m}}, fence.where
    corners = [local(lat, lon) for lat, lon in fence.polygon or ()]
    if len(corners) > 3 and math.dist(corners[0], corners[-1]) < RECTANGLE_TOLERANCE_M:
        corners = corners[:-1]  # a closing vertex repeating the first
    box = _aligned_rectangle(corners)
    if box is None:
        return {"polygon": {"vertices": [list(c) for c in corners]}}, fence.where
    return {"box": {"x": list(box[0]), "y": list(box[1])}}, fence.where


def _aligned_rectangle(
    corners: list[tuple[float, float]],
) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The (x, y) bounds of ``corners`` when they are an east-north aligned rectangle (within
    RECTANGLE_TOLERANCE_M), else ``None``."""
    if len(corners) != 4:
        return None
    xs, ys = [c[0] for c in corners], [c[1] for c in corners]
    box = (min(xs), max(xs)), (min(ys), max(ys))
    tol = RECTANGLE_TOLERANCE_M
    on_corner = all(
        min(abs(x - box[0][0]), abs(x - box[0][1])) < tol
        and min(abs(y - box[1][0]), abs(y - box[1][1])) < tol
        for x, y in corners
    )
    distinct = {(abs(x - box[0][0]) < tol, abs(y - box[1][0]) < tol) for x, y in corners}
    return box if on_corner and len(distinct) == 4 else None


def _num(value: float) -> str:
    return "none" if not math.isfinite(value) else f"{value:g}"
