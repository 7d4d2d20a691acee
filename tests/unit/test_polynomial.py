"""Piecewise polynomial evaluation checked by finite differences and quadrature."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from gcs.planning.polynomial import PiecewisePolynomial


@pytest.fixture
def pp(rng: np.random.Generator) -> PiecewisePolynomial:
    breaks = np.concatenate([[0.3], 0.3 + np.cumsum(rng.uniform(0.2, 3.0, 6))])
    return PiecewisePolynomial(breaks, rng.normal(size=(6, 8)))


def test_derivatives_match_central_differences(pp: PiecewisePolynomial) -> None:
    h = 1e-4
    centres = 0.5 * (pp.breaks[:-1] + pp.breaks[1:])  # well inside each piece
    for k in range(1, 5):
        fd = (pp(centres + h, k - 1) - pp(centres - h, k - 1)) / (2 * h)
        exact = pp(centres, k)
        np.testing.assert_allclose(fd, exact, rtol=1e-5, atol=1e-5 * np.max(np.abs(exact)))


def test_value_matches_direct_monomial_sum(pp: PiecewisePolynomial) -> None:
    i = 3
    t = pp.breaks[i] + 0.37 * pp.durations[i]
    expected = sum(c * 0.37**j for j, c in enumerate(pp.coeffs[i]))
    assert pp(t) == pytest.approx(expected, rel=1e-13)


def test_holds_end_values_and_zero_derivatives_outside_the_span(pp: PiecewisePolynomial) -> None:
    before, after = pp.breaks[0] - 1.0, pp.breaks[-1] + 2.0
    assert pp(before) == pytest.approx(pp(pp.breaks[0]))
    assert pp(after) == pytest.approx(pp(pp.breaks[-1]))
    assert pp(before, 1) == 0.0
    assert pp(after, 3) == 0.0


def test_integral_of_squared_derivative_matches_quadrature(pp: PiecewisePolynomial) -> None:
    for k in (0, 2, 4):
        numeric = sum(
            quad(lambda t, k=k: float(pp(t, k)) ** 2, a, b, epsabs=0, epsrel=1e-12)[0]
            for a, b in zip(pp.breaks[:-1], pp.breaks[1:], strict=True)
        )
        assert pp.integral_of_squared(k) == pytest.approx(numeric, rel=1e-9)


def test_vectorised_shapes_are_preserved(pp: PiecewisePolynomial) -> None:
    t = np.linspace(pp.breaks[0], pp.breaks[-1], 12).reshape(3, 4)
    assert pp(t, 2).shape == (3, 4)
    np.testing.assert_array_equal(pp(t).reshape(-1), pp(t.reshape(-1)))


def test_rejects_non_increasing_breaks() -> None:
    with pytest.raises(ValueError, match="increasing"):
        PiecewisePolynomial(np.array([0.0, 1.0, 1.0]), np.zeros((2, 4)))
