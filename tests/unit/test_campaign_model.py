"""gcs campaign without flying: the campaign file and its located errors, run ids, the scenario files, the
instance leases, the results table and the report."""

from __future__ import annotations

import math
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.campaign.errors import CampaignError, NoFreeInstance
from gcs.campaign.instances import instance_ports, lease_instance
from gcs.campaign.matrix import plan_runs, write_scenarios
from gcs.campaign.model import load_campaign
from gcs.campaign.report import build_report, render_text
from gcs.campaign.scenarios import scenario_text
from gcs.campaign.table import ResultTable, read_rows

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "missions" / "scenarios"

CAMPAIGN = f"""\
name: sweep
missions: [{REPO / "missions" / "square.yaml"}]
seeds: [1, 2, 3]
scenarios:
  - {{name: calm}}
  - {{name: heavy, vehicle: {SCENARIOS / "heavy-vehicle.yml"}}}
  - {{name: windy, wind: {{mean_ned_mps: [2, 0, 0], gusts_mps: 1.0}}}}
  - {{name: gusty, scenario: {SCENARIOS / "windy.yml"}, hover_thrust_error: 0.05}}
flight: {{mode: position, rate_hz: 50}}
"""


def write(tmp_path: Path, text: str, name: str = "campaign.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def error_of(tmp_path: Path, text: str, **kwargs: int) -> str:
    with pytest.raises(CampaignError) as info:
        load_campaign(write(tmp_path, text), **kwargs)
    return str(info.value)


def test_the_example_campaign_is_the_matrix_it_says(tmp_path: Path) -> None:
    c = load_campaign(REPO / "missions" / "campaigns" / "sweep.yaml")
    assert c.size == len(c.missions) * len(c.scenarios) * len(c.seeds) >= 4
    c = load_campaign(write(tmp_path, CAMPAIGN))
    assert (c.name, c.size, c.seeds) == ("sweep", 12, (1, 2, 3))
    assert [s.name for s in c.scenarios] == ["calm", "heavy", "windy", "gusty"]
    gusty = c.scenarios[3].params
    # the file's wind, the inline key over it
    assert gusty["wind.mean_ned_mps"] == [0.0, 3.0, 0.0]
    assert gusty["wind.turbulence_mps"] == 0.8
    assert gusty["hover_thrust_error"] == 0.05
    assert c.scenarios[1].params["vehicle"] == str(SCENARIOS / "heavy-vehicle.yml")
    assert c.scenarios[0].params["wind.gusts_mps"] == 0.0
    assert c.flight.option_changes()["mode"] == "position"
    assert c.flight.fly_flags() == ["--mode", "position", "--rate", "50"]


def test_seeds_from_count(tmp_path: Path) -> None:
    text = CAMPAIGN.replace("seeds: [1, 2, 3]", "seeds: {from: 10, count: 4}")
    assert load_campaign(write(tmp_path, text)).seeds == (10, 11, 12, 13)


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ("gusts_mps: 1.0", "gust_mps: 1.0", "campaign.yaml:7:51: scenarios[2].wind.gust_mps: unknown key"),
        ("[2, 0, 0]", "[2, 0]", "campaign.yaml:7:26: scenarios[2].wind.mean_ned_mps: expected a list"),
        ("hover_thrust_error: 0.05", "hover_thrust_eror: 0.05", "scenarios[3].hover_thrust_eror: unknown"),
        ("hover_thrust_error: 0.05", "hover_thrust_error: -2", "scenarios[3].hover_thrust_error: must be >"),
        ("{name: calm}", "{name: calm, battery_sag: 1.5}",
         "campaign.yaml:5:18: scenarios[0].battery_sag: must be >= 0 and < 1"),
        ("heavy-vehicle.yml", "nope.yml", "scenarios[1].vehicle: no such vehicle file"),
        ("windy.yml", "none.yml", "campaign.yaml:8:19: scenarios[3].scenario:"),
        ("{name: calm}", "{name: heavy}", "campaign.yaml:6:6: scenarios[1].name: 'heavy' is scenarios[0]'s"),
        ("{name: calm}", "{name: 'a b'}", "scenarios[0].name: expected a name"),
        ("seeds: [1, 2, 3]", "seeds: [1, 2, 2]", "campaign.yaml:3:15: seeds[2]: seed 2 is listed twice"),
        ("seeds: [1, 2, 3]", "seeds: {from: 1, count: 0}", "seeds.count: expected a count"),
        ("seeds: [1, 2, 3]", "seeds: 3", "campaign.yaml:3:1: seeds: expected a list of seeds"),
        ("rate_hz: 50", "rate_hz: -5", "campaign.yaml:9:26: flight.rate_hz: expected a positive number"),
        ("rate_hz: 50", "rates: 5", "flight.rates: unknown key"),
        ("name: sweep", "name: sweep\nextra: 1", "campaign.yaml:2:1: extra: unknown key"),
        ("square.yaml", "missing.yaml", "campaign.yaml:2:12: missions[0]: no such mission file"),
    ],
)  # fmt: skip
def test_every_mistake_is_located(tmp_path: Path, old: str, new: str, expected: str) -> None:
    assert old in CAMPAIGN
    message = error_of(tmp_path, CAMPAIGN.replace(old, new))
    assert expected in message, message


def test_a_huge_matrix_is_refused_unless_allowed(tmp_path: Path) -> None:
    text = CAMPAIGN.replace("seeds: [1, 2, 3]", "seeds: {from: 0, count: 1000000000}")
    message = error_of(tmp_path, text)
    assert "4000000000 runs, more than the limit of 10000 (--max-runs raises it)" in message
    assert "30 runs, more than the limit of 20" in error_of(
        tmp_path, CAMPAIGN.replace("seeds: [1, 2, 3]", "seeds: {count: 30}").replace(
            "  - {name: heavy", "  # - {name: heavy").replace("  - {name: windy", "  # - ").replace(
            "  - {name: gusty", "  # - "), max_runs=20)  # fmt: skip
    big = CAMPAIGN.replace("seeds: [1, 2, 3]", "seeds: {count: 3000}")
    assert load_campaign(write(tmp_path, big), max_runs=12_000).size == 12_000


def test_a_bad_scenario_key_is_exit_2_before_anything_starts(tmp_path: Path) -> None:
    camp = write(tmp_path, CAMPAIGN.replace("gusts_mps: 1.0", "gusts: 1.0"))
    out = tmp_path / "results.parquet"
    res = subprocess.run([sys.executable, "-m", "gcs.cli.main", "campaign", str(camp), "--out", str(out)],
                         capture_output=True, text=True, timeout=60, check=False)  # fmt: skip
    assert res.returncode == 2, res.stderr
    assert "campaign.yaml:7:51: scenarios[2].wind.gusts: unknown key" in res.stderr
    assert "Traceback" not in res.stderr
    assert not out.exists()
    assert not (tmp_path / "results-scenarios").exists()  # nothing written, no cluster started


def _runs(tmp_path: Path, text: str = CAMPAIGN) -> list:  # type: ignore[type-arg]
    c = load_campaign(write(tmp_path, text))
    files = write_scenarios(c, tmp_path / "scenarios")
    return plan_runs(c, scenario_files=files, log_dir=tmp_path / "logs")


def test_run_ids_are_stable_and_differ_by_every_input(tmp_path: Path) -> None:
    runs = _runs(tmp_path)
    ids = [r.run_id for r in runs]
    assert len(set(ids)) == len(ids) == 12
    assert [r.run_id for r in _runs(tmp_path / "..")] == ids  # the same inputs from another folder
    other = _runs(tmp_path, CAMPAIGN.replace("rate_hz: 50", "rate_hz: 100"))
    assert not {r.run_id for r in other} & set(ids)
    first = runs[0]
    square = REPO / "missions" / "square.yaml"
    assert first.command().startswith(f"gcs fly {square} --sim-speed max --scenario ")
    assert "--sim-arg=--seed --sim-arg=1 --mode position --rate 50" in first.command()


def test_each_scenario_file_is_the_scenario(tmp_path: Path) -> None:
    from sim.scenario import load_scenario

    c = load_campaign(write(tmp_path, CAMPAIGN))
    files = write_scenarios(c, tmp_path / "scenarios")
    gusty = load_scenario(files["gusty"])
    base = load_scenario(SCENARIOS / "windy.yml")
    assert gusty.wind == base.wind
    assert gusty.hover_thrust_error == 0.05
    assert load_scenario(files["heavy"]).vehicle == str(SCENARIOS / "heavy-vehicle.yml")
    assert "gusts_mps: 1.0" in scenario_text(c.scenarios[2])


def test_leases_do_not_share_ports_and_skip_ports_in_use(tmp_path: Path) -> None:
    locks = tmp_path / "locks"
    first = lease_instance(base=230, span=20, lock_dir=locks)
    second = lease_instance(base=230, span=20, lock_dir=locks)
    with first as a, second as b:
        assert a != b
        assert not set(instance_ports(a)) & set(instance_ports(b))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", instance_ports(240)[0]))  # someone outside: a ground station on 14540 + 240
        with lease_instance(base=240, span=5, lock_dir=locks) as c:
            assert c != 240
    with lease_instance(base=250, span=5, lock_dir=locks) as d:
        assert d >= 250
    with pytest.raises(NoFreeInstance), lease_instance(base=255, span=5, lock_dir=locks):
        pass


def test_the_table_round_trips_and_resumes(tmp_path: Path) -> None:
    rows = [
        {"run_id": "a", "scenario": "calm", "seed": 1, "rms_error_m": 0.01, "error": None},
        {"run_id": "b", "scenario": "calm", "seed": 2, "rms_error_m": 1, "error": "x", "extra": 3},
    ]
    for name in ("r.parquet", "r.csv"):
        t = ResultTable(tmp_path / name, rows)
        t.write()
        back = ResultTable.open(tmp_path / name)
        assert back.ids == {"a", "b"}
        assert [r["rms_error_m"] for r in back.rows] == [0.01, 1.0]
        assert back.rows[0]["error"] is None
        assert back.rows[1]["error"] == "x"
        assert back.rows[0]["extra"] is None
    with pytest.raises(CampaignError, match=r"\.parquet or \.csv"):
        ResultTable(tmp_path / "r.txt")
    (tmp_path / "x.csv").write_text("a,b\n1,2\n")
    with pytest.raises(CampaignError, match="no run_id column"):
        read_rows(tmp_path / "x.csv")


def test_the_report_counts_and_ranks() -> None:
    def row(i: int, scenario: str, code: int, rms: float, mx: float) -> dict:  # type: ignore[type-arg]
        return {"run_id": f"r{i}", "mission": "m.yaml", "scenario": scenario, "seed": i, "exit_code": code,
                "result": "completed" if code == 0 else "aborted: tracking", "rms_error_m": rms,
                "max_error_m": mx, "error": None, "command": f"gcs fly m.yaml --seed {i}"}  # fmt: skip

    rows = [row(1, "calm", 0, 0.01, 0.02), row(2, "calm", 0, 0.03, 0.05), row(3, "windy", 0, 0.1, 0.4),
            row(4, "windy", 10, 0.5, 1.2), row(5, "windy", 0, math.nan, math.nan)]  # fmt: skip
    rep = build_report(rows, worst=2)
    calm, windy = rep["by_scenario"]
    assert (calm["runs"], calm["passed"], windy["runs"], windy["passed"]) == (2, 2, 3, 2)
    assert windy["pass_rate"] == pytest.approx(2 / 3)
    assert calm["rms_error_m"]["p50"] == pytest.approx(0.02)
    assert windy["max_error_m"]["max"] == 1.2
    assert windy["max_error_m"]["n"] == 2
    assert [w["run_id"] for w in rep["worst"]] == ["r4", "r3"]  # failed first, then by max error
    text = render_text(rep)
    assert "windy                    3       2  66.7%" in text
    assert "gcs fly m.yaml --seed 4" in text
