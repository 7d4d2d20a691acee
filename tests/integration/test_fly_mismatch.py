"""Vehicles that are not the model: `gcs fly --scenario` against the bundled vehicle flying another vehicle,
in wind, on a sagging battery, with a mis-set hover thrust — real subprocesses, real UDP on loopback.

gcs plans with its default vehicle file throughout; what differs is only on the vehicle's side (docs/sim.md,
"Scenarios"), and the disturbance observer (gcs.offboard.disturbance) must find it. Bounds: issue 12's
RMS <= 5 cm and max <= 12 cm, over every phase, in attitude mode; position mode (the autopilot's own loop,
no observer) at the figures measured and documented in docs/flying.md.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from rig.ports import free_instance

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "missions" / "scenarios"
DEFAULT_VEHICLE = REPO / "gcs" / "data" / "vehicles" / "default.yaml"
# Lockstep (the bundled vehicle's default): the flight is the same at any speed and load, so all fly at max
# (real time used to be needed for gusts: at 2x a busy machine skipped ticks, 11 cm peaks against 8-9).
TRUE_HOVER = 0.3852  # the default vehicle's m·g / full thrust: what its hold holds it with

# name -> the arguments that make the vehicle differ. "--vehicle" claims gcs's default file describes the
# vehicle (its drag then enters the feed-forward) while the scenario's vehicle has another drag.
CASES: dict[str, list[str]] = {
    "exact": [],
    "heavy": ["--scenario", str(SCENARIOS / "heavy.yml")],
    "no-drag": ["--scenario", str(SCENARIOS / "no-drag.yml"), "--vehicle", str(DEFAULT_VEHICLE)],
    "drag3x": ["--scenario", str(SCENARIOS / "drag3x.yml"), "--vehicle", str(DEFAULT_VEHICLE)],
    "hover-off": ["--scenario", str(SCENARIOS / "hover-off.yml")],
    "windy": ["--scenario", str(SCENARIOS / "windy.yml")],
    "battery": ["--scenario", str(SCENARIOS / "battery.yml")],
}


def _fly(mission: str, case: str, mode: str, log: Path) -> dict[str, Any]:
    instance = free_instance(160)  # above the SITL rigs' 30..89 and the other flight tests
    speed = "max"
    cmd = [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / f"{mission}.yaml"),
           "--mode", mode, "--sim-speed", speed, "--instance", str(instance), "--log", str(log),
           "--json", *CASES[case]]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=REPO, check=False)
    assert res.stdout, res.stderr
    summary: dict[str, Any] = json.loads(res.stdout)
    assert res.returncode == 0, (case, mission, summary["result"], res.stderr[-600:])
    assert summary["result"] == "completed", summary["result"]
    return summary


@pytest.mark.parametrize("mission", ["square", "warehouse"])
@pytest.mark.parametrize("case", list(CASES))
def test_attitude_mode_tracks_a_vehicle_that_is_not_the_model(
    tmp_path: Path, case: str, mission: str
) -> None:
    s = _fly(mission, case, "attitude", tmp_path / "f.mcap")
    phases = {
        k: (round(v["rms_error_m"] * 100, 1), round(v["max_error_m"] * 100, 1))
        for k, v in s["phases"].items()
    }
    print(f"\n{case:9s} {mission:9s} attitude RMS {s['rms_error_m'] * 100:.1f} max "
          f"{s['max_error_m'] * 100:.1f} cm {phases} {s['disturbance']}")  # fmt: skip
    assert s["rms_error_m"] <= 0.05, phases
    assert s["max_error_m"] <= 0.12, phases
    d = s["disturbance"]
    assert d is not None
    assert d["commanded_s"] > 5.0
    # What the observer found, against what the scenario put there.
    if case == "hover-off":  # MPC_THR_HOVER says 0.443; the hold's own thrust is the truth
        assert s["params"]["MPC_THR_HOVER"] == pytest.approx(TRUE_HOVER * 1.15, rel=1e-3)
        assert d["hover_thrust"] == pytest.approx(TRUE_HOVER, rel=0.04)
    if case == "battery":  # 10 % of thrust lost over 30 s of armed time
        assert d["thrust_scale"] < 0.98
    if case == "windy":  # 3 m/s from the west on 0.25 N·s/m and 0.468 kg: 1.6 m/s² towards the east
        assert 1.0 < d["disturbance_ned_mps2"][1] < 2.3
    if case == "exact":
        assert "from the file" in s["vehicle_model"]
        assert d["max_disturbance_mps2"] < 0.5
    if case == "heavy":
        assert "no drag assumed" in s["vehicle_model"]


@pytest.mark.parametrize("case", ["heavy", "windy", "hover-off"])
def test_position_mode_against_a_vehicle_that_is_not_the_model(tmp_path: Path, case: str) -> None:
    # The vehicle's own position loop flies; gcs's observer is not used (docs/flying.md, position mode).
    s = _fly("square", case, "position", tmp_path / "f.mcap")
    print(
        f"\n{case:9s} square    position RMS {s['rms_error_m'] * 100:.1f} max {s['max_error_m'] * 100:.1f} cm"
    )
    assert s["disturbance"] is None
    assert s["rms_error_m"] <= 0.08
    assert s["max_error_m"] <= 0.20
