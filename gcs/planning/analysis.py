"""Checks and figures of merit computed from a trajectory: peaks, samples, limit checks."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from gcs.planning.extrema import max_on_unit_interval, product_rows
from gcs.planning.polynomial import FloatArray, falling_factorials
from gcs.planning.trajectory import Trajectory

SAMPLES_PER_PIECE = 64
# The CSV's columns, named with their units (SI, the mission frame): time, pose, then velocity,
# acceleration, jerk and snap per axis.
CSV_COLUMNS = (
    "t_s", "x_m", "y_m", "z_m", "yaw_rad",
    "vx_mps", "vy_mps", "vz_mps",
    "ax_mps2", "ay_mps2", "az_mps2",
    "jx_mps3", "jy_mps3", "jz_mps3",
    "sx_mps4", "sy_mps4", "sz_mps4",
)  # fmt: skip


@dataclass(frozen=True)
class Peaks:
    """Largest magnitudes along the trajectory, with the times they occur (s)."""

    speed_mps: float
    speed_t_s: float
    accel_mps2: float
    accel_t_s: float
    yaw_rate_radps: float


BREAK_MERGE_REL = 1e-9  # breaks of different axes closer than this (of the time scale) are one break


def all_breaks(traj: Trajectory) -> FloatArray:
    """The breaks of every axis, merged where two are only rounding apart.

    Axes compute the same nominal time in different ways (an LSPB yaw blend at t0 + T/3, a guided position
    knot at t0 + T·3/9), so their breaks can differ by an ulp; a piece that short would get all its samples
    at one time, and anything differentiating the samples (rotor-speed rates) would divide by zero.
    """
    br = np.unique(np.concatenate([a.breaks for a in traj.axes()]))
    tol = BREAK_MERGE_REL * max(1.0, float(np.max(np.abs(br))))
    merged = br[np.concatenate([[True], np.diff(br) > tol])]
    if merged.size < 2:
        return br[[0, -1]]
    merged[-1] = br[-1]  # end exactly at the end (when the last break was merged into its neighbour)
    return merged


def dense_times(traj: Trajectory, per_piece: int = SAMPLES_PER_PIECE) -> FloatArray:
    """Strictly increasing times covering every piece of every axis with ``per_piece`` samples, breaks
    included (breaks only rounding apart merged, :func:`all_breaks`)."""
    br = all_breaks(traj)
    s = np.linspace(0.0, 1.0, per_piece, endpoint=False)
    t = (br[:-1, None] + np.diff(br)[:, None] * s[None, :]).reshape(-1)
    return np.unique(np.concatenate([t, br[-1:]]))


def norm_sq_rows(traj: Trajectory, derivative: int) -> FloatArray | None:
    """Per piece, ``Σ_axis (q_axis^(k)(s))²`` — |d^k pos/dt^k|² as a polynomial in the piece's s — when the
    three position axes share their pieces (every planner here), else None."""
    axes = (traj.x, traj.y, traj.z)
    if not all(np.array_equal(a.breaks, traj.x.breaks) for a in axes[1:]):
        return None
    dur = traj.x.durations
    sq: FloatArray | None = None
    for a in axes:
        d = a.degree
        if derivative > d:
            continue
        dc = a.coeffs[:, derivative:] * falling_factorials(d, derivative) / dur[:, None] ** derivative
        term = product_rows(dc, dc)
        if sq is None:
            sq = term
        else:
            width = max(sq.shape[1], term.shape[1])
            sq = np.pad(sq, ((0, 0), (0, width - sq.shape[1]))) + np.pad(
                term, ((0, 0), (0, width - term.shape[1]))
            )
    return sq if sq is not None else np.zeros((dur.size, 1))


def peak_norm(traj: Trajectory, derivative: int, t: FloatArray | None = None) -> tuple[float, float]:
    """Max over time of |d^k pos / dt^k| (and when), exactly: per piece, the squared norm is a polynomial.

    When the three position axes share their pieces (every planner here), each piece's
    ``Σ_axis (q_axis^(k)(s))²`` is maximised on [0, 1] (:func:`max_on_unit_interval`). Otherwise the
    samples ``t`` (default: a dense grid) are refined by a bounded 1-D search around the best one.
    """
    sq = norm_sq_rows(traj, derivative)
    if sq is not None:
        dur = traj.x.durations
        vmax, s_at = max_on_unit_interval(sq, overall=True)  # only the largest is needed exactly
        i = int(np.argmax(vmax))
        return float(np.sqrt(max(vmax[i], 0.0))), float(traj.x.breaks[i] + s_at[i] * dur[i])
    from scipy.optimize import minimize_scalar  # only here: scipy.optimize costs a second to import

    t = dense_times(traj) if t is None else t
    values = np.linalg.norm(traj.position(t, derivative), axis=1)
    i = int(np.argmax(values))
    best_t, best = float(t[i]), float(values[i])
    lo, hi = float(t[max(i - 1, 0)]), float(t[min(i + 1, t.size - 1)])
    if hi > lo:
        res = minimize_scalar(
            lambda tt: -float(np.linalg.norm(traj.position(np.array([tt]), derivative)[0])),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-9 * max(1.0, hi)},
        )
        if -res.fun > best:
            best_t, best = float(res.x), float(-res.fun)
    return best, best_t


def peaks(traj: Trajectory) -> Peaks:
    """Peak speed, acceleration and yaw rate over the whole trajectory."""
    t = dense_times(traj)
    speed, speed_t = peak_norm(traj, 1, t)
    accel, accel_t = peak_norm(traj, 2, t)
    yaw_rate = float(np.max(np.abs(traj.yaw(t, 1))))
    return Peaks(speed, speed_t, accel, accel_t, yaw_rate)


CSV_CHUNK_ROWS = 100_000  # samples evaluated and written at a time by a streaming writer


def _grid_size(traj: Trajectory, dt_s: float) -> int:
    """How many points the ``dt_s`` grid from start to end has (the end included when it falls on it)."""
    if not dt_s > 0:
        raise ValueError("dt must be > 0")
    return int(np.floor(traj.duration / dt_s)) + 1


def _merge_tol_s(traj: Trajectory) -> float:
    """Grid points this close to a waypoint time are dropped, so rows stay distinct."""
    return 1e-9 * max(1.0, traj.end_time)


def _far_from(grid_s: FloatArray, sorted_s: FloatArray, tol_s: float) -> np.ndarray:
    """Mask of ``grid_s`` at least ``tol_s`` from every time of ``sorted_s`` (ascending, non-empty)."""
    if sorted_s.size == 0:
        return np.ones(grid_s.shape, dtype=bool)
    j = np.searchsorted(sorted_s, grid_s)
    above = sorted_s[np.minimum(j, sorted_s.size - 1)]
    below = sorted_s[np.maximum(j - 1, 0)]
    nearest = np.minimum(np.abs(above - grid_s), np.abs(grid_s - below))
    return np.asarray(nearest >= tol_s)


def sample_time_chunks(
    traj: Trajectory, dt_s: float, chunk_rows: int = CSV_CHUNK_ROWS
) -> Iterator[FloatArray]:
    """:func:`sample_times` in pieces of about ``chunk_rows`` grid points, in order: never all at once.

    Chunk ``c`` covers the grid points ``[a, b)`` and the waypoint times in ``[grid[a], grid[b])`` (the
    first from −∞, the last to +∞), so the chunks partition the times by value and concatenate to
    exactly :func:`sample_times`.
    """
    if chunk_rows < 1:
        raise ValueError(f"chunk_rows must be >= 1, got {chunk_rows}")
    n_grid = _grid_size(traj, dt_s)
    wt = np.unique(traj.waypoint_times)
    tol_s = _merge_tol_s(traj)
    for a in range(0, n_grid, chunk_rows):
        b = min(a + chunk_rows, n_grid)
        grid = traj.start_time + dt_s * np.arange(a, b, dtype=float)
        lo = 0 if a == 0 else int(np.searchsorted(wt, grid[0], side="left"))
        hi = wt.size if b == n_grid else int(np.searchsorted(wt, traj.start_time + dt_s * b, side="left"))
        yield np.union1d(grid[_far_from(grid, wt, tol_s)], wt[lo:hi])


def sample_times(traj: Trajectory, dt_s: float) -> FloatArray:
    """A grid of step ``dt_s`` from start to end that contains every waypoint time exactly.

    Grid points within a hair (:func:`_merge_tol_s`) of a waypoint time are dropped, so rows stay
    distinct. Sorted searches, linear in the number of samples plus waypoints.
    """
    return np.concatenate(list(sample_time_chunks(traj, dt_s, max(_grid_size(traj, dt_s), 1))))


def sample_table(traj: Trajectory, t: FloatArray) -> FloatArray:
    """(N, 17) samples in the order of :data:`CSV_COLUMNS`: t, pose, then vel, acc, jerk, snap (SI)."""
    cols = [t[:, None], traj.position(t, 0), traj.yaw(t, 0)[:, None]]
    cols += [traj.position(t, k) for k in (1, 2, 3, 4)]
    return np.hstack(cols)
