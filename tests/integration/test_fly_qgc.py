"""`gcs fly FILE.waypoints`: a Mission Planner file flown with the bundled vehicle, as its YAML square is."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_fly_a_mission_planner_file_with_the_bundled_vehicle(tmp_path: Path) -> None:
    log = tmp_path / "flight.mcap"
    res = subprocess.run(
        [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / "qgc" / "square.waypoints"),
         "--sim-speed", "max", "--instance", "143", "--log", str(log), "--json"],
        capture_output=True, text=True, timeout=240, cwd=REPO, check=False,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr + res.stdout
    summary = json.loads(res.stdout)
    assert summary["result"] == "completed"
    assert summary["rms_error_m"] <= 0.05, summary  # the bound of tests/integration/test_fly.py's square
    assert log.is_file()
