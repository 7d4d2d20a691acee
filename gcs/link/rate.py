"""Keeping a send rate on a monotonic schedule, and measuring how well it was kept."""

from __future__ import annotations

import math

import numpy as np

from gcs.clock import Clock


class RateKeeper:
    """Ticks at ``rate_hz`` on an absolute schedule ``t0 + k / rate`` (late ticks never shift later ones).

    ``wait()`` sleeps until the next tick and records when it really woke; ``stats()`` gives the achieved
    rate and the period error |actual period − nominal| at p50/p99 (ms). If a tick is missed by more than
    one period the schedule skips ahead instead of bursting to catch up.
    """

    def __init__(self, rate_hz: float, clock: Clock) -> None:
        if not rate_hz > 0:
            raise ValueError("rate must be > 0")
        self.period = 1.0 / rate_hz
        self.clock = clock
        self.t0 = clock.monotonic()
        self.k = 0
        self.ticks: list[float] = []
        self.skipped = 0

    def wait(self) -> float:
        self.k += 1
        deadline = self.t0 + self.k * self.period
        now = self.clock.monotonic()
        if now > deadline + self.period:
            missed = math.floor((now - deadline) / self.period)
            self.skipped += missed
            self.k += missed
            deadline = self.t0 + self.k * self.period
        self.clock.sleep_until(deadline)
        woke = self.clock.monotonic()
        self.ticks.append(woke)
        return woke

    def stats(self) -> dict[str, float]:
        t = np.asarray(self.ticks)
        if t.size < 3:
            return {"rate_hz": 0.0, "period_p50_ms": 0.0, "period_p99_ms": 0.0, "ticks": float(t.size)}
        periods = np.diff(t)
        err = np.abs(periods - self.period) * 1e3
        return {
            "rate_hz": float((t.size - 1) / (t[-1] - t[0])),
            "period_p50_ms": float(np.percentile(err, 50)),
            "period_p99_ms": float(np.percentile(err, 99)),
            "ticks": float(t.size),
            "skipped": float(self.skipped),
        }
