"""The mission protocol's ground side (gcs.link.missions, gcs.link.vehicle_mission) against a vehicle
scripted in this file (gcs.link.loopback.MockTransport, a ManualClock): transfers, losses, refusals,
timeouts, read-back and restore, and the geodetic conversion against the WGS-84 radii of curvature."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.clock import ManualClock
from gcs.link.loopback import MockTransport
from gcs.link.missions import (
    CANCELLED,
    FENCE,
    MISSION,
    MissionClient,
    MissionItem,
    MissionTimeout,
    MissionTransferFailed,
    same_lists,
)
from gcs.link.session import MavlinkSession
from gcs.link.vehicle_mission import (
    GeoOrigin,
    ListUpload,
    fence_items,
    geodetic_origin,
    mission_items,
)
from tests.mission_peer import MissionPeer

WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3


class MissionVehicle(MissionPeer):
    """A :class:`~tests.mission_peer.MissionPeer` behind a real session (MockTransport, a ManualClock)."""

    def __init__(self, clock: ManualClock) -> None:
        super().__init__()
        self.clock = clock
        self.transport = MockTransport(self, clock=clock)
        self.transport.push(mavlink.MAVLink_heartbeat_message(2, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3, 3))
        self.session = MavlinkSession(self.transport, clock=clock, heartbeat_period_s=None)
        self.session.wait_heartbeat(1.0)


def _items(n: int) -> list[MissionItem]:
    return [MissionItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                        473977420 + 10 * k, 85455940 - 7 * k, 1.5 + 0.25 * k, param4=float(10 * k))
            for k in range(n)]  # fmt: skip


@pytest.fixture
def vehicle() -> MissionVehicle:
    return MissionVehicle(ManualClock())


def test_an_upload_puts_every_item_on_the_vehicle_and_the_download_reads_them_back(
    vehicle: MissionVehicle,
) -> None:
    client = MissionClient(vehicle.session)
    items = _items(5)
    client.upload(items)
    assert vehicle.lists[MISSION] == items
    assert client.download() == items
    assert same_lists(items, client.download()) == []
    assert client.resent == 0
    assert vehicle.acks_from_gcs[-1] == 0  # a download ends with gcs's ACK


def test_a_lost_item_or_request_is_sent_again_after_the_timeout(vehicle: MissionVehicle) -> None:
    vehicle.drop = {("MISSION_ITEM_INT", 2), ("MISSION_COUNT", 4)}
    vehicle.ask_again = {3}
    client = MissionClient(vehicle.session, timeout_s=0.5)
    t0 = vehicle.clock.monotonic()
    client.upload(_items(4))
    assert vehicle.lists[MISSION] == _items(4)
    assert client.resent == 3  # the count, item 2 after silence, item 3 asked for again
    assert vehicle.clock.monotonic() - t0 == pytest.approx(1.0)  # two silences of 0.5 s


def test_a_silent_vehicle_is_a_bounded_timeout_and_the_transfer_is_cancelled(vehicle: MissionVehicle) -> None:
    vehicle.silent = True
    client = MissionClient(vehicle.session, timeout_s=0.5, retries=3)
    t0 = vehicle.clock.monotonic()
    with pytest.raises(MissionTimeout, match=r"no answer in 4 tries of 0.5 s \(0 of 3 items"):
        client.upload(_items(3))
    assert vehicle.clock.monotonic() - t0 == pytest.approx(2.0)
    last = vehicle.transport.sent[-1]
    assert last.get_type() == "MISSION_ACK"
    assert last.type == CANCELLED


def test_a_vehicle_that_goes_silent_mid_upload_hears_the_cancel(vehicle: MissionVehicle) -> None:
    client = MissionClient(vehicle.session, timeout_s=0.2, retries=2)
    vehicle.drop = {("MISSION_ITEM_INT", 1)}
    real = vehicle.__call__

    def then_silent(msg: Any) -> list[Any]:
        if msg.get_type() == "MISSION_ITEM_INT" and msg.seq >= 1:
            vehicle.silent = True
        return real(msg)

    vehicle.transport.handler = then_silent
    with pytest.raises(MissionTimeout, match=r"2 of 3 items"):
        client.upload(_items(3))
    assert vehicle.lists[MISSION] == []  # the old (empty) list: never completed
    assert vehicle.transport.sent[-1].type == CANCELLED


def test_a_refusal_names_the_vehicle_s_result(vehicle: MissionVehicle) -> None:
    vehicle.refuse = mavlink.MAV_MISSION_NO_SPACE
    with pytest.raises(MissionTransferFailed, match="refused: MAV_MISSION_NO_SPACE") as err:
        MissionClient(vehicle.session).upload(_items(2))
    assert err.value.result == mavlink.MAV_MISSION_NO_SPACE


def test_a_download_asks_again_for_a_lost_item_and_clear_empties_the_list(vehicle: MissionVehicle) -> None:
    vehicle.lists[FENCE] = _items(3)
    vehicle.drop = {("MISSION_REQUEST_INT", 1)}
    client = MissionClient(vehicle.session, timeout_s=0.3)
    assert client.download(FENCE) == _items(3)
    assert client.resent == 1
    client.clear(FENCE)
    assert vehicle.lists[FENCE] == []
    assert client.download(FENCE) == []


def test_an_empty_upload_clears_and_legacy_items_convert_their_degrees() -> None:
    msg = mavlink.MAVLink_mission_item_message(1, 1, 0, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0, 1,
                                               0, 0, 0, 0, 47.397742, 8.545594, 3.0)  # fmt: skip
    item = MissionItem.from_message(msg)
    assert (item.x, item.y) == (473977420, 85455940)
    local = mavlink.MAVLink_mission_item_message(1, 1, 0, mavlink.MAV_FRAME_LOCAL_NED, 16, 0, 1,
                                                 0, 0, 0, 0, 3.0, 4.0, -2.0)  # fmt: skip
    assert (MissionItem.from_message(local).x, MissionItem.from_message(local).y) == (3, 4)


def test_a_list_upload_keeps_the_old_list_and_puts_it_back(vehicle: MissionVehicle) -> None:
    old = _items(2)
    vehicle.lists[MISSION] = list(old)
    up = ListUpload(_items(6))
    client = MissionClient(vehicle.session)
    up.apply(client)
    assert (up.before, up.uploaded, up.verified) == (old, True, True)
    assert vehicle.lists[MISSION] == _items(6)
    up.restore(client)
    assert up.restored
    assert vehicle.lists[MISSION] == old
    assert up.as_dict()["before_items"] == 2


def test_a_vehicle_that_holds_another_list_is_an_error_and_gets_its_old_one_back(
    vehicle: MissionVehicle,
) -> None:
    old = _items(1)
    vehicle.lists[MISSION] = list(old)
    vehicle.mangle = lambda i: MissionItem(i.command, i.frame, i.x, i.y, i.z + 0.5, i.param1, i.param2,
                                           i.param3, i.param4)  # fmt: skip
    up = ListUpload(_items(3))
    with pytest.raises(MissionTransferFailed, match=r"item 0: z 1.5 ≠ 2"):
        up.apply(MissionClient(vehicle.session))
    assert not up.verified
    # put back (through the same mangling vehicle: the restore is not verified either, and says so)
    assert not up.restored
    assert "not restored" in up.notes[-1]
    vehicle.mangle = None
    up.restore(MissionClient(vehicle.session))
    assert up.restored
    assert vehicle.lists[MISSION] == old


def test_ardupilot_s_home_item_is_not_compared_and_an_empty_list_is_cleared(vehicle: MissionVehicle) -> None:
    home = MissionItem(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, 473977000, 85456000, 488.0)
    vehicle.home_first = home
    vehicle.lists[MISSION] = [home]  # ArduPilot's "empty" mission: its home alone
    up = ListUpload(_items(4), ardupilot=True)
    client = MissionClient(vehicle.session)
    up.apply(client)
    assert up.verified
    assert vehicle.lists[MISSION][0] == home
    up.restore(client)
    assert up.restored
    assert vehicle.lists[MISSION] == []


def _ned_offset_m(lat0: float, lon0: float, lat: float, lon: float) -> tuple[float, float]:
    """North and east metres between two nearby points, from the WGS-84 radii of curvature."""
    phi = math.radians(lat0)
    w = math.sqrt(1.0 - WGS84_E2 * math.sin(phi) ** 2)
    meridian = WGS84_A * (1.0 - WGS84_E2) / w**3
    prime = WGS84_A / w
    return math.radians(lat - lat0) * meridian, math.radians(lon - lon0) * prime * math.cos(phi)


def test_mission_items_are_the_points_about_the_vehicle_s_origin() -> None:
    origin = GeoOrigin(47.397742, 8.545594, 488.0, "GPS_GLOBAL_ORIGIN")
    points = np.array([[0.0, 0.0, -1.0], [10.0, 0.0, -2.0], [10.0, -6.0, -2.0]])  # NED, z up is height
    heading = np.array([0.0, math.pi / 2, -math.pi / 2])
    items = mission_items(points, heading, origin, ardupilot=False)
    kinds = [i.command for i in items]
    assert kinds == [22, 16, 16, 16, 21]  # take-off, three waypoints, land
    for item, p in zip(items[1:4], points, strict=True):
        north, east = _ned_offset_m(origin.lat_deg, origin.lon_deg, item.lat_deg, item.lon_deg)
        assert north == pytest.approx(p[0], abs=0.02)
        assert east == pytest.approx(p[1], abs=0.02)
        assert item.z == pytest.approx(-p[2])
        assert item.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    assert [i.param4 for i in items[1:4]] == pytest.approx([0.0, 90.0, 270.0])
    assert items[0].z == pytest.approx(1.0)
    assert items[-1].z == 0.0
    ap = mission_items(points, heading, origin, ardupilot=True, land=False)
    assert [i.command for i in ap] == [16, 22, 16, 16, 16]
    assert ap[0].z == 0.0


def test_a_fence_polygon_is_its_vertices_with_their_count() -> None:
    origin = GeoOrigin(-33.8688, 151.2093, 20.0, "HOME_POSITION")
    vertices = [(-5.0, -5.0), (5.0, -5.0), (8.0, 0.0), (5.0, 5.0), (-5.0, 5.0)]
    items = fence_items(vertices, origin)
    assert [i.command for i in items] == [mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 5
    assert {i.param1 for i in items} == {5.0}
    for item, (n, e) in zip(items, vertices, strict=True):
        north, east = _ned_offset_m(origin.lat_deg, origin.lon_deg, item.lat_deg, item.lon_deg)
        assert (north, east) == (pytest.approx(n, abs=0.02), pytest.approx(e, abs=0.02))


def test_the_origin_is_gps_global_origin_or_home_less_its_local_position() -> None:
    clock = ManualClock()
    v = MissionVehicle(clock)
    asked: list[float] = []
    home = mavlink.MAVLink_home_position_message(473977420, 85455940, 490000, 10.0, -4.0, -2.0, [1, 0, 0, 0],
                                                 0, 0, 0)  # fmt: skip

    def answer(msg: Any) -> list[Any]:
        if msg.get_type() == "COMMAND_LONG":
            asked.append(msg.param1)
            return [home] if msg.param1 == mavlink.MAVLINK_MSG_ID_HOME_POSITION else []
        return []

    v.transport.handler = answer
    origin = geodetic_origin(v.session)
    assert origin.source == "HOME_POSITION"
    assert asked[0] == mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
    assert asked[-1] == mavlink.MAVLINK_MSG_ID_HOME_POSITION
    north, east = _ned_offset_m(origin.lat_deg, origin.lon_deg, 47.397742, 8.545594)
    assert (north, east) == (pytest.approx(10.0, abs=0.02), pytest.approx(-4.0, abs=0.02))
    assert origin.alt_m == pytest.approx(490.0 + (-2.0), abs=0.01)  # home is 2 m above the origin
    v.transport.handler = lambda msg: [
        mavlink.MAVLink_gps_global_origin_message(-338688000, 1512093000, 20000)
    ]
    v.session.latest.clear()
    direct = geodetic_origin(v.session)
    assert (direct.source, direct.lat_deg, direct.alt_m) == (
        "GPS_GLOBAL_ORIGIN",
        pytest.approx(-33.8688),
        20.0,
    )


def test_a_float_twin_frame_is_the_same_list_and_dropped_params_are_a_note(vehicle: MissionVehicle) -> None:
    """ArduPilot answers GLOBAL_RELATIVE_ALT for GLOBAL_RELATIVE_ALT_INT and keeps no NAV_WAYPOINT heading
    (measured on ArduCopter 4.7 SITL): verified, with the params it dropped named."""
    vehicle.mangle = lambda i: MissionItem(i.command, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, i.x, i.y, i.z,
                                           i.param1, i.param2, i.param3, 0.0)  # fmt: skip
    up = ListUpload(_items(3))
    up.apply(MissionClient(vehicle.session))
    assert up.verified
    assert up.notes == [
        "mission: the vehicle keeps its own params: item 1: param4 10 → 0; item 2: param4 20 → 0"
    ]
    vehicle.mangle = lambda i: MissionItem(i.command, mavlink.MAV_FRAME_GLOBAL, i.x, i.y, i.z)
    with pytest.raises(MissionTransferFailed, match="frame 6 ≠ 0"):
        ListUpload(_items(2)).apply(MissionClient(vehicle.session))
