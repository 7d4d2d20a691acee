"""``gcs.plan``: a mission planned exactly as ``gcs plan`` plans it, as a :class:`Plan` (docs/api.md).

Errors are the typed ones of the command: an invalid mission is a ``MissionError`` (exit 2), one that
cannot be planned a ``PlanningError`` (exit 3; ``InfeasibleTrajectory`` when it breaks what it must keep).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gcs.feasibility import FeasibilityReport
    from gcs.mission import Mission
    from gcs.planning import Trajectory
    from gcs.vehicle import Vehicle


@dataclass(frozen=True)
class Plan:
    """A planned mission: what ``gcs plan`` computes.

    ``trajectory`` is the plan (mission frame, time scaling applied); ``report`` checks every limit of the
    mission and the vehicle on it (None when planned with ``feasibility=False``); ``time_scale`` is what
    time scaling did: the factor every segment time was multiplied by (1: none; above 1 slowed down to meet
    a limit; below 1, for an untimed mission, sped up to its limits). ``vehicle`` is the vehicle planned
    for, from ``vehicle_file`` (the one given, else the mission's ``vehicle:``) or the packaged default
    (``vehicle_file`` None). Wall-clock times, ms (:class:`gcs.feasibility.PlanTimings`): ``solve_ms``
    planning the mission at its own times, ``feasibility_ms`` checking the limits and the fence (0 without
    feasibility), ``scaling_ms`` the time-scaling search less its checks (0 without scaling).
    """

    mission: Mission
    trajectory: Trajectory
    report: FeasibilityReport | None
    vehicle: Vehicle
    vehicle_file: Path | None
    solve_ms: float
    feasibility_ms: float = 0.0
    scaling_ms: float = 0.0

    @property
    def feasible(self) -> bool | None:
        """Every limit met (None: not checked)."""
        return self.report.feasible if self.report is not None else None

    @property
    def time_scale(self) -> float:
        return self.report.scale if self.report is not None else 1.0

    @property
    def violations(self) -> list[str]:
        """Each limit broken, described (only with ``scale=False``: time scaling meets them all)."""
        return [c.describe() for c in self.report.violations()] if self.report is not None else []

    def summary(self) -> dict[str, Any]:
        """The facts ``gcs plan`` reports, JSON-compatible: ``gcs plan --json`` prints exactly this."""
        import numpy as np

        from gcs.planning import COST_ORDER, trajectory_cost
        from gcs.planning.analysis import peaks
        from gcs.planning.fence import FenceCheck, check_fence

        mission, traj, report = self.mission, self.trajectory, self.report
        if report is not None:  # the check found these exactly already: no second search
            found, at = report.peaks(), report.peak_times()
            motion = {
                "speed_mps": found["speed_mps"],
                "speed_t_s": at["speed_mps"],
                "accel_mps2": found["accel_mps2"],
                "accel_t_s": at["accel_mps2"],
                "yaw_rate_dps": found["yaw_rate_dps"],
            }
        else:
            pk = peaks(traj)
            motion = {
                "speed_mps": pk.speed_mps,
                "speed_t_s": pk.speed_t_s,
                "accel_mps2": pk.accel_mps2,
                "accel_t_s": pk.accel_t_s,
                "yaw_rate_dps": float(np.degrees(pk.yaw_rate_radps)),
            }
        corridor = traj.metadata.get("corridor")
        guide = mission.planner.guide
        info: dict[str, Any] = {
            "mission": mission.name,
            "source": mission.source,
            "frame": mission.frame,
            "method": traj.method,
            "yaw_method": traj.yaw_method,
            "waypoints": len(mission.waypoints),
            "segments": traj.segment_count,  # of the trajectory: holds are segments (see "holds")
            "speeds": waypoint_speeds(mission),
            "holds": waypoint_holds(mission),
            "timed": mission.timed,
            "time_allocation": mission.planner.time_allocation,
            "durations_s": traj.durations.tolist(),
            "total_time_s": traj.duration,
            "solve_ms": self.solve_ms,
            "feasibility_ms": self.feasibility_ms,
            "scaling_ms": self.scaling_ms,
            "cost": trajectory_cost(traj),
            "cost_derivative": {"position": COST_ORDER[traj.method], "yaw": COST_ORDER[traj.yaw_method]},
            "feasible": self.feasible,
            "time_scale": self.time_scale,
            "corridor_max_violation_m": corridor["max_violation_m"] if isinstance(corridor, dict) else None,
            "corridor": corridor if isinstance(corridor, dict) else None,
            "guide_weight": guide.weight if guide is not None else 0.0,
            "peaks": motion,
            "bounds": {},
            "violations": [],
            "fence": None,
        }
        if mission.fence is not None:
            # Planning refuses a trajectory leaving the fence; this is how close the accepted one comes.
            fc = check_fence(traj, mission.fence)
            assert isinstance(fc, FenceCheck)
            info["fence"] = {
                "shape": mission.fence.shape,
                "description": mission.fence.describe(),
                "clearance_m": -fc.excess_m,
                "closest_t_s": fc.t_s,
                "closest_face": fc.face,
            }
        if report is not None:
            info["peaks"].update(report.peaks())
            info["peak_times_s"] = report.peak_times()
            info["peak_error_bounds"] = report.error_bounds()
            info["bounds"] = report.bounds()
            info["violations"] = self.violations
        return info


def waypoint_speeds(mission: Mission) -> list[dict[str, float | int]]:
    """The waypoints that set a speed: ``{"waypoint": i, "speed_mps": v}`` (the segments from i on)."""
    return [{"waypoint": i, "speed_mps": w.speed_mps} for i, w in enumerate(mission.waypoints)
            if w.speed_mps is not None]  # fmt: skip


def waypoint_holds(mission: Mission) -> list[dict[str, float | int]]:
    """The waypoints with a hold: ``{"waypoint": i, "hold_s": h}``."""
    return [{"waypoint": i, "hold_s": w.hold_s} for i, w in enumerate(mission.waypoints)
            if w.hold_s is not None]  # fmt: skip


def as_mission(mission: str | Path | Mission) -> Mission:
    """A mission file read and validated (``MissionError``), or the Mission itself."""
    from gcs.mission import Mission, load_mission

    return mission if isinstance(mission, Mission) else load_mission(mission)


def plan(
    mission: str | Path | Mission,
    *,
    method: str | None = None,
    vehicle: str | Path | None = None,
    scale: bool = True,
    feasibility: bool = True,
) -> Plan:
    """Plan ``mission`` (a file, or a Mission from ``gcs.mission.parse_mission``) as ``gcs plan`` does.

    ``method`` overrides the mission's ``planner.method`` (``--method``); ``vehicle`` is a vehicle file
    (default: the mission's ``vehicle:``, else the packaged one). The trajectory is checked against every
    limit and scaled in time to meet them; ``scale=False`` (``--no-scale``) only checks — the Plan then
    says what is broken (``feasible`` False, ``violations``); ``feasibility=False`` (``--no-feasibility``)
    plans without limits (any method plans, ``report`` is None). A trajectory leaving the mission's fence is
    refused (``PlanningError``), as is a method whose velocity or acceleration jumps (with feasibility).
    """
    from gcs.planning import plan_mission
    from gcs.planning.fence import check_fence
    from gcs.vehicle import default_vehicle, load_vehicle

    m = as_mission(mission)
    vehicle_file = Path(vehicle) if vehicle is not None else Path(m.vehicle_path) if m.vehicle_path else None
    v = load_vehicle(vehicle_file) if vehicle_file is not None else default_vehicle()
    started = time.perf_counter()
    if not feasibility:
        traj = plan_mission(m, method=method)  # its fence check counts as the solve's
        return Plan(m, traj, None, v, vehicle_file, (time.perf_counter() - started) * 1e3)
    from gcs.feasibility import PlanTimings, plan_feasible  # the check's modules: only when it runs

    spent = PlanTimings()
    traj, report = plan_feasible(m, v, scale=scale, method=method, timings=spent)
    started = time.perf_counter()
    check_fence(traj, m.fence)  # the trajectory as finally timed (exit 3 when it leaves)
    spent.feasibility_ms += (time.perf_counter() - started) * 1e3
    return Plan(m, traj, report, v, vehicle_file, spent.solve_ms, spent.feasibility_ms, spent.scaling_ms)
