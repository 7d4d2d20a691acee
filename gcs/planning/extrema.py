"""Largest values of many polynomials on [0, 1] at once, for continuous-time checks.

Each polynomial is sampled on a grid, and the best sample is refined by Newton's method on ``p' = 0``
(kept inside the interval). With polynomials of degree ≤ 15 and 64 samples, local maxima are separated by many
samples, so the refined value is the true maximum to rounding; the grid value is kept when it is larger (an
end point, or a Newton step that wandered), so the result is never below the sampled maximum.
"""

from __future__ import annotations

import numpy as np

from gcs.planning.polynomial import FloatArray

GRID = 64
NEWTON_STEPS = 8


def polyval_rows(coeffs: FloatArray, s: FloatArray) -> FloatArray:
    """Evaluate row ``i`` of ``coeffs`` (N, m+1), ascending powers, at ``s[i]`` (N,) or ``s[i, :]`` (N, K)."""
    out = np.zeros(np.broadcast_shapes(s.shape, coeffs.shape[:1] + (1,) * (s.ndim - 1)))
    for j in range(coeffs.shape[1] - 1, -1, -1):
        cj = coeffs[:, j].reshape((-1,) + (1,) * (s.ndim - 1))
        out = out * s + cj
    return out


def derivative_rows(coeffs: FloatArray) -> FloatArray:
    """Coefficients of the derivative in ``s`` of each row (N, m+1) → (N, m)."""
    j = np.arange(1, coeffs.shape[1])
    return coeffs[:, 1:] * j[None, :]


def refine_max(coeffs: FloatArray, s_start: FloatArray) -> FloatArray:
    """Newton on ``p' = 0`` from ``s_start`` (N,) for each row, kept within one grid step and [0, 1]."""
    if coeffs.shape[1] < 3:
        return s_start.copy()
    d1 = derivative_rows(coeffs)
    d2 = derivative_rows(d1)
    h = 1.0 / GRID
    lo, hi = np.clip(s_start - h, 0.0, 1.0), np.clip(s_start + h, 0.0, 1.0)
    x = s_start.copy()
    for _ in range(NEWTON_STEPS):
        g, c = polyval_rows(d1, x), polyval_rows(d2, x)
        step = np.where(c < 0, g / np.where(c < 0, c, -1.0), 0.0)
        x = np.clip(x - step, lo, hi)
    return x


def unit_grid() -> FloatArray:
    return np.linspace(0.0, 1.0, GRID + 1)


def max_on_unit_interval(coeffs: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(max value, where) of each polynomial row of ``coeffs`` (N, m+1) over s in [0, 1]."""
    n = coeffs.shape[0]
    if n == 0:
        return np.zeros(0), np.zeros(0)
    grid = unit_grid()
    values = polyval_rows(coeffs, np.broadcast_to(grid, (n, grid.size)))
    best = np.argmax(values, axis=1)
    s = grid[best]
    vmax = values[np.arange(n), best]
    x = refine_max(coeffs, s)
    refined = polyval_rows(coeffs, x)
    better = refined > vmax
    return np.where(better, refined, vmax), np.where(better, x, s)


def product_rows(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise polynomial products: (N, p+1) × (N, q+1) → (N, p+q+1)."""
    out = np.zeros((a.shape[0], a.shape[1] + b.shape[1] - 1))
    for i in range(a.shape[1]):
        out[:, i : i + b.shape[1]] += a[:, i : i + 1] * b
    return out
