"""Time allocation and yaw unwrapping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.planning.timing import allocate_times, trapezoid_time, unwrap_shortest


def test_trapezoid_time_analytic_cases() -> None:
    # Long enough to cruise: D/v + v/a.  Too short: triangle 2 sqrt(D/a).
    assert trapezoid_time(np.array([10.0]), 2.0, 1.0)[0] == pytest.approx(10 / 2 + 2 / 1)
    assert trapezoid_time(np.array([1.0]), 2.0, 1.0)[0] == pytest.approx(2.0)
    # The two formulas meet at D = v^2 / a.
    d = 4.0
    assert trapezoid_time(np.array([d]), 2.0, 1.0)[0] == pytest.approx(2 * math.sqrt(d / 1.0))


def test_allocation_uses_the_lower_of_speed_and_velocity_limit_and_a_floor() -> None:
    pos = np.array([[0, 0, 0], [30, 0, 0], [30, 0, 0.01]], dtype=float)
    yaw = np.zeros(3)
    t = allocate_times(pos, yaw, speed_mps=5.0, velocity_limit_mps=3.0, accel_limit_mps2=1.0,
                       min_segment_time_s=0.7)  # fmt: skip
    assert t[0] == pytest.approx(30 / 3 + 3 / 1)
    assert t[1] == pytest.approx(0.7)


def test_allocation_gives_turns_time_by_the_yaw_rate_limit() -> None:
    pos = np.zeros((2, 3))
    yaw = np.array([0.0, math.pi])
    t = allocate_times(pos, yaw, speed_mps=2.0, yaw_rate_limit_radps=math.radians(45.0))
    assert t[0] > math.pi / math.radians(45.0)


def test_unwrap_takes_the_shortest_arc() -> None:
    deg = np.radians([170.0, -170.0, 60.0, 350.0, 720.0])
    out = np.degrees(unwrap_shortest(deg))
    np.testing.assert_allclose(out, [170.0, 190.0, 60.0, -10.0, 0.0], atol=1e-12)
    assert np.max(np.abs(np.diff(unwrap_shortest(deg)))) <= math.pi
