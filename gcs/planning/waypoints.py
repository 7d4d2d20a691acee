"""Waypoint arrays ready to plan: what the planner makes of a mission and the time optimiser works on."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.planning.polynomial import FloatArray


@dataclass(frozen=True)
class Waypoints:
    """Waypoint arrays ready to plan. times (n+1,) s; pos (n+1, 3) m; yaw (n+1,) rad, unwrapped; stops."""

    times: FloatArray
    pos: FloatArray
    yaw: FloatArray
    stops: np.ndarray
