"""gcs.link.loopback: a scripted vehicle in a few lines, and an in-process pair."""

from __future__ import annotations

import threading
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.clock import ManualClock
from gcs.link import MavlinkSession
from gcs.link.errors import CommandRejected, LinkTimeout
from gcs.link.loopback import LoopbackTransport, MockTransport

PX4_HEARTBEAT = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)


class Vehicle:
    """A few lines of vehicle: arms when told (unless ``refuse``), keeps parameters."""

    def __init__(self, refuse: bool = False) -> None:
        self.armed = False
        self.refuse = refuse
        self.params: dict[str, float] = {"MPC_THR_HOVER": 0.38}

    def __call__(self, msg: Any) -> list[Any]:
        kind = msg.get_type()
        if kind == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if self.refuse:
                return [mavlink.MAVLink_command_ack_message(msg.command, mavlink.MAV_RESULT_DENIED)]
            self.armed = msg.param1 == 1
            base = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
            return [mavlink.MAVLink_command_ack_message(msg.command, mavlink.MAV_RESULT_ACCEPTED),
                    mavlink.MAVLink_heartbeat_message(2, 12, base, 0, 4, 3)]  # fmt: skip
        if kind == "PARAM_SET":
            self.params[msg.param_id] = msg.param_value
        if kind in ("PARAM_SET", "PARAM_REQUEST_READ") and msg.param_id in self.params:
            value = self.params[msg.param_id]
            return [mavlink.MAVLink_param_value_message(msg.param_id.encode(), value,
                                                        mavlink.MAV_PARAM_TYPE_REAL32, 1, 0)]  # fmt: skip
        return []


def _session(vehicle: Vehicle) -> tuple[MavlinkSession, MockTransport, ManualClock]:
    clock = ManualClock()
    transport = MockTransport(vehicle, clock=clock)
    transport.push(PX4_HEARTBEAT)
    session = MavlinkSession(transport, clock=clock, heartbeat_period_s=None)
    session.wait_heartbeat(1.0)
    return session, transport, clock


def test_a_scripted_vehicle_arms_and_keeps_parameters() -> None:
    vehicle = Vehicle()
    session, transport, _ = _session(vehicle)
    session.arm()
    assert vehicle.armed
    assert session.vehicle is not None
    assert session.vehicle.armed
    assert session.set_param("MPC_THR_HOVER", 0.41) == pytest.approx(0.41)
    assert session.read_param("MPC_THR_HOVER") == pytest.approx(0.41)
    assert [m.get_type() for m in transport.sent] == ["COMMAND_LONG", "PARAM_SET", "PARAM_REQUEST_READ"]


def test_its_refusal_and_its_silence_are_the_sessions_typed_errors() -> None:
    session, _, clock = _session(Vehicle(refuse=True))
    with pytest.raises(CommandRejected, match="DENIED"):
        session.arm()
    t0 = clock.monotonic()
    with pytest.raises(LinkTimeout):
        session.read_param("NO_SUCH", retries=1, timeout_s=0.5)
    assert clock.monotonic() - t0 == pytest.approx(1.0)  # two tries of 0.5 s, passed without sleeping


def test_a_pair_carries_datagrams_both_ways_and_across_threads() -> None:
    a, b = LoopbackTransport.pair()
    a.send(b"one")
    b.send(b"two")
    assert b.recv(0.0) == b"one"
    assert a.recv(0.0) == b"two"
    assert a.recv(0.0) is None
    threading.Timer(0.05, lambda: b.send(b"late")).start()
    assert a.recv(5.0) == b"late"  # waited for it
    b.close()
    a.send(b"lost")  # like UDP: nobody there, nothing delivered
    assert b.recv(0.0) is None


def test_a_session_flies_commands_over_a_pair_to_another_thread() -> None:
    ground, air = LoopbackTransport.pair()
    vehicle = Vehicle()
    codec = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    decoder = mavlink.MAVLink(None)
    stop = threading.Event()

    def serve() -> None:
        air.send(bytes(PX4_HEARTBEAT.pack(codec)))
        while not stop.is_set():
            data = air.recv(0.05)
            for msg in decoder.parse_buffer(data or b"") or []:
                for answer in vehicle(msg):
                    air.send(bytes(answer.pack(codec)))

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        from gcs.clock import WallClock

        session = MavlinkSession(ground, clock=WallClock(), heartbeat_period_s=None)
        session.wait_heartbeat(5.0)
        session.arm()
        assert vehicle.armed
    finally:
        stop.set()
        thread.join(timeout=5)
