"""The vehicle's clock, as seen from the ground: trajectory time follows it.

Every vehicle message with ``time_boot_ms`` is a sample ``(t_vehicle, t_received)``; it arrived late by the
link and scheduling delay, never early, so ``t_vehicle − t_received`` is a lower bound of the true offset and
the least-delayed sample is the best one. The estimate is the largest offset seen over a short sliding window
(``window_s`` of local time): one late sample cannot pull it back, and when the vehicle runs slower than our
clock (a simulator that cannot keep up, a vehicle clock drifting) the window lets the estimate follow it down
within ``window_s``. Jumps that would make vehicle time run backwards are held (``now`` is monotone).

Why not our own clock: a simulated vehicle asked to run K× real time falls behind and catches up as the CPU
allows; flying the reference on our clock then puts it ahead of or behind the vehicle by that wander (measured
±0.2 s at 5× on a loaded 2-core machine, 25 cm at 2.4 m/s). Following the vehicle's clock removes it.
"""

from __future__ import annotations

import math
from collections import deque


class VehicleClock:
    """Estimate of the vehicle's time at a local instant, from timestamped messages."""

    def __init__(self, window_s: float = 0.25) -> None:
        if not window_s > 0:
            raise ValueError("window_s must be > 0")
        self.window_s = window_s
        self._samples: deque[tuple[float, float]] = deque()  # (t_received_local, offset), offsets decreasing
        self._last_now = -math.inf
        self.samples = 0

    @property
    def synced(self) -> bool:
        return bool(self._samples)

    def observe(self, t_vehicle_s: float, t_received_s: float) -> None:
        """One message stamped ``t_vehicle_s`` by the vehicle, received at local time ``t_received_s``."""
        offset = t_vehicle_s - t_received_s
        q = self._samples
        while q and q[-1][1] <= offset:  # a monotone queue: the window's maximum is at the front
            q.pop()
        q.append((t_received_s, offset))
        self.samples += 1

    def offset_s(self, t_local_s: float) -> float:
        """Vehicle time − local time, the window's best sample (the latest one when all are older)."""
        q = self._samples
        if not q:
            raise RuntimeError("no vehicle time yet")
        while len(q) > 1 and q[0][0] < t_local_s - self.window_s:
            q.popleft()
        return q[0][1]

    def now(self, t_local_s: float) -> float:
        """Vehicle time at local time ``t_local_s``; never decreasing between calls."""
        t = t_local_s + self.offset_s(t_local_s)
        if t < self._last_now:
            return self._last_now
        self._last_now = t
        return t
