"""What a flight that is one vehicle of a fleet asks of its fleet (gcs.offboard.fleet implements it)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np


class FleetHooks(Protocol):
    """One vehicle's view of its fleet: the shared start, the others' faults, and its flown positions."""

    @property
    def land_on_fault(self) -> bool:
        """Whether this vehicle lands (else holds) when another one's fault stops it."""
        ...

    def wait_start(self, stream_for: Callable[[float], None], now: Callable[[], float]) -> None:
        """Before the trajectory: hold (``stream_for(seconds)`` streams the trajectory's first frame that
        long, vehicle time) until every vehicle still flying is there — fleet time 0, at vehicle time
        ``now()`` — then this vehicle's start offset. Raises ``FlightAborted`` on another's fault."""
        ...

    def tick(self, vehicle_time_s: float) -> None:
        """Each setpoint: raise ``FlightAborted`` (ExitCode.FLEET) when another vehicle's fault stops this
        one; in lockstep, wait (the clock standing still) while this vehicle is ahead of the others on the
        fleet's time (so a fault meets every vehicle at the same fleet time)."""
        ...

    def left(self) -> None:
        """The vehicle is done streaming (its final hold is over, or it aborted): nobody waits for it."""
        ...

    def track(self, vehicle_time_s: float, pos_m: np.ndarray) -> None:
        """A reported position (mission frame, m) on the trajectory or its final hold."""
        ...
