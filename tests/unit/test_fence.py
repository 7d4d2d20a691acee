"""The mission fence: located validation, the continuous-time check of a trajectory, and ``gcs plan``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gcs.cli.main import main
from gcs.errors import InfeasibleTrajectory, MissionError, PlanningError
from gcs.mission import Fence, parse_mission
from gcs.planning import PiecewisePolynomial, Trajectory, plan_mission
from gcs.planning.fence import FENCE_TOLERANCE_M, FenceViolation, check_fence, fence_check, on_breaks

SQUARE = """\
name: square
fence: FENCE
waypoints:
  - {x: 0, y: 0, z: 1.5, yaw_deg: 0, t: 0}
  - {x: 4, y: 0, z: 2.0, yaw_deg: 90, t: 3.0}
  - {x: 4, y: 4, z: 2.0, t: 6.0, stop: true}
  - {x: 0, y: 4, z: 1.5, t: 9.0}
  - {x: 0, y: 0, z: 1.5, yaw_deg: 0, t: 12.0}
"""
WIDE_BOX = "{box: {x: [-2, 6], y: [-2, 6], z: [0.5, 3]}}"


def _mission(fence: str, text: str = SQUARE) -> str:
    return text.replace("FENCE", fence)


def _issues(fence: str, text: str = SQUARE) -> list[str]:
    with pytest.raises(MissionError) as info:
        parse_mission(_mission(fence, text), source="m.yaml")
    return [str(i) for i in info.value.issues]


def _unfenced(fence: str, text: str = SQUARE) -> Trajectory:
    """The trajectory of the mission without its fence (so that planning does not refuse it)."""
    return plan_mission(parse_mission(_mission(fence, text).replace(f"fence: {fence}\n", "")))


def _dense_excess(fence: Fence, traj: Trajectory) -> float:
    """How far ``traj`` goes beyond ``fence``, from 100,001 samples (independent of the exact check)."""
    t = np.linspace(traj.start_time, traj.end_time, 100_001)
    return max(fence.excess_m(p)[0] for p in traj.position(t))


# ----- the file format --------------------------------------------------------------------------------------
def test_box_and_cylinder_fences_load_in_the_mission_frame() -> None:
    box = parse_mission(_mission("{box: {x: [-1, 5], z: [0, 3]}, margin: 0.25}")).fence
    assert box == Fence(box=((-1.0, 5.0), None, (0.0, 3.0)), margin_m=0.25)
    cyl = parse_mission(_mission("{cylinder: {radius: 8, z: [1, 2.5]}}")).fence
    assert cyl == Fence(radius_m=8.0, z_m=(1.0, 2.5))
    assert cyl.shape == "cylinder"
    assert parse_mission(_mission(WIDE_BOX).replace("fence: " + WIDE_BOX + "\n", "")).fence is None


@pytest.mark.parametrize(
    ("fence", "where"),
    [
        ("{}", "m.yaml:2:8: fence: expected exactly one of 'box'"),
        ("{box: {x: [-9, 9]}, cylinder: {radius: 9}}", "m.yaml:2:8: fence: expected exactly one of"),
        ("{box: {}}", "m.yaml:2:14: fence.box: expected bounds for at least one of x, y, z"),
        ("{box: {x: [9, -9]}}", "m.yaml:2:18: fence.box.x: expected min < max"),
        ("{box: {x: [-9, .nan]}}", "m.yaml:2:23: fence.box.x[1]: expected a finite number"),
        ("{box: {w: [0, 1]}}", "m.yaml:2:15: fence.box.w: unknown key 'w'"),
        ("{cylinder: {z: [0, 3]}}", "m.yaml:2:19: fence.cylinder.radius: missing required key 'radius'"),
        ("{cylinder: {radius: -1}}", "m.yaml:2:28: fence.cylinder.radius: expected a value > 0"),
        ("{cylinder: {radius: 9, z: 3}}", "m.yaml:2:34: fence.cylinder.z: expected [min, max]"),
        ("{cylinder: {radius: 9}, margin: 9}", "m.yaml:2:40: fence.margin: expected less than half"),
        ("{box: {z: [0, 4]}, margin: -1}", "m.yaml:2:35: fence.margin: expected a value >= 0"),
        ("{cylinder: {radius: 9}, shape: x}", "m.yaml:2:32: fence.shape: unknown key 'shape'"),
        ("[0, 1]", "m.yaml:2:8: fence: expected a mapping with keys box, cylinder, polygon, margin"),
    ],
)
def test_a_bad_fence_is_a_located_error(fence: str, where: str) -> None:
    issues = _issues(fence)
    assert any(i.startswith(where) for i in issues), issues


def test_every_waypoint_outside_the_fence_is_a_located_error() -> None:
    issues = _issues("{cylinder: {radius: 5}}")  # (4, 4) is 5.66 m out
    assert issues == [
        "m.yaml:6:5: waypoints[2]: (4, 4, 2) lies 0.657 m outside the fence (beyond its radius 5); "
        "expected inside the cylinder radius 5 about the origin"
    ]
    issues = _issues("{box: {x: [-1, 3.5], z: [1.6, 3]}}")
    fields = [i.split(": ")[1] for i in issues]
    assert fields == ["waypoints[0]", "waypoints[1]", "waypoints[2]", "waypoints[3]", "waypoints[4]"]
    assert "beyond its z min 1.6" in issues[0]
    assert "beyond its x max 3.5" in issues[1]


def test_the_margin_applies_to_the_waypoints_too() -> None:
    issues = _issues("{box: {x: [-1, 4.5], y: [-1, 6]}, margin: 0.6}")
    assert len(issues) == 2  # waypoints 1 and 2, at x = 4
    assert (
        "waypoints[1]: (4, 0, 2) lies 0.1 m outside the fence less its margin (beyond its x max 4.5)"
        in (issues[0])
    )


def test_a_waypoint_on_the_face_of_the_fence_is_inside() -> None:
    fence = Fence(box=((0.0, 4.0), None, None))
    assert fence.excess_m((4.0, 7.0, -3.0)) == (0.0, "x max 4")
    assert parse_mission(_mission("{box: {x: [0, 4]}}"), source="m.yaml").fence is not None


# ----- the continuous-time check ----------------------------------------------------------------------------
def test_on_breaks_recuts_a_polynomial_exactly(rng: np.random.Generator) -> None:
    pp = PiecewisePolynomial(np.array([0.0, 1.0, 3.0]), rng.normal(size=(2, 8)))
    breaks = np.array([0.0, 0.25, 1.0, 1.5, 2.9, 3.0])
    cut = PiecewisePolynomial(breaks, on_breaks(pp, breaks))
    t = np.linspace(0.0, 3.0, 1001)
    np.testing.assert_allclose(cut(t), pp(t), rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "fence",
    [
        "{box: {x: [-0.5, 4.5], y: [-0.5, 4.5]}}",  # the square's sides bulge out to 4.556 m
        "{box: {x: [-0.6, 4.6], y: [-0.6, 4.6]}}",  # inside by 0.044 m
        "{box: {z: [1.45, 2.02]}}",
        "{cylinder: {radius: 5.8}}",
        "{cylinder: {radius: 5.9, z: [1.47, 2.2]}, margin: 0.02}",
    ],
)
def test_the_worst_excess_matches_dense_sampling(fence: str) -> None:
    mission = parse_mission(_mission(fence))
    assert mission.fence is not None
    traj = _unfenced(fence)
    check = fence_check(traj, mission.fence)
    dense = _dense_excess(mission.fence, traj)
    assert check.excess_m >= dense - 1e-9  # never below what samples see
    assert check.excess_m == pytest.approx(dense, abs=1e-6)  # and exact to rounding
    assert mission.fence.excess_m(check.pos_m)[0] == pytest.approx(check.excess_m, abs=1e-9)
    np.testing.assert_allclose(traj.position(check.t_s), check.pos_m, atol=1e-9)


def test_a_trajectory_that_leaves_between_samples_is_refused_with_segment_time_and_distance() -> None:
    text = _mission("{box: {x: [-0.5, 4.5], y: [-0.5, 4.5], z: [1, 3]}}")
    with pytest.raises(FenceViolation) as info:
        plan_mission(parse_mission(text))
    err = info.value
    assert isinstance(err, InfeasibleTrajectory)
    assert isinstance(err, PlanningError)
    assert err.exit_code == 3
    c = err.check
    assert 0 < c.excess_m < 0.1
    assert c.segment == int(np.searchsorted([0.0, 3.0, 6.0, 9.0, 12.0], c.t_s, side="right")) - 1
    assert f"in segment {c.segment} (waypoints[{c.segment}] to waypoints[{c.segment + 1}])" in str(err)
    assert f"at t={c.t_s:.3f} s" in str(err)
    assert f"{c.excess_m:.3g} m beyond its" in str(err)


def test_a_wide_fence_passes_and_reports_its_clearance() -> None:
    mission = parse_mission(_mission(WIDE_BOX))
    assert mission.fence is not None
    traj = plan_mission(mission)
    check = check_fence(traj, mission.fence)
    assert check is not None
    assert check.inside
    assert 0 < -check.excess_m <= 1.0  # the waypoints at z = 1.5 are 1 m above the floor 0.5
    assert -check.excess_m == pytest.approx(-_dense_excess(mission.fence, traj), abs=1e-6)


def test_no_fence_checks_nothing() -> None:
    traj = plan_mission(parse_mission(SQUARE.replace("fence: FENCE\n", "")))
    assert check_fence(traj, None) is None


def test_lspb_pieces_differ_from_the_segments_and_the_cylinder_still_sees_them() -> None:
    lspb = SQUARE.replace("name: square", "name: s\nplanner: {method: lspb}")
    mission = parse_mission(_mission("{cylinder: {radius: 5.66}}", lspb))
    traj = _unfenced("{cylinder: {radius: 5.66}}", lspb)
    assert traj.x.breaks.size > traj.waypoint_times.size  # three pieces a segment
    assert mission.fence is not None
    check = fence_check(traj, mission.fence)
    assert check.excess_m == pytest.approx(_dense_excess(mission.fence, traj), abs=1e-6)
    assert check.excess_m == pytest.approx(math.hypot(4, 4) - 5.66, abs=1e-6)  # the corner, a stop: no bulge
    assert check.excess_m < FENCE_TOLERANCE_M


# ----- gcs plan ---------------------------------------------------------------------------------------------
def test_gcs_plan_exits_3_when_the_trajectory_leaves_the_fence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(_mission("{box: {x: [-0.5, 4.5], y: [-0.5, 4.5]}}"))
    assert main(["plan", str(path)]) == 3
    err = capsys.readouterr().err
    assert err.startswith("gcs plan: the trajectory leaves the fence in segment ")
    assert main(["plan", str(path), "--no-feasibility"]) == 3
    assert "leaves the fence" in capsys.readouterr().err


def test_gcs_plan_exits_2_for_waypoints_outside_the_fence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(_mission("{cylinder: {radius: 2.5}}"))
    assert main(["plan", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:5:5: waypoints[1]: (4, 0, 2) lies 1.5 m outside the fence" in err


def test_gcs_plan_shows_the_clearance_of_a_fenced_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(_mission(WIDE_BOX))
    assert main(["plan", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["fence"]["shape"] == "box"
    assert 0 < info["fence"]["clearance_m"] <= 1.0
    assert main(["plan", str(path)]) == 0
    assert "fence     inside the box x in [-2, 6]" in capsys.readouterr().out


def test_ned_fences_bound_z_down() -> None:
    ned = SQUARE.replace("name: square", "name: n\nframe: ned").replace("z: 1.5", "z: -1.5")
    ned = ned.replace("z: 2.0", "z: -2.0")
    fence = "{box: {z: [-3, -1]}}"
    mission = parse_mission(_mission(fence, ned))
    assert mission.fence is not None
    assert fence_check(_unfenced(fence, ned), mission.fence).inside
    text = _mission(fence, ned)
    with pytest.raises(MissionError, match=r"beyond its z max -1"):
        parse_mission(text.replace("z: -1.5, yaw_deg: 0, t: 0", "z: -0.5, yaw_deg: 0, t: 0"))
