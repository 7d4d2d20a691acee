"""Hermite data of polynomial pieces: exact constant matrices shared by the solvers.

A piece of degree 2h-1 on normalised time ``s ∈ [0, 1]`` is fixed by its Hermite data
``e = [q(0), q'(0), …, q^(h-1)(0), q(1), …, q^(h-1)(1)]`` (2h values). Everything the solvers need is a
constant matrix in ``e``, computed once in exact rational arithmetic and rounded once:

- ``c = A_inv @ e`` gives the monomial coefficients;
- ``∫_0^1 (q^(k))^2 ds = e^T G_k e`` (``hermite_gram(h, k)``);
- ``∫_0^1 q(s) (l0 + l1 s) ds = e^T M [l0, l1]`` (``hermite_moments(h)``).
"""

from __future__ import annotations

from fractions import Fraction
from functools import cache
from math import factorial

import numpy as np

from gcs.planning.polynomial import FloatArray

Matrix = list[list[Fraction]]


def _hermite_matrix(h: int) -> Matrix:
    """Rows map monomial coefficients of degree 2h-1 to q^(k)(0), k<h, then q^(k)(1), k<h."""
    n = 2 * h
    a = [[Fraction(0)] * n for _ in range(n)]
    for k in range(h):
        a[k][k] = Fraction(factorial(k))
        for j in range(k, n):
            a[h + k][j] = Fraction(factorial(j), factorial(j - k))
    return a


def _inverse(m: Matrix) -> Matrix:
    """Exact Gauss–Jordan inverse of a small rational matrix."""
    n = len(m)
    aug = [row[:] + [Fraction(int(i == j)) for j in range(n)] for i, row in enumerate(m)]
    for col in range(n):
        pivot = next(r for r in range(col, n) if aug[r][col] != 0)
        aug[col], aug[pivot] = aug[pivot], aug[col]
        p = aug[col][col]
        aug[col] = [v / p for v in aug[col]]
        for r in range(n):
            if r != col and aug[r][col] != 0:
                f = aug[r][col]
                aug[r] = [vr - f * vc for vr, vc in zip(aug[r], aug[col], strict=True)]
    return [row[n:] for row in aug]


def _matmul(a: Matrix, b: Matrix) -> Matrix:
    return [[sum((a[i][k] * b[k][j] for k in range(len(b))), Fraction(0)) for j in range(len(b[0]))]
            for i in range(len(a))]  # fmt: skip


def _transpose(a: Matrix) -> Matrix:
    return [list(col) for col in zip(*a, strict=True)]


def _frozen(m: Matrix) -> FloatArray:
    out = np.array([[float(v) for v in row] for row in m])
    out.setflags(write=False)
    return out


@cache
def _exact_inverse(h: int) -> Matrix:
    return _inverse(_hermite_matrix(h))


def coefficients_from_hermite(a_inv: FloatArray, e: np.ndarray) -> np.ndarray:
    """Monomial coefficients (D, n, 2h) of pieces with Hermite data ``e`` (n, 2h, D), each piece centred
    on its start value: the derivative coefficients come from ``q(1) − q(0)`` and the derivatives alone, so
    their rounding is relative to the piece's own motion, not to where it is. (Uncentred, a 0.1 ms piece
    60 m from the origin carried eps·60 m into every coefficient — an acceleration jump of 2e-4 m/s² at its
    knot; scripts/planner_robustness.py.) ``q(0)`` is the start value itself, exactly.
    """
    h = a_inv.shape[0] // 2
    start = e[:, 0, :].copy()
    centred = e.copy()
    centred[:, 0, :] = 0.0
    centred[:, h, :] -= start
    coeffs = np.einsum("ab,nbd->dna", a_inv, centred)
    coeffs[:, :, 0] = start.T
    return np.asarray(coeffs)


@cache
def hermite_inverse(h: int) -> FloatArray:
    """A_inv : (2h, 2h), monomial coefficients from Hermite data."""
    return _frozen(_exact_inverse(h))


@cache
def hermite_gram(h: int, k: int) -> FloatArray:
    """G_k : (2h, 2h), ``∫_0^1 (q^(k))^2 ds = e^T G_k e`` for degree-(2h-1) pieces."""
    n = 2 * h
    w = [Fraction(factorial(j), factorial(j - k)) if j >= k else Fraction(0) for j in range(n)]
    q = [[w[j] * w[c] / (j + c - 2 * k + 1) if j >= k and c >= k else Fraction(0) for c in range(n)]
         for j in range(n)]  # fmt: skip
    a_inv = _exact_inverse(h)
    return _frozen(_matmul(_transpose(a_inv), _matmul(q, a_inv)))


@cache
def hermite_moments(h: int) -> FloatArray:
    """M : (2h, 2), ``∫_0^1 q(s) (l0 + l1 s) ds = e^T M [l0, l1]``."""
    n = 2 * h
    mom = [[Fraction(1, j + 1), Fraction(1, j + 2)] for j in range(n)]
    return _frozen(_matmul(_transpose(_exact_inverse(h)), mom))


def piece_hessians(
    durations: np.ndarray, gram: FloatArray, power: int, dtype: type = np.float64
) -> np.ndarray:
    """(n, 2h, 2h): ``T^(power + k_a + k_b) G[a, b]`` — a Hermite-data quadratic in physical derivatives.

    With physical knot data ``x`` (derivative k scaled by ``T^k`` into normalised time),
    ``e^T G e = x^T (S G S) x`` with ``S = diag(T^k_a)``; ``power`` carries the ``dt = T ds`` and derivative
    scalings (``1 - 2r`` for the r-th derivative cost, ``1`` for a plain ``∫ q^2 dt``).
    """
    h = gram.shape[0] // 2
    k = np.tile(np.arange(h), 2)
    expo = power + k[:, None] + k[None, :]
    t: np.ndarray = np.asarray(durations, dtype=dtype)
    lo, hi = int(expo.min()), int(expo.max())
    # T^j for j in [lo, hi] by repeated multiplication (of T or 1/T): exact to rounding in any dtype, and
    # fast for long double, where ``**`` is slow.
    table = {0: np.ones_like(t)}
    up, down = np.ones_like(t), np.ones_like(t)
    inv = 1 / t
    for j in range(1, max(hi, 0) + 1):
        up = up * t
        table[j] = up
    for j in range(1, max(-lo, 0) + 1):
        down = down * inv
        table[-j] = down
    pows = np.stack([table[j] for j in range(lo, hi + 1)], axis=1)
    return gram.astype(dtype)[None, :, :] * pows[:, expo - lo]
