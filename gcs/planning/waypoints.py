"""Waypoint arrays ready to plan: what the planner makes of a mission and the time optimiser works on."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.planning.polynomial import FloatArray


@dataclass(frozen=True)
class Waypoints:
    """Waypoint arrays ready to plan. times (n+1,) s; pos (n+1, 3) m; yaw (n+1,) rad, unwrapped; stops.

    ``origin`` (n+1,): the mission waypoint each knot is (a hold repeats its waypoint); ``None``: knot i is
    waypoint i.
    """

    times: FloatArray
    pos: FloatArray
    yaw: FloatArray
    stops: np.ndarray
    origin: np.ndarray | None = None

    def hold_segments(self) -> np.ndarray:
        """(n,) bool: the segments between two copies of one waypoint (holds)."""
        if self.origin is None:
            return np.zeros(self.times.size - 1, dtype=bool)
        return np.asarray(self.origin[1:] == self.origin[:-1])


def insert_holds(wp: Waypoints, hold_s: FloatArray) -> Waypoints:
    """``wp`` with each waypoint of ``hold_s[i] > 0`` repeated (same position, yaw, rest) ``hold_s[i]``
    later, the times after it shifted by the hold; unchanged when there is none."""
    hold = np.asarray(hold_s, dtype=float)
    if not np.any(hold > 0):
        return wp
    origin = np.repeat(np.arange(hold.size), np.where(hold > 0, 2, 1))
    second = np.concatenate([[False], origin[1:] == origin[:-1]])
    held_before = np.concatenate([[0.0], np.cumsum(hold)[:-1]])  # the holds at earlier waypoints
    times = wp.times[origin] + held_before[origin] + np.where(second, hold[origin], 0.0)
    return Waypoints(times=times, pos=wp.pos[origin], yaw=wp.yaw[origin], stops=wp.stops[origin],
                     origin=origin)  # fmt: skip
