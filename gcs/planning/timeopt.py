"""Time allocation by optimisation: minimise the derivative cost + ρ·(total time) over segment durations.

With the knot derivatives x*(T) optimal for durations T, the cost is J(T) = Σ_i x*ᵀ G_i(T_i) x* and, since
the constraints (waypoints, rest) do not depend on T, the envelope theorem gives its gradient from one solve:
∂J/∂T_i = Σ_ab (1 − 2r + k_a + k_b) / T_i · G_i[a, b] x*_a x*_b. L-BFGS-B works on log T (positive times,
relative steps) with the floor ``min_segment_time``.

ρ is made dimensionless against the trapezoidal allocation T⁰: ρ_eff = ρ (2r − 1) J(T⁰) / ΣT⁰, so that
ρ = 1 keeps the trapezoidal total time when only a uniform stretch is allowed (J scales as k^(1-2r)), and the
optimiser redistributes time between segments; larger ρ asks for a faster trajectory.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from gcs.planning.hermite import hermite_gram, piece_hessians
from gcs.planning.methods import OPTIMAL_ORDER
from gcs.planning.minderiv import min_derivative_coefficients
from gcs.planning.polynomial import FloatArray, falling_factorials
from gcs.planning.waypoints import Waypoints

MAX_STRETCH = 1e4  # no optimised segment is longer than this times the longest trapezoid segment


def cost_and_gradient(
    durations: FloatArray, wp: Waypoints, order: int, values: FloatArray | None = None
) -> tuple[float, FloatArray]:
    """Total ∫(p^(r))² dt over the columns of ``values`` (default: x, y, z) and its gradient in the times."""
    cols = wp.pos if values is None else values
    coeffs = min_derivative_coefficients(durations, cols, order, wp.stops)  # (D, n, 2r)
    r = order
    kk = np.arange(r)
    # Physical knot derivatives at both ends of each segment, from the coefficients.
    start = np.stack([coeffs[:, :, k] * falling_factorials(2 * r - 1, k)[0] for k in range(r)], axis=2)
    end = np.stack(
        [(coeffs[:, :, k:] * falling_factorials(2 * r - 1, k)).sum(axis=2) for k in range(r)], axis=2
    )
    scale = durations[None, :, None] ** -kk[None, None, :]
    x = np.concatenate([start * scale, end * scale], axis=2)  # (D, n, 2r) physical Hermite data
    h = hermite_gram(r, r)
    g = piece_hessians(durations, h, 1 - 2 * r)  # (n, 2r, 2r)
    k2 = np.tile(kk, 2)
    power = (1 - 2 * r + k2[:, None] + k2[None, :]).astype(float)
    quad = np.einsum("dna,nab,dnb->n", x, g, x)
    dquad = np.einsum("dna,nab,dnb->n", x, g * power[None] / durations[:, None, None], x)
    return float(quad.sum()), dquad


def _total(
    durations: FloatArray, wp: Waypoints, order: int, yaw_order: int | None
) -> tuple[float, FloatArray]:
    """Position cost plus the yaw's own (rad treated like m): turning needs time as much as moving."""
    j, dj = cost_and_gradient(durations, wp, order)
    if yaw_order is not None:
        jy, djy = cost_and_gradient(durations, wp, yaw_order, wp.yaw[:, None])
        j, dj = j + jy, dj + djy
    return j, dj


def optimize_durations(
    wp: Waypoints, method: str, time_weight: float, min_segment_time_s: float, yaw_method: str | None = None
) -> FloatArray:
    """Segment durations minimising J(T) + ρ_eff ΣT (J: position and yaw costs), from the current times."""
    order = OPTIMAL_ORDER.get(method, 4)
    yaw_order = OPTIMAL_ORDER.get(yaw_method) if yaw_method is not None else None
    t0 = np.diff(wp.times)
    j0, _ = _total(t0, wp, order, yaw_order)
    rho = time_weight * (2 * order - 1) * j0 / t0.sum()
    scale = j0 if j0 > 0 else 1.0

    def objective(u: FloatArray) -> tuple[float, FloatArray]:
        t = np.exp(u)
        j, dj = _total(t, wp, order, yaw_order)
        return (j + rho * t.sum()) / scale, (dj + rho) * t / scale

    lo = np.log(min_segment_time_s)
    # An upper bound too: unbounded, the line search can try log-times whose exp overflows (a segment of
    # inf s, then a refusal of a plannable mission). No optimum is 1e4 times slower than the trapezoid.
    hi = np.log(max(float(t0.max()), min_segment_time_s) * MAX_STRETCH)
    res = minimize(objective, np.log(np.maximum(t0, min_segment_time_s)), jac=True, method="L-BFGS-B",
                   bounds=[(lo, hi)] * t0.size, options={"maxiter": 200})  # fmt: skip
    return np.exp(res.x)
