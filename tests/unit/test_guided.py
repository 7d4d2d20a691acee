"""Guided polynomials (paper §4.4): what the paper claims, checked."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.integrate import quad

from gcs.mission import Corridor
from gcs.planning import SegmentSpec, plan_axes, plan_corridor
from gcs.planning.polynomial import PiecewisePolynomial
from gcs.planning.runge import global_through_virtual, swing_from_line

TIMES = np.array([0.0, 2.0, 4.0, 6.0, 8.0])
POS = np.array([[0, 0, 0], [2, 2, 0], [4, 0, 0], [6, 2, 0], [8, 0, 0]], dtype=float)
STOPS = np.zeros(5, dtype=bool)
T_DENSE = np.linspace(0.0, 8.0, 16001)
BETAS = (0.0, 0.1, 1.0, 10.0, 100.0, 1000.0)


def _guided(beta: float, order: int = 4, corridor: Corridor | None = None) -> list[PiecewisePolynomial]:
    spec = SegmentSpec(corridor=corridor, guide_weight=beta, pieces=8, samples=8 if corridor else 1)
    axes, _ = plan_corridor(TIMES, POS, STOPS, order, [spec] * 4)
    return axes


def _deviation_from_path(axes: list[PiecewisePolynomial]) -> float:
    """Largest distance to the polyline through the waypoints (independent of the planner's ℓ)."""
    p = np.stack([a(T_DENSE) for a in axes], axis=1)
    best = np.full(T_DENSE.size, np.inf)
    for a, b in itertools.pairwise(POS):
        d = b - a
        u = np.clip((p - a) @ d / (d @ d), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(p - (a + u[:, None] * d), axis=1))
    return float(best.max())


@pytest.mark.parametrize("order", [2, 3, 4])
def test_beta_zero_gives_the_unguided_optimum(order: int) -> None:
    method = {2: "min_accel", 3: "min_jerk", 4: "min_snap"}[order]
    exact = plan_axes(method, TIMES, POS, STOPS)
    axes = _guided(0.0, order)
    assert max(np.max(np.abs(a(T_DENSE) - b(T_DENSE))) for a, b in zip(axes, exact, strict=True)) < 1e-7


@pytest.mark.parametrize("order", [2, 4])
def test_deviation_from_the_straight_path_decreases_monotonically_with_beta(order: int) -> None:
    devs = [_deviation_from_path(_guided(b, order)) for b in BETAS]
    assert all(b < a for a, b in itertools.pairwise(devs)), devs
    assert devs[-1] < 0.5 * devs[0]


def test_guide_trades_derivative_cost_for_closeness_to_the_line() -> None:
    # Independent quadrature of both terms: as beta grows, ∫‖p − ℓ‖² falls and ∫ snap² rises.
    def terms(axes: list[PiecewisePolynomial]) -> tuple[float, float]:
        def gap(t: float) -> float:
            line = np.array([np.interp(t, TIMES, POS[:, k]) for k in range(3)])
            return float(np.sum((np.array([a(t) for a in axes]) - line) ** 2))

        g = sum(quad(gap, a, b, limit=200)[0] for a, b in itertools.pairwise(TIMES))
        return g, sum(a.integral_of_squared(4) for a in axes)

    results = [terms(_guided(b)) for b in (0.0, 1.0, 100.0)]
    gaps, costs = zip(*results, strict=True)
    assert gaps[0] > gaps[1] > gaps[2]
    assert costs[0] < costs[1] < costs[2]


@pytest.mark.parametrize("order", [2, 3, 4])
@pytest.mark.parametrize("beta", BETAS)
def test_velocity_and_acceleration_stay_continuous_for_every_beta(order: int, beta: float) -> None:
    for axis in _guided(beta, order):
        for k in (0, 1, 2):
            start, end = axis.boundary_values(k)
            scale = max(1.0, float(np.max(np.abs(start))))
            np.testing.assert_allclose(end[:-1], start[1:], atol=1e-8 * scale, err_msg=f"derivative {k}")


def test_guide_with_corridor_keeps_away_from_the_walls() -> None:
    corridor = Corridor(width_m=0.4, samples=8)
    walls = _deviation_from_path(_guided(0.0, corridor=corridor))
    guided = _deviation_from_path(_guided(100.0, corridor=corridor))
    assert walls <= 0.4 + 1e-3
    assert guided < walls


def test_runge_appears_with_virtual_waypoints_and_guiding_removes_it() -> None:
    y = POS[:, 1]
    swings = [swing_from_line(global_through_virtual(TIMES, y, s), TIMES, y) for s in (3, 4, 5, 6)]
    assert all(b > a for a, b in itertools.pairwise(swings)), swings  # grows with the samples
    assert swings[-1] > 100.0  # metres of oscillation on a 2 m zig-zag
    guided = [
        swing_from_line(global_through_virtual(TIMES, y, 6, guide_weight=b), TIMES, y) for b in (1, 10, 100)
    ]
    assert max(guided) < 1.0
    assert guided[0] >= guided[1] >= guided[2]
    # The guided polynomial still meets every real waypoint.
    pp = global_through_virtual(TIMES, y, 6, guide_weight=10.0)
    np.testing.assert_allclose(pp(TIMES), y, atol=1e-8)
