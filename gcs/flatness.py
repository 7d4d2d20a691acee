"""Differential flatness (paper section 3): flat outputs → attitude, thrust, rates, torques, rotor speeds.

The flat outputs are position with its derivatives up to snap and yaw with its derivatives up to yaw
acceleration (eq. 20). Everything else follows exactly, without the paper's small-angle approximation
(eqs. 26-34): attitude from the thrust direction and the heading (eqs. 22-25), body rates from jerk and
yaw rate, angular acceleration from snap and yaw acceleration (by differentiating R analytically, the
Mellinger-Kumar way), torques from Euler's equation and rotor speeds through the mixer (eqs. 7, 16).
The derivation and how it maps onto the paper's equations is in ``docs/flatness.md``.

Frames. ``"enu"``: world x east, y north, z up, gravity −z; body FLU (x forward, y left, z up), thrust along
+b_z. ``"ned"``: world x north, y east, z down, gravity +z; body FRD, thrust along −b_z. Rotation matrices
map body to world coordinates; quaternions are in **w, x, y, z** order (scipy's ``Rotation`` uses
x, y, z, w). Everything is vectorised over N samples and pure numpy.

Rotor numbering is physical, the same in both frames: rotor 1 front, 2 right, 3 rear, 4 left
(plus configuration, arm length l); rotors 1 and 3 spin counter-clockwise seen from above, 2 and 4
clockwise. Eq. 7 holds for torques about the FLU body axes; NED (FRD) torques are mapped to FLU first.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.errors import PlanningError
from gcs.planning.polynomial import FloatArray
from gcs.planning.trajectory import Trajectory
from gcs.vehicle import Vehicle

BoolArray = NDArray[np.bool_]
Frame = Literal["enu", "ned"]
Heading = Literal["auto", "paper", "alternate"]

FREE_FALL_TOL = 1e-6
"""Collective thrust below this fraction of the weight is free fall: the attitude is undefined."""

HEADING_TOL = 1e-3
"""With ``heading="auto"``, the paper's heading construction is replaced where ‖b_z × b_n‖ is below this."""

_SINGULAR_TOL = 1e-9
_GYRO_MAX_ITER = 50
_GYRO_RTOL = 1e-13


class FlatnessSingularity(PlanningError):
    """The flat outputs define no attitude at some sample (free fall, or the heading along the thrust axis).

    ``index`` is the first offending sample, ``time_s`` its time when times were given (else ``None``),
    ``kind`` is ``"free_fall"`` or ``"heading"``.
    """

    def __init__(self, message: str, *, index: int, time_s: float | None, kind: str) -> None:
        super().__init__(message)
        self.index = index
        self.time_s = time_s
        self.kind = kind


@dataclass(frozen=True, eq=False)
class FlatOutputs:
    """The flat outputs (eq. 20) and their derivatives at N samples, in the world frame ``frame``.

    pos_m, vel_mps, acc_mps2, jerk_mps3, snap_mps4 : (N, 3) position and its derivatives 1-4, m/s^k.
    yaw_rad, yaw_rate_radps, yaw_acc_radps2 : (N,) yaw about the world z axis (counter-clockwise from x
        seen from above in ENU, clockwise from north seen from above in NED) and its derivatives 1-2.
    frame : "enu" or "ned".
    t_s : (N,) s, optional sample times; only used to name the time of a singularity.

    Continuous torque needs snap and yaw acceleration continuous: position in C⁴ and yaw in C²
    (``min_snap`` position with ``min_jerk`` or ``min_snap`` yaw; ``min_accel`` yaw is a cubic spline
    whose yaw acceleration jumps at waypoints, and so does the yaw torque).
    """

    pos_m: FloatArray
    vel_mps: FloatArray
    acc_mps2: FloatArray
    jerk_mps3: FloatArray
    snap_mps4: FloatArray
    yaw_rad: FloatArray
    yaw_rate_radps: FloatArray
    yaw_acc_radps2: FloatArray
    frame: Frame = "enu"
    t_s: FloatArray | None = None

    def __post_init__(self) -> None:
        if self.frame not in ("enu", "ned"):
            raise ValueError(f"frame must be 'enu' or 'ned', got {self.frame!r}")
        n: int | None = None
        for name in ("pos_m", "vel_mps", "acc_mps2", "jerk_mps3", "snap_mps4"):
            arr = _frozen(getattr(self, name))
            if arr.ndim != 2 or arr.shape[1] != 3:
                raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
            n = arr.shape[0] if n is None else n
            if arr.shape[0] != n:
                raise ValueError(f"{name} has {arr.shape[0]} samples, pos_m has {n}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} is not finite")
            object.__setattr__(self, name, arr)
        for name in ("yaw_rad", "yaw_rate_radps", "yaw_acc_radps2"):
            arr = _frozen(getattr(self, name))
            if arr.shape != (n,):
                raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} is not finite")
            object.__setattr__(self, name, arr)
        if self.t_s is not None:
            t = _frozen(self.t_s)
            if t.shape != (n,):
                raise ValueError(f"t_s must have shape ({n},), got {t.shape}")
            object.__setattr__(self, "t_s", t)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.pos_m.shape[0])

    @classmethod
    def from_trajectory(cls, traj: Trajectory, t: ArrayLike) -> FlatOutputs:
        """Sample ``traj`` at times ``t`` ((N,) s, or a scalar) in the trajectory's own frame."""
        times = np.atleast_1d(np.asarray(t, dtype=float))
        if times.ndim != 1:
            raise ValueError(f"t must be a scalar or 1-D, got shape {times.shape}")
        if traj.frame not in ("enu", "ned"):
            raise ValueError(f"trajectory frame must be 'enu' or 'ned', got {traj.frame!r}")
        frame: Frame = "ned" if traj.frame == "ned" else "enu"
        per_axis = [a.eval_derivatives(times, range(5)) for a in (traj.x, traj.y, traj.z)]
        pos = [np.stack([per_axis[i][k] for i in range(3)], axis=-1) for k in range(5)]
        yaw = traj.yaw.eval_derivatives(times, range(3))
        return cls(
            pos_m=pos[0],
            vel_mps=pos[1],
            acc_mps2=pos[2],
            jerk_mps3=pos[3],
            snap_mps4=pos[4],
            yaw_rad=yaw[0],
            yaw_rate_radps=yaw[1],
            yaw_acc_radps2=yaw[2],
            frame=frame,
            t_s=times,
        )


@dataclass(frozen=True, eq=False)
class FlatState:
    """State and inputs that fly the flat outputs exactly; N samples, frames as in :class:`FlatOutputs`.

    rotation : (N, 3, 3) body → world (columns b_x, b_y, b_z in world coordinates); body FLU for ENU,
        FRD for NED.
    quaternion : (N, 4) the same rotation in **w, x, y, z** order (scipy's Rotation is x, y, z, w), unit
        norm; w >= 0 at the first sample, then the sign that keeps consecutive samples in one hemisphere
        (so the array interpolates), either sign being the same rotation.
    thrust_n : (N,) collective thrust U1, N, along +b_z (ENU) / −b_z (NED).
    thrust_rate_nps : (N,) its time derivative, N/s.
    body_rate_radps : (N, 3) ω = (p, q, r), rad/s, in the body frame: Ṙ = R S(ω).
    body_accel_radps2 : (N, 3) ω̇, rad/s², body frame.
    torque_nm : (N, 3) body torque, N·m: I ω̇ + ω × (I ω + h_r), h_r the rotors' angular momentum along
        the thrust axis (the gyroscopic term of eq. 9; zero with ``gyroscopic=False``).
    rotor_speed_sq : (N, 4) Ω_i², rad²/s², solved from eq. 16 as is: never clipped, may be negative
        or beyond the limits.
    rotor_speed_radps : (N, 4) sqrt(Ω_i²), rad/s; NaN where Ω_i² < 0 (no speed makes that thrust).
    rotor_feasible : (N, 4) Ω_min² <= Ω_i² <= Ω_max² (the vehicle's limits).
    tilt_rad : (N,) angle between the thrust axis and the world vertical, rad.
    roll_rad, pitch_rad, yaw_rad : (N,) Z-Y-X Euler angles of ``rotation`` (yaw in (−π, π]), for
        reporting; in ENU/FLU positive pitch is nose down (the paper's eqs. 8, 14), in NED/FRD nose up.
        The Euler yaw equals the flat yaw exactly when roll or pitch is zero (``heading="paper"``) or
        always (``heading="alternate"``).
    heading_alternate : (N,) True where the alternate heading construction was used.
    frame : "enu" or "ned"; t_s : (N,) s or None, copied from the flat outputs.
    """

    rotation: FloatArray
    quaternion: FloatArray
    thrust_n: FloatArray
    thrust_rate_nps: FloatArray
    body_rate_radps: FloatArray
    body_accel_radps2: FloatArray
    torque_nm: FloatArray
    rotor_speed_sq: FloatArray
    rotor_speed_radps: FloatArray
    rotor_feasible: BoolArray
    tilt_rad: FloatArray
    roll_rad: FloatArray
    pitch_rad: FloatArray
    yaw_rad: FloatArray
    heading_alternate: BoolArray
    frame: Frame = "enu"
    t_s: FloatArray | None = field(default=None)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.thrust_n.shape[0])

    @property
    def feasible(self) -> BoolArray:
        """(N,) every rotor within its speed limits."""
        return np.all(self.rotor_feasible, axis=1)


def _dynamics(
    flat: FlatOutputs,
    vehicle: Vehicle,
    heading: Heading,
    heading_tol: float,
    gyroscopic: bool,
    free_fall_tol: float,
) -> _Dynamics:
    """Attitude, thrust, rates, torque and rotor speeds squared: the body of :func:`flat_state`."""
    if not 0.0 <= heading_tol <= 0.5:
        raise ValueError(f"heading_tol must be in [0, 0.5], got {heading_tol}")
    s = 1.0 if flat.frame == "enu" else -1.0  # world up is s·e_z; the body thrust axis is s·e_z too
    m = vehicle.mass_kg
    g = vehicle.gravity_mps2
    k = vehicle.linear_drag_coeff
    up = np.array([0.0, 0.0, s])

    # Thrust force vector (world): m·a = f − m·g·up − k·v, and its first two derivatives (eq. 22).
    f = m * (flat.acc_mps2 + g * up) + k * flat.vel_mps
    fd = m * flat.jerk_mps3 + k * flat.acc_mps2
    fdd = m * flat.snap_mps4 + k * flat.jerk_mps3
    thrust = np.linalg.norm(f, axis=1)
    fallen = thrust <= free_fall_tol * vehicle.weight_n
    if np.any(fallen):
        i = int(np.argmax(fallen))
        raise FlatnessSingularity(
            f"free fall {_when(flat, i)}: the commanded acceleration needs a collective thrust of "
            f"{thrust[i]:.3g} N (m(a + g·up) + k·v ≈ 0), so the attitude is undefined there; keep the "
            "acceleration away from free fall, a = −g·up − k·v/m",
            index=i,
            time_s=_time(flat, i),
            kind="free_fall",
        )
    z_t = f / thrust[:, None]  # thrust direction, world
    thrust_rate = _dot(z_t, fd)
    b_z = s * z_t  # eq. 23

    psi = flat.yaw_rad
    c, sn = np.cos(psi), np.sin(psi)
    zero = np.zeros_like(psi)
    h = np.stack([c, sn, zero], axis=1)  # b_n, heading
    h_perp = np.stack([-sn, c, zero], axis=1)  # d b_n / dψ

    cross_a = _cross(b_z, h)
    norm_a = np.linalg.norm(cross_a, axis=1)
    cross_b = _cross(h_perp, b_z)
    norm_b = np.linalg.norm(cross_b, axis=1)
    if heading == "paper":
        alternate = np.zeros(flat.n, dtype=bool)
    elif heading == "alternate":
        alternate = np.ones(flat.n, dtype=bool)
    elif heading == "auto":
        alternate = norm_a < heading_tol
    else:
        raise ValueError(f"heading must be 'auto', 'paper' or 'alternate', got {heading!r}")
    used = np.where(alternate, norm_b, norm_a)
    if np.any(used < _SINGULAR_TOL):
        i = int(np.argmax(used < _SINGULAR_TOL))
        axis = "b_n⊥ = (−sin ψ, cos ψ, 0)" if alternate[i] else "the heading b_n = (cos ψ, sin ψ, 0)"
        raise FlatnessSingularity(
            f"heading undefined {_when(flat, i)}: the thrust axis is parallel to {axis}; use heading='auto'",
            index=i,
            time_s=_time(flat, i),
            kind="heading",
        )
    safe_a = np.where(alternate, 1.0, norm_a)[:, None]
    safe_b = np.where(alternate, norm_b, 1.0)[:, None]
    b_y_paper = cross_a / safe_a  # eq. 24
    b_x_alt = cross_b / safe_b
    alt = alternate[:, None]
    b_y = np.where(alt, _cross(b_z, b_x_alt), b_y_paper)
    b_x = np.where(alt, b_x_alt, _cross(b_y_paper, b_z))
    rotation = np.stack([b_x, b_y, b_z], axis=2)  # eq. 25

    # Body rates p, q from ż_t = ω_w × z_t (world ω_w = R ω), ż_t = (ḟ − Ṫ z_t) / T.
    p = -s * _dot(b_y, fd) / thrust
    q = s * _dot(b_x, fd) / thrust
    # Yaw rate from the heading constraint b_k · v = 0 (paper: k = y, v = b_n; alternate: k = x,
    # v = b_n⊥), differentiated: ω_w · (b_k × v) + b_k · v̇ = 0.
    dpsi, ddpsi = flat.yaw_rate_radps[:, None], flat.yaw_acc_radps2[:, None]
    b_k = np.where(alt, b_x, b_y)
    v = np.where(alt, h_perp, h)
    v_d = np.where(alt, -h, h_perp) * dpsi
    v_dd = np.where(alt, -h * ddpsi - h_perp * dpsi**2, h_perp * ddpsi - h * dpsi**2)
    w = _cross(b_k, v)
    w_x, w_y, w_z = _dot(b_x, w), _dot(b_y, w), _dot(b_z, w)
    r = -(_dot(b_k, v_d) + p * w_x + q * w_y) / w_z
    omega = np.stack([p, q, r], axis=1)

    # Angular acceleration: differentiate once more. z̈_t = ω̇_w × z_t + ω_w × (ω_w × z_t) and
    # f̈ = T̈ z_t + 2 Ṫ ż_t + T z̈_t give the first two components; the constraint's second derivative
    # α_w · w + ω_w · (ḃ_k × v) + 2 ω_w · (b_k × v̇) + b_k · v̈ = 0 gives the third.
    alpha_x = -s * _dot(b_y, fdd) / thrust - 2.0 * thrust_rate * p / thrust + r * q
    alpha_y = s * _dot(b_x, fdd) / thrust - 2.0 * thrust_rate * q / thrust - r * p
    omega_w = p[:, None] * b_x + q[:, None] * b_y + r[:, None] * b_z
    b_k_d = _cross(omega_w, b_k)
    rest = _dot(omega_w, _cross(b_k_d, v)) + 2.0 * _dot(omega_w, _cross(b_k, v_d)) + _dot(b_k, v_dd)
    alpha_z = -(rest + alpha_x * w_x + alpha_y * w_y) / w_z
    alpha = np.stack([alpha_x, alpha_y, alpha_z], axis=1)

    torque, rotor_sq = _torque_and_rotors(thrust, omega, alpha, vehicle, s, gyroscopic)
    return _Dynamics(rotation, thrust, thrust_rate, omega, alpha, torque, rotor_sq, alternate)


def flat_state(
    flat: FlatOutputs,
    vehicle: Vehicle,
    *,
    heading: Heading = "auto",
    heading_tol: float = HEADING_TOL,
    gyroscopic: bool = True,
    free_fall_tol: float = FREE_FALL_TOL,
) -> FlatState:
    """The state and inputs of ``vehicle`` flying ``flat`` exactly.

    heading : how R is built from the thrust axis b_z and the heading b_n = (cos ψ, sin ψ, 0):
        ``"paper"`` eq. 24, b_y = b_z × b_n / ‖…‖, b_x = b_y × b_z (singular when b_z ∥ b_n: thrust
        horizontal along the heading, 90° pitch); ``"alternate"`` b_x = b_n⊥ × b_z / ‖…‖, b_y = b_z × b_x
        with b_n⊥ = (−sin ψ, cos ψ, 0) (Z-Y-X yaw = ψ; singular at 90° roll); ``"auto"`` (default) the
        paper's construction, the alternate one where ‖b_z × b_n‖ < ``heading_tol`` (<= 0.5; there
        ‖b_z × b_n⊥‖ > 0.86, so "auto" is never singular). Pitching up to b_z ∥ b_n without roll, the
        two give the same R and the switch is seamless; approached with roll, eq. 24 itself turns fast
        (r ∝ 1/‖b_z × b_n‖) and the switch is a jump. No construction is continuous everywhere.
    gyroscopic : include the rotors' gyroscopic torque ω × h_r (eq. 9's I_r·Ω_r terms), solved together
        with the mixer by fixed-point iteration (it converges in a few steps: h_r is small).
    free_fall_tol : thrust below ``free_fall_tol`` · m·g raises :class:`FlatnessSingularity`.

    Raises :class:`FlatnessSingularity` naming the first sample (and its time, if ``flat.t_s`` is given)
    where the thrust vanishes, or where a forced heading construction is singular.
    """
    dyn = _dynamics(flat, vehicle, heading, heading_tol, gyroscopic, free_fall_tol)
    rotation, rotor_sq = dyn.rotation, dyn.rotor_sq
    rotor_speed = np.where(rotor_sq >= 0.0, np.sqrt(np.maximum(rotor_sq, 0.0)), np.nan)
    lo, hi = vehicle.rotor_speed_min_radps**2, vehicle.rotor_speed_max_radps**2
    feasible = (rotor_sq >= lo) & (rotor_sq <= hi)

    roll, pitch, yaw = _euler_zyx(rotation)
    return FlatState(
        rotation=_frozen(rotation),
        quaternion=_frozen(quaternion_wxyz(rotation, continuous=True)),
        thrust_n=_frozen(dyn.thrust),
        thrust_rate_nps=_frozen(dyn.thrust_rate),
        body_rate_radps=_frozen(dyn.omega),
        body_accel_radps2=_frozen(dyn.alpha),
        torque_nm=_frozen(dyn.torque),
        rotor_speed_sq=_frozen(rotor_sq),
        rotor_speed_radps=_frozen(rotor_speed),
        rotor_feasible=_frozen_bool(feasible),
        tilt_rad=_frozen(_tilt(rotation)),
        roll_rad=_frozen(roll),
        pitch_rad=_frozen(pitch),
        yaw_rad=_frozen(yaw),
        heading_alternate=_frozen_bool(dyn.alternate),
        frame=flat.frame,
        t_s=flat.t_s,
    )


@dataclass(frozen=True, eq=False)
class LimitState:
    """What the limits of a feasibility check read, at N samples (fields as in :class:`FlatState`)."""

    thrust_n: FloatArray
    thrust_rate_nps: FloatArray
    tilt_rad: FloatArray
    body_rate_radps: FloatArray
    body_accel_radps2: FloatArray
    rotor_speed_sq: FloatArray


def limit_state(flat: FlatOutputs, vehicle: Vehicle) -> LimitState:
    """The part of :func:`flat_state` (default options) that feasibility limits read, without the attitude
    representations (quaternion, Euler angles) it does not: the same values, bit for bit."""
    dyn = _dynamics(flat, vehicle, "auto", HEADING_TOL, True, FREE_FALL_TOL)
    return LimitState(dyn.thrust, dyn.thrust_rate, _tilt(dyn.rotation), dyn.omega, dyn.alpha, dyn.rotor_sq)


def _tilt(rotation: FloatArray) -> FloatArray:
    return np.asarray(np.arctan2(np.hypot(rotation[:, 0, 2], rotation[:, 1, 2]), rotation[:, 2, 2]))


@dataclass(frozen=True, eq=False)
class _Dynamics:
    rotation: FloatArray
    thrust: FloatArray
    thrust_rate: FloatArray
    omega: FloatArray
    alpha: FloatArray
    torque: FloatArray
    rotor_sq: FloatArray
    alternate: BoolArray


def trajectory_state(
    traj: Trajectory,
    t: ArrayLike,
    vehicle: Vehicle,
    *,
    heading: Heading = "auto",
    heading_tol: float = HEADING_TOL,
    gyroscopic: bool = True,
    free_fall_tol: float = FREE_FALL_TOL,
) -> FlatState:
    """:func:`flat_state` of ``traj`` sampled at times ``t`` ((N,) s), in the trajectory's frame."""
    return flat_state(
        FlatOutputs.from_trajectory(traj, t),
        vehicle,
        heading=heading,
        heading_tol=heading_tol,
        gyroscopic=gyroscopic,
        free_fall_tol=free_fall_tol,
    )


def mix(thrust_n: ArrayLike, torque_nm: ArrayLike, vehicle: Vehicle, frame: Frame = "enu") -> FloatArray:
    """Rotor speeds squared (N, 4), rad²/s², for collective thrust (N,) N and body torque (N, 3) N·m.

    Eq. 16, the inverse of eq. 7 (U1 = bΣΩ², U2 = b(Ω4² − Ω2²), U3 = b(Ω3² − Ω1²),
    U4 = d(Ω4² + Ω2² − Ω3² − Ω1²), torque about FLU axes = (l·U2, l·U3, U4)); NED torques are about FRD
    axes and are mapped to FLU, (τx, −τy, −τz), so rotor i is the same physical rotor in both frames.
    Not clipped: the result may be negative or beyond the limits.
    """
    thrust = np.asarray(thrust_n, dtype=float)
    tau = np.asarray(torque_nm, dtype=float)
    s = 1.0 if frame == "enu" else -1.0
    b, d, arm = vehicle.thrust_factor, vehicle.drag_factor, vehicle.arm_length_m
    total = thrust / b  # Σ Ω²
    roll = tau[..., 0] / (arm * b)  # Ω4² − Ω2²
    pitch = s * tau[..., 1] / (arm * b)  # Ω3² − Ω1²
    yaw = s * tau[..., 2] / d  # Ω2² + Ω4² − Ω1² − Ω3²
    return np.stack(
        [
            0.25 * total - 0.25 * yaw - 0.5 * pitch,
            0.25 * total + 0.25 * yaw - 0.5 * roll,
            0.25 * total - 0.25 * yaw + 0.5 * pitch,
            0.25 * total + 0.25 * yaw + 0.5 * roll,
        ],
        axis=-1,
    )


def quaternion_wxyz(rotation: ArrayLike, *, continuous: bool = False) -> FloatArray:
    """Unit quaternions (N, 4), **w, x, y, z**, of rotation matrices (N, 3, 3) (Shepperd's method).

    Sign: w >= 0, or with ``continuous`` w >= 0 at the first sample and then the sign closest to the
    previous sample.
    """
    R = np.asarray(rotation, dtype=float)
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    # Row i of this symmetric matrix is 4·q_i·q; the row with the largest diagonal is best conditioned.
    rows = np.stack(
        [
            np.stack(
                [1.0 + tr, R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1
            ),
            np.stack(
                [
                    R[:, 2, 1] - R[:, 1, 2],
                    1.0 + 2 * R[:, 0, 0] - tr,
                    R[:, 0, 1] + R[:, 1, 0],
                    R[:, 0, 2] + R[:, 2, 0],
                ],
                1,
            ),
            np.stack(
                [
                    R[:, 0, 2] - R[:, 2, 0],
                    R[:, 0, 1] + R[:, 1, 0],
                    1.0 + 2 * R[:, 1, 1] - tr,
                    R[:, 1, 2] + R[:, 2, 1],
                ],
                1,
            ),
            np.stack(
                [
                    R[:, 1, 0] - R[:, 0, 1],
                    R[:, 0, 2] + R[:, 2, 0],
                    R[:, 1, 2] + R[:, 2, 1],
                    1.0 + 2 * R[:, 2, 2] - tr,
                ],
                1,
            ),
        ],
        axis=1,
    )
    best = np.argmax(np.stack([rows[:, i, i] for i in range(4)], axis=1), axis=1)
    quat = rows[np.arange(R.shape[0]), best]
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    if not continuous:
        return np.where(quat[:, :1] < 0.0, -quat, quat)
    flips = np.ones(quat.shape[0])
    if quat.shape[0]:
        flips[0] = -1.0 if quat[0, 0] < 0.0 else 1.0
        step = np.where(np.sum(quat[1:] * quat[:-1], axis=1) < 0.0, -1.0, 1.0)
        flips[1:] = flips[0] * np.cumprod(step)
    return quat * flips[:, None]


# -- internals ---------------------------------------------------------------------------------------
def _torque_and_rotors(
    thrust: FloatArray,
    omega: FloatArray,
    alpha: FloatArray,
    vehicle: Vehicle,
    s: float,
    gyroscopic: bool,
) -> tuple[FloatArray, FloatArray]:
    """Body torque (N, 3) and rotor speeds squared (N, 4), with the gyroscopic term solved consistently."""
    inertia = np.asarray(vehicle.inertia_kgm2, dtype=float)
    rigid = inertia * alpha + _cross(omega, inertia * omega)  # Euler's equation, eq. 3
    frame: Frame = "enu" if s > 0 else "ned"
    rotor_sq = mix(thrust, rigid, vehicle, frame)
    if not gyroscopic or vehicle.rotor_inertia_kgm2 == 0.0:
        return rigid, rotor_sq
    # ω × h_r with h_r = s·I_r·Ω_r·e_z (body), Ω_r = Ω1 − Ω2 + Ω3 − Ω4 (1, 3 spin counter-clockwise
    # seen from above, along the up axis). Ω_r depends on the rotor speeds, which depend on the torque:
    # iterate; Ω_r moves only at second order with roll/pitch torque, so this contracts fast.
    omega_x_ez = np.stack([omega[:, 1], -omega[:, 0], np.zeros_like(omega[:, 0])], axis=1)
    omega_r = np.zeros_like(thrust)
    torque = rigid
    for _ in range(_GYRO_MAX_ITER):
        torque = rigid + (s * vehicle.rotor_inertia_kgm2 * omega_r)[:, None] * omega_x_ez
        rotor_sq = mix(thrust, torque, vehicle, frame)
        speed = np.sqrt(np.maximum(rotor_sq, 0.0))
        new = speed[:, 0] - speed[:, 1] + speed[:, 2] - speed[:, 3]  # = speed @ spin, without BLAS
        done = np.max(np.abs(new - omega_r), initial=0.0) <= _GYRO_RTOL * vehicle.rotor_speed_max_radps
        omega_r = new
        if done:
            break
    return torque, rotor_sq


def _euler_zyx(R: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Roll, pitch, yaw (N,) rad with R = Rz(yaw) Ry(pitch) Rx(roll) (the paper's R in section 2.1)."""
    roll = np.arctan2(R[:, 2, 1], R[:, 2, 2])
    pitch = np.arctan2(-R[:, 2, 0], np.hypot(R[:, 2, 1], R[:, 2, 2]))
    yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    return roll, pitch, yaw


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Row-wise a × b of (N, 3) arrays: ``np.cross``'s products and differences, without its axis handling
    (a tenth of the cost at these sizes)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.einsum("ij,ij->i", a, b)


def _time(flat: FlatOutputs, i: int) -> float | None:
    return None if flat.t_s is None else float(flat.t_s[i])


def _when(flat: FlatOutputs, i: int) -> str:
    t = _time(flat, i)
    return f"at sample {i}" if t is None else f"at t = {t:.6g} s (sample {i})"


def _frozen(a: ArrayLike) -> FloatArray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def _frozen_bool(a: ArrayLike) -> BoolArray:
    out = np.array(a, dtype=bool)
    out.setflags(write=False)
    return out
