"""The least distance between two vehicles' trajectories, in continuous time and exactly.

Both trajectories are in fleet time and the shared frame (:func:`placed`). Outside its own span a
vehicle holds: it hovers at its first position until its start and at its last after its end (what
:class:`~gcs.planning.polynomial.PiecewisePolynomial` does outside its breaks). The pair is compared over
the union of the two spans — outside it both hold, so the distance there is the one at its ends — which
covers a vehicle crossing the other's start or end point while that one waits there. The least distance
while both fly (the overlap of the spans) is reported too.

Method: both trajectories' x, y, z are re-cut on the union of their breaks (:func:`gcs.planning.fence.
on_breaks`; a piece outside a vehicle's span is its held position, a constant). On each piece the squared
distance ``d²(s) = Σ_axis (p_a(s) − p_b(s))²`` is a polynomial in the piece's ``s`` ∈ [0, 1]
(:func:`~gcs.planning.extrema.product_rows`, degree 2·d); its least value is at ``s`` = 0, 1 or a real root
of its derivative in [0, 1], found for all pieces at once from companion-matrix eigenvalues polished by
Newton's method (:func:`~gcs.planning.extrema.critical_points`). No sampling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.planning.extrema import critical_points, polyval_rows, product_rows
from gcs.planning.fence import on_breaks
from gcs.planning.polynomial import FloatArray, PiecewisePolynomial
from gcs.planning.trajectory import Trajectory

Vector3 = tuple[float, float, float]


@dataclass(frozen=True)
class Separation:
    """The closest approach of two vehicles a and b (fleet time, shared frame).

    ``min_distance_m`` at fleet time ``t_s`` with a at ``pos_a_m`` and b at ``pos_b_m``, over the union of
    their flights' spans (each holding its first and last position outside its own).
    ``flying_min_distance_m`` / ``flying_t_s``: the least distance while both fly their trajectories (the
    overlap of the spans); ``None`` when the flights do not overlap.
    """

    min_distance_m: float
    t_s: float
    pos_a_m: Vector3
    pos_b_m: Vector3
    flying_min_distance_m: float | None
    flying_t_s: float | None


def placed(traj: Trajectory, start_s: float, offset_m: Vector3 = (0.0, 0.0, 0.0)) -> Trajectory:
    """``traj`` in fleet time and the shared frame: starting at fleet time ``start_s``, translated by
    ``offset_m`` (x, y, z, m). Yaw is shifted in time only."""
    shift_s = start_s - traj.start_time

    def move(pp: PiecewisePolynomial, add_m: float) -> PiecewisePolynomial:
        coeffs = pp.coeffs.copy()
        coeffs[:, 0] += add_m
        return PiecewisePolynomial(pp.breaks + shift_s, coeffs)

    return Trajectory(
        move(traj.x, offset_m[0]),
        move(traj.y, offset_m[1]),
        move(traj.z, offset_m[2]),
        move(traj.yaw, 0.0),
        traj.waypoint_times + shift_s,
        traj.frame,
        traj.method,
        traj.yaw_method,
        dict(traj.metadata),
    )


def held_on_breaks(pp: PiecewisePolynomial, breaks: FloatArray, degree: int) -> FloatArray:
    """(n, degree+1) coefficients of ``pp`` on the pieces of ``breaks`` (which contain its own breaks),
    holding its first value on pieces before its span and its last on pieces after it."""
    n = breaks.size - 1
    out = np.zeros((n, degree + 1))
    mid = 0.5 * (breaks[:-1] + breaks[1:])
    t0, t1 = pp.breaks[0], pp.breaks[-1]
    inside = np.flatnonzero((mid > t0) & (mid < t1))
    if inside.size:
        out[inside, : pp.degree + 1] = on_breaks(pp, breaks[inside[0] : inside[-1] + 2])
    out[mid <= t0, 0] = pp.coeffs[0, 0]
    out[mid >= t1, 0] = float(np.sum(pp.coeffs[-1]))
    return out


def squared_distance_pieces(a: Trajectory, b: Trajectory) -> tuple[FloatArray, FloatArray]:
    """(breaks (n+1,), coefficients (n, 2d+1)) of ``|p_a − p_b|²`` over the union of the two spans, each
    piece a polynomial in its own ``s`` ∈ [0, 1] (ascending powers)."""
    axes = ((a.x, b.x), (a.y, b.y), (a.z, b.z))
    breaks = np.unique(np.concatenate([pp.breaks for pair in axes for pp in pair]))
    degree = max(pp.degree for pair in axes for pp in pair)
    square = np.zeros((breaks.size - 1, 2 * degree + 1))
    for pa, pb in axes:
        diff = held_on_breaks(pa, breaks, degree) - held_on_breaks(pb, breaks, degree)
        square += product_rows(diff, diff)
    return breaks, square


def piece_minima(square: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(least value, where s) of each row of ``square`` (N, m+1) on [0, 1]: at an end or a real root of
    the derivative (companion-matrix eigenvalues polished by Newton)."""
    n = square.shape[0]
    ends = np.tile([0.0, 1.0], (n, 1))
    candidates = np.concatenate([ends, critical_points(square)], axis=1)
    values = polyval_rows(square, candidates)
    k = np.argmin(values, axis=1)
    rows = np.arange(n)
    return values[rows, k], candidates[rows, k]


def separation(a: Trajectory, b: Trajectory) -> Separation:
    """The closest approach of ``a`` and ``b`` (both :func:`placed`), exactly (see the module)."""
    breaks, square = squared_distance_pieces(a, b)
    least, s = piece_minima(square)
    k = int(np.argmin(least))
    t_s = float(breaks[k] + s[k] * (breaks[k + 1] - breaks[k]))
    pa, pb = a.position(t_s), b.position(t_s)
    lo, hi = max(a.start_time, b.start_time), min(a.end_time, b.end_time)
    mid = 0.5 * (breaks[:-1] + breaks[1:])
    flying = np.flatnonzero((mid > lo) & (mid < hi))
    fly_d: float | None = None
    fly_t: float | None = None
    if flying.size:
        j = int(flying[np.argmin(least[flying])])
        fly_d = math.sqrt(max(float(least[j]), 0.0))
        fly_t = float(breaks[j] + s[j] * (breaks[j + 1] - breaks[j]))
    return Separation(
        min_distance_m=math.sqrt(max(float(least[k]), 0.0)),
        t_s=t_s,
        pos_a_m=(float(pa[0]), float(pa[1]), float(pa[2])),
        pos_b_m=(float(pb[0]), float(pb[1]), float(pb[2])),
        flying_min_distance_m=fly_d,
        flying_t_s=fly_t,
    )
