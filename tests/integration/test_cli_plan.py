"""``gcs plan`` and ``gcs figures`` as a user runs them: real subprocesses, real files."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs.fleet import is_fleet_file
from gcs.planning import Trajectory

REPO = Path(__file__).resolve().parents[2]
SQUARE = REPO / "missions" / "square.yaml"


def gcs(*args: str | Path, cwd: Path = REPO) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcs.cli.main", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_plan_prints_a_readable_summary() -> None:
    res = gcs("plan", SQUARE)
    assert res.returncode == 0, res.stderr
    for word in (
        "min_snap",
        "waypoints 5",
        "segments 4",
        "duration  12.000 s",
        "limits",
        "tilt",
        "solved in",
        "ms  (feasibility checks",
        "time scaling",
    ):
        assert word in res.stdout


def test_plan_json_has_the_promised_fields() -> None:
    res = gcs("plan", SQUARE, "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    for key in (
        "method",
        "waypoints",
        "segments",
        "durations_s",
        "total_time_s",
        "solve_ms",
        "feasibility_ms",
        "scaling_ms",
        "cost",
        "peaks",
    ):
        assert key in info
    assert info["method"] == "min_snap"
    assert info["waypoints"] == 5
    assert info["durations_s"] == [3.0, 3.0, 3.0, 3.0]
    assert set(info["cost"]) == {"x", "y", "z", "yaw"}
    assert info["peaks"]["speed_mps"] > 4.0 / 3.0  # at least the mean speed of a 4 m, 3 s side
    assert info["solve_ms"] > 0
    assert info["feasibility_ms"] > 0  # the limits were checked
    assert info["scaling_ms"] >= 0  # timed and within its limits: the search stops at once


def test_plan_without_feasibility_reports_no_check_time() -> None:
    res = gcs("plan", SQUARE, "--no-feasibility", "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert info["solve_ms"] > 0
    assert info["feasibility_ms"] == 0.0
    assert info["scaling_ms"] == 0.0


def test_plan_writes_trajectory_csv_and_plot(tmp_path: Path) -> None:
    out, samples, plot = tmp_path / "plan.json", tmp_path / "s.csv", tmp_path / "plan.png"
    res = gcs("plan", SQUARE, "--out", out, "--csv", samples, "--dt", "0.07", "--plot", plot)
    assert res.returncode == 0, res.stderr
    traj = Trajectory.from_json(out.read_text())
    np.testing.assert_allclose(traj.position(traj.waypoint_times)[:, 0], [0, 4, 4, 0, 0], atol=1e-12)
    with samples.open() as f:
        rows = list(csv.reader(f))
    assert rows[0][:17] == ("t_s,x_m,y_m,z_m,yaw_rad,vx_mps,vy_mps,vz_mps,ax_mps2,ay_mps2,az_mps2,jx_mps3,"
                            "jy_mps3,jz_mps3,sx_mps4,sy_mps4,sz_mps4").split(",")  # fmt: skip
    table = np.array(rows[1:], dtype=float)
    t = table[:, 0]
    assert np.all(np.diff(t) > 0)
    for tw in (0.0, 3.0, 6.0, 9.0, 12.0):  # waypoint times appear exactly (3.0 is not a multiple of 0.07)
        assert tw in t
    row = table[t == 6.0][0]
    np.testing.assert_allclose(row[1:4], [4.0, 4.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(row[5:8], [0.0, 0.0, 0.0], atol=1e-12)  # stop waypoint
    np.testing.assert_allclose(table[:, 5:8], traj.position(t, 1), atol=1e-12)
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_invalid_mission_exits_2_with_a_located_message_and_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(SQUARE.read_text().replace("t: 6.0", "t: 2.0"))
    out = tmp_path / "plan.json"
    res = gcs("plan", bad, "--out", out, "--plot", tmp_path / "p.png")
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    line = next(i for i, text in enumerate(bad.read_text().splitlines(), 1) if "t: 2.0" in text)
    assert f"{bad}:{line}:" in res.stderr
    assert "waypoints[2].t" in res.stderr
    assert list(tmp_path.iterdir()) == [bad]


def test_yaml_garbage_exits_2_without_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("waypoints: [ {x: 1\n")
    res = gcs("plan", bad)
    assert res.returncode == 2
    assert "YAML syntax error" in res.stderr
    assert "Traceback" not in res.stderr


def test_unplannable_mission_exits_3_with_the_reason(tmp_path: Path) -> None:
    lines = ["planner: {method: global_poly}", "waypoints:"]
    lines += [f"  - {{x: {i}, y: 0, z: 1}}" for i in range(40)]
    path = tmp_path / "many.yaml"
    path.write_text("\n".join(lines) + "\n")
    res = gcs("plan", path)
    assert res.returncode == 3
    assert "Runge" in res.stderr
    assert "Traceback" not in res.stderr


def test_unwritable_output_exits_1_without_traceback(tmp_path: Path) -> None:
    res = gcs("plan", SQUARE, "--out", tmp_path / "missing-dir" / "plan.json")
    assert res.returncode == 1
    assert "does not exist" in res.stderr
    assert "Traceback" not in res.stderr


@pytest.mark.parametrize("method", ["quintic", "septic", "global_poly", "min_jerk"])
def test_every_flyable_method_plans_the_example(method: str) -> None:
    res = gcs("plan", SQUARE, "--method", method, "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert info["method"] == method
    assert info["feasible"] is True


@pytest.mark.parametrize(("method", "what"), [("linear", "velocity jumps"), ("lspb", "acceleration jumps"),
                                              ("cubic", "acceleration jumps"),
                                              ("min_accel", "acceleration jumps")])  # fmt: skip
# min_accel: a cubic spline can come to rest at the stop waypoint only with a jump in acceleration.
def test_methods_without_continuous_acceleration_are_refused_unless_asked(method: str, what: str) -> None:
    res = gcs("plan", SQUARE, "--method", method)
    assert res.returncode == 3
    assert what in res.stderr
    assert "Traceback" not in res.stderr
    res = gcs("plan", SQUARE, "--method", method, "--no-feasibility", "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["feasible"] is None


def _with_limits(tmp_path: Path, limits: str, *, timed: bool = True) -> Path:
    text = SQUARE.read_text().replace("limits: {velocity: 5.0, acceleration: 4.0}", f"limits: {limits}")
    if not timed:
        text = "\n".join(
            line.split(", t:")[0] + "}" if line.startswith("  - {x:") else line for line in text.splitlines()
        )
    path = tmp_path / "limited.yaml"
    path.write_text(text + "\n")
    return path


def test_no_scale_reports_the_violated_limit_with_time_and_value_and_exits_3(tmp_path: Path) -> None:
    res = gcs("plan", _with_limits(tmp_path, "{velocity: 1.5, tilt_deg: 10}"), "--no-scale")
    assert res.returncode == 3
    assert "speed 2.36 m/s at t=2.170 s is above its limit 1.5 m/s" in res.stderr
    assert "tilt" in res.stderr
    assert "Traceback" not in res.stderr


def test_time_scaling_meets_every_limit(tmp_path: Path) -> None:
    res = gcs("plan", _with_limits(tmp_path, "{velocity: 1.5, tilt_deg: 10, body_rate_dps: 30}"), "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert info["feasible"] is True
    assert info["time_scale"] > 1.0
    assert info["total_time_s"] == pytest.approx(12.0 * info["time_scale"])
    for name, bound in info["bounds"].items():  # to the check's own rounding allowance, 1e-9 of the bound
        if bound is None:
            continue
        if name.endswith("_min") or name == "rotor_speed_min_radps":
            assert info["peaks"][name] >= bound * (1 - 1e-9)
        else:
            assert info["peaks"][name] <= bound * (1 + 1e-9)
    # The shortest: 0.2 % faster breaks a limit (the scale is found to 0.1 %).
    assert max(info["peaks"][n] / b for n, b in info["bounds"].items() if b and n in
               ("speed_mps", "tilt_deg", "body_rate_dps")) > 0.99  # fmt: skip


def test_untimed_missions_fly_at_their_cruise_speed(tmp_path: Path) -> None:
    res = gcs("plan", _with_limits(tmp_path, "{velocity: 5.0}", timed=False), "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert info["timed"] is False
    assert info["peaks"]["speed_mps"] == pytest.approx(2.0, rel=2e-3)  # planner.speed: 2.0


def test_csv_carries_attitude_thrust_and_body_rates(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    assert gcs("plan", SQUARE, "--csv", out).returncode == 0
    header = out.read_text().splitlines()[0].split(",")
    assert header[-8:] == ["qw", "qx", "qy", "qz", "thrust_n", "p_radps", "q_radps", "r_radps"]
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    q = table[:, 17:21]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    # At the stop waypoint (t = 6) the vehicle hovers: level, thrust m g, no rotation.
    row = table[table[:, 0] == 6.0][0]
    assert row[21] == pytest.approx(0.468 * 9.81, rel=1e-6)
    np.testing.assert_allclose(row[22:25], 0.0, atol=1e-9)


def test_corridor_mission_reports_the_verified_violation() -> None:
    res = gcs("plan", REPO / "missions" / "paper" / "fig8_guided.yaml", "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert info["corridor_max_violation_m"] <= 1e-3
    assert info["guide_weight"] == 10.0
    assert info["corridor"]["solver"] in ("osqp", "direct")


def test_figures_render_every_paper_figure(tmp_path: Path) -> None:
    """Figures 2–8 are plans; 9 and 10 one flight of the bundled vehicle, flown once for both."""
    res = gcs("figures", "--out", tmp_path / "figs")
    assert res.returncode == 0, res.stderr
    pngs = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert pngs == sorted(f"fig{k}.png" for k in range(2, 11))
    for p in (tmp_path / "figs").iterdir():
        assert p.read_bytes()[:4] == b"\x89PNG"
    flights = [line for line in res.stderr.splitlines() if "flying" in line]
    assert len(flights) == 1, res.stderr
    assert "lockstep, seed 0" in flights[0]
    shipped = REPO / "gcs" / "data" / "paper" / "fig9_tracking.yaml"  # what missions/paper links to
    assert res.stdout.splitlines()[-2:] == [
        f"fig9: {shipped} -> {tmp_path / 'figs' / 'fig9.png'}",
        f"fig10: {shipped} -> {tmp_path / 'figs' / 'fig10.png'}",
    ]


def test_figures_of_plans_only_fly_nothing(tmp_path: Path) -> None:
    res = gcs("figures", "--only", "fig2", "fig8", "--out", tmp_path / "figs")
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == ["fig2.png", "fig8.png"]
    assert res.stderr == ""


# every example, the figure missions too (missions/paper links to gcs/data/paper; rglob follows no link)
# (fleet files plan too, with their own summary: tests/unit/test_fleet_cli.py)
EXAMPLES = sorted(
    p
    for p in {*(REPO / "missions").rglob("*.yaml"), *(REPO / "missions" / "paper").glob("*.yaml")}
    if not is_fleet_file(p) and "campaigns" not in p.parts  # campaigns: tests/unit/test_campaign_model.py
)


@pytest.mark.parametrize("mission", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_mission_plans_feasibly(mission: Path) -> None:
    res = gcs("plan", mission, "--json")
    assert res.returncode == 0, res.stderr
    info = json.loads(res.stdout)
    assert info["feasible"] is True
    if info["corridor"] is not None:
        assert info["corridor_max_violation_m"] <= 1e-3
