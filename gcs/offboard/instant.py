"""The reference and its flatness at one instant: the setpoint loop's hot path, in plain floats.

:mod:`gcs.flatness` and :class:`~gcs.planning.polynomial.PiecewisePolynomial` are vectorised over N samples;
called for one sample per tick they spend ~1.1 ms in NumPy's per-call overhead — a quarter of a 250 Hz
period, and the window in which the vehicle process or the recorder thread can push the tick late. This
module evaluates the same quantities for one time with a precomputed table and scalar arithmetic (~0.1 ms).
It computes only what a setpoint needs — position to jerk, yaw and its rate, the attitude (eqs. 23–25 with
the same ``"auto"`` heading rule), collective thrust and body rates (no angular acceleration, torques or rotor
speeds) — and a test holds it to :func:`gcs.flatness.flat_state` on random trajectories to 1e-9.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gcs.flatness import FREE_FALL_TOL, HEADING_TOL, FlatnessSingularity
from gcs.planning.polynomial import falling_factorials
from gcs.planning.trajectory import Trajectory
from gcs.vehicle import Vehicle

Vec = tuple[float, float, float]
ORDERS = 4  # position .. jerk (0..3) and yaw .. yaw rate (0..1) are what a setpoint needs


@dataclass(frozen=True)
class Instant:
    """The reference at one time, mission frame: position (m) to jerk (m/s³), yaw (rad) and its rate."""

    pos_m: Vec
    vel_mps: Vec
    acc_mps2: Vec
    jerk_mps3: Vec
    yaw_rad: float
    yaw_rate_radps: float


class InstantSampler:
    """Evaluates a trajectory at single times from per-piece tables of derivative coefficients."""

    def __init__(self, traj: Trajectory) -> None:
        self.start_s, self.end_s = traj.start_time, traj.end_time
        axes = (traj.x, traj.y, traj.z, traj.yaw)
        breaks = axes[0].breaks
        for a in axes[1:]:
            if not np.array_equal(a.breaks, breaks):
                raise ValueError("the trajectory's axes have different breaks")
        self._breaks = [float(b) for b in breaks]
        degree = max(a.degree for a in axes)
        n_pieces = len(self._breaks) - 1
        # table[i][axis][k] = the k-th derivative's coefficients of s**(j-k), j = k..degree (zero-padded)
        self._table: list[list[list[list[float]]]] = []
        for i in range(n_pieces):
            piece = []
            for a in axes:
                c = np.zeros(degree + 1)
                c[: a.degree + 1] = a.coeffs[i]
                piece.append([list(c[k:] * falling_factorials(degree, k)) for k in range(ORDERS)])
            self._table.append(piece)

    def at(self, t_s: float) -> Instant:
        """The reference at ``t_s``, clipped to the trajectory (derivatives zero outside it)."""
        inside = self.start_s <= t_s <= self.end_s
        t = min(max(t_s, self.start_s), self.end_s)
        i = min(max(bisect_right(self._breaks, t) - 1, 0), len(self._table) - 1)
        t0, t1 = self._breaks[i], self._breaks[i + 1]
        dur = t1 - t0
        s = (t - t0) / dur
        out: list[list[float]] = []
        for rows in self._table[i]:
            vals = []
            for k, coeffs in enumerate(rows):
                if k and not inside:
                    vals.append(0.0)
                    continue
                acc = 0.0
                for c in reversed(coeffs):  # Horner in s
                    acc = acc * s + c
                vals.append(acc / dur**k)
            out.append(vals)
        x, y, z, yaw = out
        return Instant(
            pos_m=(x[0], y[0], z[0]),
            vel_mps=(x[1], y[1], z[1]),
            acc_mps2=(x[2], y[2], z[2]),
            jerk_mps3=(x[3], y[3], z[3]),
            yaw_rad=yaw[0],
            yaw_rate_radps=yaw[1],
        )


@dataclass(frozen=True)
class Attitude:
    """Body → world rotation (matrix rows), collective thrust (N), body rates (rad/s); mission frame."""

    rotation: tuple[Vec, Vec, Vec]
    thrust_n: float
    body_rate_radps: Vec


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _scale(a: Vec, k: float) -> Vec:
    return (a[0] * k, a[1] * k, a[2] * k)


def attitude(
    vel_mps: Vec, acc_mps2: Vec, jerk_mps3: Vec, yaw_rad: float, yaw_rate_radps: float, vehicle: Vehicle,
    frame: str, drag_n_per_mps: float | None = None,
) -> Attitude:  # fmt: skip
    """:func:`gcs.flatness.flat_state` (heading ``"auto"``, no gyroscopic term) for one sample;
    ``drag_n_per_mps`` in place of the vehicle file's linear drag when given."""
    sgn = 1.0 if frame == "enu" else -1.0
    m, g = vehicle.mass_kg, vehicle.gravity_mps2
    kd = vehicle.linear_drag_coeff if drag_n_per_mps is None else drag_n_per_mps
    f: Vec = (
        m * acc_mps2[0] + kd * vel_mps[0],
        m * acc_mps2[1] + kd * vel_mps[1],
        m * (acc_mps2[2] + g * sgn) + kd * vel_mps[2],
    )
    fd: Vec = tuple(m * j + kd * a for j, a in zip(jerk_mps3, acc_mps2, strict=True))  # type: ignore[assignment]
    thrust = math.sqrt(_dot(f, f))
    if thrust <= FREE_FALL_TOL * vehicle.weight_n:
        raise FlatnessSingularity(
            f"free fall: the commanded acceleration needs a collective thrust of {thrust:.3g} N",
            index=0, time_s=None, kind="free_fall",
        )  # fmt: skip
    b_z = _scale(f, sgn / thrust)
    c, sn = math.cos(yaw_rad), math.sin(yaw_rad)
    h: Vec = (c, sn, 0.0)
    h_perp: Vec = (-sn, c, 0.0)
    cross_a = _cross(b_z, h)
    norm_a = math.sqrt(_dot(cross_a, cross_a))
    if norm_a >= HEADING_TOL:  # the paper's eq. 24
        b_y = _scale(cross_a, 1.0 / norm_a)
        b_x = _cross(b_y, b_z)
        b_k, v, v_d = b_y, h, _scale(h_perp, yaw_rate_radps)
    else:  # the alternate construction, as flat_state's "auto"
        cross_b = _cross(h_perp, b_z)
        b_x = _scale(cross_b, 1.0 / math.sqrt(_dot(cross_b, cross_b)))
        b_y = _cross(b_z, b_x)
        b_k, v, v_d = b_x, h_perp, _scale(h, -yaw_rate_radps)
    p = -sgn * _dot(b_y, fd) / thrust
    q = sgn * _dot(b_x, fd) / thrust
    w = _cross(b_k, v)
    r = -(_dot(b_k, v_d) + p * _dot(b_x, w) + q * _dot(b_y, w)) / _dot(b_z, w)
    rotation = ((b_x[0], b_y[0], b_z[0]), (b_x[1], b_y[1], b_z[1]), (b_x[2], b_y[2], b_z[2]))
    return Attitude(rotation=rotation, thrust_n=thrust, body_rate_radps=(p, q, r))


def quaternion_wxyz(r: Sequence[Sequence[float]]) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z), w >= 0, of one rotation matrix (Shepperd's method, as gcs.flatness)."""
    tr = r[0][0] + r[1][1] + r[2][2]
    rows = (
        (1.0 + tr, r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]),
        (r[2][1] - r[1][2], 1.0 + 2 * r[0][0] - tr, r[0][1] + r[1][0], r[0][2] + r[2][0]),
        (r[0][2] - r[2][0], r[0][1] + r[1][0], 1.0 + 2 * r[1][1] - tr, r[1][2] + r[2][1]),
        (r[1][0] - r[0][1], r[0][2] + r[2][0], r[1][2] + r[2][1], 1.0 + 2 * r[2][2] - tr),
    )
    best = max(range(4), key=lambda i: rows[i][i])  # the best-conditioned row, 4·q_i·q
    q = rows[best]
    n = math.sqrt(sum(x * x for x in q))
    sign = -1.0 if q[0] < 0.0 else 1.0
    return (sign * q[0] / n, sign * q[1] / n, sign * q[2] / n, sign * q[3] / n)
