"""`gcs fly`'s scenario arguments are checked before anything starts: located errors, exit 2, no log."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def gcs(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *map(str, args)], capture_output=True,
                          text=True, timeout=60, cwd=REPO, check=False)  # fmt: skip


def test_a_bad_scenario_is_a_located_error_before_anything_starts(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yml"
    bad.write_text("wind:\n  mean_ned_mps: [1.0, 2.0]\n")
    log = tmp_path / "f.mcap"
    res = gcs("fly", REPO / "missions" / "square.yaml", "--scenario", bad, "--log", log, "--instance", "190")
    assert res.returncode == 2, res.stderr
    assert "--scenario" in res.stderr
    assert "bad.yml:2" in res.stderr  # the file and line of the key
    assert "mean_ned_mps" in res.stderr
    assert "Traceback" not in res.stderr
    assert not log.exists()


def test_scenario_arguments_are_for_the_bundled_vehicle_only(tmp_path: Path) -> None:
    log = tmp_path / "f.mcap"
    res = gcs("fly", REPO / "missions" / "square.yaml", "--connect", "udpin:127.0.0.1:14999", "--scenario",
              REPO / "missions" / "scenarios" / "windy.yml", "--log", log)  # fmt: skip
    assert res.returncode == 2, res.stderr
    assert "bundled vehicle" in res.stderr
    assert not log.exists()


def test_a_missing_vehicle_file_is_refused(tmp_path: Path) -> None:
    res = gcs("fly", REPO / "missions" / "square.yaml", "--vehicle", tmp_path / "none.yaml", "--log",
              tmp_path / "f.mcap")  # fmt: skip
    assert res.returncode != 0
    assert "none.yaml" in res.stderr
    assert "Traceback" not in res.stderr
