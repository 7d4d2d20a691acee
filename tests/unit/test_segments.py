"""Per-segment speeds, holds (dwell times) and return to launch: YAML, planning, import, export, summary.

Expected durations are computed here from the rest-to-rest rule documented in gcs.planning.timing
(``T = D / v + v / a`` when the segment reaches cruise, ``D >= v^2 / a``; else ``T = 2 sqrt(D / a)``),
not by calling it; holds are checked on the planned polynomials themselves.
"""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import gcs
from gcs.errors import MissionError
from gcs.export import export
from gcs.mission import load_mission, parse_mission
from gcs.mission.model import Fence
from gcs.mission.qgc_plan import parse_plan
from gcs.mission.wpl import parse_wpl
from gcs.planning import mission_waypoints, plan_mission
from gcs.planning.fence import FenceViolation, fence_check

ROOT = Path(__file__).resolve().parents[2]
PLAN = ROOT / "missions" / "qgc" / "square.plan"
WPL = ROOT / "missions" / "qgc" / "square.waypoints"

SPEEDS = """planner: {speed: 2, limits: {acceleration: 1.5}}
waypoints:
  - {x: 0, y: 0, z: 1}
  - {x: 10, y: 0, z: 1, speed: 3}
  - {x: 20, y: 0, z: 1}
  - {x: 20, y: 9, z: 1, speed: 1}
  - {x: 14, y: 9, z: 1}
"""
HOLD = """home: {lat: 47.3977, lon: 8.5456, alt: 488}
planner: {speed: 2}
waypoints:
  - {x: 0, y: 0, z: 1}
  - {x: 6, y: 0, z: 1, yaw_deg: 90, hold_s: 4.5}
  - {x: 6, y: 6, z: 2}
  - {x: 0, y: 6, z: 2, hold_s: 2}
"""


def rest_to_rest_s(distance_m: float, speed_mps: float, accel_mps2: float) -> float:
    """The documented allocation rule, written out independently."""
    if distance_m >= speed_mps**2 / accel_mps2:
        return distance_m / speed_mps + speed_mps / accel_mps2
    return 2.0 * math.sqrt(distance_m / accel_mps2)


def _error(text: str) -> str:
    with pytest.raises(MissionError) as err:
        parse_mission(text, source="m.yaml")
    return str(err.value)


# -- per-segment speed ----------------------------------------------------------------------------
def test_each_segment_is_allocated_at_its_own_speed() -> None:
    mission = parse_mission(SPEEDS)
    assert mission.segment_speeds_mps() == (2.0, 3.0, 3.0, 1.0)
    durations = np.diff(mission_waypoints(mission).times)
    expected = [rest_to_rest_s(10, 2, 1.5), rest_to_rest_s(10, 3, 1.5), rest_to_rest_s(9, 3, 1.5),
                rest_to_rest_s(6, 1, 1.5)]  # fmt: skip
    assert durations == pytest.approx(expected, rel=1e-12)
    assert expected[1] == pytest.approx(10 / 3 + 2)  # reaches cruise
    # planned without limits, the trajectory keeps these times
    assert plan_mission(mission).durations == pytest.approx(expected, rel=1e-12)


def test_the_velocity_limit_caps_each_segment_speed() -> None:
    mission = parse_mission(SPEEDS.replace("acceleration: 1.5", "acceleration: 1.5, velocity: 2.5"))
    durations = np.diff(mission_waypoints(mission).times)
    expected = [rest_to_rest_s(10, 2, 1.5), rest_to_rest_s(10, 2.5, 1.5), rest_to_rest_s(9, 2.5, 1.5),
                rest_to_rest_s(6, 1, 1.5)]  # fmt: skip
    assert durations == pytest.approx(expected, rel=1e-12)


def test_a_faster_segment_is_not_slowed_to_the_planner_speed_by_scaling() -> None:
    # Time scaling takes the fastest segment speed as the top speed (with the velocity limit).
    fast = gcs.plan(parse_mission(SPEEDS.replace("speed: 3}", "speed: 6}"))).trajectory
    slow = gcs.plan(parse_mission(SPEEDS)).trajectory
    assert fast.duration < slow.duration


def test_speed_errors_are_located() -> None:
    timed = "waypoints:\n  - {x: 0, y: 0, z: 1, t: 0}\n  - {x: 1, y: 0, z: 1, t: 2, speed: 3}\n"
    assert "m.yaml:3:37: waypoints[1].speed: 'speed' applies to missions whose times the planner " in _error(
        timed
    )
    assert "m.yaml:3:31: waypoints[1].speed: expected a value <= 100, got 101" in _error(
        "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1, speed: 101}\n"
    )
    assert "waypoints[0].speed: expected a speed in m/s, got a string 'fast'" in _error(
        "waypoints:\n  - {x: 0, y: 0, z: 1, speed: fast}\n  - {x: 1, y: 0, z: 1}\n"
    )


def _plan_doc() -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(PLAN.read_text())
    return copy.deepcopy(doc)


def _item(command: int, params: list[Any], frame: int = 3) -> dict[str, Any]:
    return {"autoContinue": True, "command": command, "frame": frame, "params": params, "type": "SimpleItem"}


def test_qgc_plan_with_two_speed_changes_plans_with_both() -> None:
    doc = _plan_doc()
    items = doc["mission"]["items"]  # 0 speed 2, 1 take-off, 2..5 the square's corners (3 holds 1 s)
    items.insert(5, _item(178, [1, 1.0, -1, 0, 0, 0, 0], frame=2))  # after the third corner
    items.insert(3, _item(178, [1, 3.0, -1, 0, 0, 0, 0], frame=2))  # after the first corner
    items.insert(4, _item(178, [1, -1, -1, 0, 0, 0, 0], frame=2))  # p2 <= 0: no change
    mission = parse_plan(json.dumps(doc), source="m.plan")
    assert mission.planner.speed_mps == 2.0  # the change before any position
    assert [w.speed_mps for w in mission.waypoints] == [None, 3.0, None, 1.0, None]
    assert mission.segment_speeds_mps() == (2.0, 3.0, 3.0, 1.0)
    wp = mission_waypoints(mission)
    moving = np.diff(wp.times)[~wp.hold_segments()]
    pos = [w.pos_m for w in mission.waypoints]
    turn_s = 1.5  # the 90° turn of the first segment: 90°/s, 180°/s² (the defaults) -> 1 s + 0.5 s
    legs = zip(pos[:-1], pos[1:], (2.0, 3.0, 3.0, 1.0), strict=True)
    expected = [max(rest_to_rest_s(math.dist(a, b), v, 2.0), turn_s if i == 0 else 0.0)
                for i, (a, b, v) in enumerate(legs)]  # fmt: skip
    assert moving == pytest.approx(expected, rel=1e-9)
    assert gcs.plan(mission).feasible


# -- holds -----------------------------------------------------------------------------------------
def _hold_window(traj: gcs.planning.Trajectory, j: int) -> np.ndarray:
    return np.linspace(traj.waypoint_times[j], traj.waypoint_times[j + 1], 401)


@pytest.mark.parametrize("method", ["min_snap", "min_jerk", "min_accel", "quintic", "septic", "lspb"])
def test_a_hold_is_constant_for_exactly_its_time(method: str) -> None:
    mission = parse_mission(HOLD)
    traj = plan_mission(mission, method=method)
    assert traj.knot_waypoints() == [0, 1, 1, 2, 3, 3]
    for j, hold_s, where in ((1, 4.5, (6.0, 0.0, 1.0)), (4, 2.0, (0.0, 6.0, 2.0))):
        assert traj.durations[j] == pytest.approx(hold_s, abs=1e-12)
        t = _hold_window(traj, j)
        assert np.max(np.abs(traj.position(t) - np.array(where))) < 1e-9
        assert np.max(np.abs(traj.position(t[1:-1], 1))) < 1e-9
        assert np.ptp(traj.yaw_at(t)) < 1e-9
    assert traj.segment_label(1) == "the hold at waypoints[1]"
    assert traj.segment_label(2) == "segment 1 (waypoints[1] to waypoints[2])"


def test_a_hold_keeps_its_time_through_time_scaling_and_the_moving_segments_do_not_change() -> None:
    mission = parse_mission(HOLD)
    rest_only = HOLD.replace(", hold_s: 4.5", ", stop: true").replace(", hold_s: 2", ", stop: true")
    without = parse_mission(rest_only)
    plan, plain = gcs.plan(mission), gcs.plan(without)
    assert plan.time_scale != 1.0
    assert plan.trajectory.durations[[1, 4]] == pytest.approx([4.5, 2.0], abs=1e-12)
    moving = np.delete(plan.trajectory.durations, [1, 4])
    assert moving == pytest.approx(plain.trajectory.durations, rel=1e-6)
    assert plan.trajectory.duration == pytest.approx(plain.trajectory.duration + 6.5, rel=1e-6)


def test_hold_errors_are_located() -> None:
    base = "waypoints:\n  - {x: 0, y: 0, z: 1}\n  - {x: 1, y: 0, z: 1, %s}\n"
    assert "m.yaml:3:32: waypoints[1].hold_s: expected a value > 0, got 0" in _error(base % "hold_s: 0")
    assert "waypoints[1].hold_s: expected a value <= 3600, got 3601" in _error(base % "hold_s: 3601")
    assert "waypoints[1].hold_s: expected a finite number" in _error(base % "hold_s: .inf")
    assert "m.yaml:3:41: waypoints[1].stop: a waypoint with 'hold_s' comes to rest" in _error(
        base % "hold_s: 2, stop: false"
    )
    timed = "waypoints:\n  - {x: 0, y: 0, z: 1, t: 0, hold_s: 1}\n  - {x: 1, y: 0, z: 1, t: 2}\n"
    assert "m.yaml:2:38: waypoints[0].hold_s: 'hold_s' applies to missions whose times" in _error(timed)
    assert parse_mission(base % "hold_s: 2").waypoints[1].stop


def test_global_poly_cannot_hold() -> None:
    with pytest.raises(gcs.errors.PlanningError, match="cannot rest"):
        plan_mission(parse_mission(HOLD), method="global_poly")


def test_fence_messages_name_the_missions_own_waypoints_after_a_hold() -> None:
    traj = plan_mission(parse_mission(HOLD))
    # y <= 5 is left only after waypoints[2] (y = 6 from there on): its worst point lies between
    # waypoints[2] and [3] (the path overshoots the corner), trajectory segment 3 after the hold.
    check = fence_check(traj, Fence(box=(None, (-1.0, 5.0), None)))
    assert check.segment == 3
    assert check.segment_label == "segment 2 (waypoints[2] to waypoints[3])"
    assert "in segment 2 (waypoints[2] to waypoints[3]) at t=" in str(
        FenceViolation(check, Fence(box=(None, (-1.0, 5.0), None)))
    )


def test_wpl_and_loiter_hold_times_become_hold_s() -> None:
    m = parse_wpl(WPL.read_text())
    assert [w.hold_s for w in m.waypoints] == [None, None, 1.0, None, None]
    doc = _plan_doc()
    items = doc["mission"]["items"]
    items[4] = _item(19, [7.5, 0, 0, 0, *items[4]["params"][4:7]])  # loiter 7.5 s at the fourth corner
    items.append(_item(19, [0, 0, 0, 0, 47.3977, 8.54562, 1.5]))  # a loiter of no time: rest only
    m = parse_plan(json.dumps(doc))
    assert [w.hold_s for w in m.waypoints] == [None, None, 1.0, 7.5, None, None]
    assert [w.stop for w in m.waypoints] == [False, False, True, True, False, True]
    items[4]["params"][0] = 4000
    with pytest.raises(MissionError, match=r"mission.items\[4\]: \(as waypoints\[3\].hold_s\) expected a "
                                           "value <= 3600"):  # fmt: skip
        parse_plan(json.dumps(doc))


# -- return to launch ------------------------------------------------------------------------------
def test_return_to_launch_flies_back_level_then_lands_at_home() -> None:
    doc = _plan_doc()
    items = doc["mission"]["items"]
    del items[5]  # the square's last corner (home); it ends at (0, 4, 1.5)
    items[4]["params"][6] = 3.0  # ... 3 m up
    items.append(_item(20, [0, 0, 0, 0, 0, 0, 0], frame=2))
    m = parse_plan(json.dumps(doc), source="m.plan")
    assert m.waypoints[-3].pos_m == pytest.approx((0.0, 4.0, 3.0), abs=1e-4)
    assert m.waypoints[-2].pos_m == pytest.approx((0.0, 0.0, 3.0), abs=1e-4)  # over home, level
    assert m.waypoints[-1].pos_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-4)  # on the ground at home
    assert m.waypoints[-1].line == m.waypoints[-2].line  # both from the return's item
    assert gcs.plan(m).feasible
    items.append(_item(16, [0, 0, 0, 0, 47.3977, 8.5456, 2]))
    with pytest.raises(MissionError) as err:
        parse_plan(json.dumps(doc), source="m.plan")
    assert ("mission.items[6]: MAV_CMD_NAV_WAYPOINT (16) after MAV_CMD_NAV_RETURN_TO_LAUNCH (20) at "
            "mission.items[5]: that is the mission's last navigation item") in str(err.value)  # fmt: skip


def test_return_to_launch_needs_a_waypoint_before_it_and_a_wpl_reads_it() -> None:
    doc = _plan_doc()
    doc["mission"]["items"] = [doc["mission"]["items"][0], _item(20, [0, 0, 0, 0, 0, 0, 0], frame=2)]
    with pytest.raises(MissionError, match=r"mission.items\[1\]: MAV_CMD_NAV_RETURN_TO_LAUNCH \(20\) as the "
                                           "first position"):  # fmt: skip
        parse_plan(json.dumps(doc))
    lines = WPL.read_text().splitlines()
    rtl = "5\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1"
    m = parse_wpl("\n".join([*lines[:6], rtl]))  # the square without its last corner, then RTL
    assert [tuple(round(v, 3) for v in w.pos_m) for w in m.waypoints[-3:]] == [
        (0.0, 4.0, 1.5), (0.0, 0.0, 1.5), (0.0, 0.0, 0.0)]  # fmt: skip


# -- export and summary ----------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", ["plan", "waypoints"])
def test_export_writes_holds_and_speeds_back(tmp_path: Path, fmt: str) -> None:
    mission = parse_mission(HOLD.replace("yaw_deg: 90, hold_s: 4.5}", "yaw_deg: 90, hold_s: 4.5, speed: 3}"))
    text, line, _ = export(mission, fmt, tolerance_m=0.05)  # type: ignore[arg-type]
    out = tmp_path / f"back.{fmt}"
    out.write_text(text)
    back = load_mission(out)
    holds = [w.hold_s for w in back.waypoints if w.hold_s is not None]
    assert holds == [4.5, 2.0]
    held = [w for w in back.waypoints if w.hold_s is not None]
    assert held[0].pos_m == pytest.approx((6.0, 0.0, 1.0), abs=1e-4)
    assert held[1].pos_m == pytest.approx((0.0, 6.0, 2.0), abs=1e-4)
    speeds = [(i, w.speed_mps) for i, w in enumerate(back.waypoints) if w.speed_mps is not None]
    assert [s for _, s in speeds] == [3.0]
    assert back.waypoints[speeds[0][0]] is held[0]  # from where it leaves waypoints[1]
    assert line.hold_s is not None
    assert float(np.sum(line.hold_s)) == pytest.approx(6.5)


def test_plan_summary_shows_speeds_and_holds() -> None:
    mission = parse_mission(HOLD.replace("z: 2}", "z: 2, speed: 1.5}", 1))
    info = gcs.plan(mission).summary()
    assert info["waypoints"] == 4
    assert info["segments"] == 5
    assert info["speeds"] == [{"waypoint": 2, "speed_mps": 1.5}]
    assert info["holds"] == [{"waypoint": 1, "hold_s": 4.5}, {"waypoint": 3, "hold_s": 2.0}]
    assert gcs.plan(parse_mission(SPEEDS.replace("speed: 3", "speed: 2.5"))).summary()["holds"] == []


def test_cli_plan_prints_speeds_and_holds(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(HOLD.replace("z: 2}", "z: 2, speed: 1.5}", 1))
    out = subprocess.run([sys.executable, "-m", "gcs.cli.main", "plan", str(path)], capture_output=True,
                         text=True, timeout=120, check=False)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "\nspeeds    waypoints[2] 1.5 m/s\n" in out.stdout
    assert "\nholds     waypoints[1] 4.5 s, waypoints[3] 2 s\n" in out.stdout


def test_a_hold_stays_exact_and_constant_with_a_corridor_and_optimised_times() -> None:
    text = HOLD.replace("planner: {speed: 2}",
                        "planner: {speed: 2, time_allocation: optimize, corridor: {width: 0.3}}")  # fmt: skip
    traj = gcs.plan(parse_mission(text)).trajectory
    assert traj.durations[[1, 4]] == pytest.approx([4.5, 2.0], abs=1e-12)
    for j in (1, 4):
        t = _hold_window(traj, j)
        assert np.max(np.abs(traj.position(t) - traj.position(t[:1]))) < 1e-9
