"""Mission → Trajectory: pick the method, allocate times, plan position and yaw."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from gcs.errors import PlanningError
from gcs.mission import Mission
from gcs.planning import interpolation
from gcs.planning.corridor import SegmentSpec, plan_corridor
from gcs.planning.fence import check_fence
from gcs.planning.methods import COST_ORDER, OPTIMAL_ORDER, REST_ORDER
from gcs.planning.minderiv import min_derivative_coefficients
from gcs.planning.polynomial import FloatArray, PiecewisePolynomial
from gcs.planning.timing import allocate_times, unwrap_shortest
from gcs.planning.trajectory import Trajectory
from gcs.planning.waypoints import Waypoints, insert_holds


def mission_waypoints(mission: Mission, method: str | None = None) -> Waypoints:
    """Waypoint arrays of ``mission``, with times allocated when the mission gives none.

    Untimed waypoints get the trapezoid allocation at each segment's speed, then, with
    ``time_allocation: optimize``, the durations minimising cost + ρ·time for ``method`` (default the
    mission's). A timed mission keeps its times whatever the allocation setting: they are the user's.
    A waypoint's hold (``hold_s``) then becomes a segment of exactly that length between two copies of it
    (both at rest, so the plan there is constant); ``origin`` maps the knots back to the waypoints.
    """
    wps = mission.waypoints
    pos = np.array([w.pos_m for w in wps], dtype=float)
    yaw = unwrap_shortest(np.array([w.yaw_rad for w in wps], dtype=float))
    stops = np.array([w.stop for w in wps], dtype=bool)
    if mission.timed:
        times = np.array([w.t_s for w in wps], dtype=float)
    else:
        cfg = mission.planner
        durations = allocate_times(
            pos,
            yaw,
            speed_mps=np.array(mission.segment_speeds_mps(), dtype=float),
            velocity_limit_mps=cfg.limits.velocity_mps,
            accel_limit_mps2=cfg.limits.acceleration_mps2,
            yaw_rate_limit_radps=cfg.limits.yaw_rate_radps,
            min_segment_time_s=cfg.min_segment_time_s,
        )
        times = np.concatenate([[0.0], np.cumsum(durations)])
        if cfg.time_allocation == "optimize":
            # Here, not at the top: timeopt loads scipy.optimize (~0.17 s), which only this setting needs.
            from gcs.planning.timeopt import optimize_durations

            trapezoid = Waypoints(times=times, pos=pos, yaw=yaw, stops=stops)
            durations = optimize_durations(
                trapezoid, method or cfg.method, cfg.time_weight, cfg.min_segment_time_s, cfg.yaw_method
            )
            times = np.concatenate([[0.0], np.cumsum(durations)])
    moving = Waypoints(times=times, pos=pos, yaw=yaw, stops=stops)
    return insert_holds(moving, np.array(mission.hold_times_s(), dtype=float))


def plan_axes(
    method: str,
    times: FloatArray,
    values: FloatArray,
    stops: np.ndarray,
    accel_limit_mps2: float | None = None,
) -> list[PiecewisePolynomial]:
    """Plan each column of ``values`` (n+1, D) through ``times`` with ``method``."""
    if method in OPTIMAL_ORDER:
        coeffs = min_derivative_coefficients(np.diff(times), values, OPTIMAL_ORDER[method], stops)
        return [PiecewisePolynomial(times, coeffs[d]) for d in range(coeffs.shape[0])]
    if method in REST_ORDER:
        return interpolation.rest_to_rest(times, values, REST_ORDER[method])
    if method == "linear":
        return interpolation.linear(times, values)
    if method == "lspb":
        return interpolation.lspb(times, values, accel_limit_mps2)
    if method == "global_poly":
        return interpolation.global_polynomial(times, values)
    raise PlanningError(f"unknown planning method '{method}'")


def plan_waypoints(
    wp: Waypoints,
    *,
    method: str,
    yaw_method: str,
    frame: str = "enu",
    accel_limit_mps2: float | None = None,
    segments: list[SegmentSpec] | None = None,
    metadata: dict[str, object] | None = None,
) -> Trajectory:
    """Plan position with ``method`` and yaw with ``yaw_method`` through the waypoint arrays ``wp``.

    ``segments`` (one per segment) adds corridors and guides; they need an optimal method. The corridor
    report (solver, solves, iterations, verified violation) is stored in ``metadata["corridor"]``.
    """
    if wp.times.size < 2:
        raise PlanningError("a trajectory needs at least two waypoints")
    if not np.all(np.isfinite(wp.times)) or np.any(np.diff(wp.times) <= 0):
        raise PlanningError("waypoint times must be finite and strictly increasing")
    if method == "global_poly" and wp.hold_segments().any():
        raise PlanningError("method 'global_poly' is one polynomial through every waypoint and cannot rest "
                            "at one: a hold (hold_s) needs another method")  # fmt: skip
    meta: dict[str, object] = dict(metadata or {})
    if wp.origin is not None:
        meta["knot_waypoints"] = [int(i) for i in wp.origin]  # holds repeat a waypoint (Trajectory docs)
    constrained = segments is not None and any(s.corridor is not None or s.guide_weight > 0 for s in segments)
    if constrained:
        assert segments is not None
        if method not in OPTIMAL_ORDER:
            raise PlanningError(
                f"corridors and guides shape an optimal trajectory; method '{method}' has no cost to "
                "trade against them (use min_accel, min_jerk or min_snap)"
            )
        (x, y, z), report = plan_corridor(wp.times, wp.pos, wp.stops, OPTIMAL_ORDER[method], segments)
        meta["corridor"] = asdict(report)
    else:
        x, y, z = plan_axes(method, wp.times, wp.pos, wp.stops, accel_limit_mps2)
    (yaw,) = plan_axes(yaw_method, wp.times, wp.yaw[:, None], wp.stops)
    traj = Trajectory(
        x=x,
        y=y,
        z=z,
        yaw=yaw,
        waypoint_times=wp.times,
        frame=frame,
        method=method,
        yaw_method=yaw_method,
        metadata=meta,
    )
    return traj


def segment_specs(mission: Mission) -> list[SegmentSpec]:
    """Each trajectory segment's corridor and guide, with the mission-wide ones as defaults; a hold (see
    :func:`mission_waypoints`) has neither (the vehicle rests at its waypoint)."""
    specs: list[SegmentSpec] = []
    holds = mission.hold_times_s()
    for i in range(len(mission.waypoints) - 1):
        if holds[i] > 0:
            specs.append(SegmentSpec(name=f"the hold at waypoints[{i}]"))
        corridor = mission.segment_corridor(i)
        guide = mission.segment_guide(i)
        weight = guide.weight if guide is not None else 0.0
        specs.append(
            SegmentSpec(
                corridor=corridor,
                guide_weight=weight,
                pieces=guide.samples if guide is not None and weight > 0 else 1,
                samples=corridor.samples if corridor is not None else 1,
                name=f"segment {i} (waypoints[{i}] to waypoints[{i + 1}])",
            )
        )
    if holds[-1] > 0:
        specs.append(SegmentSpec(name=f"the hold at waypoints[{len(holds) - 1}]"))
    return specs


def _may_be_constrained(mission: Mission) -> bool:
    """Whether any segment of :func:`segment_specs` can have a corridor or a guide: without one the specs
    change nothing in :func:`plan_waypoints` (20,000 of them took 60 ms to build for nothing)."""
    if mission.planner.corridor is not None or mission.planner.guide is not None:
        return True
    return any(w.corridor is not None or w.guide is not None for w in mission.waypoints)


def plan_mission(mission: Mission, *, method: str | None = None) -> Trajectory:
    """Plan ``mission`` (optionally overriding its position method); refused if it leaves the fence."""
    chosen = method or mission.planner.method
    wp = mission_waypoints(mission, chosen)
    traj = plan_waypoints(
        wp,
        method=chosen,
        yaw_method=mission.planner.yaw_method,
        frame=mission.frame,
        accel_limit_mps2=mission.planner.limits.acceleration_mps2,
        segments=segment_specs(mission) if _may_be_constrained(mission) else None,
        metadata={"mission": mission.name, "source": mission.source},
    )
    check_fence(traj, mission.fence)  # the mission's geofence, in continuous time
    return traj


def trajectory_cost(traj: Trajectory) -> dict[str, float]:
    """Integral of the squared minimised derivative per axis (yaw in its own method's order)."""
    k_pos = COST_ORDER.get(traj.method, 4)
    k_yaw = COST_ORDER.get(traj.yaw_method, 2)
    return {
        "x": traj.x.integral_of_squared(k_pos),
        "y": traj.y.integral_of_squared(k_pos),
        "z": traj.z.integral_of_squared(k_pos),
        "yaw": traj.yaw.integral_of_squared(k_yaw),
    }
