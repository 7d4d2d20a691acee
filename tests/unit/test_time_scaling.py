"""Time scaling without re-solving: a stretched plan is the first plan re-timed, where the method allows it.

Each method :func:`gcs.planning.planner.stretch_invariant` calls invariant is compared with a fresh solve at
the stretched times (to 1e-9); the ones it does not are shown to differ. Then the search itself: the
shortest stretch to the tolerance, with few checks, and the refusals it certifies.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.errors import InfeasibleTrajectory
from gcs.feasibility import (
    SCALE_TOLERANCE,
    PlanTimings,
    check_feasibility,
    plan_feasible,
)
from gcs.mission.model import Corridor
from gcs.planning.corridor import SegmentSpec
from gcs.planning.planner import Waypoints, plan_waypoints, retimed, stretch_invariant
from gcs.planning.trajectory import Trajectory
from gcs.vehicle import default_vehicle
from rig.survey import survey

VEHICLE = default_vehicle()
STRETCHES = (0.6, 2.3, 17.0)


def _waypoints(n: int = 8, *, hold: bool = False, seed: int = 3) -> Waypoints:
    """A random walk with a stop in the middle; ``hold``: waypoint 3 held for 2 s (two stop knots)."""
    rng = np.random.default_rng(seed)
    pos = np.cumsum(rng.normal(size=(n, 3)) * 3.0, axis=0)
    yaw = np.cumsum(rng.normal(size=n))
    stops = np.zeros(n, dtype=bool)
    stops[n // 2] = True
    times = np.concatenate([[5.0], 5.0 + np.cumsum(rng.uniform(0.5, 3.0, n - 1))])
    origin = None
    if hold:
        i = 3
        pos = np.insert(pos, i, pos[i], axis=0)
        yaw = np.insert(yaw, i, yaw[i])
        stops = np.insert(stops, i, True)
        stops[i] = stops[i + 1] = True
        times = np.insert(times, i + 1, times[i] + 2.0)
        times[i + 2 :] += 2.0
        origin = np.concatenate([np.arange(i + 1), np.arange(i, n)])
    return Waypoints(times=times, pos=pos, yaw=yaw, stops=stops, origin=origin)


def _stretched(wp: Waypoints, k: float) -> tuple[Waypoints, np.ndarray]:
    holds = wp.hold_segments()
    factor = np.where(holds, 1.0, k)
    times = np.concatenate([[wp.times[0]], wp.times[0] + np.cumsum(np.diff(wp.times) * factor)])
    return Waypoints(times=times, pos=wp.pos, yaw=wp.yaw, stops=wp.stops, origin=wp.origin), factor


def _difference(a: Trajectory, b: Trajectory) -> float:
    """Largest relative difference of break times and coefficients, over the four axes."""
    worst = 0.0
    for x, y in zip(a.axes(), b.axes(), strict=True):
        assert x.breaks.shape == y.breaks.shape
        worst = max(
            worst,
            float(np.max(np.abs(x.breaks - y.breaks)) / np.max(np.abs(y.breaks))),
            float(np.max(np.abs(x.coeffs - y.coeffs)) / (1.0 + np.max(np.abs(y.coeffs)))),
        )
    return worst


def _assert_retimed_is_a_fresh_solve(wp: Waypoints, tol: float = 1e-9, **kw: object) -> None:
    base = plan_waypoints(wp, **kw)  # type: ignore[arg-type]
    for k in STRETCHES:
        wp_k, factor = _stretched(wp, k)
        fresh = plan_waypoints(wp_k, **kw)  # type: ignore[arg-type]
        again = retimed(base, wp_k.times, factor)
        assert again is not None
        assert _difference(again, fresh) < tol, (kw, k)


POSITION = ("min_accel", "min_jerk", "min_snap", "cubic", "quintic", "septic", "linear", "lspb",
            "global_poly")  # fmt: skip
YAW = ("min_accel", "min_jerk", "min_snap", "cubic", "linear", "lspb", "global_poly")


@pytest.mark.parametrize("method", POSITION)
@pytest.mark.parametrize("hold", [False, True])
def test_every_invariant_method_retimed_equals_a_fresh_solve(method: str, hold: bool) -> None:
    wp = _waypoints(hold=hold)
    for yaw_method in YAW:
        if method == "global_poly" and hold:
            continue  # refused by the planner: one polynomial cannot rest at a hold
        holds = wp.hold_segments()
        if not stretch_invariant(method, yaw_method, holds=holds):
            assert yaw_method == "global_poly"
            assert hold
            continue
        _assert_retimed_is_a_fresh_solve(wp, method=method, yaw_method=yaw_method)


def _tube_specs(wp: Waypoints) -> list[SegmentSpec]:
    holds = wp.hold_segments()
    tube = Corridor(width_m=0.05, samples=6)
    return [
        SegmentSpec(corridor=tube if i % 2 == 0 and not holds[i] else None, samples=6)
        for i in range(wp.times.size - 1)
    ]


def _guide_specs(wp: Waypoints) -> list[SegmentSpec]:
    holds = wp.hold_segments()
    return [
        SegmentSpec(
            guide_weight=0.0 if holds[i] else 0.5,
            pieces=1 if holds[i] else 4,
            corridor=Corridor(width_m=0.2, samples=5) if i == 1 else None,
            samples=5,
        )
        for i in range(wp.times.size - 1)
    ]


@pytest.mark.parametrize("method", ["min_accel", "min_jerk", "min_snap"])
@pytest.mark.parametrize("hold", [False, True])
def test_corridors_and_guides_retimed_equal_a_fresh_solve(method: str, hold: bool) -> None:
    wp = _waypoints(hold=hold)
    for specs in (_tube_specs(wp), _guide_specs(wp)):
        if not stretch_invariant(method, "min_snap", segments=specs, holds=wp.hold_segments()):
            assert hold
            assert method == "min_accel"
            assert any(s.guide_weight > 0 for s in specs)
            continue
        try:
            # The QP's computed optimum is as accurate as its conditioning allows (~1e-9 here): the fresh
            # solve and the re-timed one differ by that, not by the stretch.
            _assert_retimed_is_a_fresh_solve(wp, 1e-8, method=method, yaw_method="min_snap", segments=specs)
        except InfeasibleTrajectory:
            continue  # a tube this narrow some methods cannot follow: nothing to compare


def test_the_corridor_verification_carries_over_exactly() -> None:
    """The verified excursion reads the coefficients only: a re-timed corridor plan keeps its certificate."""
    wp = _waypoints()
    base = plan_waypoints(wp, method="min_jerk", yaw_method="min_snap", segments=_tube_specs(wp))
    wp_k, factor = _stretched(wp, 4.0)
    again = retimed(base, wp_k.times, factor)
    assert again is not None
    assert np.array_equal(again.x.coeffs, base.x.coeffs)
    assert again.metadata["corridor"] == base.metadata["corridor"]


def test_methods_called_not_invariant_are_not() -> None:
    """Where the predicate says no, a re-timing would not be the plan: LSPB blends under an acceleration
    limit, global_poly yaw with a hold, guides on min_accel with a hold."""
    wp = _waypoints()
    dist = np.linalg.norm(np.diff(wp.pos, axis=0), axis=1)
    demand = dist / np.diff(wp.times) ** 2
    limit = 4.25 * float(np.max(demand))  # lengthens the blends of the most demanding segment
    kw = {"method": "lspb", "yaw_method": "linear", "accel_limit_mps2": limit}
    assert not stretch_invariant("lspb", "linear", accel_limit_mps2=limit)
    base = plan_waypoints(wp, **kw)  # type: ignore[arg-type]
    wp_k, factor = _stretched(wp, 3.0)
    again = retimed(base, wp_k.times, factor)
    assert again is not None
    assert _difference(again, plan_waypoints(wp_k, **kw)) > 1e-3

    held = _waypoints(hold=True)
    assert not stretch_invariant("min_snap", "global_poly", holds=held.hold_segments())
    base = plan_waypoints(held, method="min_snap", yaw_method="global_poly")
    wp_k, factor = _stretched(held, 3.0)
    again = retimed(base, wp_k.times, factor)
    fresh = plan_waypoints(wp_k, method="min_snap", yaw_method="global_poly")
    assert again is not None
    assert _difference(again, fresh) > 1e-3

    specs = _guide_specs(held)
    assert not stretch_invariant("min_accel", "min_snap", segments=specs, holds=held.hold_segments())
    base = plan_waypoints(held, method="min_accel", yaw_method="min_snap", segments=specs)
    again = retimed(base, wp_k.times, factor)
    fresh = plan_waypoints(wp_k, method="min_accel", yaw_method="min_snap", segments=specs)
    assert again is not None
    assert _difference(again, fresh) > 1e-6


def test_retiming_refuses_times_too_coarse_for_the_pieces() -> None:
    """1 ms segments at t = 1e7 s: the stored times cannot carry the stretch to 1e-11, a new solve must."""
    wp = _waypoints()
    times = 1e7 + np.concatenate([[0.0], np.cumsum(np.full(wp.times.size - 1, 1e-3))])
    wp = Waypoints(times=times, pos=wp.pos * 1e-4, yaw=wp.yaw * 0, stops=wp.stops)
    base = plan_waypoints(wp, method="min_snap", yaw_method="min_snap")
    wp_k, factor = _stretched(wp, 1.37)
    assert retimed(base, wp_k.times, factor) is None


def _survey(limits: str) -> object:
    return survey(limits)


@pytest.mark.parametrize(
    "limits",
    [
        "{velocity: 3.0, acceleration: 2.5, jerk: 8.0, tilt_deg: 20, body_rate_dps: 90, yaw_rate_dps: 60}",
        "{velocity: 6, acceleration: 5, tilt_deg: 15}",  # minimum rotor speed binds: no power law
        "{tilt_deg: 12, body_rate_dps: 45, thrust: {min: 0.3, max: 0.6}}",
    ],
)
def test_retimed_scaling_finds_the_shortest_stretch_without_solving_again(limits: str) -> None:
    mission = _survey(limits)
    spent = PlanTimings()
    traj, report = plan_feasible(mission, VEHICLE, timings=spent)  # type: ignore[arg-type]
    assert report.feasible
    assert report.scale > 1.0
    assert spent.scaling_solves == 0
    assert spent.scaling_checks <= 6  # 5 with sampled error bounds: certified ones track the laws less
    # The final trajectory is the one checked, and it is the plan at the scaled times.
    assert check_feasibility(traj, VEHICLE, mission.planner.limits).feasible  # type: ignore[attr-defined]
    _old, old_report = plan_feasible(mission, VEHICLE, retime=False)  # type: ignore[arg-type]
    assert old_report.feasible
    # Both searches end within the tolerance of the shortest feasible stretch.
    assert report.scale == pytest.approx(old_report.scale, rel=2 * SCALE_TOLERANCE)
    # Shortest: a tolerance less is infeasible.
    shorter = replace_times(mission, report.scale / (1.0 + SCALE_TOLERANCE))
    assert not check_feasibility(shorter, VEHICLE, mission.planner.limits).feasible  # type: ignore[attr-defined]


def replace_times(mission: object, k: float) -> Trajectory:
    from gcs.planning.planner import mission_waypoints

    wp = mission_waypoints(mission)  # type: ignore[arg-type]
    wp_k, _ = _stretched(wp, k)
    return plan_waypoints(wp_k, method="min_snap", yaw_method="min_jerk")


def test_a_thrust_limit_that_excludes_hovering_is_refused_after_one_check() -> None:
    """At rest the thrust is the weight at any stretch: a maximum below it is refused at once."""
    mission = _survey("{thrust: {max: 0.3}}")
    hover = VEHICLE.weight_n / VEHICLE.max_thrust_n
    assert hover > 0.3
    spent = PlanTimings()
    with pytest.raises(InfeasibleTrajectory, match="no time scaling meets the limits"):
        plan_feasible(mission, VEHICLE, timings=spent)  # type: ignore[arg-type]
    assert spent.scaling_checks == 0
    # The old search reaches the same refusal, stretching up to the longest flight.
    with pytest.raises(InfeasibleTrajectory, match="no time scaling meets the limits"):
        plan_feasible(mission, VEHICLE, retime=False)  # type: ignore[arg-type]


def test_a_timed_mission_within_its_limits_is_not_scaled() -> None:
    spent = PlanTimings()
    traj, report = plan_feasible(_survey("{velocity: 30}"), VEHICLE, timings=spent)  # type: ignore[arg-type]
    assert report.scale == 1.0
    assert report.feasible
    assert spent.scaling_checks == 0
    assert math.isclose(traj.duration, 26.0)
