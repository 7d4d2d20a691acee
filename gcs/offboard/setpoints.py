"""Setpoints for offboard flight: the trajectory's flatness feed-forward, corrected by an outer loop.

Two modes (MAVLink, NED/FRD):
- **attitude** — SET_ATTITUDE_TARGET: quaternion, body-rate feed-forward and normalised thrust. The
  reference acceleration is corrected by a PD on the position/velocity error of the filtered telemetry and
  by the disturbance observer's estimate (gcs.offboard.disturbance),
  ``a = a_ref + Kp (p_ref − p̂) + Kd (v_ref − v̂) − d̂``, and differential flatness (gcs.flatness) turns the
  corrected acceleration, with the reference jerk and yaw and the estimated drag ``ĉ·m``, into attitude,
  rates and thrust. Thrust in newtons becomes 0..1 through the vehicle's thrust model and the estimated
  thrust scale (``thrust_n / (ŝ · max_thrust_n)``). Without an estimate (before gcs commands) the drag is
  the feed-forward's prior: the vehicle file's when it describes the vehicle, else none.
- **position** — SET_POSITION_TARGET_LOCAL_NED: position, velocity and acceleration feed-forward, yaw and
  yaw rate (the vehicle's own position controller closes the loop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.frames import body_to_frd, rotation_to_ned_frd, vec_to_ned, yaw_rate_to_ned, yaw_to_ned
from gcs.link import messages
from gcs.offboard.disturbance import Correction
from gcs.offboard.instant import InstantSampler, attitude, quaternion_wxyz
from gcs.offboard.thrust import ThrustModel
from gcs.planning.trajectory import Trajectory
from gcs.vehicle import Vehicle

FloatArray = np.ndarray


@dataclass(frozen=True)
class OuterLoopGains:
    """PD on position and velocity error, per axis (1/s², 1/s); defaults suit the bundled vehicle."""

    kp: float = 4.0
    kd: float = 3.0
    max_correction_mps2: float = 5.0
    max_disturbance_mps2: float = 4.0  # the estimated disturbance is used up to this (beyond: an abort)


@dataclass(frozen=True)
class Setpoint:
    """One setpoint, in MAVLink frames: world NED, body FRD, quaternion w, x, y, z (FRD → NED)."""

    t_traj_s: float
    pos_ned_m: FloatArray
    vel_ned_mps: FloatArray
    acc_ned_mps2: FloatArray
    yaw_rad: float
    yaw_rate_radps: float
    q_wxyz: FloatArray
    body_rate_radps: FloatArray
    thrust_norm: float
    thrust_n: float
    # attitude mode: the specific thrust commanded under the model (NED, N/kg: thrust_norm × full thrust /
    # mass along body −z), what the disturbance observer takes as the input; and whether the command
    # saturated (thrust clipped, the correction at its limit)
    specific_thrust_ned: FloatArray | None = None
    saturated: bool = False

    def record(self, stamp: dict[str, int], mode: str) -> dict[str, object]:
        """The ``gcs.Setpoint`` message of the recorder."""
        return {
            "timestamp": stamp,
            "mode": mode,
            "t_traj_s": self.t_traj_s,
            "pos_ned_m": self.pos_ned_m.tolist(),
            "vel_ned_mps": self.vel_ned_mps.tolist(),
            "acc_ned_mps2": self.acc_ned_mps2.tolist(),
            "yaw_rad": self.yaw_rad,
            "yaw_rate_radps": self.yaw_rate_radps,
            "q_wxyz": self.q_wxyz.tolist(),
            "body_rate_radps": self.body_rate_radps.tolist(),
            "thrust_norm": self.thrust_norm,
        }


class SetpointGenerator:
    """Setpoints along ``traj`` for ``vehicle`` (its mass and thrust limits enter the flatness).

    ``drag_n_per_mps``: the air drag of the feed-forward before the observer has an estimate (the vehicle
    file's when it describes the vehicle; default: the file's)."""

    def __init__(
        self,
        traj: Trajectory,
        vehicle: Vehicle,
        gains: OuterLoopGains | None = None,
        *,
        attitude: bool = True,
        thrust_model: ThrustModel | None = None,
        drag_n_per_mps: float | None = None,
    ) -> None:
        self.traj = traj
        self.vehicle = vehicle
        self.gains = gains or OuterLoopGains()
        self.frame = traj.frame
        self.attitude = attitude  # False: position targets only; flatness (attitude, thrust) is skipped
        self.thrust_model = thrust_model or ThrustModel.from_vehicle(vehicle)
        self.drag_n_per_mps = vehicle.linear_drag_coeff if drag_n_per_mps is None else drag_n_per_mps
        self._sampler = InstantSampler(traj)

    def setpoint(
        self,
        t: float,
        est_pos_ned_m: FloatArray | None = None,
        est_vel_ned_mps: FloatArray | None = None,
        correction: Correction | None = None,
    ) -> Setpoint:
        """The setpoint at trajectory time ``t``; with an estimate, the acceleration is PD-corrected; with a
        ``correction`` (attitude mode), the disturbance, thrust scale and drag estimated are flown."""
        ref = self._sampler.at(t)
        p_ref = vec_to_ned(ref.pos_m, self.frame)
        v_ref = vec_to_ned(ref.vel_mps, self.frame)
        a_cmd = vec_to_ned(ref.acc_mps2, self.frame)
        g = self.gains
        saturated = False
        if est_pos_ned_m is not None and est_vel_ned_mps is not None:
            corr = g.kp * (p_ref - est_pos_ned_m) + g.kd * (v_ref - est_vel_ned_mps)
            norm = float(np.linalg.norm(corr))
            if norm > g.max_correction_mps2:
                corr = corr * (g.max_correction_mps2 / norm)
                saturated = True
            a_cmd = a_cmd + corr
        yaw_ned = float(yaw_to_ned(ref.yaw_rad, self.frame))
        yaw_rate_ned = float(yaw_rate_to_ned(ref.yaw_rate_radps, self.frame))
        if not self.attitude:
            return Setpoint(
                t_traj_s=float(t), pos_ned_m=p_ref, vel_ned_mps=v_ref, acc_ned_mps2=a_cmd,
                yaw_rad=yaw_ned, yaw_rate_radps=yaw_rate_ned,
                q_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), body_rate_radps=np.zeros(3),
                thrust_norm=0.0, thrust_n=0.0,
            )  # fmt: skip
        drag = self.drag_n_per_mps
        scale = 1.0
        if correction is not None:
            d = correction.disturbance_ned_mps2
            d_norm = float(np.linalg.norm(d))
            if d_norm > g.max_disturbance_mps2:
                d = d * (g.max_disturbance_mps2 / d_norm)
            a_cmd = a_cmd - d
            drag = correction.drag_per_mass_per_s * self.vehicle.mass_kg
            scale = correction.thrust_scale
        # Flatness in the mission frame: the corrected acceleration back in it (ENU↔NED is its own inverse).
        a_frame = vec_to_ned(a_cmd, self.frame)
        att = attitude(ref.vel_mps, (float(a_frame[0]), float(a_frame[1]), float(a_frame[2])), ref.jerk_mps3,
                       ref.yaw_rad, ref.yaw_rate_radps, self.vehicle, self.frame, drag)  # fmt: skip
        r_ned_frd = rotation_to_ned_frd(np.array(att.rotation), self.frame)
        q = np.array(quaternion_wxyz(r_ned_frd.tolist()))
        rates_frd = body_to_frd(np.array(att.body_rate_radps), self.frame)
        wanted = att.thrust_n / (scale * self.thrust_model.max_thrust_n)
        thrust_norm = min(max(wanted, 0.0), 1.0)
        # What the model says the command gives: thrust_norm × full thrust / mass along body −z (NED).
        specific = r_ned_frd[:, 2] * (-thrust_norm * self.thrust_model.max_thrust_n / self.vehicle.mass_kg)
        return Setpoint(
            t_traj_s=float(t),
            pos_ned_m=p_ref,
            vel_ned_mps=v_ref,
            acc_ned_mps2=a_cmd,
            yaw_rad=yaw_ned,
            yaw_rate_radps=yaw_rate_ned,
            q_wxyz=q,
            body_rate_radps=rates_frd,
            thrust_norm=thrust_norm,
            thrust_n=att.thrust_n,
            specific_thrust_ned=specific,
            saturated=saturated or thrust_norm != wanted,
        )


def attitude_target_message(
    sp: Setpoint, time_boot_ms: int, target_system: int, target_component: int
) -> object:
    """SET_ATTITUDE_TARGET (82) with attitude, body-rate feed-forward and normalised thrust."""
    return messages.attitude_target(
        sp.q_wxyz, sp.body_rate_radps, sp.thrust_norm, time_boot_ms, target_system, target_component
    )


def position_target_message(
    sp: Setpoint,
    time_boot_ms: int,
    target_system: int,
    target_component: int,
    *,
    origin_ned_m: FloatArray | None = None,
) -> object:
    """SET_POSITION_TARGET_LOCAL_NED (84) with position, velocity and acceleration, yaw and yaw rate; the
    position is the mission's plus ``origin_ned_m``, the mission origin in the vehicle's local frame."""
    p = sp.pos_ned_m if origin_ned_m is None else sp.pos_ned_m + origin_ned_m
    return messages.position_target(p, sp.vel_ned_mps, sp.acc_ned_mps2, sp.yaw_rad, sp.yaw_rate_radps,
                                    time_boot_ms, target_system, target_component)  # fmt: skip


def position_hold_message(
    pos_ned_m: FloatArray, yaw_rad: float | None, time_boot_ms: int, target_system: int, target_component: int
) -> object:
    """SET_POSITION_TARGET_LOCAL_NED with the position alone (and the yaw, when given): a hold."""
    return messages.position_hold(pos_ned_m, yaw_rad, time_boot_ms, target_system, target_component)
