"""Piecewise polynomials on segment-local normalised time.

Piece ``i`` spans ``[breaks[i], breaks[i+1]]`` and is stored as monomial coefficients in the local variable
``s = (t - breaks[i]) / (breaks[i+1] - breaks[i])`` in ``[0, 1]`` (the paper's normalised time, section 4.1),
ascending powers. Normalised time keeps the coefficients of short and long pieces alike in size, which is
what keeps evaluation and the solvers accurate from 0.05 s to 60 s segments.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import factorial

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def falling_factorials(degree: int, derivative: int) -> FloatArray:
    """``j! / (j - k)!`` for ``j = k..degree``: the factors that turn ``s**j`` into its k-th derivative."""
    j = np.arange(derivative, degree + 1)
    out = np.ones(j.shape, dtype=float)
    for m in range(derivative):
        out *= j - m
    return out


def derivative_gram(degree: int, derivative: int) -> FloatArray:
    """``Q[j, l] = ∫_0^1 d^k(s^j) d^k(s^l) ds`` for monomials up to ``degree``; zero rows below ``k``."""
    q = np.zeros((degree + 1, degree + 1))
    k = derivative
    if k > degree:
        return q
    w = falling_factorials(degree, k)
    j = np.arange(k, degree + 1)
    q[k:, k:] = np.outer(w, w) / (j[:, None] + j[None, :] - 2 * k + 1)
    return q


@dataclass(frozen=True, eq=False)
class PiecewisePolynomial:
    """A scalar function of time made of polynomial pieces in normalised local time.

    breaks : (n+1,) s, strictly increasing piece boundaries.
    coeffs : (n, d+1) monomial coefficients of each piece in ``s`` in [0, 1], ascending powers.

    Outside ``[breaks[0], breaks[-1]]`` the function holds its end value and every derivative is zero:
    a trajectory is at rest before it starts and after it ends.
    """

    breaks: FloatArray
    coeffs: FloatArray

    def __post_init__(self) -> None:
        breaks = np.ascontiguousarray(self.breaks, dtype=float)
        coeffs = np.ascontiguousarray(self.coeffs, dtype=float)
        if breaks.ndim != 1 or coeffs.ndim != 2 or coeffs.shape[0] != breaks.size - 1:
            raise ValueError(f"shape mismatch: breaks {breaks.shape}, coeffs {coeffs.shape}")
        if breaks.size < 2 or not np.all(np.diff(breaks) > 0):
            raise ValueError("breaks must be at least two strictly increasing times")
        breaks.setflags(write=False)
        coeffs.setflags(write=False)
        object.__setattr__(self, "breaks", breaks)
        object.__setattr__(self, "coeffs", coeffs)

    @property
    def degree(self) -> int:
        return int(self.coeffs.shape[1] - 1)

    @property
    def durations(self) -> FloatArray:
        """(n,) s, length of each piece."""
        return np.diff(self.breaks)

    def __call__(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        return self.eval(t, derivative)

    def eval(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """Value or ``derivative``-th time derivative at times ``t`` (any shape, s)."""
        if derivative < 0:
            raise ValueError("derivative must be >= 0")
        t_arr = np.asarray(t, dtype=float)
        flat = t_arr.reshape(-1)
        t0, t1 = self.breaks[0], self.breaks[-1]
        inside = (flat >= t0) & (flat <= t1)
        tc = np.clip(flat, t0, t1)
        idx = np.searchsorted(self.breaks, tc, side="right") - 1
        idx = np.clip(idx, 0, self.coeffs.shape[0] - 1)
        dur = self.breaks[idx + 1] - self.breaks[idx]
        s = (tc - self.breaks[idx]) / dur
        d = self.degree
        if derivative > d:
            out = np.zeros_like(tc)
        else:
            dc = self.coeffs[:, derivative:] * falling_factorials(d, derivative)
            acc = dc[idx, -1].copy()
            for j in range(dc.shape[1] - 2, -1, -1):
                acc = acc * s + dc[idx, j]
            out = acc / dur**derivative
        if derivative > 0:
            out = np.where(inside, out, 0.0)
        return out.reshape(t_arr.shape)

    def eval_derivatives(self, t: FloatArray, derivatives: range) -> list[FloatArray]:
        """:meth:`eval` of each of ``derivatives`` at the 1-D times ``t``, the pieces found once (the same
        values, bit for bit)."""
        t0, t1 = self.breaks[0], self.breaks[-1]
        inside = (t >= t0) & (t <= t1)
        tc = np.clip(t, t0, t1)
        idx = np.clip(np.searchsorted(self.breaks, tc, side="right") - 1, 0, self.coeffs.shape[0] - 1)
        dur = self.breaks[idx + 1] - self.breaks[idx]
        s = (tc - self.breaks[idx]) / dur
        d = self.degree
        rows = self.coeffs[idx]
        out = []
        for k in derivatives:
            if k > d:
                out.append(np.zeros_like(tc))
                continue
            dc = rows[:, k:] * falling_factorials(d, k)
            acc = dc[:, -1].copy()
            for j in range(dc.shape[1] - 2, -1, -1):
                acc = acc * s + dc[:, j]
            value = acc / dur**k
            out.append(np.where(inside, value, 0.0) if k > 0 else value)
        return out

    def boundary_values(self, derivative: int = 0) -> tuple[FloatArray, FloatArray]:
        """Each piece's ``derivative`` at its own start and end, from its own coefficients.

        Returns (start, end), each (n,). Continuity between pieces is ``end[:-1] == start[1:]``; evaluating
        each piece on its own (not through :meth:`eval`) is what makes that a real check.
        """
        d = self.degree
        dur = self.durations
        if derivative > d:
            z = np.zeros(self.coeffs.shape[0])
            return z, z.copy()
        w = falling_factorials(d, derivative)
        dc = self.coeffs[:, derivative:] * w
        start = dc[:, 0] / dur**derivative
        end = dc.sum(axis=1) / dur**derivative
        return start, end

    def integral_of_squared(self, derivative: int) -> float:
        """``∫ (d^k p / dt^k)^2 dt`` over the whole span, exactly from the coefficients."""
        q = derivative_gram(self.degree, derivative)
        per_piece = np.einsum("ij,jk,ik->i", self.coeffs, q, self.coeffs)
        return float(np.sum(per_piece * self.durations ** (1 - 2 * derivative)))

    def shifted_to(self, t0: float) -> PiecewisePolynomial:
        """The same function with its first break moved to ``t0``."""
        return PiecewisePolynomial(self.breaks - self.breaks[0] + t0, self.coeffs)


def factorial_array(n: int) -> FloatArray:
    """``k!`` for k = 0..n-1."""
    return np.array([factorial(k) for k in range(n)], dtype=float)
