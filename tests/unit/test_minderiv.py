"""The exact minimum-derivative solver, checked against independent computation."""

from __future__ import annotations

import numpy as np
import osqp
import pytest
import scipy.sparse

from gcs.errors import PlanningError
from gcs.planning.minderiv import min_derivative_coefficients
from gcs.planning.polynomial import PiecewisePolynomial, derivative_gram
from tests.reference import square_system_coefficients_mp, square_system_coefficients_sparse

ORDERS = (2, 3, 4)


def _pp(durations: np.ndarray, coeffs: np.ndarray) -> PiecewisePolynomial:
    return PiecewisePolynomial(np.concatenate([[0.0], np.cumsum(durations)]), coeffs)


def _problem(rng: np.random.Generator, n: int, t_lo: float = 0.5, t_hi: float = 2.0):
    durations = np.exp(rng.uniform(np.log(t_lo), np.log(t_hi), n))
    values = np.cumsum(rng.normal(0.0, 3.0, (n + 1, 3)), axis=0)
    return durations, values


@pytest.mark.parametrize(
    ("order", "shape"),
    [
        (2, [0, 0, 3, -2, 0, 0, 0, 0]),
        (3, [0, 0, 0, 10, -15, 6, 0, 0]),
        (4, [0, 0, 0, 0, 35, -84, 70, -20]),
    ],
)
def test_one_segment_matches_closed_form_smoothstep(order: int, shape: list[int]) -> None:
    # Rest to rest over one segment, the optimum is the classical smoothstep polynomial of degree 2r-1.
    p0, p1 = -1.5, 4.0
    coeffs = min_derivative_coefficients(np.array([2.7]), np.array([[p0], [p1]]), order)
    expected = np.array(shape[: 2 * order], dtype=float) * (p1 - p0)
    expected[0] += p0
    np.testing.assert_allclose(coeffs[0, 0], expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("order", ORDERS)
def test_passes_waypoints_and_is_c_2r_minus_2(rng: np.random.Generator, order: int) -> None:
    durations, values = _problem(rng, 30)
    coeffs = min_derivative_coefficients(durations, values, order)
    for d in range(3):
        pp = _pp(durations, coeffs[d])
        start, end = pp.boundary_values(0)
        np.testing.assert_allclose(start, values[:-1, d], atol=1e-11)
        np.testing.assert_allclose(end, values[1:, d], atol=1e-11)
        for k in range(1, 2 * order - 1):
            s, e = pp.boundary_values(k)
            scale = max(1.0, float(np.max(np.abs(s))))
            np.testing.assert_allclose(e[:-1], s[1:], atol=1e-9 * scale, err_msg=f"derivative {k}")
        # Rest at both ends (eq. 45).
        for k in range(1, order):
            s, e = pp.boundary_values(k)
            assert abs(s[0]) < 1e-10
            assert abs(e[-1]) < 1e-10


@pytest.mark.parametrize("order", ORDERS)
def test_stop_waypoints_are_at_rest_and_decouple(rng: np.random.Generator, order: int) -> None:
    durations, values = _problem(rng, 8)
    stops = np.zeros(9, dtype=bool)
    stops[4] = True
    coeffs = min_derivative_coefficients(durations, values, order, stops)
    pp = _pp(durations, coeffs[0])
    for k in range(1, order):
        s, e = pp.boundary_values(k)
        assert abs(e[3]) < 1e-10
        assert abs(s[4]) < 1e-10
    # A stop splits the problem: the first half equals the same problem solved on its own.
    first = min_derivative_coefficients(durations[:4], values[:5], order)
    np.testing.assert_allclose(coeffs[:, :4], first, atol=1e-10)


@pytest.mark.parametrize("order", ORDERS)
def test_matches_square_system_in_50_digit_arithmetic_for_extreme_times(
    rng: np.random.Generator, order: int
) -> None:
    # Segment times spanning 0.05 s to 60 s, neighbours as far apart as allowed.
    durations = np.array([0.05, 60.0, 0.05, 3.0, 60.0, 60.0, 0.05, 0.05, 1.0])
    values = np.cumsum(rng.normal(0.0, 3.0, (durations.size + 1, 1)), axis=0)
    stops = np.zeros(durations.size + 1, dtype=bool)
    stops[5] = True
    ours = min_derivative_coefficients(durations, values, order, stops)[0]
    exact = square_system_coefficients_mp(durations, values[:, 0], order, stops)
    pp_ours, pp_exact = _pp(durations, ours), _pp(durations, exact)
    t = np.linspace(0.0, durations.sum(), 20001)
    scale = np.ptp(values)
    for k in range(order):
        err = np.max(np.abs(pp_ours(t, k) - pp_exact(t, k)))
        ref = max(scale, float(np.max(np.abs(pp_exact(t, k)))))
        assert err <= 1e-11 * ref, f"derivative {k}: {err:.3e} vs scale {ref:.3e}"


def _qp_cost_matrix(durations: np.ndarray, order: int) -> scipy.sparse.csc_matrix:
    m = 2 * order
    q = derivative_gram(m - 1, order)
    blocks = [q * float(t) ** (1 - 2 * order) for t in durations]
    return scipy.sparse.block_diag(blocks, format="csc")


def test_optimum_agrees_with_osqp_on_the_paper_qp(rng: np.random.Generator) -> None:
    # The paper's eq. 49d solved as a QP by a general solver: same cost, same trajectory.
    order, n = 4, 6
    durations, values = _problem(rng, n, 1.0, 2.0)
    x = values[:, 0]
    m = 2 * order
    # Equality constraints of the paper: positions, rest at ends, continuity of derivatives 1..4 (eq. 46).
    a_rows, b = [], []

    def row(entries: dict[int, float]) -> None:
        r_ = np.zeros(n * m)
        for c, v in entries.items():
            r_[c] = v
        a_rows.append(r_)

    from math import factorial

    def dc(j: int, k: int) -> float:
        return factorial(j) / factorial(j - k) if j >= k else 0.0

    for i in range(n):
        row({i * m: 1.0})
        b.append(x[i])
        row({i * m + j: 1.0 for j in range(m)})
        b.append(x[i + 1])
    for k in range(1, order):
        row({k: dc(k, k)})
        b.append(0.0)
        row({(n - 1) * m + j: dc(j, k) for j in range(k, m)})
        b.append(0.0)
    for i in range(1, n):
        for k in range(1, order + 1):
            e = {(i - 1) * m + j: dc(j, k) / durations[i - 1] ** k for j in range(k, m)}
            e[i * m + k] = -dc(k, k) / durations[i] ** k
            row(e)
            b.append(0.0)
    a = scipy.sparse.csc_matrix(np.array(a_rows))
    p = _qp_cost_matrix(durations, order)
    scale = 1.0 / p.diagonal().max()
    solver = osqp.OSQP()
    solver.setup(
        P=scipy.sparse.triu(p * scale, format="csc"),
        q=np.zeros(n * m),
        A=a,
        l=np.array(b),
        u=np.array(b),
        eps_abs=1e-12,
        eps_rel=1e-12,
        max_iter=200000,
        polishing=True,
        verbose=False,
    )
    res = solver.solve(raise_error=False)
    assert res.info.status == "solved"
    qp_coeffs = res.x.reshape(n, m)
    ours = min_derivative_coefficients(durations, values[:, :1], order)[0]
    cost_qp = float(res.x @ (p @ res.x))
    cost_ours = float(ours.reshape(-1) @ (p @ ours.reshape(-1)))
    assert cost_ours <= cost_qp * (1 + 1e-6)
    assert cost_ours == pytest.approx(cost_qp, rel=1e-4)
    t = np.linspace(0.0, durations.sum(), 2001)
    diff = _pp(durations, ours)(t) - _pp(durations, qp_coeffs)(t)
    assert np.max(np.abs(diff)) < 1e-3


@pytest.mark.parametrize("order", ORDERS)
def test_cost_increases_under_random_feasible_perturbations(rng: np.random.Generator, order: int) -> None:
    durations, values = _problem(rng, 10)
    coeffs = min_derivative_coefficients(durations, values[:, :1], order)[0]
    pp = _pp(durations, coeffs)
    best = pp.integral_of_squared(order)
    # s^r (1-s)^r q(s) vanishes with its first r-1 derivatives at both ends of a segment, so adding it keeps
    # every waypoint, the rest conditions and C^(r-1) continuity: a feasible competitor of degree 2r+2.
    s_poly = np.polynomial.Polynomial([0, 1]) ** order * np.polynomial.Polynomial([1, -1]) ** order
    for _ in range(20):
        padded = np.zeros((durations.size, 2 * order + 3))
        padded[:, : 2 * order] = coeffs
        for i in range(durations.size):
            bump = s_poly * np.polynomial.Polynomial(rng.normal(size=3))
            padded[i, : bump.coef.size] += 1e-2 * rng.normal() * bump.coef
        competitor = PiecewisePolynomial(pp.breaks, padded)
        np.testing.assert_allclose(competitor(pp.breaks), pp(pp.breaks), atol=1e-12)
        assert competitor.integral_of_squared(order) > best


@pytest.mark.parametrize("n_waypoints", [2, 2000, 20000])
def test_sizes_from_two_to_twenty_thousand_waypoints(rng: np.random.Generator, n_waypoints: int) -> None:
    durations, values = _problem(rng, n_waypoints - 1)
    coeffs = min_derivative_coefficients(durations, values, 4)
    pp = _pp(durations, coeffs[0])
    start, end = pp.boundary_values(0)
    np.testing.assert_allclose(start, values[:-1, 0], atol=1e-9)
    np.testing.assert_allclose(end, values[1:, 0], atol=1e-9)
    for k in range(1, 7):
        s, e = pp.boundary_values(k)
        np.testing.assert_allclose(e[:-1], s[1:], atol=1e-7 * max(1.0, float(np.max(np.abs(s)))))
    if n_waypoints <= 2000:
        # A second, independent double-precision formulation (the paper's square system, sparse LU).
        ref = square_system_coefficients_sparse(durations, values[:, 0], 4)
        t = np.linspace(0, durations.sum(), 50 * n_waypoints)
        assert np.max(np.abs(pp(t) - _pp(durations, ref)(t))) < 1e-8


def test_rejects_non_positive_durations() -> None:
    with pytest.raises(PlanningError, match="positive"):
        min_derivative_coefficients(np.array([1.0, 0.0]), np.zeros((3, 1)), 4)
