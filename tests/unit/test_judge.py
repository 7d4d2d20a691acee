"""FlightJudge: reported positions against the plan of each phase, checked with an independent reference.

A rest-to-rest min-snap segment between two waypoints is the septic "smoothstep"
p(τ) = p0 + (p1 − p0)·(35s⁴ − 84s⁵ + 70s⁶ − 20s⁷), s = τ/T (the unique degree-7 polynomial with zero
velocity, acceleration and jerk at both ends); the reference here is that closed form, converted from ENU to
NED by hand (north = y, east = x, down = −z), never the planner's own evaluation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.offboard.judge import FlightJudge
from gcs.planning import Waypoints, plan_waypoints
from gcs.planning.trajectory import Trajectory

P0 = np.array([0.0, 0.0, 2.0])  # ENU, m
P1 = np.array([2.0, 1.0, 3.0])
DURATION_S = 4.0


def _plan(p0: np.ndarray = P0, p1: np.ndarray = P1, duration_s: float = DURATION_S) -> Trajectory:
    wp = Waypoints(times=np.array([0.0, duration_s]), pos=np.vstack([p0, p1]), yaw=np.zeros(2),
                   stops=np.zeros(2, dtype=bool))  # fmt: skip
    return plan_waypoints(wp, method="min_snap", yaw_method="min_jerk", frame="enu")


def _enu_to_ned(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)


def _septic_ned(tau_s: np.ndarray, p0: np.ndarray = P0, p1: np.ndarray = P1,
                duration_s: float = DURATION_S) -> np.ndarray:  # fmt: skip
    """(N, 3) NED: the closed-form rest-to-rest segment at trajectory times ``tau_s``, clamped to it."""
    s = np.clip(np.asarray(tau_s, dtype=float) / duration_s, 0.0, 1.0)
    sigma = 35 * s**4 - 84 * s**5 + 70 * s**6 - 20 * s**7
    return _enu_to_ned(p0 + np.outer(sigma, p1 - p0))


def test_the_two_waypoint_plan_is_the_closed_form_septic_segment() -> None:
    # The premise of every other test here: the reference below is independent of the planner.
    traj = _plan()
    t = np.linspace(0.0, DURATION_S, 2001)
    assert np.max(np.abs(_enu_to_ned(traj.position(t)) - _septic_ned(t))) < 1e-9


def test_a_constant_offset_gives_rms_and_max_equal_to_its_length() -> None:
    traj = _plan()
    judge = FlightJudge()
    tv0 = 100.0  # the vehicle's time at trajectory time 0
    offset = np.array([0.03, -0.04, 0.12])  # |offset| = 0.13 m
    judge.begin("trajectory", traj, tv0)
    tau = np.linspace(0.0, DURATION_S, 201)
    errs = [judge.observe(tv0 + t, p + offset) for t, p in zip(tau, _septic_ned(tau), strict=True)]
    judge.end()
    assert errs == [pytest.approx(0.13, abs=1e-9)] * tau.size
    rms, worst = judge.totals()
    assert rms == pytest.approx(0.13, abs=1e-9)
    assert worst == pytest.approx(0.13, abs=1e-9)
    row = judge.by_phase()["trajectory"]
    assert row["samples"] == tau.size
    assert row["rms_error_m"] == pytest.approx(0.13, abs=1e-9)
    assert row["max_error_m"] == pytest.approx(0.13, abs=1e-9)


def test_a_time_varying_error_has_the_rms_and_max_computed_by_hand() -> None:
    traj = _plan()
    judge = FlightJudge()
    judge.begin("trajectory", traj, 7.0)
    tau = np.linspace(0.0, DURATION_S, 101)
    sizes = 0.01 + 0.2 * tau / DURATION_S  # error along north growing from 1 cm to 21 cm
    for t, p, e in zip(tau, _septic_ned(tau), sizes, strict=True):
        judge.observe(7.0 + t, p + np.array([e, 0.0, 0.0]))
    rms, worst = judge.totals()
    assert rms == pytest.approx(math.sqrt(float(np.mean(sizes**2))), rel=1e-9)
    assert worst == pytest.approx(0.21, rel=1e-9)


def test_the_reference_is_read_at_the_reports_own_time_relative_to_the_phase_start() -> None:
    traj = _plan()
    judge = FlightJudge()
    judge.begin("trajectory", traj, 50.0)
    for tau in (0.0, 0.7, 1.9, 2.0, 3.3, 4.0):
        ref = judge.reference_ned(50.0 + tau)
        assert ref is not None
        np.testing.assert_allclose(ref, _septic_ned(np.array([tau]))[0], atol=1e-9)
    # a report of the true position stamped 0.5 s late is an error of the path travelled in those 0.5 s
    err = judge.observe(50.0 + 2.5, _septic_ned(np.array([2.0]))[0])
    expected = np.linalg.norm(_septic_ned(np.array([2.5]))[0] - _septic_ned(np.array([2.0]))[0])
    assert err == pytest.approx(float(expected), rel=1e-9)
    assert expected > 0.1  # the check means something: the vehicle moves fast mid-segment


def test_times_before_the_start_and_after_the_end_clamp_to_the_end_points() -> None:
    traj = _plan()
    judge = FlightJudge()
    judge.begin("trajectory", traj, 20.0)
    start, end = _enu_to_ned(P0), _enu_to_ned(P1)
    for t_v in (0.0, 19.0, 19.999):
        np.testing.assert_allclose(judge.reference_ned(t_v), start, atol=1e-12)
    for t_v in (24.0, 24.5, 1e6):
        np.testing.assert_allclose(judge.reference_ned(t_v), end, atol=1e-12)
    assert judge.observe(10.0, start + np.array([0.0, 0.0, 0.5])) == pytest.approx(0.5, abs=1e-12)
    assert judge.observe(99.0, end - np.array([0.3, 0.4, 0.0])) == pytest.approx(0.5, abs=1e-12)


def test_a_final_phase_compares_with_the_end_point_whatever_the_time() -> None:
    traj = _plan()
    judge = FlightJudge()
    judge.begin("hold", traj, 30.0, final=True)
    end = _enu_to_ned(P1)
    for t_v in (0.0, 29.0, 30.0, 31.0, 32.0, 1000.0):  # before, at and after its start: all the end point
        np.testing.assert_allclose(judge.reference_ned(t_v), end, atol=1e-12)
    # at the phase start a report of the trajectory's *start* is the whole segment's length away
    err = judge.observe(30.0, _enu_to_ned(P0))
    assert err == pytest.approx(float(np.linalg.norm(P1 - P0)), rel=1e-12)
    assert judge.observe(30.5, end) == pytest.approx(0.0, abs=1e-12)


def test_phases_are_judged_against_their_own_plans_and_summarised_apart() -> None:
    transfer = _plan(np.array([0.5, -0.5, 1.0]), P0, 2.0)
    traj = _plan()
    judge = FlightJudge()
    a, b = np.array([0.0, 0.06, -0.08]), np.array([0.0, 0.0, 0.02])  # 0.10 m and 0.02 m
    judge.begin("transfer", transfer, 10.0)
    tau_a = np.linspace(0.0, 2.0, 41)
    for t, p in zip(tau_a, _septic_ned(tau_a, np.array([0.5, -0.5, 1.0]), P0, 2.0), strict=True):
        judge.observe(10.0 + t, p + a)
    judge.end()
    judge.begin("trajectory", traj, 12.5)
    tau_b = np.linspace(0.0, DURATION_S, 81)
    for t, p in zip(tau_b, _septic_ned(tau_b), strict=True):
        judge.observe(12.5 + t, p + b)
    judge.end()
    phases = judge.by_phase()
    assert set(phases) == {"transfer", "trajectory"}
    assert phases["transfer"]["samples"] == 41
    assert phases["transfer"]["rms_error_m"] == pytest.approx(0.10, abs=1e-9)
    assert phases["trajectory"]["samples"] == 81
    assert phases["trajectory"]["max_error_m"] == pytest.approx(0.02, abs=1e-9)
    rms, worst = judge.totals()
    assert rms == pytest.approx(math.sqrt((41 * 0.10**2 + 81 * 0.02**2) / 122), abs=1e-9)
    assert worst == pytest.approx(0.10, abs=1e-9)


def test_two_phases_of_one_name_are_summarised_together() -> None:
    traj = _plan()
    judge = FlightJudge()
    end = _enu_to_ned(P1)
    judge.begin("hold", traj, 0.0, final=True)
    judge.observe(1.0, end + np.array([0.3, 0.0, 0.0]))
    judge.end()
    judge.begin("hold", traj, 5.0, final=True)
    judge.observe(6.0, end + np.array([0.0, 0.4, 0.0]))
    judge.observe(6.1, end)
    judge.end()
    row = judge.by_phase()["hold"]
    assert row["samples"] == 3
    assert row["rms_error_m"] == pytest.approx(math.sqrt((0.09 + 0.16) / 3), abs=1e-12)
    assert row["max_error_m"] == pytest.approx(0.4, abs=1e-12)
    assert "_sq" not in row


def test_nothing_is_recorded_outside_the_phases() -> None:
    traj = _plan()
    judge = FlightJudge()
    assert judge.reference_ned(1.0) is None
    assert judge.observe(1.0, np.zeros(3)) is None  # before any phase
    judge.begin("trajectory", traj, 0.0)
    judge.observe(1.0, _septic_ned(np.array([1.0]))[0] + np.array([0.0, 0.0, 0.1]))
    judge.end()
    assert judge.reference_ned(1.5) is None
    assert judge.observe(1.5, np.full(3, 50.0)) is None  # between phases: a wild report changes nothing
    assert judge.all_errors().tolist() == [pytest.approx(0.1, abs=1e-12)]
    assert judge.totals()[1] == pytest.approx(0.1, abs=1e-12)


def test_totals_are_nan_when_nothing_was_measured() -> None:
    judge = FlightJudge()
    rms, worst = judge.totals()
    assert math.isnan(rms)
    assert math.isnan(worst)
    assert judge.by_phase() == {}
    judge.begin("trajectory", _plan(), 0.0)  # a phase in which no position arrived
    judge.end()
    rms, worst = judge.totals()
    assert math.isnan(rms)
    assert math.isnan(worst)
    row = judge.by_phase()["trajectory"]
    assert row["samples"] == 0
    assert math.isnan(row["rms_error_m"])
    assert math.isnan(row["max_error_m"])


def test_a_ned_mission_is_compared_without_conversion() -> None:
    wp = Waypoints(times=np.array([0.0, 2.0]), pos=np.array([[1.0, 2.0, -3.0], [1.0, 4.0, -3.0]]),
                   yaw=np.zeros(2), stops=np.zeros(2, dtype=bool))  # fmt: skip
    traj = plan_waypoints(wp, method="min_snap", yaw_method="min_jerk", frame="ned")
    judge = FlightJudge()
    judge.begin("trajectory", traj, 0.0)
    np.testing.assert_allclose(judge.reference_ned(1.0), [1.0, 3.0, -3.0], atol=1e-12)  # half way, s = ½
