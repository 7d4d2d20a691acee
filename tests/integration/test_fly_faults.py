"""Process faults during a flight (gcs fly killed, the vehicle killed): real processes, UDP on loopback."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from gcs.recorder import check, inspect, iter_records, repair
from rig.ports import API_PORT as API
from rig.ports import free_instance
from rig.procs import start_sim, stop
from rig.watch import GroundLink

REPO = Path(__file__).resolve().parents[2]


def _fly(instance: int, speed: float, log: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / "square.yaml"), "--connect",
         f"udpin:127.0.0.1:{API + instance}", "--sim-speed", str(speed), "--log", str(log), "--json"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def test_killing_gcs_fly_makes_the_vehicle_fail_safe_and_land(tmp_path: Path) -> None:
    instance = free_instance(30)
    watcher = GroundLink.bundled(instance)
    sim = start_sim(instance, speed=1.0)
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
        stop(fly, sim)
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
    instance = free_instance(30)
    watcher = GroundLink.bundled(instance)
    sim = start_sim(instance, speed=1.0)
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
        stop(fly, sim)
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
    instance = free_instance(30)
    watcher = GroundLink.bundled(instance)
    log = tmp_path / "ctrl-c.mcap"
    fly = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / "square.yaml"), "--instance",
         str(instance), "--log", str(log), "--json"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        # as from a terminal: a runner started in the background (bash '&') ignores SIGINT, and its
        # children would inherit that (Python then installs no KeyboardInterrupt)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:
        assert watcher.wait(lambda: watcher.mode == "OFFBOARD", 60), watcher.history
        os.killpg(fly.pid, signal.SIGINT)  # the terminal's way: the whole foreground group
        assert watcher.wait(lambda: watcher.mode == "AUTO.LAND", 10), watcher.history
        assert watcher.wait(lambda: fly.poll() is not None, 90), watcher.history  # watching until gcs ends
        out, err = fly.communicate(timeout=10)
    finally:
        stop(fly)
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
