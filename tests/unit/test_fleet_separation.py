"""gcs.fleet.separation against cases with a known answer and against an independent dense sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from gcs.fleet.separation import Separation, placed, separation, squared_distance_pieces
from gcs.mission import parse_mission
from gcs.planning import plan_mission
from gcs.planning.polynomial import PiecewisePolynomial
from gcs.planning.trajectory import Trajectory


def _traj(
    breaks: list[float], x: list[list[float]], y: list[list[float]], z: list[list[float]]
) -> Trajectory:
    """A trajectory from per-piece coefficients in s (ascending), yaw 0."""
    b = np.asarray(breaks, dtype=float)
    yaw = PiecewisePolynomial(b, np.zeros((b.size - 1, 1)))
    axes = [PiecewisePolynomial(b, np.asarray(c, dtype=float)) for c in (x, y, z)]
    return Trajectory(*axes, yaw, b)


def _line(p0: tuple[float, float, float], p1: tuple[float, float, float], t0: float, t1: float) -> Trajectory:
    """Constant velocity from p0 at t0 to p1 at t1 (one degree-1 piece)."""
    return _traj([t0, t1], *([[a, b - a]] for a, b in zip(p0, p1, strict=True)))


def _sampled_min(a: Trajectory, b: Trajectory, n: int = 100_001) -> tuple[float, float]:
    """Independent: the least sampled distance over the union span (positions held outside each span),
    refined by a bounded scalar minimisation around the best sample."""
    lo, hi = min(a.start_time, b.start_time), max(a.end_time, b.end_time)
    t = np.linspace(lo, hi, n)
    d = np.linalg.norm(a.position(t) - b.position(t), axis=1)
    k = int(np.argmin(d))
    h = (hi - lo) / (n - 1)
    res = minimize_scalar(
        lambda tt: float(np.linalg.norm(a.position(tt) - b.position(tt))),
        bounds=(max(lo, t[k] - h), min(hi, t[k] + h)),
        method="bounded",
        options={"xatol": 1e-12},
    )
    return (float(res.fun), float(res.x)) if res.fun < d[k] else (float(d[k]), float(t[k]))


@pytest.mark.parametrize("delay_s", [0.0, 0.5, 1.0, 3.0, 7.0])
def test_perpendicular_lines_through_one_point_at_offset_times(delay_s: float) -> None:
    # a: x = -5 + t on [0, 10]; b: y = -5 + (t - delay) from t = delay. |a - b|² = (t-5)² + (t-delay-5)²,
    # least at t = 5 + delay/2: delay/√2 apart.
    a = _line((-5, 0, 2), (5, 0, 2), 0.0, 10.0)
    b = placed(_line((0, -5, 2), (0, 5, 2), 0.0, 10.0), delay_s)
    s = separation(a, b)
    assert s.min_distance_m == pytest.approx(delay_s / math.sqrt(2), abs=1e-9)
    assert s.t_s == pytest.approx(5 + delay_s / 2, abs=1e-6)
    assert s.pos_a_m == pytest.approx((delay_s / 2, 0, 2), abs=1e-6)
    assert s.pos_b_m == pytest.approx((0, -delay_s / 2, 2), abs=1e-6)
    assert s.flying_min_distance_m == pytest.approx(s.min_distance_m, abs=1e-9)


def test_parallel_lines_keep_their_distance() -> None:
    a = _line((0, 0, 2), (10, 0, 2), 0.0, 5.0)
    b = placed(_line((0, 0, 2), (10, 0, 2), 0.0, 5.0), 0.0, (0.0, 2.5, 1.0))
    s = separation(a, b)
    assert s.min_distance_m == pytest.approx(math.hypot(2.5, 1.0), abs=1e-12)


def test_parabola_over_a_line_closest_at_its_vertex() -> None:
    # a: (t, 0, 0); b: (t, (t-3)² + 0.5, 0) on [0, 6] with s = t/6: y = 36 s² - 36 s + 9.5.
    a = _traj([0, 6], [[0, 6]], [[0]], [[0]])
    b = _traj([0, 6], [[0, 6]], [[9.5, -36, 36]], [[0]])
    s = separation(a, b)
    assert s.min_distance_m == pytest.approx(0.5, abs=1e-12)
    assert s.t_s == pytest.approx(3.0, abs=1e-9)


def test_a_flat_touch_is_found() -> None:
    # b: (t, (t-3)³, 0) on [0, 6]: d² = (t-3)⁶, whose derivative has a 5-fold root at t=3 (s = 1/2).
    cubic = np.polynomial.Polynomial([-3.0, 6.0]) ** 3  # (6 s - 3)³ in s
    a = _traj([0, 6], [[0, 6]], [[0]], [[0]])
    b = _traj([0, 6], [[0, 6]], [list(cubic.coef)], [[0]])
    s = separation(a, b)
    assert s.min_distance_m == pytest.approx(0.0, abs=1e-6)
    assert s.t_s == pytest.approx(3.0, abs=1e-2)


def test_a_vehicle_crossing_where_another_holds_is_caught() -> None:
    # a ends at (10, 0, 2) at t=10 and holds there; b passes that point at t=15: no overlap in flight.
    a = _line((0, 0, 2), (10, 0, 2), 0.0, 10.0)
    b = _line((10, -3, 2), (10, 5, 2), 12.0, 20.0)
    s = separation(a, b)
    assert s.min_distance_m == pytest.approx(0.0, abs=1e-9)
    assert s.t_s == pytest.approx(15.0, abs=1e-6)
    assert s.flying_min_distance_m is None
    assert s.flying_t_s is None


def test_distance_while_both_fly_is_the_overlaps_least() -> None:
    # a holds at its start (0, 0) until t=4, where b has already passed it (b at (0, y) from y=-4 at t=0).
    a = _line((0, 0, 0), (10, 0, 0), 4.0, 14.0)
    b = _line((0, -4, 0), (0, 6, 0), 0.0, 10.0)
    s = separation(a, b)
    assert s.min_distance_m == pytest.approx(0.0, abs=1e-9)  # b passes a's start at t=4 (a just leaving)
    assert s.t_s == pytest.approx(4.0, abs=1e-6)
    assert s.flying_min_distance_m is not None
    assert s.flying_min_distance_m == pytest.approx(0.0, abs=1e-6)
    # a late start: b passes a's start point while a holds there, before a flies
    a_late = placed(a, 6.0)
    s_late = separation(a_late, b)
    assert s_late.min_distance_m == pytest.approx(0.0, abs=1e-9)
    assert s_late.t_s == pytest.approx(4.0, abs=1e-6)
    assert s_late.flying_min_distance_m is not None
    assert s_late.flying_min_distance_m > 1.0  # while both fly they are apart: only the hold is close


def _random_piecewise(rng: np.random.Generator, t0: float, pieces: int, degree: int) -> Trajectory:
    """Random pieces joined end to start (continuous, as a trajectory is; a jump's one-sided limit is a
    value no sample reaches)."""
    breaks = t0 + np.concatenate([[0.0], np.cumsum(rng.uniform(0.3, 3.0, pieces))])
    coeffs = [rng.normal(0, 2, (pieces, degree + 1)) for _ in range(3)]
    for c in coeffs:
        for i in range(1, pieces):
            c[i, 0] = c[i - 1].sum()
    return _traj(list(breaks), *(c.tolist() for c in coeffs))


@pytest.mark.parametrize("seed", range(40))
def test_random_piecewise_polynomials_against_dense_sampling(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = _random_piecewise(rng, rng.uniform(0, 3), int(rng.integers(1, 6)), int(rng.integers(1, 8)))
    b = _random_piecewise(rng, rng.uniform(0, 3), int(rng.integers(1, 6)), int(rng.integers(1, 8)))
    s = separation(a, b)
    d_ref, _ = _sampled_min(a, b)
    assert s.min_distance_m <= d_ref + 1e-9  # exact is never above a sample
    assert s.min_distance_m == pytest.approx(d_ref, abs=1e-6)
    pa, pb = a.position(s.t_s), b.position(s.t_s)
    assert float(np.linalg.norm(pa - pb)) == pytest.approx(s.min_distance_m, abs=1e-9)


def test_squared_distance_pieces_are_the_distance_everywhere(rng: np.random.Generator) -> None:
    a = _random_piecewise(rng, 0.0, 4, 7)
    b = _random_piecewise(rng, 1.7, 3, 5)
    breaks, square = squared_distance_pieces(a, b)
    assert breaks[0] == 0.0
    assert breaks[-1] == max(a.end_time, b.end_time)
    t = rng.uniform(breaks[0], breaks[-1], 2000)
    k = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, square.shape[0] - 1)
    s = (t - breaks[k]) / np.diff(breaks)[k]
    poly = np.array([np.polyval(square[i, ::-1], si) for i, si in zip(k, s, strict=True)])
    direct = np.sum((a.position(t) - b.position(t)) ** 2, axis=1)
    np.testing.assert_allclose(poly, direct, rtol=1e-9, atol=1e-9)


_LINE = """
planner: {{method: {method}, speed: 2.0}}
waypoints:
  - {{x: 0, y: 0, z: 2, stop: true}}
  - {{x: 4, y: 3, z: 2}}
  - {{x: 8, y: -1, z: 3}}
  - {{x: 12, y: 0, z: 2, stop: true}}
"""
_CROSS = """
planner: {{method: {method}, speed: 1.5}}
waypoints:
  - {{x: 6, y: -6, z: 2.5, stop: true}}
  - {{x: 5, y: 1, z: 2}}
  - {{x: 6, y: 7, z: 2, stop: true}}
"""


@pytest.mark.parametrize("method", ["min_snap", "min_jerk", "lspb", "cubic"])
@pytest.mark.parametrize("start_s", [0.0, 1.3])
def test_planned_trajectories_against_dense_sampling(method: str, start_s: float) -> None:
    a = plan_mission(parse_mission(_LINE.format(method=method)))
    b = placed(plan_mission(parse_mission(_CROSS.format(method=method))), start_s, (0.5, 0.0, 0.2))
    s = separation(a, b)
    d_ref, t_ref = _sampled_min(a, b)
    assert isinstance(s, Separation)
    assert s.min_distance_m <= d_ref + 1e-9
    assert s.min_distance_m == pytest.approx(d_ref, abs=1e-7)
    assert s.t_s == pytest.approx(t_ref, abs=1e-3)


def test_placed_shifts_time_and_translates_position() -> None:
    a = _line((0, 0, 0), (10, 0, 0), 0.0, 10.0)
    b = placed(a, 2.5, (1.0, 2.0, 3.0))
    assert (b.start_time, b.end_time) == (2.5, 12.5)
    np.testing.assert_allclose(b.position(7.5), a.position(5.0) + np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(b.position(0.0), [1.0, 2.0, 3.0])  # held before the start
