"""``--resolve delay`` (gcs.fleet.resolve): the least delay that clears, checked against the analytic one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.fleet.resolve import UnresolvedConflict, resolve_delay
from gcs.fleet.separation import placed, separation
from gcs.planning.polynomial import PiecewisePolynomial
from gcs.planning.trajectory import Trajectory


def _line(p0: tuple[float, float, float], p1: tuple[float, float, float], duration_s: float) -> Trajectory:
    b = np.array([0.0, duration_s])
    axes = [PiecewisePolynomial(b, np.array([[a, c - a]])) for a, c in zip(p0, p1, strict=True)]
    return Trajectory(*axes, PiecewisePolynomial(b, np.zeros((1, 1))), b)


EAST = _line((-5, 0, 2), (5, 0, 2), 10.0)
NORTH = _line((0, -5, 2), (0, 5, 2), 10.0)


@pytest.mark.parametrize("separation_m", [0.5, 1.0, 2.0])
def test_two_crossing_vehicles_get_the_least_delay_that_clears(separation_m: float) -> None:
    # Crossing at (0, 0, 2) at t=5 together: delayed by δ they come δ/√2 apart (at t = 5 + δ/2).
    res = resolve_delay(
        ["a", "b"], [EAST, NORTH], [0.0, 0.0], [(0, 0, 0)] * 2, separation_m, tolerance_s=1e-4
    )
    assert [c.id for c in res.changes] == ["a", "b"]
    assert res.changes[0].start_s_after == 0.0
    delay = res.changes[1].start_s_after
    assert math.sqrt(2) * separation_m <= delay <= math.sqrt(2) * separation_m + 1e-4
    s = separation(EAST, placed(NORTH, delay))
    assert s.min_distance_m >= separation_m


def test_clear_vehicles_are_not_moved() -> None:
    res = resolve_delay(["a", "b"], [EAST, NORTH], [0.0, 3.0], [(0, 0, 0)] * 2, 1.0)
    assert res.starts_s == (0.0, 3.0)


def test_each_vehicle_clears_every_earlier_one() -> None:
    # c flies b's line 3 m east from t=3: it crosses a's path at (3, 0) at t=8, as a does.
    trajs, offsets = [EAST, NORTH, NORTH], [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (3.0, 0.0, 0.0)]
    res = resolve_delay(["a", "b", "c"], trajs, [0.0, 0.0, 3.0], offsets, 1.0)
    flights = [placed(t, s, o) for t, s, o in zip(trajs, res.starts_s, offsets, strict=True)]
    for i in range(3):
        for j in range(i + 1, 3):
            assert separation(flights[i], flights[j]).min_distance_m >= 1.0
    assert res.starts_s[1] > 0.0
    assert res.starts_s[2] == pytest.approx(3.0 + math.sqrt(2), abs=2e-3)  # as b's: a crossing alike
    # c alone at its resolved start minus a step of the tolerance conflicts with a or b: the least delay
    early = placed(NORTH, res.starts_s[2] - 2e-3, (3.0, 0.0, 0.0))
    assert min(separation(f, early).min_distance_m for f in flights[:2]) < 1.0


def test_no_delay_clears_a_path_through_where_another_holds() -> None:
    short = _line((-2, 0, 2), (0, 0, 2), 1.0)  # arrives at the origin at t=1 and holds there
    long = _line((0, -10, 2), (0, 10, 2), 20.0)  # passes the origin at t=10 + delay
    with pytest.raises(UnresolvedConflict, match="vehicle b") as info:
        resolve_delay(["a", "b"], [short, long], [0.0, 0.0], [(0, 0, 0)] * 2, 1.0)
    assert info.value.exit_code == 3


def test_max_delay_bounds_the_search() -> None:
    with pytest.raises(UnresolvedConflict, match=r"up to 1\.000 s"):
        resolve_delay(["a", "b"], [EAST, NORTH], [0.0, 0.0], [(0, 0, 0)] * 2, 1.0, max_delay_s=1.0)
