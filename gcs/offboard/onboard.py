"""The plan on the vehicle's own lists: its mission (``--upload-mission``) and its fence polygon (a box or
polygon fence of the mission), uploaded before arming, read back, and put back as they were after the
flight (gcs.link.vehicle_mission does the protocol; this module decides what goes up for a flight).

The points and vertices are the plan's, in the vehicle's local frame (the mission origin's horizontal
position in it, ``Flight.origin_ned``), turned into latitude and longitude about the vehicle's own local
origin (:func:`~gcs.link.vehicle_mission.geodetic_origin`): where the vehicle flies them, so where it holds
the fence and where QGroundControl or MAVProxy draw them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from gcs.exitcode import ExitCode
from gcs.frames import vec_from_ned, vec_to_ned, yaw_to_ned
from gcs.link.errors import LinkError
from gcs.link.missions import FENCE, MISSION, MissionClient
from gcs.link.vehicle_mission import GeoOrigin, ListUpload, fence_items, geodetic_origin, mission_items
from gcs.offboard.aborted import FlightAborted

if TYPE_CHECKING:
    from gcs.offboard.flight import Flight

UploadWhat = Literal["waypoints", "path"]
PATH_TOLERANCE_M = 0.1  # ``path``: the trajectory as a polyline within this of it (gcs.export.polyline)


def _origin(flight: Flight) -> GeoOrigin:
    if flight.geo_origin is None:
        flight.geo_origin = geodetic_origin(flight.s)
        o = flight.geo_origin
        flight.event("info", f"the vehicle's local origin: {o.lat_deg:.7f}, {o.lon_deg:.7f}, {o.alt_m:.2f} m "
                             f"({o.source})")  # fmt: skip
    return flight.geo_origin


def _client(flight: Flight) -> MissionClient:
    if flight.mission_client is None:
        flight.mission_client = MissionClient(flight.s)
    return flight.mission_client


def _aborted(flight: Flight, what: str, exc: LinkError, hint: str) -> Exception:
    return FlightAborted(f"{what}: {exc} ({hint})", ExitCode.PREFLIGHT)


def place_mission(flight: Flight, origin_geo: tuple[float, float, float]) -> str:
    """A fleet's shared frame: the mission origin (``origin_geo``: lat, lon, alt) placed in the vehicle's
    local frame through its GPS origin, so a vehicle that stands away from it flies the mission where it is
    (and not about where it happens to stand). Before the fence and the origin's height."""
    import pymap3d

    o = _origin(flight)
    n, e, _ = pymap3d.geodetic2ned(origin_geo[0], origin_geo[1], origin_geo[2], o.lat_deg, o.lon_deg, o.alt_m)
    jump = np.array([float(n), float(e), 0.0]) - np.array([flight.origin_ned[0], flight.origin_ned[1], 0.0])
    flight.origin_ned = flight.origin_ned + jump
    flight.filter = flight.new_filter()  # its state was about the old origin
    flight._wait(lambda: flight.filter.updates > 3, 5.0, "a position estimate about the mission origin")
    return f"the mission origin at ({float(n):.2f}, {float(e):.2f}) m north, east of the vehicle's origin"


def inside_polygon(point: tuple[float, float], vertices: tuple[tuple[float, float], ...]) -> bool:
    """Whether ``point`` lies inside the simple polygon ``vertices`` (even-odd rule)."""
    x, y = point
    inside = False
    for (x0, y0), (x1, y1) in zip(vertices, vertices[1:] + vertices[:1], strict=True):
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


def upload_fence_polygon(flight: Flight, polygon_xy_m: tuple[tuple[float, float], ...]) -> None:
    """The mission's horizontal fence as the vehicle's inclusion polygon (before its fence parameters are
    set: ArduPilot turns the polygon on by FENCE_TYPE, which must find it there). A vehicle standing outside
    it would refuse to arm or fail safe at once: that stops the flight here."""
    frame = flight.traj.frame
    pos_ned, _ = flight.estimate_now()  # NED about the mission origin
    xy = vec_from_ned(pos_ned, frame)
    here = (float(xy[0]), float(xy[1]))
    if not inside_polygon(here, polygon_xy_m):
        at = f"({here[0]:.2f}, {here[1]:.2f}) m"
        raise FlightAborted(f"vehicle fence: the vehicle stands at {at}, outside the mission fence polygon: "
                            "it would refuse to arm, or fail safe at once; move it inside, or fly with "
                            "--vehicle-fence off", ExitCode.PREFLIGHT)  # fmt: skip
    ned = vec_to_ned(np.array([[x, y, 0.0] for x, y in polygon_xy_m]), frame) + flight.origin_ned
    try:
        origin = _origin(flight)
        up = flight.fence_list = ListUpload(fence_items([(float(n), float(e)) for n, e, _ in ned], origin),
                                            FENCE, ardupilot=flight.ardupilot)  # fmt: skip
        up.apply(_client(flight))
    except LinkError as exc:
        raise _aborted(flight, "vehicle fence polygon", exc, "--vehicle-fence off flies without it") from exc
    flight.event("info", f"vehicle fence: a {len(polygon_xy_m)}-vertex inclusion polygon uploaded and read "
                         f"back (the vehicle held {len(up.before or [])} fence items before)")  # fmt: skip


def plan_points(flight: Flight, what: UploadWhat) -> tuple[np.ndarray, np.ndarray]:
    """The plan's points (vehicle NED about its local origin horizontally, z minus the height above the
    arming ground) and NED headings: the waypoints, or the trajectory as a polyline."""
    traj = flight.traj
    if what == "path":
        from gcs.export import polyline

        line = polyline(traj, PATH_TOLERANCE_M)
        pos, yaw = line.pos_m, line.yaw_rad
    else:
        knots = traj.knot_waypoints()  # a hold repeats its waypoint: the mission's own waypoints once each
        first = [j for j, k in enumerate(knots) if j == 0 or knots[j - 1] != k]
        t = np.asarray(traj.waypoint_times, dtype=float)[first]
        pos, yaw = traj.position(t), traj.yaw_at(t)
    ned = vec_to_ned(pos, traj.frame)
    ned[:, :2] += flight.origin_ned[:2]
    return ned, yaw_to_ned(yaw, traj.frame)


def upload_mission(flight: Flight, what: UploadWhat) -> None:
    """``--upload-mission``: the plan as the vehicle's mission list, read back; refused or unverified, the
    flight stops here with the vehicle's old mission put back."""
    points, heading = plan_points(flight, what)
    try:
        origin = _origin(flight)
        items = mission_items(points, heading, origin, ardupilot=flight.ardupilot, land=flight.o.land)
        up = flight.mission_list = ListUpload(items, MISSION, ardupilot=flight.ardupilot)
        try:
            up.apply(_client(flight))
        finally:
            flight.summary.vehicle_mission = mission_dict(flight)
    except LinkError as exc:
        raise _aborted(flight, "mission upload", exc, "fly without --upload-mission") from exc
    source = "waypoints" if what == "waypoints" else "points of the path"
    flight.event("info", f"mission: {len(items)} items ({len(points)} {source}) uploaded and read back (the "
                         f"vehicle held {len(up.before or [])} before)")  # fmt: skip


def restore_lists(flight: Flight, *, fence: bool) -> None:
    """After the flight, disarmed and with the link alive: the vehicle's fence list (``fence``) or mission
    list as it was (what failed is a warning and stays in the summary)."""
    up, name = (flight.fence_list, "vehicle fence polygon") if fence else (flight.mission_list, "mission")
    if up is None or not up.uploaded or up.restored:
        return
    if flight.armed:
        up.notes.append("left on the vehicle: it is still armed")
    elif flight.clock.monotonic() - flight.last_vehicle_msg_s > flight.o.heartbeat_timeout_s:
        up.notes.append("left on the vehicle: the link is lost")
    else:
        up.restore(_client(flight))
    if not up.restored:
        flight.event("warning", f"{name}: {up.notes[-1]}")
    if not fence:
        flight.summary.vehicle_mission = mission_dict(flight)


def mission_dict(flight: Flight) -> dict[str, Any] | None:
    """The summary's ``vehicle_mission``: the list's record and the geodetic origin it was placed about."""
    up, o = flight.mission_list, flight.geo_origin
    if up is None:
        return None
    origin = None if o is None else {"lat_deg": o.lat_deg, "lon_deg": o.lon_deg, "alt_m": o.alt_m,
                                     "source": o.source}  # fmt: skip
    return {**up.as_dict(), "origin": origin}
