"""``--resolve delay``: delay start times, vehicle by vehicle, until every pair keeps its separation.

Greedy, in the fleet's order: the first vehicle keeps its start; each next one is delayed by the least
amount (on a scan of ``step_s``, then bisected to ``tolerance_s``) at which its separation from every
earlier vehicle (at their resolved starts) is at least the fleet's, computed exactly each time
(:func:`gcs.fleet.separation.separation`). The scan ends where delaying more changes nothing: once the
vehicle starts after every earlier one has ended, those all hold their last positions and the pair's
distances no longer depend on the delay. A vehicle no delay clears is an :class:`UnresolvedConflict`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from gcs.errors import PlanningError
from gcs.fleet.separation import Vector3, placed, separation
from gcs.planning.trajectory import Trajectory

DEFAULT_STEP_S = 0.1
DEFAULT_TOLERANCE_S = 1.0e-3
MAX_SCAN_STEPS = 2000  # a longer horizon scans in coarser steps


class UnresolvedConflict(PlanningError):
    """No delay of a vehicle's start (up to the bound) keeps it clear of the vehicles before it."""


@dataclass(frozen=True)
class DelayChange:
    """What ``--resolve delay`` did to one vehicle's start (fleet time, s)."""

    id: str
    start_s_before: float
    start_s_after: float


@dataclass(frozen=True)
class DelayResolution:
    """The resolved starts, one per vehicle in the fleet's order."""

    changes: tuple[DelayChange, ...]

    @property
    def starts_s(self) -> tuple[float, ...]:
        return tuple(c.start_s_after for c in self.changes)


def resolve_delay(
    ids: Sequence[str],
    trajectories: Sequence[Trajectory],
    starts_s: Sequence[float],
    offsets_m: Sequence[Vector3],
    separation_m: float,
    *,
    step_s: float = DEFAULT_STEP_S,
    tolerance_s: float = DEFAULT_TOLERANCE_S,
    max_delay_s: float | None = None,
) -> DelayResolution:
    """The least delays (see the module) of ``starts_s`` that keep every pair ``separation_m`` apart.

    ``trajectories`` in each vehicle's own time and mission frame, ``offsets_m`` their translations into
    the shared frame. ``max_delay_s`` bounds each vehicle's delay (default: the point beyond which delays
    change nothing). Raises :class:`UnresolvedConflict` naming the vehicle that cannot be cleared.
    """
    if not step_s > 0 or not tolerance_s > 0:
        raise ValueError("step_s and tolerance_s must be > 0")
    moved = [placed(t, 0.0, o) for t, o in zip(trajectories, offsets_m, strict=True)]
    done: list[Trajectory] = []  # earlier vehicles at their resolved starts
    changes: list[DelayChange] = []
    for k, (vid, traj, start) in enumerate(zip(ids, moved, starts_s, strict=True)):

        def clearance(delay_s: float, traj: Trajectory = traj, start: float = start) -> tuple[float, int]:
            """(least distance to an earlier vehicle, which) with this vehicle delayed by ``delay_s``."""
            me = placed(traj, start + delay_s)
            worst, who = math.inf, -1
            for j, other in enumerate(done):
                d = separation(other, me).min_distance_m
                if d < worst:
                    worst, who = d, j
            return worst, who

        delay = 0.0
        if k > 0 and clearance(0.0)[0] < separation_m:
            horizon = max(0.0, max(t.end_time for t in done) - start)
            if max_delay_s is not None:
                horizon = min(horizon, max_delay_s)
            delay = _least_clear_delay(clearance, separation_m, horizon, step_s, tolerance_s, vid, ids)
        changes.append(DelayChange(vid, start, start + delay))
        done.append(placed(traj, start + delay))
    return DelayResolution(tuple(changes))


def _least_clear_delay(
    clearance: Callable[[float], tuple[float, int]],
    separation_m: float,
    horizon_s: float,
    step_s: float,
    tolerance_s: float,
    vid: str,
    ids: Sequence[str],
) -> float:
    """The first delay on the scan at which ``clearance`` clears, bisected down to ``tolerance_s``."""
    step = max(step_s, horizon_s / MAX_SCAN_STEPS)
    n = max(1, math.ceil(horizon_s / step))
    best, best_at, best_who = -math.inf, 0.0, -1
    previous = 0.0
    for i in range(1, n + 1):
        delay = min(i * step, horizon_s) if horizon_s > 0 else 0.0
        d, who = clearance(delay)
        if d >= separation_m:
            lo, hi = previous, delay  # lo conflicts, hi clears
            while hi - lo > tolerance_s:
                mid = 0.5 * (lo + hi)
                if clearance(mid)[0] >= separation_m:
                    hi = mid
                else:
                    lo = mid
            return float(hi)
        if d > best:
            best, best_at, best_who = d, delay, who
        previous = delay
    raise UnresolvedConflict(
        f"--resolve delay: no delay of vehicle {vid} up to {horizon_s:.3f} s keeps it {separation_m:g} m "
        f"from the vehicles before it; the best, {best:.3f} m from {ids[best_who]} (at a delay of "
        f"{best_at:.3f} s), is too close (a path that passes where another vehicle waits or holds is not "
        "cleared by waiting: move a start or end point, or the offset)"
    )
