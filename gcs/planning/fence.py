"""The mission's geofence, checked on a planned trajectory in continuous time.

Every face of the fence is a polynomial inequality on each piece of the trajectory: ``p_axis(s) <= max``,
``p_axis(s) >= min`` for a box (and a cylinder's or a polygon's z), ``x(s)² + y(s)² <= R²`` for a cylinder.
The largest value of each polynomial on its piece is found exactly
(:func:`~gcs.planning.extrema.max_on_unit_interval`, a dense grid refined by Newton's method), so a
trajectory that pokes out between samples is still caught. A polygon's edges are checked at the roots of
polynomials of each (edge, piece) (:mod:`gcs.planning.polygon_fence`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.errors import InfeasibleTrajectory
from gcs.mission.model import Fence
from gcs.mission.polygon import edge_label
from gcs.planning.extrema import max_on_unit_interval, polyval_rows, product_rows
from gcs.planning.polygon_fence import polygon_worst
from gcs.planning.polynomial import FloatArray, PiecewisePolynomial
from gcs.planning.trajectory import Trajectory

# Leaving the fence by less than this (m) is rounding, not a violation: waypoints may sit on its faces.
FENCE_TOLERANCE_M = 1.0e-6


@dataclass(frozen=True)
class FenceCheck:
    """The worst point of a trajectory against a fence: how far beyond it (m, <= 0 inside), where, when."""

    excess_m: float
    t_s: float
    segment: int  # trajectory segment (a hold is one: see Trajectory.knot_waypoints)
    face: str  # "x max 5", "radius 3", "polygon edge 2 ((4,0)→(4,3))", ...
    pos_m: tuple[float, float, float]
    segment_label: str = ""  # the segment in the mission's terms: "segment 2 (waypoints[2] to waypoints[3])"

    @property
    def inside(self) -> bool:
        return self.excess_m <= FENCE_TOLERANCE_M


class FenceViolation(InfeasibleTrajectory):
    """The planned trajectory leaves the mission's fence (``check`` says where, when and how far)."""

    def __init__(self, check: FenceCheck, fence: Fence) -> None:
        self.check = check
        self.fence = fence
        x, y, z = check.pos_m
        less = " less its margin" if fence.margin_m else ""
        super().__init__(
            f"the trajectory leaves the fence{less} in {check.segment_label} at t={check.t_s:.3f} s: "
            f"({x:.3f}, {y:.3f}, {z:.3f}) is "
            f"{check.excess_m:.3g} m beyond its {check.face} ({fence.describe()}); the waypoints are inside, "
            "the path between them is not: add a waypoint there, or a corridor (planner.corridor)"
        )


def on_breaks(pp: PiecewisePolynomial, breaks: FloatArray) -> FloatArray:
    """Coefficients of ``pp`` re-cut on ``breaks`` (a refinement of its own breaks), in each new piece's s."""
    mid = 0.5 * (breaks[:-1] + breaks[1:])
    i = np.clip(np.searchsorted(pp.breaks, mid, side="right") - 1, 0, pp.coeffs.shape[0] - 1)
    dur = pp.durations[i]
    a = (breaks[:-1] - pp.breaks[i]) / dur  # s = a + c u for the new piece's u in [0, 1]
    c = np.diff(breaks) / dur
    src = pp.coeffs[i]
    out = np.zeros_like(src)
    lin = np.stack([a, c], axis=1)
    for j in range(src.shape[1] - 1, -1, -1):  # Horner on polynomials in u
        out = product_rows(out, lin)[:, : src.shape[1]]
        out[:, 0] += src[:, j]
    return out


def _segment_of(traj: Trajectory, t_s: float) -> int:
    i = int(np.searchsorted(traj.waypoint_times, t_s, side="right")) - 1
    return max(0, min(i, traj.segment_count - 1))


def fence_check(traj: Trajectory, fence: Fence) -> FenceCheck:
    """The worst excess of ``traj`` beyond ``fence`` (less its margin) over its whole duration."""
    axes = (traj.x, traj.y, traj.z)
    breaks = np.unique(np.concatenate([a.breaks for a in axes]))
    coeffs = [a.coeffs if np.array_equal(a.breaks, breaks) else on_breaks(a, breaks) for a in axes]
    m = fence.margin_m
    worst_excess, worst_piece, worst_s, worst_face = -math.inf, 0, 0.0, ""

    def consider(rows: FloatArray, offset: float, face: str, transform: str = "") -> None:
        """Largest ``rows(s) - offset`` on all pieces (``transform="sqrt"``: ``sqrt(rows(s)) - offset``)."""
        nonlocal worst_excess, worst_piece, worst_s, worst_face
        vmax, s_at = max_on_unit_interval(rows)
        k = int(np.argmax(vmax))
        value = math.sqrt(max(float(vmax[k]), 0.0)) if transform == "sqrt" else float(vmax[k])
        if value - offset > worst_excess:
            worst_excess, worst_piece, worst_s, worst_face = value - offset, k, float(s_at[k]), face

    for axis, bounds, rows in zip("xyz", fence.axis_bounds(), coeffs, strict=True):
        if bounds is None:
            continue
        consider(rows, bounds[1] - m, f"{axis} max {bounds[1]:g}")
        consider(-rows, -(bounds[0] + m), f"{axis} min {bounds[0]:g}")
    if fence.radius_m is not None:
        square = product_rows(coeffs[0], coeffs[0]) + product_rows(coeffs[1], coeffs[1])
        consider(square, fence.radius_m - m, f"radius {fence.radius_m:g}", "sqrt")
    if fence.polygon is not None:
        inner = polygon_worst(coeffs[0], coeffs[1], fence.polygon)
        if m - inner.inside_m > worst_excess:
            worst_excess, worst_piece, worst_s = m - inner.inside_m, inner.piece, inner.s
            worst_face = edge_label(fence.polygon, inner.edge)
    t = float(breaks[worst_piece] + worst_s * (breaks[worst_piece + 1] - breaks[worst_piece]))
    s_row = np.array([worst_s])
    pos = tuple(float(polyval_rows(c[worst_piece : worst_piece + 1], s_row)[0]) for c in coeffs)
    segment = _segment_of(traj, t)
    return FenceCheck(
        excess_m=worst_excess,
        t_s=t,
        segment=segment,
        face=worst_face,
        pos_m=(pos[0], pos[1], pos[2]),
        segment_label=traj.segment_label(segment),
    )


def check_fence(traj: Trajectory, fence: Fence | None) -> FenceCheck | None:
    """Refuse (:class:`FenceViolation`) a trajectory that leaves ``fence``; ``None`` when there is none."""
    if fence is None:
        return None
    check = fence_check(traj, fence)
    if not check.inside:
        raise FenceViolation(check, fence)
    return check
