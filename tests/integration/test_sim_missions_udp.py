"""The bundled vehicle's mission protocol and uploaded fence over real UDP on 127.0.0.1, seen by pymavlink.

The simulation runs in a thread as in ``test_sim_endpoint`` (kinematic vehicle, simulated time at 8 × real
time, an instance whose ports are free); every wait is bounded in count and real time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from tests.integration.test_sim_endpoint import TIMEOUT_S, Vehicle, vehicle

M = mavlink2
LAND = 0x06040000
EARTH_RADIUS_M = 6_378_137.0
FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4",
          "x", "y", "z", "mission_type")  # fmt: skip


def upload(v: Vehicle, items: list[tuple[Any, ...]], mission_type: int = 0) -> Any:
    """Upload ``items`` (MISSION_ITEM_INT fields from frame to z); returns the final MISSION_ACK."""
    v.conn.mav.mission_count_send(v.sysid, 1, len(items), mission_type)
    for _ in range(10 * len(items) + 10):
        msg = v.wait(["MISSION_REQUEST_INT", "MISSION_ACK"])
        if msg.get_type() == "MISSION_ACK":
            return msg
        assert msg.mission_type == mission_type
        v.conn.mav.mission_item_int_send(v.sysid, 1, msg.seq, *items[msg.seq], mission_type)
    raise AssertionError("the upload did not end")


def _seq_is(seq: int) -> Callable[[Any], bool]:
    return lambda m: bool(m.seq == seq)


def download(v: Vehicle, mission_type: int = 0) -> list[Any]:
    v.conn.mav.mission_request_list_send(v.sysid, 1, mission_type)
    count = v.wait("MISSION_COUNT", lambda m: m.mission_type == mission_type).count
    got = []
    for seq in range(count):
        v.conn.mav.mission_request_int_send(v.sysid, 1, seq, mission_type)
        got.append(v.wait("MISSION_ITEM_INT", _seq_is(seq)))
    v.conn.mav.mission_ack_send(v.sysid, 1, M.MAV_MISSION_ACCEPTED, mission_type)
    return got


def at(north_m: float, east_m: float, lat0: float = 47.397742, lon0: float = 8.545594) -> tuple[int, int]:
    """degE7 of a point north/east of (lat0, lon0), by the endpoint's own spherical conversion."""
    lat = lat0 + math.degrees(north_m / EARTH_RADIUS_M)
    lon = lon0 + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return round(lat * 1e7), round(lon * 1e7)


def square(half_m: float, north_m: float = 0.0, origin_deg: tuple[float, float] | None = None) -> list[Any]:
    """A 4-vertex inclusion polygon (MISSION_ITEM_INT fields) around a point ``north_m`` of the origin."""
    o = origin_deg or (47.397742, 8.545594)
    corners = [(-1, -1), (-1, 1), (1, 1), (1, -1)]
    return [
        (
            M.MAV_FRAME_GLOBAL_INT,
            5001,
            0,
            1,
            4.0,
            0.0,
            0.0,
            0.0,
            *at(north_m + a * half_m, b * half_m, *o),
            0.0,
        )
        for a, b in corners
    ]


def five_items() -> list[tuple[Any, ...]]:
    rel = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    return [
        (rel, M.MAV_CMD_NAV_TAKEOFF, 0, 1, 0.0, 0.0, 0.0, math.nan, *at(0, 0), 5.0),
        (rel, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 1.0, 0.5, 0.0, 90.0, *at(10, 0), 10.0),
        (M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1.0, 3.0, -1.0, 0.0, 0, 0, 0.0),
        (rel, M.MAV_CMD_NAV_LOITER_TIME, 0, 1, 5.0, 0.0, 0.0, 0.0, *at(10, 10), 10.0),
        (rel, M.MAV_CMD_NAV_LAND, 0, 1, 0.0, 0.0, 0.0, 0.0, *at(0, 0), 0.0),
    ]


def same(got: list[Any], sent: list[tuple[Any, ...]], mission_type: int) -> None:
    assert len(got) == len(sent)
    for seq, (item, fields) in enumerate(zip(got, sent, strict=True)):
        want = [seq, *fields, mission_type]
        back = [getattr(item, f) for f in FIELDS]
        for name, w, b in zip(FIELDS, want, back, strict=True):
            if isinstance(w, float) and math.isnan(w):
                assert math.isnan(b), (seq, name)
            else:
                assert b == pytest.approx(w, rel=1e-7), (seq, name, b, w)


def test_upload_download_clear_and_a_cancelled_upload_over_udp(monkeypatch: pytest.MonkeyPatch) -> None:
    with vehicle(224, monkeypatch) as v:
        mission, fence = five_items(), square(10.0)
        ack = upload(v, mission)
        assert (ack.type, ack.mission_type, ack.get_srcSystem(), ack.target_system) == (0, 0, v.sysid, 255)
        assert upload(v, fence, 1).type == M.MAV_MISSION_ACCEPTED
        same(download(v, 0), mission, 0)
        same(download(v, 1), fence, 1)
        assert download(v, 2) == []
        assert len(v.sim.autopilot.fence_areas.polygons) == 1
        # a cancelled upload leaves the stored mission as it was
        v.conn.mav.mission_count_send(v.sysid, 1, 3, 0)
        req = v.wait("MISSION_REQUEST_INT")
        v.conn.mav.mission_item_int_send(v.sysid, 1, req.seq, *five_items()[0], 0)
        v.conn.mav.mission_ack_send(v.sysid, 1, M.MAV_MISSION_OPERATION_CANCELLED, 0)
        same(download(v, 0), mission, 0)
        # clear the fence, then everything
        v.conn.mav.mission_clear_all_send(v.sysid, 1, 1)
        assert v.wait("MISSION_ACK", lambda m: m.mission_type == 1).type == 0
        assert download(v, 1) == []
        assert v.sim.autopilot.fence_areas.empty
        v.conn.mav.mission_clear_all_send(v.sysid, 1, M.MAV_MISSION_TYPE_ALL)
        assert v.wait("MISSION_ACK", lambda m: m.mission_type == M.MAV_MISSION_TYPE_ALL).type == 0
        assert download(v, 0) == []
        # another system's mission messages are not answered
        before = v.counters.rx_other_target
        v.conn.mav.mission_request_list_send(v.sysid + 1, 1, 0)
        deadline = time.monotonic() + TIMEOUT_S
        while v.counters.rx_other_target == before and time.monotonic() < deadline:
            v.recv()
        assert v.counters.rx_other_target == before + 1
        assert not [m for m in v.drain(0.3) if m.get_type() == "MISSION_COUNT"]


def test_the_vehicle_asks_again_when_an_item_is_lost_and_times_out(monkeypatch: pytest.MonkeyPatch) -> None:
    with vehicle(226, monkeypatch) as v:
        v.conn.mav.mission_count_send(v.sysid, 1, 2, 0)
        first = v.wait("MISSION_REQUEST_INT")
        start_s = v.sim_time()
        again = v.wait("MISSION_REQUEST_INT")  # nothing sent: asked again after RETRY_S of simulated time
        assert again.seq == first.seq == 0
        v.text("Operation timeout", timeout=TIMEOUT_S)
        assert 4.0 <= v.sim_time() - start_s <= 7.0
        assert download(v, 0) == []


def _fly_to(v: Vehicle, north_m: float, seconds: float) -> None:
    """Stream an offboard position setpoint north of home at 2 m height for ``seconds`` of real time."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        v.conn.mav.set_position_target_local_ned_send(0, v.sysid, 1, 1, 0x09F8, north_m, 0, -2.0,
                                                      0, 0, 0, 0, 0, 0, 0.0, 0)  # fmt: skip
        v.recv(0.02)


def test_an_uploaded_fence_refuses_arming_outside_and_a_breach_lands(monkeypatch: pytest.MonkeyPatch) -> None:
    with vehicle(228, monkeypatch) as v:
        v.wait("SYS_STATUS", lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK)
        assert v.ack(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN) == 0
        origin = v.wait("GPS_GLOBAL_ORIGIN")
        assert (origin.latitude, origin.longitude, origin.altitude) == (473977420, 85455940, 488000)
        # a fence 30 m north of home: the vehicle is outside it
        assert upload(v, square(5.0, north_m=30.0), 1).type == 0
        v.wait("SYS_STATUS", lambda m: not m.onboard_control_sensors_health & M.MAV_SYS_STATUS_GEOFENCE)
        assert v.ack(400, 1) == M.MAV_RESULT_TEMPORARILY_REJECTED
        assert "Arming denied: outside geofence" in v.text("outside geofence")
        # a 20 m square around home, drawn from the vehicle's own GLOBAL_POSITION_INT
        gp = v.wait("GLOBAL_POSITION_INT")
        assert upload(v, square(10.0, origin_deg=(gp.lat * 1e-7, gp.lon * 1e-7)), 1).type == 0
        v.wait("SYS_STATUS", lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK)
        assert v.ack(400, 1) == 0
        assert v.ack(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == 0
        v.text("Takeoff complete")
        _fly_to(v, 0.0, 0.3)
        assert v.ack(176, 1, 6, 0) == 0  # OFFBOARD: keep streaming at once (its loss is a failsafe too)
        deadline = time.monotonic() + TIMEOUT_S
        while not any("geofence breach" in t for t in v.texts) and time.monotonic() < deadline:
            _fly_to(v, 20.0, 0.1)
        assert "Failsafe: geofence breach, land" in v.texts
        v.heartbeat(lambda m: m.custom_mode == LAND)
        north = v.wait("LOCAL_POSITION_NED").x
        assert 9.0 <= north <= 12.0, north  # stopped at the fence's edge, 10 m north
