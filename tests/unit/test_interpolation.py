"""The paper's interpolation family, checked against analytic properties."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.errors import PlanningError
from gcs.figures import swing
from gcs.planning import interpolation, plan_axes

TIMES = np.array([0.0, 2.0, 3.5, 7.0])
VALUES = np.array([[0.0, 0.0, 1.0], [4.0, 1.0, 1.0], [4.0, 3.0, 2.0], [-1.0, 2.0, 1.0]])


def _dense(t0: float, t1: float, n: int = 4001) -> np.ndarray:
    return np.linspace(t0, t1, n)


@pytest.mark.parametrize("method", ["linear", "lspb", "cubic", "quintic", "septic", "global_poly"])
def test_every_method_passes_every_waypoint(method: str) -> None:
    axes = plan_axes(method, TIMES, VALUES, np.zeros(4, dtype=bool))
    for d, pp in enumerate(axes):
        np.testing.assert_allclose(pp(TIMES), VALUES[:, d], atol=1e-12)


def test_linear_has_constant_velocity_equal_to_the_chord() -> None:
    (pp,) = interpolation.linear(TIMES, VALUES[:, :1])
    mid = 0.5 * (TIMES[:-1] + TIMES[1:])
    np.testing.assert_allclose(pp(mid, 1), np.diff(VALUES[:, 0]) / np.diff(TIMES))
    assert np.all(pp(mid, 2) == 0.0)


@pytest.mark.parametrize(("method", "order"), [("cubic", 2), ("quintic", 3), ("septic", 4)])
def test_rest_to_rest_is_at_rest_at_every_waypoint(method: str, order: int) -> None:
    axes = plan_axes(method, TIMES, VALUES, np.zeros(4, dtype=bool))
    for pp in axes:
        for k in range(1, order):
            start, end = pp.boundary_values(k)
            assert np.max(np.abs(start)) < 1e-10
            assert np.max(np.abs(end)) < 1e-10


def test_lspb_is_a_straight_line_with_trapezoidal_speed() -> None:
    axes = interpolation.lspb(TIMES, VALUES)
    seg = 0
    t = _dense(TIMES[seg], TIMES[seg + 1])
    p = np.stack([a(t) for a in axes], axis=1)
    chord = VALUES[seg + 1] - VALUES[seg]
    # Every point lies on the chord: the cross product with the chord direction vanishes.
    rel = np.cross(p - VALUES[seg], chord / np.linalg.norm(chord))
    assert np.max(np.linalg.norm(rel, axis=1)) < 1e-12
    speed = np.linalg.norm(np.stack([a(t, 1) for a in axes], axis=1), axis=1)
    T, D = TIMES[1] - TIMES[0], np.linalg.norm(chord)
    # Blend of T/3: cruise at 1.5 D / T, from rest to rest.
    assert speed.max() == pytest.approx(1.5 * D / T, rel=1e-9)
    assert speed[0] == pytest.approx(0.0, abs=1e-12)
    assert speed[-1] == pytest.approx(0.0, abs=1e-12)
    # Velocity is continuous (C^1); acceleration is piecewise constant.
    for a in axes:
        s, e = a.boundary_values(1)
        np.testing.assert_allclose(e[:-1], s[1:], atol=1e-12)


def test_lspb_respects_an_acceleration_limit_down_to_the_triangular_profile() -> None:
    times, values = np.array([0.0, 4.0]), np.array([[0.0], [8.0]])
    # 4.5 D / T^2 = 2.25 m/s^2 with the classic blends; 4 D / T^2 = 2.0 is the least possible.
    for limit, expected in ((2.1, 2.1), (1.0, 2.0), (10.0, 2.25)):
        (pp,) = interpolation.lspb(times, values, limit)
        t = _dense(0.0, 4.0)
        assert np.max(np.abs(pp(t, 2))) == pytest.approx(expected, rel=1e-9)
        assert pp(4.0) == pytest.approx(8.0, abs=1e-12)


def test_global_polynomial_has_degree_n_and_refuses_large_n() -> None:
    axes = interpolation.global_polynomial(TIMES, VALUES)
    # Degree 3 through 4 points: the fourth derivative vanishes everywhere.
    t = _dense(0, 7)
    assert np.max(np.abs(axes[0](t, 4))) < 1e-9
    # Same polynomial on every piece: the values agree with numpy's own interpolation.
    ref = np.polynomial.Polynomial.fit(TIMES, VALUES[:, 0], 3)
    np.testing.assert_allclose(axes[0](t), ref(t), atol=1e-10)
    n = interpolation.GLOBAL_POLY_MAX_WAYPOINTS + 1
    with pytest.raises(PlanningError, match="Runge"):
        interpolation.global_polynomial(np.arange(n, dtype=float), np.zeros((n, 1)))


def test_swing_grows_with_polynomial_order_as_in_figure_2() -> None:
    times = np.arange(6, dtype=float)
    values = np.array([0, 2, 1, 3, 2, 4], dtype=float)[:, None]
    stops = np.zeros(6, dtype=bool)

    def sw(m: str) -> float:
        return swing(plan_axes(m, times, values, stops)[0])

    assert sw("linear") < 1e-12
    assert 0 < sw("cubic") < sw("quintic") < sw("septic")
    assert 0 < sw("min_accel") < sw("min_jerk") < sw("min_snap") < sw("global_poly")
