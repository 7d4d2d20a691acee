"""Fleets from one gcs process (gcs.offboard.fleet): real bundled vehicles (``gcs sim`` subprocesses, UDP on
127.0.0.1, lockstep at max speed), one Flight per vehicle on its own thread, one coordinator.

Checked: two vehicles that cross fly their plans (each within its bound, each started on the ground below
its first waypoint, its mission placed about the fleet's origin through its GPS origin); the separation
flown matches the separation of the plans, computed here independently by dense sampling; the fleet's log
holds every vehicle under its namespace with its own frames and forms one frame tree; and a fault of one
vehicle stops the others as ``--on-fault`` says, at the same fleet time (lockstep pace).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import gcs
from gcs.exitcode import ExitCode
from gcs.mission.loader import parse_mission
from gcs.offboard.fleet import FleetFlightOptions, FleetMember, fly_fleet
from rig.ports import free_instance
from tests.scene_checks import assert_tree, records


def _free_pair(start: int) -> int:
    """An instance i with i and i + 1 free (two bundled vehicles side by side)."""
    i = free_instance(start, span=40)
    while free_instance(i + 1, span=40) != i + 1:
        i = free_instance(i + 1, span=40)
    return i


def _line(name: str, a: tuple[float, float], b: tuple[float, float], z: float = 1.5) -> gcs.Plan:
    return gcs.plan(
        parse_mission(f"""name: {name}
frame: enu
planner: {{method: min_snap, speed: 1.5, limits: {{velocity: 3, acceleration: 3}}}}
waypoints:
  - {{x: {a[0]}, y: {a[1]}, z: {z}, yaw_deg: 0}}
  - {{x: {b[0]}, y: {b[1]}, z: {z}}}
""")
    )


def _planned_separation(
    p: gcs.Plan, q: gcs.Plan, start_p: float, start_q: float, q_offset: np.ndarray
) -> float:
    """The plans' smallest distance over the time both fly them (each on the fleet's time, ``q`` moved by
    its offset), sampled."""
    lo = max(start_p, start_q)
    hi = min(start_p + p.trajectory.duration, start_q + q.trajectory.duration)
    t = np.linspace(lo, hi, 20001)
    tp, tq = p.trajectory, q.trajectory
    a = tp.position(t - start_p + tp.start_time)
    b = tq.position(t - start_q + tq.start_time) + q_offset
    return float(np.min(np.linalg.norm(a - b, axis=1)))


def test_two_crossing_vehicles_fly_their_plans_and_the_separation_they_were_planned(tmp_path: Path) -> None:
    base = _free_pair(150)
    east = _line("east", (0.0, 0.0), (4.0, 0.0))
    north = _line("north", (0.0, -2.0), (0.0, 2.0), z=2.0)  # flown 2 m east: crosses east's line 0.5 m above
    members = [FleetMember("v1", east, 0.0, instance=base),
               FleetMember("v2", north, 0.8, instance=base + 1, offset_m=(2.0, 0.0))]  # fmt: skip
    log = tmp_path / "fleet.mcap"
    s = fly_fleet(members, FleetFlightOptions(speed=float("inf")), log_path=str(log))
    assert s.result == "completed", s.vehicles
    assert s.exit_code == 0
    for v in s.vehicles:
        assert v["result"] == "completed", v["result"]
        assert v["rms_error_m"] < 0.03, v["id"]
        assert v["landing_error_m"] < 0.1, v["id"]
    # v2 stood below its first waypoint, (0, -2) + its offset (2, 0) in ENU: its mission origin (the fleet
    # origin moved by the offset) is 2 m north of it
    np.testing.assert_allclose(s.vehicles[1]["origin_ned_m"][:2], [2.0, 0.0], atol=0.02)
    planned = _planned_separation(east, north, 0.0, 0.8, np.array([2.0, 0.0, 0.0]))
    assert abs(s.min_separation_flown_m - planned) < 0.05, (s.min_separation_flown_m, planned)
    assert s.min_separation_pair == ["v1", "v2"]
    f = records(log)
    assert {"/v1/telemetry", "/v2/telemetry", "/tf", "/v1/vehicle/model"} <= set(f), sorted(f)[:20]
    frames = {t["child_frame_id"] for _, d in f["/tf"] for t in d["transforms"]}
    assert {"v1/base_link", "v2/base_link", "map_ned"} <= frames, frames
    assert_tree([f])


@pytest.mark.parametrize("policy", ["continue", "hold-all", "land-all"])
def test_one_vehicle_s_fault_stops_the_others_as_the_policy_says(policy: str, tmp_path: Path) -> None:
    base = _free_pair(170)
    ok = _line("ok", (0.0, 0.0), (4.0, 0.0))
    bad = _line("bad", (0.0, 3.0), (4.0, 3.0))
    members = [FleetMember("v1", ok, 0.0, instance=base),
               FleetMember("v2", bad, 0.0, instance=base + 1, changes={"max_error_m": 1e-4})]  # fmt: skip
    s = fly_fleet(members, FleetFlightOptions(speed=float("inf"), on_fault=policy))  # type: ignore[arg-type]
    v1, v2 = s.vehicles
    assert v2["exit_code"] == ExitCode.TRACKING, v2["result"]  # its own abort: held, then landed
    assert s.first_fault is not None
    assert s.first_fault.startswith("v2: tracking error")
    assert s.exit_code == ExitCode.TRACKING
    if policy == "continue":
        assert v1["exit_code"] == 0, v1["result"]
        assert v1["landing_error_m"] < 0.1
    else:
        assert v1["exit_code"] == ExitCode.FLEET, v1["result"]
        assert "fleet: v2 failed (tracking" in v1["result"]
        # stopped at the fleet time of v2's fault (its first setpoints): at its start (still at the fleet's
        # start, or a few reports into its trajectory), not its end
        assert v1["phases"].get("trajectory", {"samples": 0})["samples"] < 20, v1["phases"]
        landed = not np.isnan(v1["landing_error_m"]) or "AUTO.LAND" in v1["modes"]
        assert landed == (policy == "land-all"), v1["modes"]


def _fleet_file(tmp_path: Path, sysid0: int, *, start_b: float, separation_m: float = 1.0) -> Path:
    (tmp_path / "east.yaml").write_text("""name: east
frame: enu
planner: {method: min_snap, speed: 1.5, limits: {velocity: 3, acceleration: 3}}
waypoints:
  - {x: 0, y: 0, z: 1.5, yaw_deg: 0}
  - {x: 4, y: 0, z: 1.5}
""")
    path = tmp_path / "pair.yaml"
    path.write_text(f"""name: pair
separation_m: {separation_m}
frame: enu
vehicles:
  - {{id: a, sysid: {sysid0}, mission: east.yaml}}
  - id: b
    sysid: {sysid0 + 1}
    start_s: {start_b}
    offset: [2, 0, 0]
    planner: {{method: min_snap, speed: 1.5, limits: {{velocity: 3, acceleration: 3}}}}
    waypoints:
      - {{x: 0, y: -2, z: 2.0, yaw_deg: 90}}
      - {{x: 0, y: 2, z: 2.0}}
""")
    return path


def test_gcs_fly_flies_a_fleet_file_and_reports_each_vehicle_and_the_separation(tmp_path: Path) -> None:
    import json
    import subprocess
    import sys

    instance = _free_pair(190)
    fleet = _fleet_file(tmp_path, instance + 1, start_b=0.8, separation_m=0.5)
    plan = subprocess.run([sys.executable, "-m", "gcs.cli.main", "plan", str(fleet), "--json"],
                          capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert plan.returncode == 0, plan.stderr
    planned = json.loads(plan.stdout)["min_separation_m"]
    cmd = [sys.executable, "-m", "gcs.cli.main", "fly", str(fleet), "--sim-speed", "max", "--json",
           "--log", str(tmp_path / "pair.mcap"), "--quiet"]  # fmt: skip
    fly = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert fly.returncode == 0, fly.stderr[-2000:]
    s = json.loads(fly.stdout)
    assert [v["id"] for v in s["vehicles"]] == ["a", "b"]
    assert all(v["result"] == "completed" for v in s["vehicles"]), [v["result"] for v in s["vehicles"]]
    assert abs(s["min_separation_flown_m"] - planned) < 0.05, (s["min_separation_flown_m"], planned)
    assert (tmp_path / "pair.mcap").stat().st_size > 0


def test_gcs_fly_refuses_a_fleet_whose_plans_conflict_before_anything_flies(tmp_path: Path) -> None:
    import subprocess
    import sys

    fleet = _fleet_file(tmp_path, 101, start_b=0.8, separation_m=2.0)  # they pass 0.97 m apart
    fly = subprocess.run([sys.executable, "-m", "gcs.cli.main", "fly", str(fleet), "--sim-speed", "max",
                          "--log", str(tmp_path / "never.mcap")],
                         capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert fly.returncode == ExitCode.UNPLANNABLE, fly.stderr
    assert "vehicles a and b come 0.971 m apart" in fly.stderr
    assert "nothing flies" in fly.stderr
    assert not (tmp_path / "never.mcap").exists()


def test_a_fault_before_the_fleet_starts_lands_the_others_whatever_the_policy(tmp_path: Path) -> None:
    """A fleet that cannot start is not held in the air: v2 is refused in its preflight (a rate too slow
    for PX4's offboard-loss timeout), v1 — hold-all — stops before the start and lands."""
    base = _free_pair(210)
    ok = _line("ok", (0.0, 0.0), (4.0, 0.0))
    members = [FleetMember("v1", ok, 0.0, instance=base),
               FleetMember("v2", _line("b", (0.0, 3.0), (4.0, 3.0)), 0.0, instance=base + 1,
                           changes={"rate_hz": 1.0})]  # fmt: skip
    s = fly_fleet(members, FleetFlightOptions(speed=float("inf"), on_fault="hold-all"))
    v1, v2 = s.vehicles
    assert v2["exit_code"] == ExitCode.PREFLIGHT, v2["result"]
    assert v1["exit_code"] == ExitCode.FLEET, v1["result"]
    assert "before the fleet's start; landing" in v1["result"]
    assert "trajectory" not in v1["phases"]
