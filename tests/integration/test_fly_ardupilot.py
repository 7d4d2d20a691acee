"""`gcs fly` against an ArduCopter-speaking peer: GUIDED, position targets, takeoff altitude in param 7, LAND.

The real ArduCopter SITL is flown in test_fly_sitl.py; this scripted peer checks what gcs puts on the wire
in the cases a SITL cannot show cheaply (a vehicle without parameters, exact message counts). It speaks
ArduCopter's side of the protocol over a real UDP socket — its heartbeat (autopilot 3, mode numbers in
custom_mode), DO_SET_MODE with the mode in param 2, arming only in GUIDED/LOITER, NAV_TAKEOFF only in
GUIDED, armed, with a positive param 7 — and a point mass that follows the position targets. It records
everything it is sent, so the tests check what gcs did on the wire.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from rig.ports import free_port

REPO = Path(__file__).resolve().parents[2]
GUIDED, LOITER, LAND, STABILIZE = 4, 5, 9, 0


class ArduCopterPeer(threading.Thread):
    def __init__(self, gcs_port: int, *, max_s: float = 120.0) -> None:
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.005)
        self.gcs = ("127.0.0.1", gcs_port)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.stop_event = threading.Event()
        self.max_s = max_s
        self.mode, self.armed = STABILIZE, False
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self.target: np.ndarray | None = None
        self.target_vel = np.zeros(3)
        self.takeoff_alt: float | None = None
        self.received: dict[str, int] = {}
        self.modes_requested: list[int] = []
        self.commands: list[tuple[int, list[float], int]] = []  # (command, params, result)
        self.ever_armed = False
        int8, real = mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_REAL32
        self.params: dict[str, tuple[float, int]] = {  # ArduCopter's defaults (AC_Fence), fence off
            "FENCE_ENABLE": (0, int8), "FENCE_TYPE": (7, int8), "FENCE_ACTION": (1, int8),
            "FENCE_RADIUS": (300.0, real), "FENCE_ALT_MAX": (100.0, real),
        }  # fmt: skip
        self.param_history: list[tuple[str, float, bool]] = []  # (name, value set, armed at the time)

    def send(self, msg: object) -> None:
        self.sock.sendto(msg.pack(self.mav), self.gcs)  # type: ignore[attr-defined]

    def ack(self, command: int, result: int) -> None:
        self.send(mavlink.MAVLink_command_ack_message(command, result))

    def on_command(self, m: object) -> None:
        cmd = int(m.command)  # type: ignore[attr-defined]
        p = [float(getattr(m, f"param{i}")) for i in range(1, 8)]
        ok, failed, unsupported = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_FAILED, 3
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            self.modes_requested.append(int(p[1]))
            result = ok if int(p[1]) in (GUIDED, LOITER, LAND, STABILIZE) else failed
            if result == ok:
                self.mode = int(p[1])
        elif cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1:
                result = ok if self.mode in (GUIDED, LOITER) and self.pos[2] > -0.05 else failed
                self.armed = self.armed or result == ok
                self.ever_armed = self.ever_armed or self.armed
            else:
                self.armed, result = False, ok
        elif cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            good = self.mode == GUIDED and self.armed and p[6] > 0
            result = ok if good else failed
            if good:
                self.takeoff_alt = p[6]
                self.target = np.array([self.pos[0], self.pos[1], -p[6]])
        else:
            result = unsupported
        self.commands.append((cmd, p, result))
        self.ack(cmd, result)

    def on_message(self, m: object) -> None:
        kind = m.get_type()  # type: ignore[attr-defined]
        self.received[kind] = self.received.get(kind, 0) + 1
        if kind == "COMMAND_LONG" and m.target_system == 1:  # type: ignore[attr-defined]
            self.on_command(m)
        elif kind == "PARAM_REQUEST_READ" and m.target_system == 1:  # type: ignore[attr-defined]
            self.send_param(m.param_id)  # type: ignore[attr-defined]
        elif kind == "PARAM_SET" and m.target_system == 1:  # type: ignore[attr-defined]
            name = m.param_id  # type: ignore[attr-defined]
            if name in self.params:
                _, ptype = self.params[name]
                value = float(m.param_value)  # type: ignore[attr-defined]
                self.params[name] = (round(value) if ptype == mavlink.MAV_PARAM_TYPE_INT8 else value, ptype)
                self.param_history.append((name, self.params[name][0], self.armed))
                self.send_param(name)
        elif kind == "SET_POSITION_TARGET_LOCAL_NED" and self.mode == GUIDED and self.armed:
            self.target = np.array([m.x, m.y, m.z])  # type: ignore[attr-defined]
            self.target_vel = np.array([m.vx, m.vy, m.vz])  # type: ignore[attr-defined]

    def send_param(self, name: str) -> None:
        """PARAM_VALUE as ArduPilot sends it: integers cast to float (not byte-wise like PX4)."""
        if name in self.params:
            value, ptype = self.params[name]
            self.send(mavlink.MAVLink_param_value_message(name.encode(), float(value), ptype,
                                                          len(self.params), 0))  # fmt: skip

    def step(self, dt: float) -> None:
        if not self.armed:
            self.vel[:] = 0
            return
        if self.mode == LAND:
            self.vel = np.array([0.0, 0.0, 0.7])
        elif self.mode == GUIDED and self.target is not None:
            self.vel = self.target_vel + (self.target - self.pos) / 0.1  # first-order follower, 0.1 s
            if self.takeoff_alt is not None and not self.target_vel.any():
                self.vel = np.clip(self.vel, -1.5, 1.5)
        else:
            self.vel[:] = 0
        self.pos = self.pos + self.vel * dt
        if self.pos[2] >= 0:
            self.pos[2] = 0.0
            if self.mode == LAND:
                self.armed = False

    def run(self) -> None:
        t0 = time.monotonic()
        last, next_hb, next_pos = t0, t0, t0
        while not self.stop_event.is_set() and time.monotonic() - t0 < self.max_s:
            try:
                data, _ = self.sock.recvfrom(4096)
                for m in self.mav.parse_buffer(data) or []:
                    self.on_message(m)
            except (TimeoutError, mavlink.MAVError):
                pass
            now = time.monotonic()
            self.step(now - last)
            last = now
            boot_ms = int((now - t0) * 1000)
            if now >= next_hb:
                next_hb = now + 0.5
                base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                    mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
                )
                self.send(mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode,
                    mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY, 3,
                ))  # fmt: skip
            if now >= next_pos:
                next_pos = now + 1 / 30
                self.send(mavlink.MAVLink_local_position_ned_message(boot_ms, *self.pos, *self.vel))
        self.sock.close()


def _mission(tmp_path: Path) -> Path:
    path = tmp_path / "short.yaml"
    path.write_text(
        "name: short\nplanner: {method: min_snap}\nfence: {cylinder: {radius: 10, z: [0, 5]}}\nwaypoints:\n"
        "  - {x: 0, y: 0, z: 2.0, t: 0}\n  - {x: 2, y: 1, z: 2.0, yaw_deg: 45, t: 3}\n"
        "  - {x: 3, y: 3, z: 2.5, t: 6}\n"
    )
    return path


def _fly(tmp_path: Path, *extra: str) -> tuple[subprocess.CompletedProcess[str], ArduCopterPeer]:
    port = free_port()
    peer = ArduCopterPeer(port)
    peer.start()
    try:
        res = subprocess.run(
            [sys.executable, "-m", "gcs.cli.main", "fly", str(_mission(tmp_path)), "--connect",
             f"udpin:127.0.0.1:{port}", "--log", str(tmp_path / "ap.mcap"), "--json", *extra],
            capture_output=True, text=True, timeout=120, cwd=REPO, check=False,
        )  # fmt: skip
    finally:
        peer.stop_event.set()
        peer.join(timeout=5)
    return res, peer


def test_ardupilot_flies_in_guided_with_position_targets(tmp_path: Path) -> None:
    res, peer = _fly(tmp_path, "--mode", "position")
    assert res.returncode == 0, res.stderr + res.stdout
    summary = json.loads(res.stdout)
    assert summary["result"] == "completed"
    assert summary["autopilot"] == "ArduPilot"
    assert summary["modes"].index("GUIDED") < summary["modes"].index("LAND")
    # GUIDED first (ArduCopter arms and takes off in it), then LAND at the end, then back to the mode it
    # was in before the flight; never PX4's OFFBOARD
    assert peer.modes_requested[0] == GUIDED
    assert peer.modes_requested[-2:] == [LAND, STABILIZE]
    takeoffs = [p for c, p, r in peer.commands if c == mavlink.MAV_CMD_NAV_TAKEOFF and r == 0]
    assert len(takeoffs) == 1
    assert abs(takeoffs[0][6] - 2.0) < 0.05
    assert peer.received.get("SET_POSITION_TARGET_LOCAL_NED", 0) > 500  # 6 s + hold at 100 Hz
    assert peer.received.get("SET_ATTITUDE_TARGET", 0) == 0
    assert peer.ever_armed
    assert not peer.armed
    assert summary["max_error_m"] < 0.5  # the point mass lags 0.1 s behind its targets
    # The mission's 10 m / 5 m cylinder was the vehicle's fence while it flew, and only then:
    sets = peer.param_history
    on = [(n, v) for n, v, armed in sets if not armed][:4]
    assert on == [("FENCE_TYPE", 7), ("FENCE_RADIUS", 10.0), ("FENCE_ALT_MAX", 5.0), ("FENCE_ENABLE", 1)], (
        sets
    )
    assert sets[-4:] == [("FENCE_ENABLE", 0, False), ("FENCE_ALT_MAX", 100.0, False),
                         ("FENCE_RADIUS", 300.0, False), ("FENCE_TYPE", 7, False)], sets  # fmt: skip
    assert len(sets) == 8  # nothing changed while armed
    assert summary["vehicle_fence"]["restored"] is True


def test_attitude_mode_without_guid_options_is_refused_on_ardupilot_before_arming(tmp_path: Path) -> None:
    """Attitude targets need GUID_OPTIONS bit 3 (thrust as thrust); a vehicle that does not answer for it is
    not flown in attitude mode (its thrust would be read as a climb rate)."""
    res, peer = _fly(tmp_path, "--mode", "attitude")
    assert res.returncode == 13, res.stderr + res.stdout
    assert "GUID_OPTIONS" in res.stderr
    assert "Traceback" not in res.stderr
    assert not peer.ever_armed
    assert not [c for c, _, _ in peer.commands if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM]
