"""`gcs fly` against the bundled vehicle: real subprocesses, real UDP on loopback, real logs read back."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.recorder import check, inspect
from tests.mcap_independent import assert_counts_match
from tests.scene_checks import assert_flight_scene

REPO = Path(__file__).resolve().parents[2]


def gcs(*args: str | Path, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO, check=False)  # fmt: skip


# In lockstep (the bundled vehicle's default) the flight is the same at any speed (tests/integration/
# test_lockstep.py): these fly as fast as the machine goes.
@pytest.mark.parametrize(("mode", "instance", "speed"), [("attitude", 21, "max"), ("position", 22, "max")])
def test_fly_the_square_with_the_bundled_vehicle(
    tmp_path: Path, mode: str, instance: int, speed: str
) -> None:
    log = tmp_path / "flight.mcap"
    res = gcs("fly", REPO / "missions" / "square.yaml", "--mode", mode, "--sim-speed", speed, "--instance",
              str(instance), "--log", log, "--json")  # fmt: skip
    assert res.returncode == 0, res.stderr + res.stdout
    summary = json.loads(res.stdout)
    assert summary["result"] == "completed"
    modes = summary["modes"]
    assert modes.index("AUTO.TAKEOFF") < modes.index("OFFBOARD") < modes.index("AUTO.LAND")
    # The bounds (peak speed 2.4 m/s here, sensor noise on). Measured on this machine at speeds
    # 1–3: attitude RMS 0.9–1.0 cm, max 1.7–4.4 cm; position RMS 2.2 cm, max 4.1–5.3 cm.
    assert summary["rms_error_m"] <= 0.05, summary
    assert summary["max_error_m"] <= 0.15, summary
    assert summary["setpoints"] > 1000
    for path in (log, log.with_name("flight-vehicle.mcap")):
        info = inspect(path)
        assert info.finished
        assert check(path).ok
        assert sum(assert_counts_match(path).values()) == info.messages  # the mcap package reads the same
    topics = {c.topic for c in inspect(log).channels}
    assert {
        "/setpoint",
        "/telemetry",
        "/tracking_error",
        "/mavlink/in",
        "/mavlink/out",
        "/plan/trajectory",
    } <= topics
    # both logs together are one Foxglove scene: frame tree, model, paths, GPS track, every phase's events
    assert_flight_scene(log, log.with_name("flight-vehicle.mcap"), summary, mode)
    # through a pipe gcs fly said each phase as a line with its duration, in order, from the first one
    said = [line.split()[0] for line in res.stderr.splitlines() if " s" in line and not line.startswith("t=")]
    want = ["plan", "start", "connect", "telemetry", "ready", "params", "fence", "origin", "arm", "take-off"]
    want += ["hover-calibration"] if mode == "attitude" else []
    want += ["offboard", "transfer", "trajectory", "hold", "land", "touchdown", "restore"]
    assert [w for w in said if w in want] == want, res.stderr
    assert "\r" not in res.stderr, "no terminal: no rewritten live line"


def test_infeasible_mission_is_refused_before_connecting(tmp_path: Path) -> None:
    mission = tmp_path / "m.yaml"
    mission.write_text(
        (REPO / "missions" / "square.yaml").read_text().replace("method: min_snap", "method: linear")
    )
    res = gcs("fly", mission, "--log", tmp_path / "x.mcap", timeout=60)
    assert res.returncode == 3
    assert "not flyable" in res.stderr
    assert not (tmp_path / "x.mcap").exists()


def test_fly_the_warehouse_corridor_mission(tmp_path: Path) -> None:
    # Untimed, corridors, a stop, limits: measured RMS 0.7 cm, max 2.8 cm at speed 4.
    res = gcs("fly", REPO / "missions" / "warehouse.yaml", "--sim-speed", "max", "--instance", "27",
              "--log", tmp_path / "w.mcap", "--json")  # fmt: skip
    assert res.returncode == 0, res.stderr + res.stdout
    summary = json.loads(res.stdout)
    assert summary["result"] == "completed"
    assert summary["rms_error_m"] <= 0.05
    assert summary["max_error_m"] <= 0.15
