"""gcs's clocks: the one clock protocol and its real-time clocks live in :mod:`wire.clock` (shared with the
bundled vehicle); a lockstep link is one too (:mod:`gcs.link.lockstep`). ``stamp`` is the recorder's.
"""

from __future__ import annotations

from wire.clock import Clock, ManualClock, ScaledClock, WallClock

__all__ = ["Clock", "ManualClock", "ScaledClock", "WallClock", "stamp"]


def stamp(t_ns: int) -> dict[str, int]:
    """In-message timestamp ``{sec, nsec}`` of Unix-epoch nanoseconds."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}
