"""gcs campaign on a real LocalCluster of 2 workers: a 2-waypoint hop × 2 scenarios × 2 seeds = 4 lockstep
flights of the bundled vehicle; the rows, the report, a worst run's gcs fly line flying the same flight
again, and a resumed campaign flying only its new runs."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.campaign.table import read_rows

pytestmark = pytest.mark.slow  # 8 flights (6 on 2 workers): 98 s on the 2-core machine under load 13

REPO = Path(__file__).resolve().parents[2]
HOP = """\
name: hop
frame: enu
planner: {method: min_snap, speed: 1.0}
waypoints:
  - {x: 0, y: 0, z: 1.0, t: 0}
  - {x: 1, y: 0, z: 1.0, t: 2.0}
"""
CAMPAIGN = """\
name: hops
missions: [hop.yaml]
seeds: [1, 2]
scenarios:
  - {name: calm}
  - {name: windy, wind: {mean_ned_mps: [2, 0, 0], gusts_mps: 1.0}}
flight: {mode: attitude, rate_hz: 50}
"""
INSTANCE_BASE = "215"  # the campaign's leases from here (free ones only); the gcs fly check takes 245


def gcs(*args: str | Path, timeout_s: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout_s, cwd=REPO, check=False)  # fmt: skip


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, subprocess.CompletedProcess[str]]:
    folder = tmp_path_factory.mktemp("campaign")
    (folder / "hop.yaml").write_text(HOP)
    (folder / "hops.yaml").write_text(CAMPAIGN)
    out = folder / "results.parquet"
    res = gcs("campaign", folder / "hops.yaml", "--out", out, "--workers", "2", "--instance-base",
              INSTANCE_BASE)  # fmt: skip
    return folder, out, res


def test_every_run_is_a_row_with_its_summary_and_scenario(flown: tuple) -> None:  # type: ignore[type-arg]
    folder, out, res = flown
    assert res.returncode == 0, res.stderr
    assert "4 runs (1 missions × 2 scenarios × 2 seeds), 0 in" in res.stderr
    assert "4 runs flown, 0 failed" in res.stderr
    rows = read_rows(out)
    assert sorted((r["scenario"], r["seed"]) for r in rows) == [("calm", 1), ("calm", 2), ("windy", 1),
                                                                ("windy", 2)]  # fmt: skip
    assert len({r["run_id"] for r in rows}) == 4
    keys = {"run_id", "mission", "scenario", "seed", "result", "rms_error_m", "max_error_m",
            "landing_error_m", "duration_s", "setpoints", "rate_hz", "period_p99_ms", "wind.gusts_mps",
            "wind.mean_ned_mps.n", "battery_sag", "hover_thrust_error", "exit_code", "wall_s", "error",
            "instance", "command"}  # fmt: skip
    for r in rows:
        assert keys <= r.keys(), keys - r.keys()
        assert (r["exit_code"], r["result"], r["error"]) == (0, "completed", None)
        assert 0 < r["rms_error_m"] < 0.3
        assert r["rate_hz"] == pytest.approx(50, rel=0.01)
        assert r["wind.gusts_mps"] == (1.0 if r["scenario"] == "windy" else 0.0)
        assert r["log"] is None  # completed: no log kept
        assert r["wall_s"] > 0
    assert not any((folder / "results-logs").glob("*.mcap"))
    windy = {r["seed"]: r["rms_error_m"] for r in rows if r["scenario"] == "windy"}
    assert windy[1] != windy[2]  # the seed is the wind's and the noise's


def test_the_report_is_the_table(flown: tuple) -> None:  # type: ignore[type-arg]
    _, out, _ = flown
    rows = read_rows(out)
    res = gcs("campaign-report", out, "--json")
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["runs"] == 4
    for s in report["by_scenario"]:
        mine = [r for r in rows if r["scenario"] == s["scenario"]]
        assert s["runs"] == len(mine) == 2
        assert s["passed"] == sum(r["exit_code"] == 0 for r in mine)
        assert s["rms_error_m"]["max"] == max(r["rms_error_m"] for r in mine)
    text = gcs("campaign-report", out).stdout
    assert "calm                     2       2 100.0%" in text
    assert "gcs fly " in text
    assert "--sim-arg=--seed" in text


def test_a_worst_runs_command_flies_the_same_flight(flown: tuple, tmp_path: Path) -> None:  # type: ignore[type-arg]
    _, out, _ = flown
    worst = json.loads(gcs("campaign-report", out, "--json", "--worst", "1").stdout)["worst"][0]
    row = next(r for r in read_rows(out) if r["run_id"] == worst["run_id"])
    args = worst["command"].split()
    assert args[:2] == ["gcs", "fly"]
    res = gcs(*args[1:], "--json", "--quiet", "--log", tmp_path / "again.mcap", "--instance", "245")
    assert res.returncode == 0, res.stderr
    again = json.loads(res.stdout)
    # lockstep + seed: the same flight, bit for bit
    assert again["rms_error_m"] == row["rms_error_m"]
    assert again["max_error_m"] == row["max_error_m"]
    assert again["setpoints"] == row["setpoints"]


def test_a_resumed_campaign_flies_only_its_new_runs(flown: tuple, tmp_path: Path) -> None:  # type: ignore[type-arg]
    _folder, out, _ = flown
    before = {r["run_id"]: r for r in read_rows(out)}
    resumed = tmp_path / "results.parquet"
    shutil.copy(out, resumed)
    (tmp_path / "hop.yaml").write_text(HOP)
    (tmp_path / "hops.yaml").write_text(CAMPAIGN.replace("seeds: [1, 2]", "seeds: [1, 2, 3]"))
    res = gcs("campaign", tmp_path / "hops.yaml", "--out", resumed, "--workers", "2", "--instance-base",
              INSTANCE_BASE)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert f"6 runs (1 missions × 2 scenarios × 3 seeds), 4 in {resumed} already, 2 to fly" in res.stderr
    assert "2 runs flown, 0 failed" in res.stderr
    rows = read_rows(resumed)
    assert len(rows) == 6
    new = [r for r in rows if r["run_id"] not in before]
    assert sorted((r["scenario"], r["seed"]) for r in new) == [("calm", 3), ("windy", 3)]
    for r in rows:
        if r["run_id"] in before:  # not flown again: the same row, its wall time too
            assert r["wall_s"] == before[r["run_id"]]["wall_s"]
            assert math.isclose(r["rms_error_m"], before[r["run_id"]]["rms_error_m"])


def test_a_failed_run_is_a_row_with_its_error_and_its_logs(tmp_path: Path) -> None:
    from gcs.campaign.matrix import plan_runs, write_scenarios
    from gcs.campaign.model import load_campaign
    from gcs.campaign.runner import fly_run

    (tmp_path / "hop.yaml").write_text(HOP)
    # a 5 mm tracking bound: the hop (RMS ~1.5 cm) is aborted, held and landed (exit 10)
    text = CAMPAIGN.replace("seeds: [1, 2]", "seeds: [1]").replace(
        "rate_hz: 50}", "rate_hz: 50, max_error_m: 0.005}"
    )
    (tmp_path / "hops.yaml").write_text(text)
    c = load_campaign(tmp_path / "hops.yaml")
    files = write_scenarios(c, tmp_path / "scenarios")
    run = plan_runs(c, scenario_files=files, log_dir=tmp_path / "logs", instance_base=int(INSTANCE_BASE))[0]
    row = fly_run(run)
    assert row["exit_code"] == 10, row["error"]
    assert "tracking" in row["error"]
    assert row["result"].startswith("aborted")
    assert row["attempts"] == 1  # it flew: not a stranger on its ports
    assert Path(row["log"]).is_file()
    assert Path(row["vehicle_log"]).is_file()
    assert Path(row["log"]).parent == tmp_path / "logs"
    assert "--max-error 0.005" in row["command"]
