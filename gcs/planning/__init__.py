"""Trajectory planning: the interpolation family, exact minimum-derivative splines, time allocation."""

from gcs.planning.corridor import CorridorReport, SegmentSpec, plan_corridor
from gcs.planning.minderiv import min_derivative_coefficients
from gcs.planning.planner import (
    COST_ORDER,
    Waypoints,
    mission_waypoints,
    plan_axes,
    plan_mission,
    plan_waypoints,
    segment_specs,
    trajectory_cost,
)
from gcs.planning.polynomial import PiecewisePolynomial
from gcs.planning.timing import allocate_times, unwrap_shortest
from gcs.planning.trajectory import Trajectory

__all__ = [
    "COST_ORDER",
    "CorridorReport",
    "PiecewisePolynomial",
    "SegmentSpec",
    "Trajectory",
    "Waypoints",
    "allocate_times",
    "min_derivative_coefficients",
    "mission_waypoints",
    "plan_axes",
    "plan_corridor",
    "plan_mission",
    "plan_waypoints",
    "segment_specs",
    "trajectory_cost",
    "unwrap_shortest",
]
