"""A huge but valid mission plans end to end: 20,000 waypoints (18 h), feasibility checked, CSV written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
N_WAYPOINTS = 20_000
SEGMENT_S = 3.25  # benchmarks/scale.py: a waypoint every 3.25 s
DT_S = 0.5  # coarse: the test checks rows, not density (0.01 writes 6.5 million)


def _expected_rows() -> int:
    """Grid points plus waypoint times, those on the grid counted once (independent of sample_times)."""
    wt = SEGMENT_S * np.arange(N_WAYPOINTS)
    grid_steps = int(np.floor(wt[-1] / DT_S + 1e-9)) + 1
    on_grid = np.abs(wt / DT_S - np.round(wt / DT_S)) < 1e-6
    return grid_steps + N_WAYPOINTS - int(np.count_nonzero(on_grid))


@pytest.mark.slow
def test_twenty_thousand_waypoints_plan_and_write_their_csv(tmp_path: Path) -> None:
    mission, samples = tmp_path / "huge.yaml", tmp_path / "s.csv"
    subprocess.run(
        [
            sys.executable,
            str(REPO / "benchmarks" / "scale.py"),
            "--write",
            str(mission),
            "--n",
            str(N_WAYPOINTS),
        ],
        check=True,
        timeout=60,
    )
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "gcs.cli.main",
            "plan",
            str(mission),
            "--csv",
            str(samples),
            "--dt",
            str(DT_S),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,  # a hang guard, not a timing assertion
        check=False,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert "Traceback" not in res.stderr
    assert "feasible  True" in res.stdout
    with samples.open(encoding="utf-8") as fh:
        header = fh.readline().rstrip("\n").split(",")
        rows = sum(1 for _ in fh)
    assert header[0] == "t_s"
    assert len(header) == 25
    assert rows == _expected_rows()
