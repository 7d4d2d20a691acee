"""Largest values of many polynomials on [0, 1] at once, for continuous-time checks.

The maximum of a polynomial on [0, 1] is at an end or at a real root of its derivative. Candidates:

- the real roots of ``p'`` in [0, 1], from the eigenvalues of its companion matrix (all rows at once,
  grouped by effective degree), each polished by Newton's method on ``p'``;
- a grid of 64 samples, and every local maximum of the samples refined by Newton on ``p' = 0`` within one
  grid step (insurance where eigenvalues are inaccurate: clustered roots, high degree).

The value kept is the largest polynomial value at any candidate, so the result is never above the true
maximum and never below the sampled one. Sampling alone is not enough (scripts/planner_robustness.py found
both): a narrow hump can fall entirely between two samples (a trajectory leaving a waypoint fast, turning
back within 1/64 of its piece), and two humps of nearly equal height can swap order between the grid and
the truth, so refining only the best sample misses the maximum by more than the corridor tolerance.
"""

from __future__ import annotations

from functools import cache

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
    """Newton on ``p' = 0`` from ``s_start`` (N,) or (N, K) for each row, kept within one grid step and
    [0, 1]."""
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


def _newton_roots(d1: FloatArray, d2: FloatArray, x: FloatArray, steps: int = 4) -> FloatArray:
    """Newton on ``d1 = 0`` from ``x`` (N, K), row-wise coefficients ``d1``, ``d2 = d1'``; kept in [0, 1]."""
    for _ in range(steps):
        g, c = polyval_rows(d1, x), polyval_rows(d2, x)
        ok = np.abs(c) > 0
        x = np.clip(x - np.where(ok, g / np.where(ok, c, 1.0), 0.0), 0.0, 1.0)
    return x


def critical_points(coeffs: FloatArray) -> FloatArray:
    """(N, m-1) real roots in [0, 1] of each row's derivative (rows (N, m+1)); unused slots hold 0.

    Companion-matrix eigenvalues, grouped by each row's effective degree (coefficients below 1e-13 of the
    row's largest are dropped from the top), real parts of the nearly real ones clipped into the interval
    and polished by Newton. Rows that are not finite get no roots.
    """
    n = coeffs.shape[0]
    d1 = derivative_rows(coeffs)  # (N, m)
    k = d1.shape[1] - 1  # degree of p'
    out = np.zeros((n, max(k, 0)))
    if k < 1:
        return out
    finite = np.all(np.isfinite(d1), axis=1)
    scale = np.max(np.abs(d1), axis=1)
    big = np.abs(d1) > 1e-13 * scale[:, None]
    eff = np.where(finite & (scale > 0), k - np.argmax(big[:, ::-1], axis=1), 0)
    for deg in np.unique(eff):
        deg = int(deg)
        if deg < 1:
            continue
        rows = np.flatnonzero(eff == deg)
        monic = d1[rows, :deg] / d1[rows, deg : deg + 1]
        comp = np.zeros((rows.size, deg, deg))
        comp[:, np.arange(1, deg), np.arange(deg - 1)] = 1.0
        comp[:, :, -1] = -monic
        ev = np.linalg.eigvals(comp)
        near_real = (np.abs(ev.imag) <= 1e-3 * (1.0 + np.abs(ev.real))) & (ev.real > -0.05) & (ev.real < 1.05)
        out[rows, :deg] = np.where(near_real, np.clip(ev.real, 0.0, 1.0), 0.0)
    return _newton_roots(d1, derivative_rows(d1), out)


def unit_grid() -> FloatArray:
    return np.linspace(0.0, 1.0, GRID + 1)


def max_humps(coeffs: FloatArray) -> int:
    """How many local maxima on [0, 1] (ends included) a row of ``coeffs`` (N, m+1) can have: ⌊m/2⌋ + 1."""
    return (coeffs.shape[1] - 1) // 2 + 1


def grid_local_maxima(values: FloatArray, count: int) -> np.ndarray:
    """(N, count) grid indices of each row's ``count`` largest local maxima of ``values`` (N, G), best first.

    The ends count as local maxima when they are not below their neighbour. Rows with fewer local maxima
    repeat their best one.
    """
    n = values.shape[0]
    pad = np.full((n, 1), -np.inf)
    left = np.concatenate([pad, values[:, :-1]], axis=1)
    right = np.concatenate([values[:, 1:], pad], axis=1)
    is_max = (values >= left) & (values >= right)
    score = np.where(is_max, values, -np.inf)
    order = np.argsort(-score, axis=1, kind="stable")[:, :count]
    valid = np.take_along_axis(is_max, order, axis=1)
    return np.where(valid, order, order[:, :1])


def sampling_slack(coeffs: FloatArray) -> FloatArray:
    """(N,) how far each row can rise above the larger of two neighbouring grid samples between them.

    Linear interpolation between samples h apart is within h²/8 · max|p''| of p, and |p''| ≤ Σ j(j−1)|c_j|
    on [0, 1]: a certificate that the sampled maximum is the maximum to within this slack.
    """
    j = np.arange(coeffs.shape[1], dtype=float)
    return np.asarray(np.abs(coeffs) @ (j * (j - 1.0))) / (8.0 * GRID**2)


def max_on_unit_interval(
    coeffs: FloatArray, *, only_above: FloatArray | float | None = None, overall: bool = False
) -> tuple[FloatArray, FloatArray]:
    """(max value, where) of each polynomial row of ``coeffs`` (N, m+1) over s in [0, 1].

    Exact by default. The root stage (the costly part) is skipped for rows whose sampling certificate
    (:func:`sampling_slack`) shows they cannot exceed their refined sample, and — when the caller needs less
    than every row's maximum — for rows that cannot exceed ``only_above`` (a value or one per row: rows
    certified below it keep a lower bound) or, with ``overall``, the largest value found on any row (then
    only the largest of the returned values is guaranteed exact).
    """
    n = coeffs.shape[0]
    if n == 0:
        return np.zeros(0), np.zeros(0)
    if overall:
        # Rows whose Bernstein bound stays below a value some row attains at an end cannot hold the largest:
        # they keep their larger end value (a lower bound, as ``overall`` allows) and skip the search.
        rows = rows_that_may_hold_the_max(coeffs)
        if rows.size < n:
            vmax = np.maximum(coeffs[:, 0], np.sum(coeffs, axis=1))
            s = np.where(vmax == coeffs[:, 0], 0.0, 1.0)
            vmax[rows], s[rows] = max_on_unit_interval(coeffs[rows], only_above=only_above, overall=True)
            return vmax, s
    grid = unit_grid()
    values = polyval_rows(coeffs, np.broadcast_to(grid, (n, grid.size)))
    best = np.argmax(values, axis=1)
    s = grid[best]
    vmax = values[np.arange(n), best]
    x = refine_max(coeffs, grid[grid_local_maxima(values, max_humps(coeffs))])  # (N, humps), best first
    refined = polyval_rows(coeffs, x)
    first = np.argmax(refined, axis=1)  # the first of equals, as refining the humps one by one would keep
    top, at = refined[np.arange(n), first], x[np.arange(n), first]
    better = top > vmax
    vmax, s = np.where(better, top, vmax), np.where(better, at, s)
    upper = values[np.arange(n), best] + sampling_slack(coeffs)
    need = upper > vmax
    if only_above is not None:
        need &= upper > only_above
    if overall:
        need &= upper > np.max(vmax)
    rows = np.flatnonzero(need)
    if rows.size:
        sub = coeffs[rows]
        cand = critical_points(sub)  # (R, K)
        cand_v = polyval_rows(sub, cand)
        k = np.argmax(cand_v, axis=1)
        v_c, s_c = cand_v[np.arange(rows.size), k], cand[np.arange(rows.size), k]
        better = v_c > vmax[rows]
        vmax[rows], s[rows] = np.where(better, v_c, vmax[rows]), np.where(better, s_c, s[rows])
    return vmax, s


def max_of_groups(groups: list[FloatArray]) -> list[tuple[float, int, float]]:
    """The largest value over all rows of each group of polynomial rows (each (N_g, m_g+1), ascending
    powers, on [0, 1]), exactly: (value, row, s) per group, in one search for all groups.

    Per group, rows whose Bernstein bound (:func:`bernstein_upper`) stays below the best end value any of
    its rows attains cannot hold the maximum; the others, of every group at once (padded to one degree),
    go through :func:`max_on_unit_interval`.
    """
    width = max(g.shape[1] for g in groups)
    kept: list[FloatArray] = []
    origin: list[tuple[int, np.ndarray]] = []
    for gi, g in enumerate(groups):
        if g.shape[0] == 0:
            continue
        rows = rows_that_may_hold_the_max(g)
        kept.append(np.pad(g[rows], ((0, 0), (0, width - g.shape[1]))))
        origin.append((gi, rows))
    out: list[tuple[float, int, float]] = [(-np.inf, 0, 0.0)] * len(groups)
    if not kept:
        return out
    values, at = max_on_unit_interval(np.concatenate(kept))
    start = 0
    for gi, rows in origin:
        v, s_at = values[start : start + rows.size], at[start : start + rows.size]
        i = int(np.argmax(v))
        out[gi] = (float(v[i]), int(rows[i]), float(s_at[i]))
        start += rows.size
    return out


MAX_BERNSTEIN_DEGREE = 24  # beyond this the change of basis loses too much to be a bound


def rows_that_may_hold_the_max(coeffs: FloatArray) -> np.ndarray:
    """Indices of the rows (polynomials on [0, 1]) whose Bernstein bound reaches the largest value any row
    attains at an end: only those can hold the largest value of all (every row beyond the degree the
    bound is trusted at, or when there is one row)."""
    n = coeffs.shape[0]
    if n <= 1 or coeffs.shape[1] - 1 > MAX_BERNSTEIN_DEGREE:
        return np.arange(n)
    best_end = float(np.max(np.maximum(coeffs[:, 0], np.sum(coeffs, axis=1))))
    return np.flatnonzero(bernstein_upper(coeffs) >= best_end - 1e-12 * abs(best_end))


def bernstein_upper(coeffs: FloatArray) -> FloatArray:
    """(N,) an upper bound of each row's polynomial (ascending powers) on [0, 1]: its largest Bernstein
    coefficient, b_k = Σ_{i≤k} C(k, i)/C(n, i)·a_i, widened by the rounding of the sum."""
    n = coeffs.shape[1] - 1
    basis = _bernstein_basis(n)
    b = coeffs @ basis
    rounding = 4.0 * (n + 1) * np.finfo(float).eps * (np.abs(coeffs) @ np.abs(basis))
    return np.asarray(np.max(b + rounding, axis=1))


@cache
def _bernstein_basis(n: int) -> FloatArray:
    """(n+1, n+1) the monomial-to-Bernstein matrix: row i, column k holds C(k, i)/C(n, i) for i ≤ k."""
    from math import comb

    m = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        for k in range(i, n + 1):
            m[i, k] = comb(k, i) / comb(n, i)
    return m


def product_rows(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise polynomial products: (N, p+1) × (N, q+1) → (N, p+q+1)."""
    out = np.zeros((a.shape[0], a.shape[1] + b.shape[1] - 1))
    for i in range(a.shape[1]):
        out[:, i : i + b.shape[1]] += a[:, i : i + 1] * b
    return out
