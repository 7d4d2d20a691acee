"""The vehicle-clock estimate against a simulated vehicle clock with delays and rate changes."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.offboard.vclock import VehicleClock


def _fly(rate_of, delays: np.ndarray, window_s: float = 0.25, dt_s: float = 0.01) -> np.ndarray:
    """Samples every ``dt_s`` of local time; returns estimate − truth at each local instant after warm-up."""
    clock = VehicleClock(window_s)
    t_vehicle = 100.0  # the vehicle booted earlier than us
    errors = []
    pending: list[tuple[float, float]] = []  # (arrival local time, vehicle stamp)
    for k, delay in enumerate(delays):
        t_local = k * dt_s
        pending.append((t_local + delay, t_vehicle))
        for item in [p for p in pending if p[0] <= t_local]:
            clock.observe(item[1], item[0])
            pending.remove(item)
        if clock.synced and k > 50:
            errors.append(clock.now(t_local) - t_vehicle)
        t_vehicle += rate_of(t_local) * dt_s
    return np.asarray(errors)


def test_delayed_samples_never_put_the_estimate_ahead_and_the_best_sample_wins() -> None:
    rng = np.random.default_rng(3)
    delays = rng.exponential(0.004, 3000) + 0.0005  # at least 0.5 ms late, mean 4.5 ms, tail tens of ms
    err = _fly(lambda t: 1.0, delays)
    assert err.max() <= 1e-12
    # the error is the least delay among the window's samples, not the mean or the latest one's
    assert err.min() >= -0.01
    assert abs(np.mean(err)) < 0.5 * np.mean(delays)


def test_a_vehicle_falling_behind_is_followed_within_the_window() -> None:
    # A simulator asked for 5x that manages 4x for a while (20 % slow), then catches up at 6x.
    def rate(t: float) -> float:
        return 0.8 if 5.0 <= t < 10.0 else (1.2 if 10.0 <= t < 15.0 else 1.0)

    delays = np.full(3000, 0.001)
    err = _fly(rate, delays, window_s=0.25)
    # ahead by at most the rate deficit times the window (0.2 * 0.25 s) plus one sample interval's worth
    assert err.max() <= 0.2 * 0.25 + 0.2 * 0.01 + 1e-9
    assert err.min() >= -0.001 - 0.2 * 0.01 - 1e-9  # one delay plus the catch-up within one sample
    # The all-time maximum (no window) would end 1 s ahead after 5 s at 80 %; the window does not.
    assert err[-1] == pytest.approx(-0.001, abs=1e-9)


def test_vehicle_time_never_runs_backwards() -> None:
    clock = VehicleClock(window_s=0.05)
    clock.observe(10.0, 0.0)  # a fast sample, then the vehicle is seen to be 30 ms later
    first = clock.now(0.04)
    clock.observe(10.05, 0.1)  # offset dropped from 10.0 to 9.95
    assert clock.now(0.1) >= first
    assert clock.now(0.2) == pytest.approx(10.15)


def test_no_samples_no_time() -> None:
    with pytest.raises(RuntimeError, match="no vehicle time"):
        VehicleClock().now(0.0)
    with pytest.raises(ValueError, match="window_s"):
        VehicleClock(0.0)
