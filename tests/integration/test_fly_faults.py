"""Process faults during a flight (gcs fly killed, the vehicle killed): real processes, UDP on loopback."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from gcs.link import px4
from gcs.recorder import check, inspect, iter_records, repair

REPO = Path(__file__).resolve().parents[2]
API, GCS_LINK = 14540, 14550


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


class Watcher:
    """A plain MAVLink listener on the vehicle's GCS link: what mode is it in, is it armed."""

    def __init__(self, instance: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", GCS_LINK + instance))
        self.sock.settimeout(0.1)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.mode = ""
        self.armed = False
        self.history: list[str] = []

    def poll(self) -> None:
        try:
            data, _ = self.sock.recvfrom(65535)
        except TimeoutError:
            return
        for msg in self.parser.parse_buffer(data) or []:
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.mode = px4.name(msg.custom_mode)
                self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                if not self.history or self.history[-1] != self.mode:
                    self.history.append(self.mode)

    def wait(self, cond: object, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.poll()
            if cond():  # type: ignore[operator]
                return True
        return False

    def close(self) -> None:
        self.sock.close()


def _start_sim(instance: int, speed: float, log: Path | None = None) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, "-m", "gcs.cli.main", "sim", "--instance", str(instance), "--speed", str(speed)]
    if log is not None:
        cmd += ["--record", str(log)]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _fly(instance: int, speed: float, log: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / "square.yaml"), "--connect",
         f"udpin:127.0.0.1:{API + instance}", "--sim-speed", str(speed), "--log", str(log), "--json"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _stop(*procs: subprocess.Popen[object]) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)
        for stream in (p.stdout, p.stderr):
            if stream is not None:
                stream.close()


def test_killing_gcs_fly_makes_the_vehicle_fail_safe_and_land(tmp_path: Path) -> None:
    instance = _free_instance(30)
    watcher = Watcher(instance)
    sim = _start_sim(instance, 1.0)
    log = tmp_path / "killed.mcap"
    fly = _fly(instance, 1.0, log)
    try:
        assert watcher.wait(lambda: watcher.mode == "OFFBOARD", 60), watcher.history
        # Fly until the log holds flushed setpoints (its writer flushes every second): something to recover.
        deadline = time.monotonic() + 30
        while sum(r.topic == "/setpoint" for r in iter_records(log)) < 50:
            assert time.monotonic() < deadline, "no setpoints reached the log"
            watcher.poll()
        fly.send_signal(signal.SIGKILL)
        killed_wall_ns = time.time_ns()  # the flight's clock at speed 1 is wall time (epoch-anchored)
        fly.wait(timeout=10)
        killed_at = time.monotonic()
        # COM_OF_LOSS_T = 1 s: the vehicle leaves OFFBOARD by itself, then holds and lands, then disarms.
        assert watcher.wait(lambda: watcher.mode != "OFFBOARD", 5), watcher.history
        left_after = time.monotonic() - killed_at
        assert left_after < 1.0 + 1.0  # the stream timeout plus a heartbeat period
        assert watcher.wait(lambda: not watcher.armed, 90), watcher.history
        assert "AUTO.LAND" in watcher.history
    finally:
        _stop(fly, sim)
        watcher.close()
    assert not inspect(log).finished
    fixed = tmp_path / "fixed.mcap"
    result = repair(log, fixed)
    assert result.messages > 100
    assert check(fixed).ok
    assert any(r.topic == "/setpoint" for r in iter_records(fixed))
    # What the kill cost: the last second or so (the writer flushes a chunk every second).
    last_ns = max(r.log_time_ns for r in iter_records(fixed))
    lost_s = (killed_wall_ns - last_ns) / 1e9
    assert -0.1 < lost_s < 1.5, lost_s


def test_killing_the_vehicle_ends_gcs_fly_with_the_link_lost_code(tmp_path: Path) -> None:
    instance = _free_instance(30)
    watcher = Watcher(instance)
    sim = _start_sim(instance, 1.0)
    log = tmp_path / "lost.mcap"
    fly = _fly(instance, 1.0, log)
    try:
        assert watcher.wait(lambda: watcher.mode == "OFFBOARD", 60), watcher.history
        sim.send_signal(signal.SIGKILL)
        sim.wait(timeout=10)
        killed_at = time.monotonic()
        out, err = fly.communicate(timeout=30)
        noticed_after = time.monotonic() - killed_at
    finally:
        _stop(fly, sim)
        watcher.close()
    assert fly.returncode == 11, err
    assert noticed_after < 3.0 + 2.0  # heartbeat timeout plus process exit
    summary = json.loads(out)
    assert "heartbeat lost" in summary["result"]
    assert inspect(log).finished
    assert check(log).ok


def test_ctrl_c_lands_the_bundled_vehicle_before_stopping_it(tmp_path: Path) -> None:
    """A terminal's Ctrl-C reaches gcs fly's whole process group: the bundled vehicle it started must not die
    with it in mid-air (it did: its log ended armed, in OFFBOARD, 2 m up). gcs holds, lands, then stops it."""
    instance = _free_instance(30)
    watcher = Watcher(instance)
    log = tmp_path / "ctrl-c.mcap"
    fly = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / "square.yaml"), "--instance",
         str(instance), "--log", str(log), "--json"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        assert watcher.wait(lambda: watcher.mode == "OFFBOARD", 60), watcher.history
        os.killpg(fly.pid, signal.SIGINT)  # the terminal's way: the whole foreground group
        assert watcher.wait(lambda: watcher.mode == "AUTO.LAND", 10), watcher.history
        assert watcher.wait(lambda: fly.poll() is not None, 90), watcher.history  # watching until gcs ends
        out, err = fly.communicate(timeout=10)
    finally:
        _stop(fly)
        watcher.close()
    assert fly.returncode == 130, err
    summary = json.loads(out)
    assert summary["result"].startswith("aborted: interrupted"), summary
    # The vehicle's own log: it ends disarmed, on the ground — it landed before gcs stopped it.
    assert not watcher.armed, watcher.history  # its last heartbeat before gcs stopped it: disarmed
    truth = [r for r in iter_records(log.with_name("ctrl-c-vehicle.mcap")) if r.topic == "/sim/truth"]
    assert truth, "the vehicle recorded no truth"
    last = truth[-1].decoded()
    assert last["pos_m"][2] > -0.1, last  # NED: on the ground
