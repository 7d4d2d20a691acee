"""The MAVLink session against a scripted vehicle over real UDP on 127.0.0.1."""

from __future__ import annotations

import itertools
import socket
import threading
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs.clock import ManualClock, WallClock
from gcs.link import (
    CommandRejected,
    LinkError,
    LinkTimeout,
    MavlinkSession,
    ParamNotSet,
    RateKeeper,
    decode_param,
    encode_int_param,
    open_transport,
    parse_connection,
    px4,
)
from rig.ports import free_port


class ScriptedVehicle(threading.Thread):
    """A PX4-like vehicle in a thread: heartbeats, ACKs, mode and arming state, two parameters."""

    def __init__(self, gcs_port: int, sysid: int = 1, *, stream_ok: bool = False) -> None:
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.02)
        self.gcs = ("127.0.0.1", gcs_port)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.stop = threading.Event()
        self.armed = False
        self.custom = px4.custom_mode(*px4.HOLD)
        self.stream_ok = stream_ok
        self.commands: list[int] = []
        real, int32 = mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32
        self.params: dict[str, tuple[float, int]] = {
            "COM_OBL_RC_ACT": (5, int32), "MPC_THR_HOVER": (0.385, real), "GF_MAX_HOR_DIST": (0.0, real),
            "GF_MAX_VER_DIST": (0.0, real), "GF_ACTION": (2, int32), "SYS_READ_ONLY": (1.0, real),
        }  # fmt: skip
        self.param_sets: list[str] = []

    def send(self, msg: object) -> None:
        self.sock.sendto(bytes(msg.pack(self.mav)), self.gcs)  # type: ignore[attr-defined]

    def heartbeat(self) -> None:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
        )
        hb = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR,
            mavlink.MAV_AUTOPILOT_PX4,
            base,
            self.custom,
            mavlink.MAV_STATE_STANDBY,
            3,
        )
        self.send(hb)

    def run(self) -> None:
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        beats = 0
        for _ in range(5000):  # bounded: 5000 × 20 ms = 100 s at most
            if self.stop.is_set():
                break
            if beats % 5 == 0:
                self.heartbeat()
            beats += 1
            try:
                data, _ = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            for msg in parser.parse_buffer(data) or []:
                self.handle(msg)
        self.sock.close()

    def handle(self, msg: object) -> None:
        kind = msg.get_type()  # type: ignore[attr-defined]
        if kind == "COMMAND_LONG":
            cmd = msg.command  # type: ignore[attr-defined]
            self.commands.append(cmd)
            if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed = msg.param1 == 1  # type: ignore[attr-defined]
                result = mavlink.MAV_RESULT_ACCEPTED
            elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
                want = px4.custom_mode(int(msg.param2), int(msg.param3))  # type: ignore[attr-defined]
                if want == px4.custom_mode(*px4.OFFBOARD) and not self.stream_ok:
                    result = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                else:
                    self.custom = want
                    result = mavlink.MAV_RESULT_ACCEPTED
            else:
                return  # silence: the GCS must time out
            self.heartbeat()
            self.send(mavlink.MAVLink_command_ack_message(cmd, result))
        elif kind == "PARAM_REQUEST_READ":
            self.send_param(msg.param_id)  # type: ignore[attr-defined]
        elif kind == "PARAM_SET":
            name = msg.param_id  # type: ignore[attr-defined]
            if name not in self.params:
                return  # PX4 answers nothing for an unknown parameter
            self.param_sets.append(name)
            if name == "SYS_READ_ONLY":
                pass  # answered with the value it keeps
            elif self.params[name][1] == mavlink.MAV_PARAM_TYPE_INT32:
                value = decode_param(msg.param_value, mavlink.MAV_PARAM_TYPE_INT32)  # type: ignore[attr-defined]
                self.params[name] = (value, mavlink.MAV_PARAM_TYPE_INT32)
            else:
                self.params[name] = (msg.param_value, mavlink.MAV_PARAM_TYPE_REAL32)  # type: ignore[attr-defined]
            if name == "GF_MAX_VER_DIST" and self.param_sets.count(name) == 1:
                return  # the first answer is lost: the GCS must send again
            self.send_param(name)

    def send_param(self, name: str) -> None:
        if name not in self.params:
            return
        value, ptype = self.params[name]
        wire = encode_int_param(int(value)) if ptype == mavlink.MAV_PARAM_TYPE_INT32 else value
        self.send(mavlink.MAVLink_param_value_message(name.encode(), wire, ptype, len(self.params), 0))


@pytest.fixture
def link() -> Iterator[tuple[MavlinkSession, ScriptedVehicle]]:
    port = free_port()
    transport = open_transport(parse_connection(f"udpin:127.0.0.1:{port}"))
    vehicle = ScriptedVehicle(port)
    vehicle.start()
    session = MavlinkSession(transport, clock=WallClock())
    try:
        yield session, vehicle
    finally:
        vehicle.stop.set()
        vehicle.join(timeout=5)
        transport.close()


def test_connection_strings_parse_or_fail_clearly() -> None:
    assert str(parse_connection("udpin:0.0.0.0:14540")) == "udpin:0.0.0.0:14540"
    assert parse_connection("udpout:127.0.0.1:14580").kind == "udpout"
    assert parse_connection("tcp:127.0.0.1:5760").port == 5760
    serial = parse_connection("/dev/ttyACM0:57600")
    assert (serial.kind, serial.device, serial.baud) == ("serial", "/dev/ttyACM0", 57600)
    for bad in ("udpin:14540", "udp:host:port", "http://x", "udpin:0.0.0.0:99999"):
        with pytest.raises(LinkError, match="connection"):
            parse_connection(bad)


def test_discovery_reads_px4_modes_and_arming(link: tuple[MavlinkSession, ScriptedVehicle]) -> None:
    session, _ = link
    info = session.wait_heartbeat(timeout_s=5)
    assert (info.sysid, info.compid) == (1, 1)
    assert info.is_px4
    assert info.mode == "HOLD"
    assert not info.armed
    session.arm()
    assert session.vehicle is not None
    assert session.vehicle.armed
    session.disarm()
    assert not session.vehicle.armed


def test_mode_change_is_confirmed_by_heartbeat_and_rejection_is_typed(
    link: tuple[MavlinkSession, ScriptedVehicle],
) -> None:
    session, vehicle = link
    session.wait_heartbeat(timeout_s=5)
    with pytest.raises(CommandRejected) as info:
        session.set_mode_px4(*px4.OFFBOARD)
    assert info.value.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert info.value.result_name == "MAV_RESULT_TEMPORARILY_REJECTED"
    vehicle.stream_ok = True
    session.set_mode_px4(*px4.OFFBOARD)
    assert session.vehicle is not None
    assert session.vehicle.mode == "OFFBOARD"


def test_unanswered_command_times_out_after_its_retries(link: tuple[MavlinkSession, ScriptedVehicle]) -> None:
    session, vehicle = link
    session.wait_heartbeat(timeout_s=5)
    with pytest.raises(LinkTimeout, match="no COMMAND_ACK after 3 tries"):
        session.command(mavlink.MAV_CMD_NAV_TAKEOFF, retries=2, timeout_s=0.2)
    assert vehicle.commands.count(mavlink.MAV_CMD_NAV_TAKEOFF) == 3


def test_parameters_decode_px4_int32_encoding(link: tuple[MavlinkSession, ScriptedVehicle]) -> None:
    session, _ = link
    session.wait_heartbeat(timeout_s=5)
    assert session.read_param("COM_OBL_RC_ACT") == 5.0
    assert session.read_param("MPC_THR_HOVER") == pytest.approx(0.385)
    with pytest.raises(LinkTimeout, match="NO_SUCH"):
        session.read_param("NO_SUCH", retries=1, timeout_s=0.1)
    for v in (0, 1, -7, 123456, 2**31 - 1):
        assert decode_param(encode_int_param(v), mavlink.MAV_PARAM_TYPE_INT32) == v


def test_set_param_is_confirmed_by_the_value_the_vehicle_reports(
    link: tuple[MavlinkSession, ScriptedVehicle],
) -> None:
    session, vehicle = link
    session.wait_heartbeat(timeout_s=5)
    assert session.set_param("GF_MAX_HOR_DIST", 7.3) == pytest.approx(7.3, rel=1e-7)  # float32 of 7.3
    assert session.read_param("GF_MAX_HOR_DIST") == pytest.approx(7.3, rel=1e-7)
    assert session.set_param("GF_ACTION", 5, param_type=mavlink.MAV_PARAM_TYPE_INT32) == 5.0
    assert vehicle.params["GF_ACTION"][0] == 5  # it travelled byte-wise, as PX4 wants
    # The first answer lost: sent again, confirmed by the second.
    assert session.set_param("GF_MAX_VER_DIST", 4.0, timeout_s=0.2) == 4.0
    assert vehicle.param_sets.count("GF_MAX_VER_DIST") == 2
    with pytest.raises(ParamNotSet, match="SYS_READ_ONLY: set to 3, the vehicle reports 1"):
        session.set_param("SYS_READ_ONLY", 3.0, retries=1, timeout_s=0.2)
    assert vehicle.param_sets.count("SYS_READ_ONLY") == 2
    with pytest.raises(LinkTimeout, match="NO_SUCH: no PARAM_VALUE after 2 PARAM_SETs"):
        session.set_param("NO_SUCH", 1.0, retries=1, timeout_s=0.1)


def test_only_the_chosen_vehicle_is_followed() -> None:
    port = free_port()
    transport = open_transport(parse_connection(f"udpin:127.0.0.1:{port}"))
    other, ours = ScriptedVehicle(port, sysid=9), ScriptedVehicle(port, sysid=3)
    other.custom = px4.custom_mode(*px4.OFFBOARD)
    other.start()
    ours.start()
    try:
        session = MavlinkSession(transport, clock=WallClock(), target_sysid=3)
        info = session.wait_heartbeat(timeout_s=5)
        assert info.sysid == 3
        for _ in range(200):  # bounded: until the other system has been seen and ignored
            session.poll(0.02)
            if session.ignored_other_systems:
                break
        assert session.ignored_other_systems > 0
        assert info.mode == "HOLD"  # the other system's OFFBOARD heartbeats changed nothing
    finally:
        for v in (other, ours):
            v.stop.set()
            v.join(timeout=5)
        transport.close()


def test_no_heartbeat_is_a_timeout() -> None:
    transport = open_transport(parse_connection(f"udpin:127.0.0.1:{free_port()}"))
    try:
        with pytest.raises(LinkTimeout, match="no heartbeat"):
            MavlinkSession(transport, clock=WallClock()).wait_heartbeat(timeout_s=0.3)
    finally:
        transport.close()


def test_rate_keeper_keeps_an_absolute_schedule_without_drift() -> None:
    clock = ManualClock()
    keeper = RateKeeper(100.0, clock)
    woke = []
    for k in range(1, 501):
        woke.append(keeper.wait())
        if k == 250:
            clock.advance(0.035)  # a 35 ms stall in the loop's own work
        else:
            clock.advance(0.002)  # ordinary work: 2 ms per cycle
    before, after = woke[:250], woke[251:]
    assert before == pytest.approx([0.01 * k for k in range(1, 251)], abs=1e-9)
    # After the stall the ticks are back on the same 10 ms grid (no drift), and there is no burst of
    # catch-up ticks: the missed ones are skipped.
    grid = [round(t / 0.01) * 0.01 for t in after]
    assert after == pytest.approx(grid, abs=1e-9)
    assert min(b - a for a, b in itertools.pairwise(woke[250:])) >= 0.005 - 1e-9
    stats = keeper.stats()
    assert stats["skipped"] == 2
    assert stats["ticks"] == 500


def test_a_second_ground_station_on_a_udpin_port_is_refused() -> None:
    """Two sockets on one UDP port split the vehicle's datagrams between them: the second is an error."""
    port = free_port()
    first = open_transport(parse_connection(f"udpin:127.0.0.1:{port}"))
    try:
        with pytest.raises(LinkError, match="cannot open"):
            open_transport(parse_connection(f"udpin:127.0.0.1:{port}"))
    finally:
        first.close()
    open_transport(parse_connection(f"udpin:127.0.0.1:{port}")).close()  # free again once closed
