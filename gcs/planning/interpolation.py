"""The paper's interpolation family (figures 2–3), one scalar axis at a time.

Each function takes waypoint times (n+1,) s and values (n+1, D) and returns one
:class:`~gcs.planning.polynomial.PiecewisePolynomial` per axis.

- ``linear``: straight lines; velocity jumps at waypoints (infinite acceleration there).
- ``lspb``: linear segments with parabolic blends, at rest at every waypoint (trapezoidal velocity).
- ``rest_to_rest``: cubic / quintic / septic with derivatives 1..r-1 zero at every waypoint.
- ``global_polynomial``: one polynomial of degree n through all n+1 waypoints (Runge's phenomenon).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import Chebyshev, Polynomial

from gcs.errors import PlanningError
from gcs.planning.minderiv import min_derivative_coefficients
from gcs.planning.polynomial import FloatArray, PiecewisePolynomial

# Degree n interpolation is already a demonstration of failure at n ≈ 10; past this it is numerically
# meaningless in double precision, so we refuse rather than plot rounding noise.
GLOBAL_POLY_MAX_WAYPOINTS = 25


def _per_axis(times: FloatArray, coeffs: FloatArray) -> list[PiecewisePolynomial]:
    return [PiecewisePolynomial(times, coeffs[d]) for d in range(coeffs.shape[0])]


def linear(times: FloatArray, values: FloatArray) -> list[PiecewisePolynomial]:
    """Piecewise-linear interpolation."""
    c = np.stack([values[:-1], values[1:] - values[:-1]], axis=1)  # (n, 2, D)
    return _per_axis(times, np.moveaxis(c, 2, 0))


def rest_to_rest(times: FloatArray, values: FloatArray, order: int) -> list[PiecewisePolynomial]:
    """Degree 2r-1 polynomial per segment, at rest (derivatives 1..r-1 zero) at every waypoint."""
    stops = np.ones(times.size, dtype=bool)
    return _per_axis(times, min_derivative_coefficients(np.diff(times), values, order, stops))


def lspb_blend_times(
    durations: FloatArray, distances: FloatArray, accel_limit_mps2: float | None
) -> FloatArray:
    """Blend time of each rest-to-rest segment of linear-with-parabolic-blends interpolation.

    The classic choice is a third of the segment (cruise at 1.5x the mean speed). Where that needs more
    acceleration than ``accel_limit_mps2`` the blends lengthen, down to the triangular profile (blend of half
    the segment, acceleration ``4 D / T^2``), which is the least acceleration any rest-to-rest motion needs.
    """
    tb = durations / 3.0
    if accel_limit_mps2 is None:
        return tb
    a_third = 4.5 * distances / durations**2
    need = a_third > accel_limit_mps2
    a = np.maximum(accel_limit_mps2, 4.0 * distances / durations**2)
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = np.maximum(a**2 * durations**2 - 4.0 * a * distances, 0.0)
        tb_limited = durations / 2.0 - np.sqrt(disc) / (2.0 * a)
    return np.where(need & (distances > 0), tb_limited, tb)


def lspb(
    times: FloatArray, values: FloatArray, accel_limit_mps2: float | None = None
) -> list[PiecewisePolynomial]:
    """Rest-to-rest trapezoidal-velocity segments along the straight line between waypoints.

    Every axis follows the same normalised profile ``sigma(t)`` from 0 to 1 on a segment, so the path is the
    straight line between waypoints. Blend times follow :func:`lspb_blend_times` with the distance in
    ``values`` (all D columns, Euclidean) — pass position columns only for a path-length blend.
    """
    durations = np.diff(times)
    delta = values[1:] - values[:-1]  # (n, D)
    dist = np.linalg.norm(delta, axis=1)
    tb = lspb_blend_times(durations, dist, accel_limit_mps2)
    breaks: list[float] = [float(times[0])]
    pieces: list[FloatArray] = []  # each (D, 3): quadratic coefficients per axis in local s
    for i in range(durations.size):
        T, b = float(durations[i]), float(tb[i])
        p0, dp = values[i], delta[i]
        t0, t1 = float(times[i]), float(times[i + 1])
        knots = [t0, t0 + b, t1 - b, t1] if T - 2.0 * b > 1e-9 * T else [t0, t0 + b, t1]
        # The profile is built on the pieces' actual durations (differences of the rounded break times),
        # not the nominal b and T - 2b: at t = 2e8 s those differ by an ulp of t, and a profile built on
        # the nominal ones breaks velocity continuity by that much (scripts/planner_robustness.py).
        d = np.diff(knots)
        b1, b2 = float(d[0]), float(d[-1])
        cruise = float(d[1]) if d.size == 3 else 0.0
        v_n = 1.0 / (0.5 * b1 + cruise + 0.5 * b2)  # normalised cruise speed: sigma goes 0 -> 1
        s_acc = 0.5 * v_n * b1  # sigma at the end of the blend up
        s_dec = s_acc + v_n * cruise  # sigma at the start of the blend down
        pieces.append(np.stack([p0, 0 * dp, dp * s_acc], axis=1))  # sigma = (v_n / b1) t² / 2
        if d.size == 3:
            pieces.append(np.stack([p0 + dp * s_acc, dp * v_n * cruise, 0 * dp], axis=1))
        pieces.append(np.stack([p0 + dp * s_dec, dp * v_n * b2, -dp * 0.5 * v_n * b2], axis=1))
        breaks.extend(knots[1:])
    coeffs = np.stack(pieces, axis=1)  # (D, pieces, 3)
    return [PiecewisePolynomial(np.array(breaks), coeffs[d]) for d in range(coeffs.shape[0])]


def global_polynomial(times: FloatArray, values: FloatArray) -> list[PiecewisePolynomial]:
    """One polynomial of degree n through all n+1 waypoints, cut into per-segment pieces.

    Interpolated in the Chebyshev basis on the mapped interval (well conditioned), then converted exactly to
    each segment's local monomial form.
    """
    n_pts = times.size
    if n_pts > GLOBAL_POLY_MAX_WAYPOINTS:
        raise PlanningError(
            f"global_poly fits one polynomial of degree {n_pts - 1} through {n_pts} waypoints; above "
            f"{GLOBAL_POLY_MAX_WAYPOINTS} waypoints it is dominated by rounding. It exists to show "
            "Runge's phenomenon: use min_snap for real missions"
        )
    domain = [float(times[0]), float(times[-1])]
    out = []
    for d in range(values.shape[1]):
        x = 2.0 * (times - times[0]) / (times[-1] - times[0]) - 1.0
        vander = np.polynomial.chebyshev.chebvander(x, n_pts - 1)
        try:
            cheb_c = np.linalg.solve(vander, values[:, d])
        except np.linalg.LinAlgError:  # nodes a rounding apart on the mapped interval
            raise PlanningError(_INACCURATE.format(err="an exactly singular system")) from None
        poly = Chebyshev(cheb_c, domain=domain)
        pieces = []
        for i in range(n_pts - 1):
            local = poly.convert(
                kind=Polynomial, domain=[float(times[i]), float(times[i + 1])], window=[0.0, 1.0]
            )
            c = np.zeros(n_pts)
            c[: local.coef.size] = local.coef
            pieces.append(c)
        coeffs = np.array(pieces)
        _check_global_fit(coeffs, values[:, d])
        out.append(PiecewisePolynomial(times, coeffs))
    return out


_INACCURATE = (
    "global_poly cannot be computed accurately for these waypoint times ({err}): they are too unevenly "
    "spaced for one polynomial in double precision; use min_snap"
)
GLOBAL_POLY_REL_TOL = 1e-9  # of the larger of the waypoint values and the piece coefficients


def _check_global_fit(coeffs: FloatArray, values: FloatArray) -> None:
    """Refuse a global polynomial whose pieces miss their waypoints: one polynomial through times as uneven
    as 1e-3 s next to 1e4 s has nodes a hair apart on its interval, and double precision then gives a
    polynomial that is neither through the waypoints nor continuous (scripts/planner_robustness.py)."""
    start = coeffs[:, 0]
    end = coeffs.sum(axis=1)
    # Per piece, against that piece's own size (a global scale would hide a miss on a small piece).
    scale = 1.0 + np.maximum(
        np.max(np.abs(coeffs), axis=1), np.maximum(np.abs(values[:-1]), np.abs(values[1:]))
    )
    miss = np.maximum(np.abs(start - values[:-1]), np.abs(end - values[1:])) / scale
    err = float(np.max(miss * scale)) if np.all(np.isfinite(miss)) else math.inf
    if not np.all(miss <= GLOBAL_POLY_REL_TOL):
        raise PlanningError(_INACCURATE.format(err=f"a miss of {err:.3g} at a waypoint"))
