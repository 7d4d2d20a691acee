"""Time allocation for waypoints that carry no times (issue §5, documented in docs/planning.md).

Each segment gets the time of a rest-to-rest trapezoidal velocity profile along its straight line, at the
cruise speed ``min(speed, velocity limit)`` (each segment's own speed when the mission sets speeds per
segment) and the acceleration limit: ``T = D / v + v / a`` when the segment
is long enough to reach cruise (``D >= v^2 / a``), otherwise the triangular ``T = 2 sqrt(D / a)``.
The same rule with the yaw-rate limit (and its default) gives the time to turn; a segment takes the
longer of the two, and never less than the floor ``min_segment_time``.
"""

from __future__ import annotations

import math

import numpy as np

from gcs.planning.polynomial import FloatArray

DEFAULT_ACCEL_MPS2 = 2.0
DEFAULT_YAW_RATE_RADPS = math.radians(90.0)
DEFAULT_YAW_ACCEL_RADPS2 = math.radians(180.0)


def trapezoid_time(distance: FloatArray, v_max: float | FloatArray, a_max: float) -> FloatArray:
    """Time (s) to cover ``distance`` from rest to rest with speed ``v_max`` (one, or one per distance)
    and acceleration ``a_max``."""
    d = np.abs(np.asarray(distance, dtype=float))
    reach = d >= v_max**2 / a_max
    return np.where(reach, d / v_max + v_max / a_max, 2.0 * np.sqrt(d / a_max))


def allocate_times(
    pos_m: FloatArray,
    yaw_rad: FloatArray,
    *,
    speed_mps: float | FloatArray,
    velocity_limit_mps: float | None = None,
    accel_limit_mps2: float | None = None,
    yaw_rate_limit_radps: float | None = None,
    min_segment_time_s: float = 0.5,
) -> FloatArray:
    """Segment durations (n,) s for waypoints ``pos_m`` (n+1, 3) m and unwrapped ``yaw_rad`` (n+1,).

    ``speed_mps``: one cruise speed for all segments, or one per segment (n,).
    """
    v = np.broadcast_to(np.asarray(speed_mps, dtype=float), (len(pos_m) - 1,))
    if velocity_limit_mps is not None:
        v = np.minimum(v, velocity_limit_mps)
    a = accel_limit_mps2 if accel_limit_mps2 is not None else DEFAULT_ACCEL_MPS2
    w = yaw_rate_limit_radps if yaw_rate_limit_radps is not None else DEFAULT_YAW_RATE_RADPS
    dist = np.linalg.norm(np.diff(pos_m, axis=0), axis=1)
    t_move = trapezoid_time(dist, v, a)
    t_turn = trapezoid_time(np.diff(yaw_rad), w, DEFAULT_YAW_ACCEL_RADPS2)
    return np.maximum(np.maximum(t_move, t_turn), min_segment_time_s)


def unwrap_shortest(yaw_rad: FloatArray) -> FloatArray:
    """Yaw made continuous: each step takes the shortest arc, in [-pi, pi)."""
    yaw = np.asarray(yaw_rad, dtype=float)
    step = np.mod(np.diff(yaw) + math.pi, 2.0 * math.pi) - math.pi
    return np.concatenate([yaw[:1], yaw[0] + np.cumsum(step)])
