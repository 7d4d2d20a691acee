"""Mission → Trajectory: pick the method, allocate times, plan position and yaw."""

from __future__ import annotations

from dataclasses import asdict, replace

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


# Retiming: a plan made again at stretched times, without solving again.
RETIME_ROUNDING_TOL = 1e-11  # largest relative error the stored break times may put on a piece's stretch


def stretch_invariant(
    method: str,
    yaw_method: str,
    *,
    segments: list[SegmentSpec] | None = None,
    holds: np.ndarray | None = None,
    accel_limit_mps2: float | None = None,
) -> bool:
    """Whether the plan at the segment times stretched by any k > 0 — every segment but the holds, which
    keep their length — is the plan at the given times with each piece's duration stretched by k and the
    same coefficients (normalised local time), so that :func:`retimed` may stand in for a new solve.

    Per method (``tests/unit/test_planner.py`` compares the two to 1e-9 for each):

    - min_accel / min_jerk / min_snap: the cost is ``Σ T_i^(1-2r) e_iᵀ H e_i`` in the normalised Hermite data
      ``e_i`` (``T_i^j p^(j)`` at both ends of segment i); with the knot derivatives written as
      ``p^(j) = q^(j) / k^j`` a uniform stretch leaves every ``e_i`` a function of q alone and multiplies the
      cost by ``k^(1-2r)``: the same minimiser, the same coefficients. A hold lies between two stop knots,
      where every Hermite variable is fixed, so the problem splits there into independent parts each
      stretched uniformly (and the hold is the constant at its waypoint, whatever its length).
    - cubic / quintic / septic (rest to rest), linear: each segment's coefficients are its end values only.
    - lspb: blends of a third of the segment, unless ``accel_limit_mps2`` lengthens them: that limit is an
      absolute acceleration and does not stretch (not invariant then).
    - global_poly: one polynomial in ``2 (t − t0) / (t_n − t0) − 1``, the same nodes for a uniform stretch;
      not with holds (their length is fixed: the stretch is not uniform).
    - corridors and guides (:func:`gcs.planning.corridor.plan_corridor`): the guide term carries
      ``T^(-2r) ∫ dt``, the same power ``T^(1-2r)`` as the derivative cost, and the corridor rows bound
      positions at fixed normalised times: the QP in normalised units is the same (it is solved in units of
      the geometric mean segment time), and so are its continuous-time verification rounds, which read the
      coefficients only. With holds, guides on min_accel keep the acceleration free at rest knots (the
      problem does not split at the hold): not invariant.
    """
    any_hold = holds is not None and bool(np.any(holds))
    for m, is_position in ((method, True), (yaw_method, False)):
        if m == "lspb" and is_position and accel_limit_mps2 is not None:
            return False
        if m == "global_poly" and any_hold:
            return False
        if m not in OPTIMAL_ORDER and m not in REST_ORDER and m not in ("linear", "lspb", "global_poly"):
            return False
    guiding = segments is not None and any(s.guide_weight > 0 for s in segments)
    return not (guiding and any_hold and OPTIMAL_ORDER.get(method, 3) < 3)


def retimed(traj: Trajectory, times: FloatArray, stretch: FloatArray) -> Trajectory | None:
    """``traj`` with its waypoint times replaced by ``times``, segment i meant to be ``stretch[i]`` times as
    long as before: every piece keeps its coefficients and its place in its segment (the fraction of the
    segment where it starts). :func:`stretch_invariant` says when that is the plan at ``times``.

    None when the stored times cannot carry it exactly enough: a piece's new duration is a difference of
    rounded times, and its relative error against ``stretch`` times the old one (an ulp of t over the
    piece's length) becomes a jump of that relative size in the derivatives at its ends, where a new solve
    is consistent with the rounded times. Retimed only when that error is at most ``RETIME_ROUNDING_TOL``
    on every piece.
    """
    old = traj.waypoint_times
    new = np.ascontiguousarray(times, dtype=float)
    factor = np.asarray(stretch, dtype=float)
    if new.shape != old.shape or factor.shape != (old.size - 1,) or not np.all(np.diff(new) > 0):
        return None
    axes = []
    for axis in traj.axes():
        b = axis.breaks
        seg = np.clip(np.searchsorted(old, b, side="right") - 1, 0, old.size - 2)
        frac = (b - old[seg]) / (old[seg + 1] - old[seg])
        nb = new[seg] + (new[seg + 1] - new[seg]) * frac
        at_knot = b == old[seg]
        nb[at_knot] = new[seg[at_knot]]
        nb[-1] = new[-1]
        dur = np.diff(nb)
        if not np.all(dur > 0):
            return None
        err = np.abs(dur / (axis.durations * factor[seg[:-1]]) - 1.0)
        if not np.all(err <= RETIME_ROUNDING_TOL):
            return None
        axes.append(PiecewisePolynomial(nb, axis.coeffs))
    return replace(traj, x=axes[0], y=axes[1], z=axes[2], yaw=axes[3], waypoint_times=new,
                   metadata=dict(traj.metadata))  # fmt: skip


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


def constraining_specs(mission: Mission) -> list[SegmentSpec] | None:
    """:func:`segment_specs` when some segment can have a corridor or a guide, else None: without one the
    specs change nothing in :func:`plan_waypoints` (20,000 of them took 60 ms to build for nothing)."""
    constrained = mission.planner.corridor is not None or mission.planner.guide is not None
    if constrained or any(w.corridor is not None or w.guide is not None for w in mission.waypoints):
        return segment_specs(mission)
    return None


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
        segments=constraining_specs(mission),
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
