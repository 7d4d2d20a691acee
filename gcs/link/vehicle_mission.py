"""What gcs flies, as the vehicle's own mission and fence lists: built from the plan in the vehicle's
geodetic frame, uploaded (gcs.link.missions), read back and compared, and put back as they were.

- :func:`geodetic_origin`: the latitude, longitude and altitude of the vehicle's local frame origin — its
  GPS_GLOBAL_ORIGIN (asked with MAV_CMD_REQUEST_MESSAGE), else its HOME_POSITION less home's local
  position. Lists go up in that frame, not the mission file's home: the vehicle flies the plan about its
  local origin (PX4 SITL's home is 5,798 km from a mission's), so that is where QGC must draw it and where
  the vehicle must enforce the fence.
- :func:`mission_items`: NAV_TAKEOFF, a NAV_WAYPOINT per point (heading in param 4), NAV_LAND at the end;
  altitudes relative to home (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: the mission's heights are above the ground
  the vehicle arms on). ArduPilot's list starts with its home (seq 0), written by the vehicle.
- :func:`fence_items`: one inclusion polygon (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, the vertex count
  in param 1, MAV_FRAME_GLOBAL_INT). The fence's heights stay parameters (gcs.link.vehicle_fence).
- :class:`ListUpload`: one list for one flight: what the vehicle held before, what went up, what it holds
  now (read back), and whether the old list was put back.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link.errors import LinkError, LinkTimeout
from gcs.link.missions import (
    MISSION,
    TYPE_NAMES,
    MissionClient,
    MissionItem,
    MissionTransferFailed,
    dropped_params,
    same_lists,
    to_e7,
)
from gcs.link.session import MavlinkSession

ORIGIN_WAIT_S = 2.0  # per request
ORIGIN_TRIES = 3
REQUEST_MESSAGE: int = mavlink.MAV_CMD_REQUEST_MESSAGE
GPS_GLOBAL_ORIGIN: int = mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
HOME_POSITION: int = mavlink.MAVLINK_MSG_ID_HOME_POSITION
RELATIVE_ALT: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
GLOBAL: int = mavlink.MAV_FRAME_GLOBAL_INT
NAV_WAYPOINT: int = mavlink.MAV_CMD_NAV_WAYPOINT
NAV_TAKEOFF: int = mavlink.MAV_CMD_NAV_TAKEOFF
NAV_LAND: int = mavlink.MAV_CMD_NAV_LAND
POLYGON_INCLUSION: int = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION


@dataclass(frozen=True)
class GeoOrigin:
    """The vehicle's local NED origin: WGS-84 latitude, longitude (deg) and altitude (m AMSL)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    source: str  # "GPS_GLOBAL_ORIGIN" or "HOME_POSITION"

    def geodetic(self, ned_m: np.ndarray) -> np.ndarray:
        """(n, 3) NED offsets (m) from the origin → (n, 3) lat deg, lon deg, alt m AMSL (WGS-84)."""
        import pymap3d

        p = np.atleast_2d(np.asarray(ned_m, dtype=float))
        lat, lon, alt = pymap3d.ned2geodetic(
            p[:, 0], p[:, 1], p[:, 2], self.lat_deg, self.lon_deg, self.alt_m
        )
        return np.column_stack([np.atleast_1d(lat), np.atleast_1d(lon), np.atleast_1d(alt)])


def _named(name: str) -> Callable[[Any], bool]:
    return lambda m: bool(m.get_type() == name)


def geodetic_origin(session: MavlinkSession) -> GeoOrigin:
    """The vehicle's local origin in latitude and longitude: GPS_GLOBAL_ORIGIN as it last sent it or as
    asked for, else HOME_POSITION less home's own local position. :class:`LinkTimeout` when it says
    neither (no GPS: a vehicle without a global origin cannot hold a geodetic mission or fence)."""
    for message_id, name in ((GPS_GLOBAL_ORIGIN, "GPS_GLOBAL_ORIGIN"), (HOME_POSITION, "HOME_POSITION")):
        msg = session.latest.get(name)
        for _ in range(ORIGIN_TRIES):
            if msg is not None:
                break
            session.discard_inbox()
            session.send_command(REQUEST_MESSAGE, float(message_id))
            msg = session.wait_for(_named(name), ORIGIN_WAIT_S)
        if msg is None:
            continue
        lat, lon, alt = msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
        if (lat, lon) == (0.0, 0.0):
            continue  # no fix yet
        if name == "GPS_GLOBAL_ORIGIN":
            return GeoOrigin(lat, lon, alt, name)
        home = GeoOrigin(lat, lon, alt, name)  # home's local x, y, z (NED) are its offset from the origin
        back = home.geodetic(-np.array([[msg.x, msg.y, msg.z]]))[0]
        return GeoOrigin(float(back[0]), float(back[1]), float(back[2]), name)
    raise LinkTimeout("the vehicle's local origin: neither GPS_GLOBAL_ORIGIN nor HOME_POSITION arrived "
                      f"({ORIGIN_TRIES} requests of {ORIGIN_WAIT_S:g} s each)")  # fmt: skip


def mission_items(
    points_ned_m: np.ndarray,
    heading_rad: np.ndarray,
    origin: GeoOrigin,
    *,
    ardupilot: bool,
    land: bool = True,
) -> list[MissionItem]:
    """The mission list for ``points_ned_m`` (n, 3: NED about the vehicle's local origin horizontally,
    z = minus the height above the ground it arms on) with NED headings (rad)."""
    geo = origin.geodetic(
        np.column_stack([points_ned_m[:, 0], points_ned_m[:, 1], np.zeros(len(points_ned_m))])
    )
    heights = -np.asarray(points_ned_m[:, 2], dtype=float)
    deg = np.mod(np.degrees(np.asarray(heading_rad, dtype=float)), 360.0)
    items: list[MissionItem] = []
    if ardupilot:  # seq 0 is its home: the vehicle writes it, whatever is sent
        items.append(MissionItem(NAV_WAYPOINT, GLOBAL, to_e7(origin.lat_deg), to_e7(origin.lon_deg), 0.0))
    lat, lon = to_e7(geo[0, 0]), to_e7(geo[0, 1])
    items.append(MissionItem(NAV_TAKEOFF, RELATIVE_ALT, lat, lon, round(float(heights[0]), 2),
                             param4=float(deg[0])))  # fmt: skip
    for k in range(len(points_ned_m)):
        items.append(MissionItem(NAV_WAYPOINT, RELATIVE_ALT, to_e7(geo[k, 0]), to_e7(geo[k, 1]),
                                 round(float(heights[k]), 2), param4=float(deg[k])))  # fmt: skip
    if land:
        items.append(MissionItem(NAV_LAND, RELATIVE_ALT, to_e7(geo[-1, 0]), to_e7(geo[-1, 1]), 0.0,
                                 param4=float(deg[-1])))  # fmt: skip
    return items


def fence_items(vertices_ned_m: Sequence[tuple[float, float]], origin: GeoOrigin) -> list[MissionItem]:
    """One inclusion polygon of (north, east) vertices (m about the vehicle's local origin)."""
    v = np.array([[n, e, 0.0] for n, e in vertices_ned_m], dtype=float)
    geo = origin.geodetic(v)
    count = float(len(v))
    return [MissionItem(POLYGON_INCLUSION, GLOBAL, to_e7(lat), to_e7(lon), 0.0, param1=count)
            for lat, lon, _ in geo]  # fmt: skip


@dataclass
class ListUpload:
    """One of the vehicle's lists (``mission_type``) replaced for one flight, and put back after it.

    ``apply``: read what the vehicle holds (``before``), upload ``wanted``, read it back and compare (a
    difference is an error: the vehicle would not hold what gcs flies). Any failure after the upload began
    puts the old list back (ArduPilot writes items as they arrive) before it is raised. ``restore``: the
    old list back (or cleared when there was none), read back too."""

    wanted: list[MissionItem]
    mission_type: int = MISSION
    ardupilot: bool = False
    before: list[MissionItem] | None = None
    uploaded: bool = False
    verified: bool = False
    restored: bool = False
    notes: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return TYPE_NAMES.get(self.mission_type, str(self.mission_type))

    @property
    def _home_first(self) -> bool:
        return self.ardupilot and self.mission_type == MISSION

    def apply(self, client: MissionClient) -> None:
        self.before = client.download(self.mission_type)
        try:
            client.upload(self.wanted, self.mission_type)
            self.uploaded = True
            held = client.download(self.mission_type)
            differ = same_lists(self.wanted, held, skip_first=self._home_first)
            if differ:
                raise MissionTransferFailed(f"{self.name} read back", "the vehicle holds another list: "
                                            + "; ".join(differ[:3]), result=None, done=len(self.wanted),
                                            total=len(self.wanted))  # fmt: skip
            self.verified = True
            dropped = dropped_params(self.wanted, held, skip_first=self._home_first)
            if dropped:
                more = f" (and {len(dropped) - 3} more)" if len(dropped) > 3 else ""
                self.notes.append(
                    f"{self.name}: the vehicle keeps its own params: {'; '.join(dropped[:3])}{more}"
                )
        except LinkError as exc:
            self.notes.append(f"{self.name} upload failed: {exc}")
            self.restore(client)
            raise

    def _empty(self, items: Sequence[MissionItem]) -> bool:
        return len(items) <= (1 if self._home_first else 0)

    def restore(self, client: MissionClient) -> None:
        """The vehicle's list as it was before (each step tried; ``restored`` when read back the same)."""
        if self.before is None:
            return
        try:
            if self._empty(self.before):
                client.clear(self.mission_type)
            else:
                client.upload(self.before, self.mission_type)
            held = client.download(self.mission_type)
            differ = [] if self._empty(self.before) and self._empty(held) else same_lists(
                self.before, held, skip_first=self._home_first)  # fmt: skip
            if differ:
                self.notes.append(f"{self.name} not restored: " + "; ".join(differ[:3]))
                return
            self.restored = True
        except LinkError as exc:
            self.notes.append(f"{self.name} not restored: {exc}")

    def as_dict(self) -> dict[str, Any]:
        before = None if self.before is None else len(self.before)
        return {"items": len(self.wanted), "before_items": before, "uploaded": self.uploaded,
                "verified": self.verified, "restored": self.restored, "notes": list(self.notes)}  # fmt: skip
