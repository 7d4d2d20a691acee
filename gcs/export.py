"""The planned trajectory for other tools: a polyline within a tolerance, as QGC plan, WPL, KML or GeoJSON.

:func:`polyline` samples the trajectory densely and simplifies the samples (Douglas–Peucker) so that every
point of the trajectory lies within the tolerance of the polyline; :func:`export` renders it, geodetic
through the mission's home (WGS-84, pymap3d). Altitudes are in the home's datum (AMSL).

The mission's fence goes along as its outline in the horizontal plane (:meth:`Fence.horizontal_polygon`:
a polygon, or a box bounding x and y): an inclusion polygon in the plan's ``geoFence``, a ``Polygon``
feature in GeoJSON, a ``Polygon`` placemark in KML; a cylinder is a plan's inclusion circle about home.
Those formats have no floor or ceiling and no margin: the fence's z bounds and margin are not written.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal
from xml.sax.saxutils import escape

import numpy as np

from gcs.errors import Location, MissionError, MissionIssue

if TYPE_CHECKING:
    from gcs.mission import Mission
    from gcs.planning import Trajectory

Format = Literal["plan", "waypoints", "kml", "geojson"]
FORMATS: tuple[str, ...] = ("plan", "waypoints", "kml", "geojson")
SUFFIX = {"plan": ".plan", "waypoints": ".waypoints", "kml": ".kml", "geojson": ".geojson"}
DEFAULT_TOLERANCE_M = 0.1
MIN_TOLERANCE_M = 1e-3
MAX_SAMPLES = 2_000_000


@dataclass(frozen=True)
class Polyline:
    """Points (n, 3) m in the mission frame at times ``t_s`` (n,), with yaw (rad) there."""

    t_s: np.ndarray
    pos_m: np.ndarray
    yaw_rad: np.ndarray
    tolerance_m: float
    max_error_m: float  # the largest distance of a dense sample from the polyline
    hold_s: np.ndarray | None = None  # (n,) s the trajectory rests at each point (a hover), 0 where it passes


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    denom = float(ab @ ab)
    s = np.zeros(len(p)) if denom == 0.0 else np.clip((p - a) @ ab / denom, 0.0, 1.0)
    return np.asarray(np.linalg.norm(p - (a + s[:, None] * ab), axis=1))


def simplify(points: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices of ``points`` (n, 3) kept by Douglas–Peucker: each point within ``tolerance`` of the result."""
    keep = np.zeros(len(points), dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, len(points) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        d = _point_segment_distance(points[i + 1 : j], points[i], points[j])
        k = int(np.argmax(d))
        if d[k] > tolerance:
            m = i + 1 + k
            keep[m] = True
            stack += [(i, m), (m, j)]
    return np.flatnonzero(keep)


def distance_to_polyline(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Each of ``points`` (n, 3): its distance to the polyline through ``vertices`` (m, 3)."""
    best = np.full(len(points), math.inf)
    for a, b in itertools.pairwise(vertices):
        best = np.minimum(best, _point_segment_distance(points, a, b))
    return best


def polyline(traj: Trajectory, tolerance_m: float = DEFAULT_TOLERANCE_M) -> Polyline:
    """The trajectory as a polyline within ``tolerance_m`` of it (waypoints of the plan always kept).

    Dense samples every ``dt`` are simplified with the tolerance less the chord's sag between two samples
    (at most a·dt²/8 for the trajectory's peak acceleration a), so the whole curve, not only the samples,
    stays within the tolerance.
    """
    duration = traj.duration
    n = int(min(MAX_SAMPLES, max(2, math.ceil(duration / 0.01) + 1)))
    t = np.linspace(traj.start_time, traj.end_time, n)
    t = np.union1d(t, traj.waypoint_times)
    pos = traj.position(t)
    acc = float(np.max(np.linalg.norm(traj.position(t, derivative=2), axis=1)))
    dt = float(np.max(np.diff(t))) if len(t) > 1 else 0.0
    sag = 1.5 * acc * dt * dt / 8.0  # 1.5: the peak between samples can exceed the sampled peak
    inner = max(tolerance_m - sag, tolerance_m / 2.0)
    keep = simplify(pos, inner)
    keep = np.union1d(keep, np.searchsorted(t, traj.waypoint_times))
    yaw = traj.yaw_at(t)
    keep, hold = _merge_hovers(keep, t, pos, yaw)
    error = float(np.max(distance_to_polyline(pos, pos[keep]))) if len(keep) > 1 else 0.0
    return Polyline(t[keep], pos[keep], yaw[keep], tolerance_m, error, hold)


HOVER_TOLERANCE = 1e-6  # m and rad: points this close in position and yaw are one place
MIN_HOLD_S = 1e-3  # a hover shorter than this is a pass


def _merge_hovers(
    keep: np.ndarray, t: np.ndarray, pos: np.ndarray, yaw: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``keep`` with each hover (kept samples at one place and heading: a hold, or timed waypoints there)
    one point, and the time (s, rounded to ms) the trajectory rests at each kept point.

    A mission file has no zero-length segment; its hold time (p1) is the hover's length. The end of the
    trajectory stays the end point.
    """
    kept, arrived, hold = [int(keep[0])], [float(t[keep[0]])], [0.0]
    for k in keep[1:]:
        last = kept[-1]
        if np.linalg.norm(pos[k] - pos[last]) < HOVER_TOLERANCE and abs(yaw[k] - yaw[last]) < HOVER_TOLERANCE:
            hold[-1] = float(t[k]) - arrived[-1]
            if k == keep[-1]:
                kept[-1] = int(k)
            continue
        kept.append(int(k))
        arrived.append(float(t[k]))
        hold.append(0.0)
    rested = np.array([round(h, 3) if h >= MIN_HOLD_S else 0.0 for h in hold])
    return np.array(kept), rested


def _geodetic(mission: Mission, pos_m: np.ndarray) -> np.ndarray:
    """(n, 3) lat deg, lon deg, alt m AMSL."""
    import pymap3d

    assert mission.home is not None
    h = mission.home
    convert = pymap3d.ned2geodetic if mission.frame == "ned" else pymap3d.enu2geodetic
    lat, lon, alt = convert(pos_m[:, 0], pos_m[:, 1], pos_m[:, 2], h.lat_deg, h.lon_deg, h.alt_m)
    return np.column_stack([np.atleast_1d(lat), np.atleast_1d(lon), np.atleast_1d(alt)])


def _headings_deg(mission: Mission, yaw_rad: np.ndarray) -> list[float]:
    """Compass headings (deg, (0, 360]: 0 is "unset" in WPL files) of the mission-frame yaws."""
    deg = np.degrees(yaw_rad) if mission.frame == "ned" else 90.0 - np.degrees(yaw_rad)
    out = np.mod(deg, 360.0)
    return [360.0 if round(v, 6) in (0.0, 360.0) else round(float(v), 6) for v in out]


def fence_outline(mission: Mission) -> np.ndarray | None:
    """(n, 3) lat deg, lon deg, alt m AMSL (the home's) of the fence's horizontal outline, counter-clockwise
    seen from above (east-north), not closed; ``None`` when the fence has none."""
    outline = mission.fence.horizontal_polygon() if mission.fence is not None else None
    if outline is None:
        return None
    pos = np.array([(x, y, 0.0) for x, y in outline])
    if mission.frame == "ned":  # counter-clockwise in (north, east) is clockwise seen from above
        pos = pos[::-1]
    return _geodetic(mission, pos)


def _plan_geofence(mission: Mission) -> dict[str, object]:
    """The plan's ``geoFence``: the fence's outline as an inclusion polygon, a cylinder as a circle."""
    assert mission.home is not None
    outline = fence_outline(mission)
    polygons = []
    if outline is not None:
        vertices = [[round(lat, 10), round(lon, 10)] for lat, lon, _ in outline]
        polygons.append({"inclusion": True, "version": 1, "polygon": vertices})
    circles = []
    if mission.fence is not None and mission.fence.radius_m is not None:
        centre = [mission.home.lat_deg, mission.home.lon_deg]
        circles.append(
            {"inclusion": True, "version": 1, "circle": {"center": centre, "radius": mission.fence.radius_m}}
        )
    return {"circles": circles, "polygons": polygons, "version": 2}


def _geojson_fence(mission: Mission) -> list[dict[str, object]]:
    """A ``Polygon`` feature of the fence's outline (a closed counter-clockwise ring), if it has one."""
    outline = fence_outline(mission)
    if outline is None or mission.fence is None:
        return []
    ring = [[round(lon, 10), round(lat, 10)] for lat, lon, _ in outline]
    fence = mission.fence
    z = fence.axis_bounds()[2]
    properties = {"name": "fence", "shape": fence.shape, "description": fence.describe(),
                  "frame": mission.frame, "z_m": list(z) if z is not None else None,
                  "margin_m": fence.margin_m}  # fmt: skip
    return [{"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [[*ring, ring[0]]]},
             "properties": properties}]  # fmt: skip


def _kml_fence(mission: Mission) -> str:
    """A ``Polygon`` placemark of the fence's outline (on the ground), if it has one."""
    outline = fence_outline(mission)
    if outline is None or mission.fence is None:
        return ""
    ring = [*outline, outline[0]]
    coords = " ".join(f"{lon:.10f},{lat:.10f}" for lat, lon, _ in ring)
    return (
        f"<Placemark><name>fence ({escape(mission.fence.describe())})</name><Polygon>"
        "<altitudeMode>clampToGround</altitudeMode><outerBoundaryIs><LinearRing>"
        f"<coordinates>{coords}</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>\n"
    )


def speed_changes(mission: Mission, traj: Trajectory, line: Polyline) -> dict[int, float]:
    """The mission's per-waypoint speeds as DO_CHANGE_SPEED after polyline points: point index → m/s.

    A waypoint's speed applies from where it leaves it (after its hold): the last point of ``line`` at or
    before that time (PX4 changes speed when it reaches the item before the change).
    """
    knots = traj.knot_waypoints()
    out: dict[int, float] = {}
    for k, wp in enumerate(mission.waypoints[:-1]):
        if wp.speed_mps is None:
            continue
        leave_s = float(traj.waypoint_times[max(j for j, i in enumerate(knots) if i == k)])
        point = int(np.searchsorted(line.t_s, leave_s + 1e-9, side="right")) - 1
        out[max(point, 0)] = wp.speed_mps
    return out


def render(mission: Mission, line: Polyline, fmt: Format, speeds: dict[int, float] | None = None) -> str:
    """The text of the exported file; ``speeds`` (point index → m/s, :func:`speed_changes`): a
    DO_CHANGE_SPEED after those points (.plan and .waypoints), each point's hover its hold time (p1)."""
    geo = _geodetic(mission, line.pos_m)
    assert mission.home is not None
    home = mission.home
    heading = _headings_deg(mission, line.yaw_rad)
    if fmt == "geojson":
        feature = {
            "type": "Feature",
            "geometry": {"type": "LineString",
                         "coordinates": [[round(lon, 10), round(lat, 10), round(alt, 4)]
                                         for lat, lon, alt in geo]},
            "properties": {"name": mission.name, "source": mission.source,
                           "altitude": "m AMSL (home's datum)",
                           "tolerance_m": line.tolerance_m, "duration_s": float(line.t_s[-1] - line.t_s[0]),
                           "time_s": [round(float(t), 4) for t in line.t_s]},
        }  # fmt: skip
        home_point = {"type": "Feature", "geometry": {"type": "Point", "coordinates": [
            home.lon_deg, home.lat_deg, home.alt_m]}, "properties": {"name": "home"}}  # fmt: skip
        features = [feature, home_point, *_geojson_fence(mission)]
        return json.dumps({"type": "FeatureCollection", "features": features}, indent=1) + "\n"
    if fmt == "kml":
        coords = " ".join(f"{lon:.10f},{lat:.10f},{alt:.4f}" for lat, lon, alt in geo)
        name = escape(mission.name)
        return (
            '<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2">\n<Document>\n'
            f"<name>{name}</name>\n"
            f"<Placemark><name>{name} (planned, within {line.tolerance_m:g} m)</name>\n"
            f"<LineString><altitudeMode>absolute</altitudeMode><coordinates>{coords}</coordinates></LineString>\n"
            "</Placemark>\n"
            f"<Placemark><name>home</name><Point><altitudeMode>absolute</altitudeMode><coordinates>"
            f"{home.lon_deg:.10f},{home.lat_deg:.10f},{home.alt_m:.4f}</coordinates></Point></Placemark>\n"
            f"{_kml_fence(mission)}</Document>\n</kml>\n"
        )
    rel = [(lat, lon, alt - home.alt_m) for lat, lon, alt in geo]
    rows = _mission_rows(rel, heading, line, speeds or {})
    if fmt == "waypoints":
        lines = [
            "QGC WPL 110",
            f"0\t1\t0\t16\t0\t0\t0\t0\t{home.lat_deg:.10f}\t{home.lon_deg:.10f}\t{home.alt_m:.4f}\t1",
        ]
        lines += [f"{i}\t0\t{frame}\t{cmd}\t" + "\t".join(_wpl_number(v) for v in params) + "\t1"
                  for i, (cmd, frame, params) in enumerate(rows, start=1)]  # fmt: skip
        return "\r\n".join(lines) + "\r\n"
    items = [_plan_item(i, cmd, frame, params) for i, (cmd, frame, params) in enumerate(rows, start=1)]
    doc = {
        "fileType": "Plan",
        "groundStation": "gcs",
        "version": 1,
        "geoFence": _plan_geofence(mission),
        "rallyPoints": {"points": [], "version": 2},
        "mission": {"version": 2, "firmwareType": 0, "vehicleType": 2, "globalPlanAltitudeMode": 1,
                    "cruiseSpeed": mission.planner.speed_mps, "hoverSpeed": mission.planner.speed_mps,
                    "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_m], "items": items},
    }  # fmt: skip
    return json.dumps(doc, indent=4) + "\n"


MissionRow = tuple[int, int, list[float]]  # command, frame, params p1..p7


def _mission_rows(
    rel: list[tuple[float, float, float]], heading: list[float], line: Polyline, speeds: dict[int, float]
) -> list[MissionRow]:
    """The mission items of the polyline: a NAV_WAYPOINT (16) per point (p1 its hold, p4 the heading,
    altitude above home), each followed by the DO_CHANGE_SPEED (178) that ``speeds`` puts after it."""
    holds = line.hold_s if line.hold_s is not None else np.zeros(len(rel))
    rows: list[MissionRow] = []
    for i, ((lat, lon, alt), hd) in enumerate(zip(rel, heading, strict=True)):
        rows.append((16, 3, [float(holds[i]), 0.0, 0.0, hd, round(lat, 10), round(lon, 10), round(alt, 4)]))
        if i in speeds:
            rows.append((178, 2, [1.0, speeds[i], -1.0, 0.0, 0.0, 0.0, 0.0]))  # p1 1: ground speed
    return rows


def _plan_item(seq: int, command: int, frame: int, params: list[float]) -> dict[str, object]:
    item: dict[str, object] = {"autoContinue": True, "command": command, "doJumpId": seq, "frame": frame,
                               "type": "SimpleItem", "params": [_plan_number(v) for v in params]}  # fmt: skip
    if command == 16:
        item.update({"AMSLAltAboveTerrain": None, "Altitude": params[6], "AltitudeMode": 1})
    return item


def _plan_number(value: float) -> float | int:
    return int(value) if value.is_integer() and abs(value) < 1e6 else value


def _wpl_number(value: float) -> str:
    return f"{value:.10f}" if abs(value) < 1000 else f"{value:.4f}"


def export(
    mission: str | Path | Mission, fmt: Format, *, tolerance_m: float = DEFAULT_TOLERANCE_M
) -> tuple[str, Polyline, Mission]:
    """Plan ``mission`` as ``gcs plan`` does: its trajectory as ``fmt`` (text), the polyline, the mission.

    A mission without a home is a ``MissionError`` (the export is geodetic); one that cannot be planned a
    ``PlanningError``.
    """
    from gcs.plan_api import as_mission, plan

    m = as_mission(mission)
    if m.home is None:
        what = "exporting needs the mission's home {lat, lon, alt}: the geodetic origin of its local frame"
        issue = MissionIssue(Location(m.source, 1, 1, "home"), what)
        raise MissionError([issue])
    traj = plan(m).trajectory
    line = polyline(traj, tolerance_m)
    return render(m, line, fmt, speed_changes(m, traj, line)), line, m
