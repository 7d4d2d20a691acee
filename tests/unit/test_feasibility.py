"""Dynamic feasibility and time scaling, checked against independent formulas and denser sampling."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gcs.errors import InfeasibleTrajectory
from gcs.feasibility import (
    FeasibilityReport,
    check_feasibility,
    derivative_jumps,
    plan_feasible,
    scale_to_limits,
)
from gcs.mission import Limits, parse_mission
from gcs.planning import Waypoints, plan_waypoints
from gcs.planning.timeopt import cost_and_gradient, optimize_durations
from gcs.vehicle import default_vehicle

VEHICLE = default_vehicle()
TIMES = np.array([0.0, 2.0, 4.0, 6.0])
POS = np.array([[0, 0, 1.0], [3, 1, 1.5], [4, 4, 1.0], [1, 5, 2.0]], dtype=float)
YAW = np.array([0.0, 0.5, 1.5, 1.0])


def _wp(times: np.ndarray = TIMES) -> Waypoints:
    return Waypoints(times=times, pos=POS, yaw=YAW, stops=np.zeros(4, dtype=bool))


def _plan(durations: np.ndarray) -> object:
    times = np.concatenate([[0.0], np.cumsum(durations)])
    return plan_waypoints(_wp(times), method="min_snap", yaw_method="min_jerk")


def test_hover_thrust_fraction_and_tilt_match_the_closed_form() -> None:
    traj = _plan(np.diff(TIMES))
    report = check_feasibility(traj, VEHICLE, Limits())
    t = np.linspace(0, 6, 60001)
    acc = traj.position(t, 2)
    g = VEHICLE.gravity_mps2
    # Independent: the thrust vector is f = m (a + g e_z) + k v (linear drag); tilt is its angle from up.
    force = VEHICLE.mass_kg * (acc + np.array([0, 0, g])) + VEHICLE.linear_drag_coeff * traj.position(t, 1)
    tilt = np.degrees(np.arctan2(np.linalg.norm(force[:, :2], axis=1), force[:, 2]))
    peaks = report.peaks()
    errs = report.error_bounds()
    assert tilt.max() <= peaks["tilt_deg"] + errs["tilt_deg"] + 1e-9
    assert tilt.max() >= peaks["tilt_deg"] - 1e-3
    frac = np.linalg.norm(force, axis=1) / VEHICLE.max_thrust_n
    assert frac.max() == pytest.approx(peaks["thrust_frac"], abs=errs["thrust_frac"] + 1e-6)
    assert frac.min() == pytest.approx(peaks["thrust_frac_min"], abs=errs["thrust_frac_min"] + 1e-6)


def test_error_bounds_cover_what_lies_between_samples() -> None:
    traj = _plan(np.diff(TIMES) * 0.6)  # aggressive
    coarse = check_feasibility(traj, VEHICLE, Limits(), samples_per_piece=8)
    fine = check_feasibility(traj, VEHICLE, Limits(), samples_per_piece=512)
    for c in coarse.checks:
        f = next(x for x in fine.checks if x.name == c.name)
        if c.kind == "max":
            assert f.peak <= c.peak + c.error_bound + 1e-9, c.name
        else:
            assert f.peak >= c.peak - c.error_bound - 1e-9, c.name


def test_polynomial_peaks_are_exact() -> None:
    traj = _plan(np.diff(TIMES))
    report = check_feasibility(traj, VEHICLE, Limits())
    t = np.linspace(0, 6, 600001)
    speed = np.linalg.norm(traj.position(t, 1), axis=1).max()
    jerk = np.linalg.norm(traj.position(t, 3), axis=1).max()
    assert report.peaks()["speed_mps"] == pytest.approx(speed, rel=1e-9)
    assert report.peaks()["jerk_mps3"] == pytest.approx(jerk, rel=1e-7)
    assert report.peaks()["yaw_rate_dps"] == pytest.approx(np.degrees(np.abs(traj.yaw(t, 1)).max()), rel=1e-7)


def test_speed_limit_scales_time_by_the_exact_law() -> None:
    d0 = np.diff(TIMES)
    peak = check_feasibility(_plan(d0), VEHICLE, Limits()).peaks()["speed_mps"]
    bound = 0.5 * peak
    limits = Limits(velocity_mps=bound)
    traj, report = scale_to_limits(_plan, d0, lambda tr: check_feasibility(tr, VEHICLE, limits),
                                   allow_speedup=False)  # fmt: skip
    assert report.feasible
    # Speed scales as 1/k exactly: the shortest feasible stretch is peak / bound = 2.
    assert report.scale == pytest.approx(2.0, rel=2e-3)
    assert report.scale >= 2.0 * (1 - 1e-9)
    assert traj.duration == pytest.approx(6.0 * report.scale)


def test_speedup_reaches_the_limit_from_below_and_timed_missions_are_not_sped_up() -> None:
    d0 = np.diff(TIMES)
    peak = check_feasibility(_plan(d0), VEHICLE, Limits()).peaks()["speed_mps"]
    limits = Limits(velocity_mps=2.0 * peak)

    def check(tr: object) -> FeasibilityReport:
        return check_feasibility(tr, VEHICLE, limits)

    _, fast = scale_to_limits(_plan, d0, check, allow_speedup=True)
    # No faster than the speed law allows (k = 0.5), and as fast as the binding limit allows: some limit
    # is on its bound: 0.2 % faster breaks one (here a rotor reaches idle before the speed limit binds).
    assert fast.scale >= 0.5 * (1 - 1e-9)
    assert fast.scale < 1.0
    assert not check(_plan(d0 * fast.scale / 1.002)).feasible
    _, kept = scale_to_limits(_plan, d0, check, allow_speedup=False)
    assert kept.scale == 1.0


def test_limit_that_no_scaling_can_meet_is_a_typed_error() -> None:
    # Minimum thrust above hover: slowing down only approaches hover.
    limits = Limits(thrust_min_frac=0.9)
    with pytest.raises(InfeasibleTrajectory, match="no time scaling meets the limits"):
        scale_to_limits(_plan, np.diff(TIMES), lambda tr: check_feasibility(tr, VEHICLE, limits),
                        allow_speedup=False)  # fmt: skip


def test_a_drop_faster_than_gravity_needs_inverted_thrust_and_is_slowed() -> None:
    # Rest to rest 8 m down in 1 s peaks near -4 g: the thrust would have to point down (tilt > 90°).
    times = np.array([0.0, 1.0])
    pos = np.array([[0, 0, 10.0], [0, 0, 2.0]])
    wp = Waypoints(times=times, pos=pos, yaw=np.zeros(2), stops=np.zeros(2, dtype=bool))

    def plan(d: np.ndarray) -> object:
        return plan_waypoints(Waypoints(np.array([0.0, d[0]]), pos, np.zeros(2), wp.stops),
                              method="min_snap", yaw_method="min_jerk")  # fmt: skip

    report = check_feasibility(plan(np.array([1.0])), VEHICLE, Limits())
    assert not report.feasible
    assert "tilt_deg" in [c.name for c in report.violations()]
    _, scaled = scale_to_limits(plan, np.array([1.0]), lambda tr: check_feasibility(tr, VEHICLE, Limits()),
                                allow_speedup=False)  # fmt: skip
    assert scaled.feasible
    assert scaled.scale > 1.0


def test_jumps_are_found_where_they_are() -> None:
    traj = plan_waypoints(_wp(), method="linear", yaw_method="min_jerk")
    dv, tv, _, _ = derivative_jumps(traj)
    assert tv in (2.0, 4.0)
    v1 = (POS[1] - POS[0]) / 2.0
    v2 = (POS[2] - POS[1]) / 2.0
    v3 = (POS[3] - POS[2]) / 2.0
    assert dv == pytest.approx(max(np.abs(v2 - v1).max(), np.abs(v3 - v2).max()))
    smooth = plan_waypoints(_wp(), method="min_snap", yaw_method="min_jerk")
    assert derivative_jumps(smooth)[0] == 0.0
    assert derivative_jumps(smooth)[2] == 0.0


def test_envelope_gradient_matches_finite_differences() -> None:
    wp = _wp()
    d = np.diff(TIMES) * np.array([1.0, 0.7, 1.3])
    _, grad = cost_and_gradient(d, wp, 4)
    for i in range(d.size):
        h = 1e-6 * d[i]
        e = np.zeros(d.size)
        e[i] = h
        fd = (cost_and_gradient(d + e, wp, 4)[0] - cost_and_gradient(d - e, wp, 4)[0]) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=1e-5)
    # And the cost is the trajectory's own ∫ snap² (an independent evaluation).
    traj = _plan(d)
    cost, _ = cost_and_gradient(d, wp, 4)
    assert cost == pytest.approx(sum(a.integral_of_squared(4) for a in (traj.x, traj.y, traj.z)), rel=1e-9)


def test_optimised_allocation_lowers_cost_plus_time() -> None:
    wp = _wp(np.array([0.0, 1.0, 5.0, 6.0]))  # badly balanced times
    d0 = np.diff(wp.times)
    j0, _ = cost_and_gradient(d0, wp, 4)
    rho = 1.0 * 7 * j0 / d0.sum()
    d = optimize_durations(wp, "min_snap", 1.0, 0.2)
    j, grad = cost_and_gradient(d, wp, 4)
    assert j + rho * d.sum() < j0 + rho * d0.sum()
    np.testing.assert_allclose(grad + rho, 0.0, atol=1e-4 * rho)  # stationary: ∂J/∂T_i = -ρ


def test_plan_feasible_uses_the_mission_vehicle_and_limits(tmp_path: object) -> None:
    text = """planner: {method: min_snap, speed: 3.0, limits: {tilt_deg: 8}}
waypoints:
  - {x: 0, y: 0, z: 1}
  - {x: 6, y: 0, z: 1}
  - {x: 6, y: 6, z: 1}
"""
    mission = parse_mission(text)
    traj, report = plan_feasible(mission, VEHICLE)
    assert report.feasible
    peaks = report.peaks()
    # Untimed: as fast as the cruise speed and the 8° tilt allow — one of them is on its bound.
    assert peaks["speed_mps"] <= 3.0 * (1 + 1e-9)
    assert peaks["tilt_deg"] + report.error_bounds()["tilt_deg"] <= 8.0 * (1 + 1e-9)
    assert max(peaks["speed_mps"] / 3.0, (peaks["tilt_deg"] + report.error_bounds()["tilt_deg"]) / 8.0) > 0.99
    lighter = replace(VEHICLE, mass_kg=0.3)
    _, report_light = plan_feasible(mission, lighter, scale=False)
    assert report_light.peaks()["thrust_frac_min"] < report.peaks()["thrust_frac_min"]
    assert math.isfinite(traj.duration)


def test_limits_no_time_scaling_can_meet_are_refused_before_overflowing(tmp_path: Path) -> None:
    # Found by the mission fuzzer: a rotor-speed limit far below hover stretched the times up to 4e266x
    # (overflow warnings) before the refusal. Now refused as soon as the stretch passes a mission's length.
    from gcs.mission import load_mission

    path = tmp_path / "tiny.yaml"
    path.write_text(
        "name: tiny\nplanner:\n  method: min_snap\n  limits: {rotor_speed: {max: 4.4e-173}}\n"
        "waypoints:\n  - {x: 0, y: 0, z: 1.5, t: 0}\n  - {x: 4, y: 0, z: 2.0, t: 3.0}\n"
    )
    with pytest.raises(InfeasibleTrajectory, match="a mission may last") as err:
        plan_feasible(load_mission(path), default_vehicle())
    assert "rotor speed" in str(err.value)


def test_speeding_up_an_untimed_mission_keeps_every_segment_at_its_floor() -> None:
    """Bug: an untimed mission with loose limits was sped up uniformly below ``min_segment_time`` (the
    allocation's floor): 1 m hops at 40 m/s came out 0.75 s long with a floor of 1.5 s."""
    text = """planner:
  method: min_snap
  speed: 40.0
  min_segment_time: 1.5
waypoints:
  - {x: 0, y: 0, z: 1}
  - {x: 1, y: 0, z: 1}
  - {x: 1, y: 1, z: 1.2}
  - {x: 2, y: 1, z: 1}
"""
    mission = parse_mission(text)
    traj, report = plan_feasible(mission, VEHICLE)
    segments = np.diff(traj.waypoint_times)
    assert report.feasible
    assert segments.min() >= 1.5 * (1 - 1e-9), segments
    # The floor binds, not a limit: every segment is exactly on it (the allocation gave each 1.5 s).
    np.testing.assert_allclose(segments, 1.5, rtol=1e-9)
    assert report.scale == pytest.approx(1.0)
