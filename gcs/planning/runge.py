"""Runge's phenomenon with virtual waypoints, and its removal by guiding (paper §4.4, figure 8).

Corridor sampling adds virtual waypoints on the straight segments between the real ones. Interpolate real
and virtual waypoints with one high-order polynomial per axis and it oscillates, worst near the ends and the
more the more samples (Runge: equispaced interpolation of a kinked path). The guided polynomial keeps the
same degree but meets only the real waypoints exactly and is steered toward the straight path ℓ by the guide
``β C_r T̄^(-2r) ∫ ‖p − ℓ‖² dt`` (T̄ the mean segment time), next to the derivative cost ``∫ (p^(r))² dt``:
the oscillation goes.

Solved per axis in the Chebyshev basis on the whole time span (Gram matrices by exact Gauss–Legendre
quadrature, equality constraints through their null space), then cut into monomial pieces per segment.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.polynomial import Chebyshev, Polynomial

from gcs.errors import PlanningError
from gcs.planning.hermite import hermite_gram
from gcs.planning.polynomial import FloatArray, PiecewisePolynomial

MAX_DEGREE = 40


def virtual_times(times: FloatArray, samples: int) -> FloatArray:
    """Real and virtual waypoint times: each segment split into ``samples`` equal parts."""
    parts = [
        times[i] + (times[i + 1] - times[i]) * np.arange(samples) / samples for i in range(times.size - 1)
    ]
    return np.concatenate([*parts, times[-1:]])


def global_through_virtual(
    times: FloatArray,
    values: FloatArray,
    samples: int,
    *,
    order: int = 4,
    guide_weight: float | None = None,
) -> PiecewisePolynomial:
    """One polynomial through ``values`` (n+1,) at ``times``, ``samples - 1`` virtual waypoints per segment.

    guide_weight None: interpolate real and virtual waypoints exactly (degree = their count - 1).
    A number β: the same degree; real waypoints exact, virtual ones replaced by the guide toward ℓ.
    """
    t_all = virtual_times(times, samples)
    degree = t_all.size - 1
    if degree > MAX_DEGREE:
        raise PlanningError(f"degree {degree} is beyond {MAX_DEGREE}; use fewer samples or waypoints")
    domain = [float(times[0]), float(times[-1])]
    basis = [Chebyshev.basis(j, domain=domain) for j in range(degree + 1)]
    line = np.interp(t_all, times, values)
    if guide_weight is None:
        vander = np.array([[b(t) for b in basis] for t in t_all])
        coef = np.linalg.solve(vander, line)
    else:
        nodes, weights = np.polynomial.legendre.leggauss(degree + 2)
        quad = np.zeros((degree + 1, degree + 1))
        lin = np.zeros(degree + 1)
        mean_t = float(np.mean(np.diff(times)))
        w = guide_weight * float(hermite_gram(order, order)[order, order]) * mean_t ** (-2 * order)
        for i in range(times.size - 1):
            half = 0.5 * (times[i + 1] - times[i])
            t = times[i] + half * (nodes + 1.0)
            wq = half * weights
            d_vals = np.array([b.deriv(order)(t) for b in basis])
            vals = np.array([b(t) for b in basis])
            ell = np.interp(t, times, values)
            quad += (d_vals * wq) @ d_vals.T + w * (vals * wq) @ vals.T
            lin += w * (vals * wq) @ ell
        a_eq = np.array([[b(t) for b in basis] for t in times])
        a_p = np.linalg.lstsq(a_eq, values, rcond=None)[0]
        null = scipy.linalg.null_space(a_eq)
        z = np.linalg.solve(null.T @ quad @ null, null.T @ (lin - quad @ a_p))
        coef = a_p + null @ z
    poly = Chebyshev(coef, domain=domain)
    pieces = []
    for i in range(times.size - 1):
        local = poly.convert(
            kind=Polynomial, domain=[float(times[i]), float(times[i + 1])], window=[0.0, 1.0]
        )
        c = np.zeros(degree + 1)
        c[: local.coef.size] = local.coef
        pieces.append(c)
    return PiecewisePolynomial(times, np.array(pieces))


def swing_from_line(pp: PiecewisePolynomial, times: FloatArray, values: FloatArray, n: int = 8001) -> float:
    """Largest |p(t) − ℓ(t)|, ℓ the straight-line (linear in time) interpolation of the waypoints."""
    t = np.linspace(times[0], times[-1], n)
    return float(np.max(np.abs(pp(t) - np.interp(t, times, values))))
