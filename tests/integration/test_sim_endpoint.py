"""The bundled vehicle's MAVLink endpoint over real UDP on 127.0.0.1, seen by a plain pymavlink client.

Each test runs the simulation in a thread (kinematic vehicle, simulated time at ``SPEED`` × real time) on
its own instance number, so its ports never clash with PX4 SITL or another test; every wait is a loop
bounded in count and real time, and every socket and thread is stopped at the end.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from rig.ports import free_instance
from sim import mavlink as mh
from sim.runner import KinematicVehicle, SimConfig, Simulation, run

SPEED = 8.0
TIMEOUT_S = 10.0  # real seconds any single wait may take
HOLD = 0x03040000
OFFBOARD = 0x00060000
KEY = bytes(range(1, 33))
# Each test's instance, or the first free one within this many after it (a second run of this suite or a
# PX4 SITL on the machine must not make these tests fail).
SPAN = 12


class Vehicle:
    """A running simulation and a pymavlink client on its API link (``udpin:127.0.0.1:14540+i``)."""

    def __init__(self, sim: Simulation, conn: Any, instance: int) -> None:
        self.sim = sim
        self.conn = conn
        self.instance = instance
        self.sysid = 1 + instance
        self.last: dict[str, Any] = {}
        self.texts: list[str] = []  # every STATUSTEXT received

    @property
    def counters(self) -> Any:
        return self.sim.endpoint.counters

    def recv(self, timeout: float = 0.05) -> Any:
        msg = self.conn.recv_match(blocking=True, timeout=timeout)
        if msg is not None:
            self.last[msg.get_type()] = msg
            if msg.get_type() == "STATUSTEXT":
                self.texts.append(msg.text)
        return msg

    def wait(
        self, mtype: str | list[str], pred: Callable[[Any], bool] = lambda m: True, timeout: float = TIMEOUT_S
    ) -> Any:
        types = [mtype] if isinstance(mtype, str) else mtype
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self.recv()
            if msg is not None and msg.get_type() in types and pred(msg):
                return msg
        raise AssertionError(f"no {types} matching within {timeout} s; last: {self.last.get(types[0])}")

    def text(self, part: str, timeout: float = TIMEOUT_S) -> str:
        """The first STATUSTEXT (received so far or within ``timeout``) containing ``part``."""
        deadline = time.monotonic() + timeout
        while True:
            found = [t for t in self.texts if part in t]
            if found:
                return found[0]
            if time.monotonic() >= deadline:
                raise AssertionError(f"no STATUSTEXT with {part!r} within {timeout} s: {self.texts}")
            self.recv()

    def drain(self, seconds: float) -> list[Any]:
        """Every message for ``seconds`` of real time (bounded)."""
        out = []
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            msg = self.recv()
            if msg is not None:
                out.append(msg)
        return out

    def command(self, command: int, *params: float, target: int | None = None) -> None:
        p = [*params, *([0.0] * (7 - len(params)))]
        self.conn.mav.command_long_send(self.sysid if target is None else target, 1, command, 0, *p)

    def ack(self, command: int, *params: float) -> int:
        self.command(command, *params)
        return int(self.wait("COMMAND_ACK", lambda m: m.command == command).result)

    def heartbeat(self, pred: Callable[[Any], bool] = lambda m: True, timeout: float = TIMEOUT_S) -> Any:
        return self.wait("HEARTBEAT", lambda m: m.get_srcComponent() == 1 and pred(m), timeout)

    def send_position(
        self, n: int, z: float = -2.0, period_s: float = 0.02, target: int | None = None
    ) -> None:
        for _ in range(n):
            self.conn.mav.set_position_target_local_ned_send(
                0, self.sysid if target is None else target, 1, 1, 0x09F8, 0, 0, z, 0, 0, 0, 0, 0, 0, 0.0, 0
            )
            self.recv(period_s)

    def sim_time(self) -> float:
        """Simulated seconds of the latest telemetry (LOCAL_POSITION_NED's time_boot_ms)."""
        return float(self.wait("LOCAL_POSITION_NED").time_boot_ms) / 1000.0


@contextlib.contextmanager
def vehicle(
    instance: int,
    monkeypatch: pytest.MonkeyPatch,
    *,
    vehicle_kw: dict[str, Any] | None = None,
    physics: bool = False,
    speed: float = SPEED,
    **config: Any,
) -> Iterator[Vehicle]:
    """The simulation on ``instance`` with the kinematic vehicle (or the physics one: ``physics``)."""
    monkeypatch.setenv("MAVLINK20", "1")  # the client speaks MAVLink 2 from its first packet
    instance = free_instance(instance, span=SPAN)
    cfg = SimConfig(instance=instance, status_interval_s=0.0, **config)
    stop = threading.Event()
    ready = threading.Event()
    box: dict[str, Any] = {}

    def on_ready(sim: Simulation) -> None:
        box["sim"] = sim
        ready.set()

    def target() -> None:
        try:
            run(
                cfg,
                clock_or_speed=speed,
                stop_event=stop,
                vehicle=None if physics else KinematicVehicle(**(vehicle_kw or {})),
                on_ready=on_ready,
            )
        except BaseException as exc:  # surfaced by the test below
            box["error"] = exc
            ready.set()

    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{14540 + instance}", source_system=255, source_component=190, dialect="common"
    )
    thread = threading.Thread(target=target, name=f"sim-{instance}", daemon=True)
    thread.start()
    try:
        assert ready.wait(TIMEOUT_S), "simulation did not start"
        assert "error" not in box, box.get("error")
        v = Vehicle(box["sim"], conn, instance)
        v.heartbeat()  # the link is up; the client now replies to the vehicle's address
        yield v
    finally:
        stop.set()
        thread.join(TIMEOUT_S)
        conn.close()
    assert not thread.is_alive(), "simulation did not stop"
    assert "error" not in box, box.get("error")
    assert box["sim"].endpoint.counters.rx_errors == 0


def test_discovery_heartbeat_from_compid_1_with_px4_modes(monkeypatch: pytest.MonkeyPatch) -> None:
    with vehicle(7, monkeypatch) as v:
        hb = v.heartbeat()
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (v.sysid, 1)
        assert hb.type == mavlink2.MAV_TYPE_QUADROTOR
        assert hb.autopilot == mavlink2.MAV_AUTOPILOT_PX4
        assert hb.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode == HOLD
        assert (hb.custom_mode >> 16 & 0xFF, hb.custom_mode >> 24 & 0xFF) == (4, 3)
        assert hb.system_status == mavlink2.MAV_STATE_STANDBY
        # what MAVSDK asks for on connect
        assert v.ack(mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == 0
        av = v.wait("AUTOPILOT_VERSION")
        for bit in (
            "MAVLINK2",
            "PARAM_FLOAT",
            "SET_ATTITUDE_TARGET",
            "SET_POSITION_TARGET_LOCAL_NED",
            "COMMAND_INT",
        ):
            assert av.capabilities & getattr(mavlink2, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
        assert v.ack(mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == 0
        v.wait("AUTOPILOT_VERSION")
        assert v.ack(mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAVLINK_MSG_ID_HOME_POSITION) == 0
        home = v.wait("HOME_POSITION")
        assert (home.latitude, home.longitude, home.altitude) == (473977420, 85455940, 488000)
        assert v.ack(31010) == mavlink2.MAV_RESULT_UNSUPPORTED
        # SET_MESSAGE_INTERVAL: EXTENDED_SYS_STATE at 10 Hz of simulated time
        assert (
            v.ack(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 100_000)
            == 0
        )
        stamps = []
        for _ in range(200):
            m = v.wait(["EXTENDED_SYS_STATE", "LOCAL_POSITION_NED"])
            if m.get_type() == "LOCAL_POSITION_NED":
                stamps.append((m.time_boot_ms, m.get_type()))
            else:
                stamps.append((v.last.get("LOCAL_POSITION_NED").time_boot_ms, "X"))
            if sum(1 for s in stamps if s[1] == "X") >= 11:
                break
        xs = [t for t, k in stamps if k == "X"]
        span_s = (xs[-1] - xs[1]) / 1000.0
        assert span_s / (len(xs) - 2) == pytest.approx(0.1, abs=0.04)
        # telemetry clients rely on
        v.wait(
            "SYS_STATUS", lambda m: m.onboard_control_sensors_health & mavlink2.MAV_SYS_STATUS_PREARM_CHECK
        )
        gp = v.wait("GLOBAL_POSITION_INT")
        assert (gp.lat, gp.lon, gp.alt, gp.relative_alt) == (473977420, 85455940, 488000, 0)
        for name in ("ATTITUDE", "ATTITUDE_QUATERNION", "BATTERY_STATUS"):
            v.wait(name)
        v.conn.mav.mission_request_list_send(v.sysid, 1)
        assert v.wait("MISSION_COUNT").count == 0
        # the GCS link (QGroundControl, MAVProxy) sends from 18570 + i to 14550 + i
        gcs = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{14550 + v.instance}", source_system=255, dialect="common"
        )
        try:
            hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=TIMEOUT_S)
            assert hb is not None
            assert (hb.get_srcSystem(), hb.get_srcComponent(), hb.custom_mode) == (v.sysid, 1, HOLD)
            gcs.mav.command_long_send(v.sysid, 1, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
            ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=TIMEOUT_S)
            assert ack is not None
            assert ack.result == 0
        finally:
            gcs.close()


def test_telemetry_rates_follow_simulated_time(monkeypatch: pytest.MonkeyPatch) -> None:
    with vehicle(8, monkeypatch) as v:
        msgs = v.drain(1.0)
        t = [m.time_boot_ms for m in msgs if m.get_type() == "ATTITUDE"]
        span = (t[-1] - t[0]) / 1000.0
        counts = {
            k: sum(1 for m in msgs if m.get_type() == k)
            for k in ("ATTITUDE", "LOCAL_POSITION_NED", "HEARTBEAT")
        }
        assert span > 2.0
        assert counts["ATTITUDE"] / span == pytest.approx(50, rel=0.15)
        assert counts["LOCAL_POSITION_NED"] / span == pytest.approx(30, rel=0.15)
        assert counts["HEARTBEAT"] / span == pytest.approx(1, abs=0.5)


def test_arm_and_disarm_are_acknowledged_and_shown_in_the_heartbeat(monkeypatch: pytest.MonkeyPatch) -> None:
    with vehicle(9, monkeypatch) as v:
        assert v.ack(400, 1) == mavlink2.MAV_RESULT_ACCEPTED
        hb = v.heartbeat(lambda m: m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb.system_status == mavlink2.MAV_STATE_ACTIVE
        assert v.ack(400, 0) == mavlink2.MAV_RESULT_ACCEPTED
        v.heartbeat(lambda m: not m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)


def test_arming_rejected_while_not_armable(monkeypatch: pytest.MonkeyPatch) -> None:
    with vehicle(10, monkeypatch, vehicle_kw={"pos_valid_after_s": 1e9}) as v:
        v.wait(
            "SYS_STATUS",
            lambda m: not m.onboard_control_sensors_health & mavlink2.MAV_SYS_STATUS_PREARM_CHECK,
        )
        assert v.ack(400, 1) == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
        v.text("Arming denied")
        assert v.last["STATUSTEXT"].severity == mavlink2.MAV_SEVERITY_CRITICAL
        v.heartbeat(lambda m: not m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        assert v.ack(400, 1, 21196) == mavlink2.MAV_RESULT_ACCEPTED  # forced
        v.heartbeat(lambda m: m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)


def _takeoff(v: Vehicle) -> None:
    assert v.ack(400, 1) == 0
    assert v.ack(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == 0
    v.wait("LOCAL_POSITION_NED", lambda m: abs(m.z + 2.5) < 0.1)
    v.heartbeat(lambda m: m.custom_mode == HOLD)


def test_offboard_rejected_without_stream_accepted_with_one_and_fails_safe_when_it_stops(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    with vehicle(11, monkeypatch) as v:
        _takeoff(v)
        assert v.ack(176, 1, 6, 0) == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
        v.text("Offboard rejected")
        v.send_position(10)
        assert v.ack(176, 1, 6, 0) == mavlink2.MAV_RESULT_ACCEPTED
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline:  # confirm by the next HEARTBEAT, streaming meanwhile
            v.send_position(1)
            hb = v.last.get("HEARTBEAT")
            if hb is not None and hb.custom_mode == OFFBOARD:
                break
        assert v.last["HEARTBEAT"].custom_mode == OFFBOARD
        v.send_position(20, z=-3.0)
        last_setpoint_t = v.sim.autopilot._last_setpoint_t
        assert last_setpoint_t is not None
        hb = v.heartbeat(lambda m: m.custom_mode != OFFBOARD)
        left_t = v.sim_time()
        assert hb.custom_mode == HOLD  # COM_OBL_RC_ACT 0: hold (no RC)
        assert hb.system_status == mavlink2.MAV_STATE_CRITICAL
        # left OFFBOARD COM_OF_LOSS_T after the last setpoint (+ heartbeat period + telemetry latency)
        assert 1.0 <= left_t - last_setpoint_t <= 1.0 + 1.0 + 0.2
        assert "Failsafe: offboard lost, hold" in v.texts


def test_takeoff_then_land_disarms_on_touchdown(monkeypatch: pytest.MonkeyPatch) -> None:
    with vehicle(12, monkeypatch) as v:
        _takeoff(v)
        v.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == mavlink2.MAV_LANDED_STATE_IN_AIR)
        assert v.ack(21) == 0
        v.heartbeat(lambda m: m.custom_mode == 0x06040000)
        v.wait("LOCAL_POSITION_NED", lambda m: m.z > -0.01)
        v.heartbeat(lambda m: not m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        v.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND)
        v.text("Disarmed")


def _physics_takeoff_to_hold(v: Any) -> None:
    """Ready, arm, NAV_TAKEOFF, and wait for the physics vehicle to hold at its take-off height."""
    v.wait("SYS_STATUS", lambda m: m.onboard_control_sensors_health & mavlink2.MAV_SYS_STATUS_PREARM_CHECK)
    assert v.ack(400, 1) == 0
    assert v.ack(22, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == 0
    v.text("Takeoff complete", timeout=3 * TIMEOUT_S)
    v.heartbeat(lambda m: m.custom_mode == HOLD)


def test_physics_vehicle_takes_off_holds_and_lands(monkeypatch: pytest.MonkeyPatch) -> None:
    """The same commands with the real physics, controller and estimator (tolerances are the endpoint's,
    not a measure of control quality)."""
    pytest.importorskip("sim.vehicle")
    with vehicle(18, monkeypatch, physics=True, speed=4.0) as v:
        assert v.sim.vehicle_desc.startswith("SimVehicle")
        _physics_takeoff_to_hold(v)
        zs = [m.z for m in v.drain(0.5) if m.get_type() == "LOCAL_POSITION_NED"]
        assert zs
        assert all(-3.0 < z < -2.0 for z in zs), zs  # holding about MIS_TAKEOFF_ALT = 2.5 m
        assert v.ack(21) == 0
        v.heartbeat(lambda m: not m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED, timeout=3 * TIMEOUT_S)
        assert v.sim.vehicle.truth.landed
        assert "Disarmed (landed)" in v.texts


def test_the_vehicle_streams_its_own_attitude_and_thrust_setpoint_while_it_holds(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """As PX4 does: in HOLD, ATTITUDE_TARGET is the controller's own setpoint, its thrust normalised by the
    true full thrust — the default vehicle's hover is m·g / (4·b·Ω_max²) = 4.591 / 11.92 = 0.385."""
    pytest.importorskip("sim.vehicle")
    with vehicle(17, monkeypatch, physics=True, speed=4.0) as v:
        _physics_takeoff_to_hold(v)
        v.drain(1.0)  # settled in the hold
        targets = [m for m in v.drain(1.0) if m.get_type() == "ATTITUDE_TARGET"]
        assert len(targets) >= 3  # 10 Hz of simulated time
        hover = 0.468 * 9.81 / (4 * 2.98e-6 * 1000.0**2)
        for m in targets:
            assert m.thrust == pytest.approx(hover, rel=0.05)
            assert m.q[0] > 0.999  # level (no wind): w of the quaternion
        assert v.ack(21) == 0


def test_params_list_read_and_set_with_int32_bytewise(monkeypatch: pytest.MonkeyPatch) -> None:
    with vehicle(13, monkeypatch) as v:
        v.conn.mav.param_request_list_send(v.sysid, 1)
        first = v.wait("PARAM_VALUE")
        seen = {first.param_id: first}
        while len(seen) < first.param_count:
            m = v.wait("PARAM_VALUE")
            seen[m.param_id] = m
        for name in (
            "MPC_THR_HOVER",
            "SIM_MASS_KG",
            "SIM_THRUST_MAX_N",
            "COM_OF_LOSS_T",
            "COM_OBL_RC_ACT",
            "MIS_TAKEOFF_ALT",
        ):
            assert name in seen, name
        assert any(n.startswith("CTL_") for n in seen)
        assert sorted(m.param_index for m in seen.values()) == list(range(first.param_count))
        act = seen["COM_OBL_RC_ACT"]
        assert act.param_type == mavlink2.MAV_PARAM_TYPE_INT32
        assert struct.unpack("<i", struct.pack("<f", act.param_value))[0] == 0
        assert seen["COM_OF_LOSS_T"].param_value == pytest.approx(1.0)
        # set an INT32 the PX4 way: the int's bytes in the float
        four = struct.unpack("<f", struct.pack("<i", 4))[0]
        v.conn.mav.param_set_send(v.sysid, 1, b"COM_OBL_RC_ACT", four, mavlink2.MAV_PARAM_TYPE_INT32)
        echo = v.wait("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")
        assert struct.unpack("<i", struct.pack("<f", echo.param_value))[0] == 4
        assert v.sim.autopilot.p("COM_OBL_RC_ACT") == 4
        v.conn.mav.param_set_send(v.sysid, 1, b"MIS_TAKEOFF_ALT", 4.5, mavlink2.MAV_PARAM_TYPE_REAL32)
        assert v.wait("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 4.5
        v.conn.mav.param_request_read_send(v.sysid, 1, b"MIS_TAKEOFF_ALT", -1)
        assert v.wait("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 4.5
        v.conn.mav.param_request_read_send(v.sysid, 1, b"", seen["COM_OBL_RC_ACT"].param_index)
        again = v.wait("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")
        assert struct.unpack("<i", struct.pack("<f", again.param_value))[0] == 4


def test_signing_accepts_signed_rejects_unsigned_forged_and_replayed(monkeypatch: pytest.MonkeyPatch) -> None:
    with vehicle(14, monkeypatch, signing_key=KEY, require_signing=True) as v:
        hb = v.heartbeat()
        assert hb._header.incompat_flags & mh.IFLAG_SIGNED  # the vehicle signs what it sends
        # unsigned: no answer, counted
        v.command(400, 1)
        v.heartbeat()
        v.heartbeat()
        assert v.counters.rx_unsigned_rejected >= 1
        assert not v.sim.autopilot.armed
        # signed with the right key: accepted (and the client verifies the vehicle's signatures)
        v.conn.setup_signing(KEY, sign_outgoing=True, link_id=3)
        assert v.ack(400, 1) == mavlink2.MAV_RESULT_ACCEPTED
        assert v.last["COMMAND_ACK"]._signed
        # a replay of a signed frame is dropped
        frame = v.conn.mav.command_long_encode(v.sysid, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(v.conn.mav)
        v.conn.write(frame)
        assert v.wait("COMMAND_ACK").result == 0
        before = v.counters.rx_replay
        v.conn.write(frame)
        v.heartbeat()
        v.heartbeat()
        assert v.counters.rx_replay == before + 1
        # wrong key: dropped as a bad signature
        v.conn.setup_signing(bytes(32), sign_outgoing=True, link_id=4)
        v.conn.mav.signing.allow_unsigned_callback = lambda mav, msg_id: True
        v.command(400, 1)
        v.heartbeat()
        v.heartbeat()
        assert v.counters.rx_bad_signature >= 1
        assert not v.sim.autopilot.armed


def test_garbage_datagrams_are_survived_and_counted(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(7)
    with vehicle(15, monkeypatch) as v:
        good = v.conn.mav.command_long_encode(v.sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(v.conn.mav)
        bad_crc = bytearray(good)
        bad_crc[-1] ^= 0x5A
        unknown = bytearray(good)
        unknown[7:10] = (0x33, 0x33, 0x03)  # a message id no dialect has
        kinds = [bytes(bad_crc), good[:9], good[: len(good) // 2], bytes(unknown), b"\xfd", b"\xfe\xff"]
        port = 14580 + v.instance
        sent = 0
        deadline = time.monotonic() + 3 * TIMEOUT_S
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for batch in range(100):
                for i in range(100):
                    k = batch * 100 + i
                    if k % 4 == 0:
                        data = kinds[k // 4 % len(kinds)]
                    else:
                        data = rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes()
                    s.sendto(data, ("127.0.0.1", port))
                    sent += 1
                # let the vehicle read the batch before the next (the kernel drops what overflows its buffer)
                while v.counters.rx_datagrams < sent and time.monotonic() < deadline:
                    v.recv(0.002)
        c = v.counters
        assert c.rx_datagrams >= sent
        assert c.rx_malformed + c.rx_unknown >= 5000
        assert c.rx_unknown >= 1
        assert not v.sim.autopilot.armed
        assert v.ack(400, 1) == 0  # still answering
        v.heartbeat(lambda m: m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)


def test_messages_for_another_system_are_ignored(monkeypatch: pytest.MonkeyPatch) -> None:
    with vehicle(16, monkeypatch) as v:
        v.command(400, 1, target=99)
        v.send_position(10, target=99)
        v.heartbeat()
        v.heartbeat()
        assert "COMMAND_ACK" not in v.last
        assert v.counters.rx_other_target >= 11
        assert not v.sim.autopilot.armed
        # those setpoints did not count: OFFBOARD still has no stream
        assert v.ack(176, 1, 6, 0) == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
        assert v.ack(400, 1) == 0  # broadcast-free, addressed to us: fine
        v.command(400, 0, target=0)  # target_system 0 = broadcast
        assert v.wait("COMMAND_ACK").result == 0


def test_cli_runs_for_a_duration_and_exits(tmp_path: Path) -> None:
    import subprocess
    import sys

    key = tmp_path / "key"
    key.write_text(KEY.hex() + "\n")
    repo = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(repo)}
    instance = free_instance(17, span=SPAN)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sim",
            "--instance",
            str(instance),
            "--speed",
            "max",
            "--duration",
            "2",
            "--signing-key",
            str(key),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        cwd=repo,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert f"sim#{instance}" in proc.stderr
    assert "t=    2.00s" in proc.stderr
    bad = subprocess.run(
        [sys.executable, "-m", "sim", "--require-signing"],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        cwd=repo,
        check=False,
    )
    assert bad.returncode == 2


def test_cli_stops_cleanly_on_sigterm(monkeypatch: pytest.MonkeyPatch) -> None:
    import signal
    import subprocess
    import sys

    monkeypatch.setenv("MAVLINK20", "1")
    repo = Path(__file__).resolve().parents[2]
    instance = free_instance(19, span=SPAN)
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{14540 + instance}", source_system=255, dialect="common"
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim", "--instance", str(instance), "--speed", "2", "--quiet"],
        cwd=repo,
        env={**os.environ, "PYTHONPATH": str(repo)},
        stderr=subprocess.PIPE,
    )
    try:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=30)
        assert hb is not None
        assert hb.get_srcSystem() == 1 + instance
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        if proc.stderr is not None:
            proc.stderr.close()
        conn.close()


def test_run_with_injected_clocks_and_recording_hooks() -> None:
    from gcs.clock import ManualClock, ScaledClock

    instance = free_instance(22, span=SPAN)
    frames: dict[str, int] = {"rx": 0, "tx": 0}
    truths: list[float] = []

    def on_mavlink(direction: str, link: str, frame: bytes) -> None:
        assert link in ("api", "gcs")
        assert frame[0] == mh.MAGIC_V2
        frames[direction] += 1

    # a manual clock: the loop advances it step by step (lockstep), exactly duration / dt steps
    sim = run(
        SimConfig(instance=instance, duration_s=0.5, status_interval_s=0.0),
        clock_or_speed=ManualClock(),
        vehicle=KinematicVehicle(),
        on_mavlink=on_mavlink,
        on_truth=lambda truth: truths.append(truth.t_s),
    )
    assert sim.steps == 500
    assert sim.t_s == pytest.approx(0.5)
    assert frames["tx"] > 0
    assert len(truths) == pytest.approx(25, abs=1)  # 50 Hz of simulated time
    assert all(b > a for a, b in itertools.pairwise(truths))
    # gcs's scaled clock: simulated time at 20x real time
    t0 = time.monotonic()
    sim = run(
        SimConfig(instance=instance, duration_s=2.0, status_interval_s=0.0),
        clock_or_speed=ScaledClock(20.0),
        vehicle=KinematicVehicle(),
    )
    assert sim.t_s == pytest.approx(2.0)
    assert time.monotonic() - t0 >= 0.09  # paced, not flat out
