"""``gcs plan FLEET.yaml``: the summary, --json, exit codes, --resolve delay, --plot, the example fleets."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gcs.cli.main import main
from gcs.exitcode import ExitCode
from gcs.fleet import is_fleet_file, load_fleet, plan_fleet

REPO = Path(__file__).resolve().parents[2]
TRIO = REPO / "missions" / "fleet" / "trio.yaml"
EXAMPLE_FLEETS = sorted(p for p in (REPO / "missions").rglob("*.y*ml") if is_fleet_file(p))

# Two vehicles crossing at (0, 0, 2) at t=5, together (timed waypoints: no time scaling moves them).
CROSSING = """name: crossing
separation_m: 1.0
vehicles:
  - id: east
    sysid: 1
    waypoints:
      - {x: -5, y: 0, z: 2, t: 0, stop: true}
      - {x: 5, y: 0, z: 2, t: 10, stop: true}
  - id: north
    sysid: 2
    waypoints:
      - {x: 0, y: -5, z: 2, t: 0, stop: true}
      - {x: 0, y: 5, z: 2, t: 10, stop: true}
"""


def _run(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    code = main(["plan", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def _fleet(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "fleet.yaml"
    path.write_text(text)
    return path


def test_example_fleets_are_found() -> None:
    assert TRIO in EXAMPLE_FLEETS


@pytest.mark.parametrize("fleet", EXAMPLE_FLEETS, ids=lambda p: p.stem)
def test_every_example_fleet_plans_cleanly(capsys: pytest.CaptureFixture[str], fleet: Path) -> None:
    code, out, err = _run(capsys, fleet, "--json")
    assert code == ExitCode.OK, err
    info = json.loads(out)
    assert info["feasible"] is True
    assert all(v["feasible"] for v in info["vehicles"])
    assert info["conflicts"] == []
    assert info["min_separation_m"] >= info["separation_m"]


def test_text_summary_has_a_line_per_vehicle_and_pair(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(capsys, TRIO)
    assert code == ExitCode.OK, err
    lines = out.splitlines()
    assert lines[0].startswith("fleet     trio")
    vehicle_lines = [line for line in lines if line.startswith("vehicle ")]
    assert len(vehicle_lines) == 3
    assert "v2" in vehicle_lines[1]
    assert "sysid 2" in vehicle_lines[1]
    assert "start    0.500 s" in vehicle_lines[1]
    assert "feasible True" in vehicle_lines[1]
    assert sum(line.startswith("pair ") for line in lines) == 3
    assert all(line.endswith("ok") for line in lines if line.startswith("pair "))
    assert lines[-1].startswith("min separation")
    assert lines[-1].endswith(": ok")


def test_json_has_the_promised_fields(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _run(capsys, TRIO, "--json")
    assert code == ExitCode.OK, err
    info = json.loads(out)
    assert [v["id"] for v in info["vehicles"]] == ["v1", "v2", "v3"]
    single = main(["plan", str(REPO / "missions" / "fleet" / "line.yaml"), "--json"])
    assert single == ExitCode.OK
    line_info = json.loads(capsys.readouterr().out)
    # each vehicle's object is `gcs plan --json`'s, plus its place in the fleet
    assert set(line_info) <= set(info["vehicles"][0])
    assert info["vehicles"][0]["total_time_s"] == line_info["total_time_s"]
    assert info["vehicles"][1]["offset_m"] == [0.0, 3.0, 0.0]
    assert info["vehicles"][1]["start_s"] == 0.5
    assert len(info["pairs"]) == 3
    for key in ("min_separation_m", "min_separation_pair", "min_separation_t_s", "separation_m"):
        assert key in info
    closest = min(info["pairs"], key=lambda p: p["min_distance_m"])
    assert info["min_separation_pair"] == [closest["a"], closest["b"]]
    assert info["min_separation_m"] == closest["min_distance_m"]
    assert info["resolved"] is None


def test_the_reported_minimum_agrees_with_dense_sampling() -> None:
    fp = plan_fleet(TRIO)
    for pair in fp.pairs:
        a = next(vp.flight for vp in fp.vehicles if vp.vehicle.id == pair.a)
        b = next(vp.flight for vp in fp.vehicles if vp.vehicle.id == pair.b)
        t = np.linspace(min(a.start_time, b.start_time), max(a.end_time, b.end_time), 100_001)
        sampled = np.linalg.norm(a.position(t) - b.position(t), axis=1)
        assert pair.separation.min_distance_m <= sampled.min() + 1e-9
        assert pair.separation.min_distance_m == pytest.approx(sampled.min(), abs=1e-6)
        # the offset is applied: v2 flies v1's line 3 m north
    v1, v2 = fp.vehicles[0].flight, fp.vehicles[1].flight
    np.testing.assert_allclose(v2.position(5.5) - v1.position(5.0), [0.0, 3.0, 0.0], atol=1e-12)


def test_a_conflict_is_exit_3_naming_the_pair_time_and_distance(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, out, err = _run(capsys, _fleet(tmp_path, CROSSING))
    assert code == ExitCode.UNPLANNABLE
    assert "CONFLICT" in out
    assert "vehicles east and north come 0.000 m apart at t=5.000 s" in err
    assert "Traceback" not in err
    code, out, err = _run(capsys, _fleet(tmp_path, CROSSING), "--json")
    assert code == ExitCode.UNPLANNABLE
    info = json.loads(out)
    assert info["conflicts"] == [["east", "north"]]
    assert info["pairs"][0]["ok"] is False
    assert info["min_separation_t_s"] == pytest.approx(5.0, abs=1e-6)


def test_resolve_delay_clears_the_crossing(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, err = _run(capsys, _fleet(tmp_path, CROSSING), "--resolve", "delay", "--json")
    assert code == ExitCode.OK, err
    info = json.loads(out)
    east, north = info["resolved"]
    assert east == {"id": "east", "start_s_before": 0.0, "start_s_after": 0.0}
    assert north["id"] == "north"
    assert north["start_s_before"] == 0.0
    assert 0.5 < north["start_s_after"] < 5.0
    assert info["vehicles"][1]["start_s"] == north["start_s_after"]
    assert info["min_separation_m"] >= info["separation_m"]
    assert info["conflicts"] == []
    # independently: the flights at the new starts, sampled
    fp = plan_fleet(_fleet(tmp_path, CROSSING), resolve="delay")
    a, b = (vp.flight for vp in fp.vehicles)
    t = np.linspace(0.0, b.end_time, 100_001)
    assert np.linalg.norm(a.position(t) - b.position(t), axis=1).min() >= 1.0 - 1e-9
    code, out, err = _run(capsys, _fleet(tmp_path, CROSSING), "--resolve", "delay")
    assert code == ExitCode.OK, err
    assert "resolved  north  start 0.000 →" in out
    assert "(delayed" in out


def test_resolve_that_cannot_clear_is_exit_3(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    # north passes through east's last point, where east holds from t=1 on: waiting never helps
    text = CROSSING.replace("{x: -5, y: 0, z: 2, t: 0, stop: true}", "{x: -2, y: 0, z: 2, t: 0, stop: true}")
    text = text.replace("{x: 5, y: 0, z: 2, t: 10, stop: true}", "{x: 0, y: 0, z: 2, t: 1, stop: true}")
    code, _, err = _run(capsys, _fleet(tmp_path, text), "--resolve", "delay")
    assert code == ExitCode.UNPLANNABLE
    assert "no delay of vehicle north" in err


def test_resolve_is_for_fleets(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(capsys, REPO / "missions" / "square.yaml", "--resolve", "delay")
    assert code == ExitCode.USAGE
    assert "--resolve is for a fleet file" in err


def test_single_mission_outputs_are_refused_for_a_fleet(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(capsys, TRIO, "--out", "x.json")
    assert code == ExitCode.USAGE
    assert "--out" in err


def test_an_invalid_fleet_is_exit_2_located(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = _fleet(tmp_path, CROSSING.replace("sysid: 2", "sysid: 0"))
    code, _, err = _run(capsys, path)
    assert code == ExitCode.USAGE
    assert err.startswith("gcs plan: invalid fleet (1 problem):")
    assert f"{path}:10:12: vehicles[1].sysid: expected a value >= 1, got 0" in err
    assert "Traceback" not in err


def test_an_infeasible_vehicle_is_exit_3_naming_it(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    slow = CROSSING.replace(
        "  - id: north\n    sysid: 2\n",
        "  - id: north\n    sysid: 2\n    planner: {limits: {velocity: 0.5}}\n",
    )
    code, out, err = _run(capsys, _fleet(tmp_path, slow), "--no-scale")
    assert code == ExitCode.UNPLANNABLE
    assert "vehicle north: the trajectory breaks its limits" in err
    assert "feasible False" in out


def test_plot_is_written(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    plot = tmp_path / "fleet.png"
    code, _, err = _run(capsys, TRIO, "--plot", plot)
    assert code == ExitCode.OK, err
    assert plot.stat().st_size > 10_000
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_fleet_of_one_has_no_pairs(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    one = "vehicles:\n  - {id: solo, sysid: 1, mission: " + str(REPO / "missions" / "square.yaml") + "}\n"
    code, out, err = _run(capsys, _fleet(tmp_path, one), "--json")
    assert code == ExitCode.OK, err
    info = json.loads(out)
    assert info["pairs"] == []
    assert info["min_separation_m"] is None
    assert load_fleet(tmp_path / "fleet.yaml").home is not None  # the mission's own home is the fleet's
