"""Independent reference solvers for the minimum-derivative problem, used only by tests.

``square_system_coefficients`` builds the paper's square system (eqs. 44–47) directly in coefficient space —
positions at both ends of every segment, rest at the ends (eq. 45), continuity of derivatives 1..2r-2 at
interior knots (the optimum's C^(2r-2)), or rest on both sides of a stop — and solves it either in
``mpmath`` at 50 digits or with scipy's sparse LU. It shares no code with ``gcs.planning.minderiv``.
"""

from __future__ import annotations

from math import factorial

import mpmath
import numpy as np
import scipy.sparse
import scipy.sparse.linalg


def _dcoef(j: int, k: int) -> int:
    return factorial(j) // factorial(j - k) if j >= k else 0


def _rows(durations: list, values: list, r: int, stops: list[bool]) -> tuple[list, list]:
    """Rows (dict col -> value) and right-hand sides of the square system, in exact-friendly numbers."""
    n = len(durations)
    m = 2 * r
    rows: list[dict[int, object]] = []
    rhs: list[object] = []
    for i in range(n):
        rows.append({i * m: 1})
        rhs.append(values[i])
        rows.append({i * m + j: 1 for j in range(m)})
        rhs.append(values[i + 1])
    for k in range(1, r):
        rows.append({k: _dcoef(k, k)})
        rhs.append(0)
        last = (n - 1) * m
        rows.append({last + j: _dcoef(j, k) for j in range(k, m)})
        rhs.append(0)
    for i in range(1, n):
        left, right = (i - 1) * m, i * m
        ta, tb = durations[i - 1], durations[i]
        if stops[i]:
            for k in range(1, r):
                rows.append({left + j: _dcoef(j, k) for j in range(k, m)})
                rhs.append(0)
                rows.append({right + k: _dcoef(k, k)})
                rhs.append(0)
        else:
            for k in range(1, 2 * r - 1):
                row = {left + j: _dcoef(j, k) / ta**k for j in range(k, m)}
                row[right + k] = -_dcoef(k, k) / tb**k
                rows.append(row)
                rhs.append(0)
    return rows, rhs


def square_system_coefficients_mp(
    durations: np.ndarray, values: np.ndarray, r: int, stops: np.ndarray | None = None, dps: int = 50
) -> np.ndarray:
    """(n, 2r) coefficients of one axis, solved in ``dps``-digit arithmetic."""
    n = durations.size
    stops_l = [False] * (n + 1) if stops is None else [bool(s) for s in stops]
    with mpmath.workdps(dps):
        d = [mpmath.mpf(float(x)) for x in durations]
        v = [mpmath.mpf(float(x)) for x in values]
        rows, rhs = _rows(d, v, r, stops_l)
        size = n * 2 * r
        assert len(rows) == size
        a = mpmath.zeros(size, size)
        for i, row in enumerate(rows):
            for c, val in row.items():
                a[i, c] = val
        b = mpmath.matrix([mpmath.mpf(x) for x in rhs])
        x = mpmath.lu_solve(a, b)
        return np.array([float(x[i]) for i in range(size)]).reshape(n, 2 * r)


def square_system_coefficients_sparse(
    durations: np.ndarray, values: np.ndarray, r: int, stops: np.ndarray | None = None
) -> np.ndarray:
    """(n, 2r) coefficients of one axis via scipy's sparse LU in double precision."""
    n = durations.size
    stops_l = [False] * (n + 1) if stops is None else [bool(s) for s in stops]
    rows, rhs = _rows([float(x) for x in durations], [float(x) for x in values], r, stops_l)
    ri, ci, vals = [], [], []
    for i, row in enumerate(rows):
        for c, val in row.items():
            ri.append(i)
            ci.append(c)
            vals.append(float(val))  # type: ignore[arg-type]
    size = n * 2 * r
    a = scipy.sparse.csc_matrix((vals, (ri, ci)), shape=(size, size))
    x = scipy.sparse.linalg.spsolve(a, np.array(rhs, dtype=float))
    return np.asarray(x).reshape(n, 2 * r)
