"""The one clock protocol, and the clocks of real time: wall, scaled, manual (tests).

Everything that needs time takes a :class:`Clock`; nothing reads ``time.time()`` itself. ``now_ns`` is
Unix-epoch nanoseconds (what MCAP's ``log_time`` means); ``monotonic`` is seconds that never go back (for
rates and deadlines); ``sleep_until`` waits for a ``monotonic`` deadline. A lockstep link
(``gcs.link.lockstep``) is a clock too: its time is the vehicle's, and waiting on it advances the vehicle.
"""

from __future__ import annotations

import math
import time
from typing import Protocol


class Clock(Protocol):
    def now_ns(self) -> int: ...

    def monotonic(self) -> float: ...

    def sleep_until(self, deadline: float) -> None: ...


class WallClock:
    """Real time."""

    def now_ns(self) -> int:
        return time.time_ns()

    def monotonic(self) -> float:
        return time.monotonic()

    def sleep_until(self, deadline: float) -> None:
        delay = deadline - time.monotonic()
        if delay > 0:
            time.sleep(delay)


class ScaledClock:
    """Time running ``speed`` times faster than real time, anchored at the wall-clock start.

    ``now_ns`` starts at the wall-clock epoch time of creation, so recordings show real dates; seconds then
    pass ``speed`` times faster. ``speed`` must be > 0; ``math.inf`` is a clock that is always past every
    deadline (``monotonic`` is inf, nothing waits): a simulation then runs as fast as it can.
    """

    def __init__(self, speed: float = 1.0, *, start_ns: int | None = None) -> None:
        if not speed > 0:
            raise ValueError("speed must be > 0 (math.inf: as fast as possible)")
        self.speed = speed
        self._epoch0_ns = time.time_ns() if start_ns is None else start_ns
        self._mono0 = time.monotonic()

    def monotonic(self) -> float:
        if math.isinf(self.speed):
            return math.inf
        return (time.monotonic() - self._mono0) * self.speed

    def now_ns(self) -> int:
        if math.isinf(self.speed):
            return time.time_ns()
        return self._epoch0_ns + round(self.monotonic() * 1e9)

    def sleep_until(self, deadline: float) -> None:
        if math.isinf(self.speed):
            return
        delay = (deadline - self.monotonic()) / self.speed
        if delay > 0:
            time.sleep(delay)


class ManualClock:
    """A clock that moves only when told (tests): ``advance(dt)``; sleeping advances it, never waits."""

    def __init__(self, start_ns: int = 1_700_000_000_000_000_000) -> None:
        self._epoch0_ns = start_ns
        self._t = 0.0

    def advance(self, dt: float) -> None:
        if dt < 0:
            raise ValueError("a clock does not go backwards")
        self._t += dt

    def monotonic(self) -> float:
        return self._t

    def now_ns(self) -> int:
        return self._epoch0_ns + round(self._t * 1e9)

    def sleep_until(self, deadline: float) -> None:
        if deadline > self._t:
            self._t = deadline
