"""The vehicle's own geofence: a real ``gcs sim`` process, its fence set over MAVLink (PARAM_SET on UDP,
127.0.0.1), and a real ``gcs fly`` whose mission crosses it. The vehicle must fail safe by itself: leave
OFFBOARD for AUTO.LAND, say why in a STATUSTEXT, stop near the fence, land and disarm; ``gcs fly`` sees it
leave OFFBOARD and stops with exit code 12 instead of fighting it.
"""

from __future__ import annotations

import json
import math
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from gcs.exitcode import ExitCode
from gcs.link import px4

REPO = Path(__file__).resolve().parents[2]
API, GCS_LINK = 14540, 14550
FENCE_RADIUS_M = 2.5  # the square mission flies to 4 m east of home first


def _free_instance(start: int) -> int:
    for i in range(start, start + 40):
        try:
            for port in (API + i, GCS_LINK + i, 14580 + i, 18570 + i):
                with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                    s.bind(("127.0.0.1", port))
            return i
        except OSError:
            continue
    raise RuntimeError("no free instance")


class GroundLink:
    """A plain MAVLink peer on the vehicle's GCS link: mode, arming, position, STATUSTEXT, parameters."""

    def __init__(self, instance: int) -> None:
        self.sysid = 1 + instance
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", GCS_LINK + instance))
        self.sock.settimeout(0.05)
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.vehicle: tuple[str, int] | None = None  # where the vehicle's datagrams come from
        self.mode = ""
        self.armed = False
        self.ever_armed = False
        self.modes: list[str] = []
        self.texts: list[str] = []
        self.params: dict[str, float] = {}
        self.param_history: list[tuple[str, float, bool]] = []  # (name, value, armed when it was reported)
        self.max_hor_m = 0.0
        self.hor_m = 0.0
        self.breach_hor_m: float | None = None  # horizontal distance from home when it said "geofence"

    def poll(self) -> None:
        try:
            data, addr = self.sock.recvfrom(65535)
        except TimeoutError:
            return
        self.vehicle = addr
        for msg in self.mav.parse_buffer(data) or []:
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.mode = px4.name(msg.custom_mode)
                self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                self.ever_armed = self.ever_armed or self.armed
                if not self.modes or self.modes[-1] != self.mode:
                    self.modes.append(self.mode)
            elif kind == "STATUSTEXT":
                self.texts.append(msg.text)
                if "geofence" in msg.text and self.breach_hor_m is None:
                    self.breach_hor_m = self.hor_m
            elif kind == "PARAM_VALUE":
                self.params[msg.param_id] = msg.param_value
                self.param_history.append((msg.param_id, msg.param_value, self.armed))
            elif kind == "LOCAL_POSITION_NED":
                self.hor_m = math.hypot(msg.x, msg.y)
                self.max_hor_m = max(self.max_hor_m, self.hor_m)

    def wait(self, cond: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.poll()
            if cond():
                return True
        return False

    def set_param(self, name: str, value: float, timeout_s: float = 10.0) -> bool:
        """PARAM_SET (REAL32), resent every half second until PARAM_VALUE echoes the new value."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.vehicle is not None:
                msg = self.mav.param_set_encode(
                    self.sysid, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32
                )
                self.sock.sendto(msg.pack(self.mav), self.vehicle)
            if self.wait(lambda: self.params.get(name) == value, 0.5):
                return True
        return False

    def close(self) -> None:
        self.sock.close()


def _stop(proc: subprocess.Popen[bytes] | subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()


def test_the_vehicle_fails_safe_when_a_flight_crosses_its_geofence(tmp_path: Path) -> None:
    instance = _free_instance(60)
    ground = GroundLink(instance)
    sim = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli.main", "sim", "--instance", str(instance), "--speed", "1"],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    fly: subprocess.Popen[str] | None = None
    try:
        assert ground.wait(lambda: ground.mode != "", 30), "no heartbeat from the vehicle"
        assert ground.set_param("GF_MAX_HOR_DIST", FENCE_RADIUS_M), ground.params
        fly = subprocess.Popen(
            [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / "square.yaml"), "--connect",
             f"udpin:127.0.0.1:{API + instance}", "--log", str(tmp_path / "fence.mcap"), "--json",
             "--vehicle-fence", "off",  # the mission's own (8 m) fence would replace the one set here
             # The vehicle's heartbeat says it left OFFBOARD up to a second after it did, while the plan
             # runs on: the default 1 m abort would race it (exit 10 or 12 by the heartbeat's phase).
             "--max-error", "5"],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert ground.wait(lambda: ground.mode == "OFFBOARD", 60), ground.modes
        assert ground.wait(lambda: ground.mode == "AUTO.LAND", 30), (ground.modes, ground.texts)
        assert any("geofence" in t for t in ground.texts), ground.texts
        assert ground.wait(lambda: not ground.armed, 30), (ground.modes, ground.texts)
        out, err = fly.communicate(timeout=30)
        assert fly.returncode == ExitCode.LEFT_OFFBOARD, err
        summary = json.loads(out)
        assert summary["result"].startswith("aborted: the vehicle left OFFBOARD (now AUTO.LAND)"), summary
        # ... and the user is told why, in the vehicle's own words
        assert "Failsafe: geofence breach, land" in summary["vehicle_messages"], summary["vehicle_messages"]
    finally:
        if fly is not None:
            _stop(fly)
        _stop(sim)
        ground.close()
    assert ground.modes[ground.modes.index("OFFBOARD") + 1] == "AUTO.LAND"  # straight from OFFBOARD to land
    # It failed safe at the fence (telemetry at 30 Hz lags a few cm), not at the mission's 4 m, and stopped
    # within a braking distance beyond it.
    assert ground.breach_hor_m is not None
    assert FENCE_RADIUS_M - 0.2 <= ground.breach_hor_m < FENCE_RADIUS_M + 0.2, ground.breach_hor_m
    assert ground.max_hor_m < FENCE_RADIUS_M + 1.0, ground.max_hor_m


def test_gcs_fly_sets_the_mission_fence_on_the_vehicle_before_arming_and_restores_it(tmp_path: Path) -> None:
    """The square mission declares an 8 m cylinder with a 4 m ceiling: gcs fly must put it on the vehicle
    (PARAM_SET, read back) before it arms, fly, and after the vehicle disarms put back what was there. The
    vehicle broadcasts every parameter change on all its links, so a second ground link sees each one."""
    instance = _free_instance(100)
    ground = GroundLink(instance)
    sim = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli.main", "sim", "--instance", str(instance), "--speed", "1"],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    fly: subprocess.Popen[str] | None = None
    try:
        assert ground.wait(lambda: ground.mode != "", 30), "no heartbeat from the vehicle"
        assert ground.set_param("GF_MAX_VER_DIST", 50.0), ground.params  # "before": not the default 0
        fly = subprocess.Popen(
            [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / "square.yaml"), "--connect",
             f"udpin:127.0.0.1:{API + instance}", "--log", str(tmp_path / "fenced.mcap"), "--json"],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert ground.wait(lambda: fly.poll() is not None, 120), "gcs fly did not finish"
        out, err = fly.communicate(timeout=30)
        ground.wait(lambda: False, 0.5)  # the last broadcasts
    finally:
        if fly is not None:
            _stop(fly)
        _stop(sim)
        ground.close()
    assert fly.returncode == 0, err
    summary = json.loads(out)
    assert summary["vehicle_fence"]["set"] == {"GF_MAX_HOR_DIST": 8.0, "GF_MAX_VER_DIST": 4.0}, summary
    assert summary["vehicle_fence"]["before"] == {"GF_MAX_HOR_DIST": 0.0, "GF_MAX_VER_DIST": 50.0}
    assert summary["vehicle_fence"]["restored"] is True
    hist = [(name, value, armed) for name, value, armed in ground.param_history if name.startswith("GF_MAX")]
    set_radius = [i for i, h in enumerate(hist) if h[:2] == ("GF_MAX_HOR_DIST", 8.0)]
    set_ceiling = [i for i, h in enumerate(hist) if h[:2] == ("GF_MAX_VER_DIST", 4.0)]
    assert set_radius, hist
    assert set_ceiling, hist
    assert not hist[set_radius[0]][2], hist  # set while still disarmed
    assert not hist[set_ceiling[0]][2], hist
    # ... and put back after it disarmed, the last word on each
    assert hist[-2:] == [("GF_MAX_VER_DIST", 50.0, False), ("GF_MAX_HOR_DIST", 0.0, False)], hist  # reversed
    assert "OFFBOARD" in ground.modes, ground.modes  # between the two, it flew
    assert ground.ever_armed
