"""Exact minimum-derivative splines (minimum acceleration, jerk, snap) in time linear in the segments.

Problem (paper, section 4.2, eq. 49): for each axis, minimise ``∫ (p^(r))^2 dt`` over piecewise
polynomials through every waypoint at its time, at rest at both ends (eq. 45: derivatives 1..r-1 zero), with
derivatives 1..r-1 also zero at ``stop`` waypoints.

Method. The optimum is a spline of degree 2r-1 (Euler–Lagrange: ``p^(2r) = 0`` on each segment). A
segment of degree 2r-1 is fixed by its position and derivatives 1..r-1 at both ends (Hermite data), so
the unknowns are the derivatives 1..r-1 at the interior knots. With ``e_i`` the Hermite data of segment
``i`` in its normalised time ``s``, its cost is ``T_i^(1-2r) e_i^T H e_i`` with one constant matrix ``H``
(exact rationals). Summing over segments gives a symmetric positive-definite block-tridiagonal system in
the knot derivatives — the cubic spline's tridiagonal slope system, generalised. It is assembled
vectorised straight into LAPACK band storage, symmetrically (Jacobi) scaled so segment times from
milliseconds to minutes mix safely, and solved by a banded Cholesky factorisation: O(n r^3) work and O(n
r^2) memory, one factorisation for all axes that share times.

The stationarity conditions of this system are continuity of derivatives r..2r-2 at interior knots, so the
result is C^(2r-2) — a superset of the paper's eq. 46 constraints, hence also the optimum of the paper's
formulation. ``tests/unit/test_minderiv.py`` checks it against an independent solve of the paper's square
coefficient system in 50-digit arithmetic and against OSQP.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from gcs.errors import PlanningError
from gcs.planning.hermite import coefficients_from_hermite, hermite_gram, hermite_inverse, piece_hessians
from gcs.planning.polynomial import FloatArray

ORDER_NAMES = {2: "acceleration", 3: "jerk", 4: "snap"}


def hermite_constants(r: int) -> tuple[FloatArray, FloatArray]:
    """(A_inv, H) for order ``r``: coefficients from Hermite data, and the r-th derivative cost matrix."""
    return hermite_inverse(r), hermite_gram(r, r)


def min_derivative_coefficients(
    durations: FloatArray,
    values: FloatArray,
    order: int,
    stops: NDArray[np.bool_] | None = None,
) -> FloatArray:
    """Coefficients of the exact minimum-``order`` spline through ``values``.

    durations : (n,) s, segment times, all > 0.
    values : (n+1, D) waypoint values of D axes that share the times (m or rad).
    order : r — 2 minimum acceleration (cubic), 3 jerk (quintic), 4 snap (septic).
    stops : (n+1,) bool, knots where derivatives 1..r-1 are zero; the two ends always are.

    Returns (D, n, 2r) monomial coefficients per axis and segment in normalised time.
    """
    if order < 1:
        raise ValueError("order must be >= 1")
    durations = np.asarray(durations, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.ndim == 1:
        values = values[:, None]
    n = durations.size
    if values.shape[0] != n + 1:
        raise ValueError(f"{values.shape[0]} values for {n} segments")
    if n < 1 or not np.all(np.isfinite(durations)) or np.any(durations <= 0):
        raise PlanningError("every segment needs a positive, finite duration")
    r = order
    a_inv, h = hermite_constants(r)
    dims = values.shape[1]

    fixed = np.zeros((n + 1, r), dtype=bool)
    fixed[:, 0] = True
    fixed[0, :] = fixed[-1, :] = True
    if stops is not None:
        fixed[np.asarray(stops, dtype=bool), :] = True
    # Solved relative to the first waypoint (the optimum is translation invariant): 50 km from the frame's
    # origin, absolute positions would put rounding of 1e-11 m into every derivative the solve produces.
    origin = values[0].copy()
    knot = np.zeros((n + 1, r, dims))
    knot[:, 0, :] = values - origin

    if r > 1 and not fixed.all():
        knot = _solve_free_derivatives(durations, knot, fixed, h)

    # Hermite data in normalised time: T^k * p^(k) at both ends of every segment.
    tk = durations[:, None] ** np.arange(r)[None, :]  # (n, r)
    e = np.concatenate([knot[:-1] * tk[:, :, None], knot[1:] * tk[:, :, None]], axis=1)  # (n, 2r, D)
    e[:, 0, :] = values[:-1]  # q(0) is the waypoint itself: exactly, not origin + (p - origin)
    e[:, r, :] = values[1:]
    return np.ascontiguousarray(coefficients_from_hermite(a_inv, e))


def _segment_hessians(durations: NDArray[np.floating], h: FloatArray, dtype: type) -> NDArray[np.floating]:
    """(n, 2r, 2r) Hessians of each segment's cost in physical knot variables, in ``dtype``."""
    r = h.shape[0] // 2
    return piece_hessians(durations, h, 1 - 2 * r, dtype)


def _cost_gradient(g: NDArray[np.floating], x: NDArray[np.floating]) -> NDArray[np.floating]:
    """K @ x for the block-tridiagonal K made of the segment Hessians ``g``; x is (n+1, r, D)."""
    r = x.shape[1]
    y = np.matmul(g, np.concatenate([x[:-1], x[1:]], axis=1))
    out = np.zeros_like(x)
    out[:-1] += y[:, :r]
    out[1:] += y[:, r:]
    return out


def _solve_free_derivatives(
    durations: FloatArray, knot: FloatArray, fixed: NDArray[np.bool_], h: FloatArray
) -> FloatArray:
    """Fill the free knot derivatives of ``knot`` (n+1, r, D) by the banded SPD solve (see module doc).

    One step of iterative refinement follows, with the residual (the cost gradient at the free variables)
    computed in extended precision: where short and long segments alternate (0.05 s next to 60 s) the scaled
    system still has a condition number near 1e7, and the refinement takes the error from ~1e-9 to ~1e-12
    of the trajectory's size (tests/unit/test_minderiv.py, against 50-digit arithmetic).
    """
    n = durations.size
    r = knot.shape[1]
    m = 2 * r
    size = (n + 1) * r
    g = _segment_hessians(durations, h, np.float64)
    free = ~fixed.reshape(-1)
    fixed3 = fixed[:, :, None]

    # Lower band storage: ab[u, c] = K[c + u, c]; segment i occupies rows/cols i*r .. i*r + 2r - 1.
    ab = np.zeros((m, size))
    for a in range(m):
        for b in range(a + 1):
            ab[a - b, b : b + r * n : r] += g[:, a, b]
    cols = np.arange(size)
    for u in range(m):
        rows = cols + u
        valid = rows < size
        keep = np.zeros(size, dtype=bool)
        keep[valid] = free[cols[valid]] & free[rows[valid]]
        ab[u, ~keep] = 0.0
    ab[0, ~free] = 1.0
    diag = ab[0]
    if not np.all(np.isfinite(ab)) or np.any(diag <= 0):
        raise PlanningError("segment times out of range for an accurate solve")
    # Symmetric Jacobi scaling: variables of every derivative order and segment length become O(1).
    s = 1.0 / np.sqrt(diag)
    for u in range(m):
        ab[u, : size - u] *= s[: size - u] * s[u:]
    try:
        chol = scipy.linalg.cholesky_banded(ab, lower=True, check_finite=False)
    except np.linalg.LinAlgError as exc:
        raise PlanningError(f"minimum-derivative system is singular: {exc}") from None

    def correction(x: NDArray[np.floating], dtype: type) -> FloatArray:
        """Newton step for the free variables from the cost gradient at ``x`` (fixed values in place)."""
        grad = _cost_gradient(g if dtype is np.float64 else _segment_hessians(durations, h, dtype), x)
        rhs = -np.where(fixed3, 0.0, grad).reshape(size, -1).astype(np.float64)
        z = scipy.linalg.cho_solve_banded((chol, True), rhs * s[:, None], check_finite=False)
        return np.asarray(z * s[:, None]).reshape(n + 1, r, -1)

    x0 = np.where(fixed3, knot, 0.0)
    x1 = x0 + correction(x0, np.float64)
    x_ext = x1.astype(np.longdouble)
    x2 = (x_ext + correction(x_ext, np.longdouble)).astype(np.float64)
    return np.where(fixed3, knot, x2)
