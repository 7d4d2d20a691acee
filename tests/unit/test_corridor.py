"""Corridor constraints (paper §4.3, eq. 50) solved as a QP, verified independently in continuous time."""

from __future__ import annotations

import itertools
from math import factorial

import numpy as np
import pytest
from scipy.optimize import LinearConstraint, minimize

from gcs.errors import InfeasibleTrajectory
from gcs.mission import Corridor
from gcs.planning import SegmentSpec, plan_axes, plan_corridor
from gcs.planning.polynomial import PiecewisePolynomial

TIMES = np.array([0.0, 3.0, 6.0, 9.0, 12.0])
POS = np.array([[0, 0, 1.5], [4, 0, 2.0], [4, 4, 2.0], [0, 4, 1.5], [0, 0, 1.5]], dtype=float)
STOPS = np.zeros(5, dtype=bool)
T_DENSE = np.linspace(0.0, 12.0, 24001)


def _tube(width: float, samples: int = 8) -> list[SegmentSpec]:
    return [SegmentSpec(Corridor(width_m=width, samples=samples), samples=samples)] * 4


def _cost(axes: list[PiecewisePolynomial], order: int = 4) -> float:
    return sum(a.integral_of_squared(order) for a in axes)


def _distance_to_segments(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Independent check: distance of each sample to the straight segment its time belongs to."""
    seg = np.clip(np.searchsorted(TIMES, t, side="right") - 1, 0, 3)
    a, b = POS[seg], POS[seg + 1]
    d = b - a
    u = np.clip(np.einsum("ij,ij->i", p - a, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
    return np.linalg.norm(p - (a + u[:, None] * d), axis=1)


def test_without_an_active_corridor_it_equals_the_exact_planner() -> None:
    exact = plan_axes("min_snap", TIMES, POS, STOPS)
    for spec in (_tube(100.0), [SegmentSpec(Corridor(box=((-50, 50), (-50, 50), (-50, 50))), samples=8)] * 4):
        axes, report = plan_corridor(TIMES, POS, STOPS, 4, spec)
        # Every sampled row holds at the unconstrained optimum, so it is the QP's optimum: no OSQP run.
        assert report.solver == "direct"
        assert report.osqp_iterations == 0
        diff = max(np.max(np.abs(a(T_DENSE) - b(T_DENSE))) for a, b in zip(axes, exact, strict=True))
        assert diff <= 1e-6


@pytest.mark.parametrize("width", [0.5, 0.2, 0.05])
def test_tube_is_respected_in_continuous_time_and_costs_at_least_the_optimum(width: float) -> None:
    axes, report = plan_corridor(TIMES, POS, STOPS, 4, _tube(width))
    p = np.stack([a(T_DENSE) for a in axes], axis=1)
    worst = float(np.max(_distance_to_segments(p, T_DENSE)))
    assert worst <= width + 1e-3
    assert report.max_violation_m <= 1e-3
    assert report.max_violation_m >= worst - width - 1e-6  # the report is not optimistic
    exact = plan_axes("min_snap", TIMES, POS, STOPS)
    assert _cost(axes) >= _cost(exact) * (1 - 1e-9)
    np.testing.assert_allclose(np.stack([a(TIMES) for a in axes], axis=1), POS, atol=1e-9)


def test_narrower_corridors_cost_more() -> None:
    costs = [_cost(plan_corridor(TIMES, POS, STOPS, 4, _tube(w))[0]) for w in (2.0, 0.5, 0.2, 0.05)]
    assert all(a <= b * (1 + 1e-9) for a, b in itertools.pairwise(costs))
    assert costs[-1] > 2 * costs[0]


def test_box_corridor_bounds_every_axis_it_names() -> None:
    # The paper's eq. 50: the square must stay within y >= -0.1 and x <= 4.1 (the optimum overshoots both).
    box = Corridor(box=((-0.1, 4.1), (-0.1, 4.1), None))
    axes, report = plan_corridor(TIMES, POS, STOPS, 4, [SegmentSpec(box, samples=10)] * 4)
    x, y = axes[0](T_DENSE), axes[1](T_DENSE)
    assert x.max() <= 4.1 + 1e-3
    assert y.min() >= -0.1 - 1e-3
    exact = plan_axes("min_snap", TIMES, POS, STOPS)
    assert exact[0](T_DENSE).max() > 4.3  # the constraint was needed
    assert report.max_violation_m <= 1e-3


def test_matches_an_independent_nlp_solver_on_the_papers_formulation() -> None:
    # One axis, one polynomial per segment in coefficient space (the paper's eq. 49d) with the box at the
    # same sample points, solved by scipy's SLSQP: same optimum when no refinement was needed.
    times = np.array([0.0, 2.0, 4.0, 6.0])
    x = np.array([0.0, 3.0, 3.0, 0.0])
    pos = np.stack([x, np.zeros(4), np.zeros(4)], axis=1)
    samples, hi = 10, 3.2
    spec = [SegmentSpec(Corridor(box=((-10.0, hi), None, None)), samples=samples)] * 3
    axes, report = plan_corridor(times, pos, np.zeros(4, dtype=bool), 4, spec)
    assert report.solves == 1
    n, m = 3, 8

    def dc(j: int, k: int) -> float:
        return factorial(j) / factorial(j - k) if j >= k else 0.0

    eq_rows, eq_rhs = [], []

    def row(entries: dict[int, float], rhs: float) -> None:
        r = np.zeros(n * m)
        for c, v in entries.items():
            r[c] = v
        eq_rows.append(r)
        eq_rhs.append(rhs)

    for i in range(n):
        row({i * m: 1.0}, x[i])
        row({i * m + j: 1.0 for j in range(m)}, x[i + 1])
    for k in range(1, 4):
        row({k: dc(k, k)}, 0.0)
        row({(n - 1) * m + j: dc(j, k) for j in range(k, m)}, 0.0)
    for i in range(1, n):
        for k in range(1, 4):  # C^3: the continuity our Hermite form shares at every knot
            e = {(i - 1) * m + j: dc(j, k) / 2.0**k for j in range(k, m)}
            e[i * m + k] = -dc(k, k) / 2.0**k
            row(e, 0.0)
    a_eq, b_eq = np.array(eq_rows), np.array(eq_rhs)
    q = np.zeros((m, m))
    for j in range(4, m):
        for c in range(4, m):
            q[j, c] = dc(j, 4) * dc(c, 4) / (j + c - 7)
    big_q = np.kron(np.eye(n), q) * 2.0**-7
    s = np.arange(1, samples) / samples
    ineq = np.zeros((n * (samples - 1), n * m))
    for i in range(n):
        ineq[i * (samples - 1) : (i + 1) * (samples - 1), i * m : (i + 1) * m] = s[:, None] ** np.arange(m)
    # Scale every coefficient by the Gram diagonal so the NLP solver sees an O(1) problem.
    scale = 1.0 / np.sqrt(np.maximum(np.diag(big_q), 1.0))
    qs = big_q * np.outer(scale, scale)
    res = minimize(
        lambda y: y @ qs @ y,
        np.zeros(n * m),
        jac=lambda y: 2 * qs @ y,
        hess=lambda y: 2 * qs,
        constraints=[
            LinearConstraint(a_eq * scale, b_eq, b_eq),
            LinearConstraint(ineq * scale, -np.inf, hi),
        ],
        method="trust-constr",
        options={"maxiter": 5000, "gtol": 1e-12, "xtol": 1e-14},
    )
    assert res.status in (1, 2)
    res_x = res.x * scale
    ours = axes[0].integral_of_squared(4)
    assert ours == pytest.approx(res.fun, rel=1e-5)
    theirs = PiecewisePolynomial(times, res_x.reshape(n, m))
    t = np.linspace(0, 6, 3001)
    assert np.max(np.abs(axes[0](t) - theirs(t))) < 1e-3


def test_a_corridor_that_cannot_be_verified_raises_naming_the_segment() -> None:
    # With no re-solves allowed, a tight tube sampled coarsely is left between samples.
    with pytest.raises(InfeasibleTrajectory, match=r"segment \d+ cannot be kept inside its corridor"):
        plan_corridor(TIMES, POS, STOPS, 4, _tube(0.02, samples=2), max_rounds=0)
