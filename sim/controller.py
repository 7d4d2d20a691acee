"""The paper's controller (§2.2, eqs. 10-16), generalised to any yaw and large angles; NED / FRD.

Position mode (:class:`~sim.interfaces.PositionTarget`)::

    a   = a_ff + Kp·(p_d − p) + Kd·(v_d − v) + Ki·∫(p_d − p)     (eqs. 13-14's "ẍ = ẍ_d + Kd ė + Kp e")
    F   = m·(a − g·e_z) + k·v                                    thrust force wanted (world), drag compensated
    b_z,d = −F/‖F‖,  R_d = [b_x b_y b_z], b_y ∝ b_z × (cos ψ_d, sin ψ_d, 0)   (eqs. 23-25, as gcs.flatness)
    T   = −F_z / R₂₂                                             eq. 10: vertical demand over cos φ·cos θ

eqs. 13-14 are R_d's small-angle roll/pitch: φ_d ≈ (a_x sin ψ − a_y cos ψ)/g, θ_d ≈ (a_x cos ψ + a_y sin ψ)/g
in the paper's ENU/FLU (in NED the signs of θ follow the frame). A target field that is ``None`` is not
commanded: without a position the P and I terms drop (velocity-only targets hold velocity with ``kv``);
without a velocity, v_d = 0 (position-only targets stop at the point); with nothing at all the vehicle
brakes to zero velocity; yaw ``None`` holds the last yaw (integrating ``yaw_rate`` if given).

Attitude (eq. 15 with a quaternion error instead of Euler differences, so it holds at any tilt)::

    q_e = q⁻¹ ⊗ q_d (w >= 0),   e_R = 2·vec(q_e),   e_ω = q_e ⊗ ω_d ⊗ q_e⁻¹ − ω
    τ   = I·(Kp_att·e_R + Kd_att·e_ω) + ω × (I·ω + h_r)                  gyroscopic and Coriolis compensation

For small angles e_R = (φ_e, θ_e, ψ_e) and this is eq. 15 term by term. Attitude mode
(:class:`~sim.interfaces.AttitudeTarget`) tracks the streamed quaternion with the body-rate feed-forward
and T = thrust_norm·4·b·Ω_max² (``None``: hover thrust; no quaternion: rate control only).

Mixer: eq. 16 (eq. 7 inverted, FRD torque mapped to FLU as (τx, −τy, −τz)), then saturation with priority
roll/pitch > collective > yaw: roll/pitch are scaled down only if their spread alone exceeds
[Ω_min², Ω_max²], the collective is shifted to fit them, and the yaw torque is scaled to what is left.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from sim.interfaces import AttitudeTarget, MotorsOff, PositionTarget, Target
from sim.params import ControllerGains, VehicleParams


def quat_from_matrix(R: Sequence[Sequence[float]]) -> tuple[float, float, float, float]:
    """Unit quaternion w, x, y, z (w >= 0) of a rotation matrix (Shepperd's method)."""
    r00, r01, r02 = R[0]
    r10, r11, r12 = R[1]
    r20, r21, r22 = R[2]
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        q = ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    if q[0] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return q


def attitude_from_thrust_axis(
    bz: Sequence[float], yaw_rad: float
) -> tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]:
    """Body axes (b_x, b_y, b_z) in world coordinates from the unit body z axis and the heading (eq. 24).

    b_y = b_z × b_n / ‖…‖, b_x = b_y × b_z with b_n = (cos ψ, sin ψ, 0) — ``gcs.flatness``'s construction;
    where ‖b_z × b_n‖ < 1e-3 the alternate one (b_x ∝ b_n⊥ × b_z) takes over, as its ``heading="auto"``.
    """
    zx, zy, zz = bz
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    yx, yy, yz = -zz * s, zz * c, zx * s - zy * c  # b_z × (c, s, 0)
    n = math.sqrt(yx * yx + yy * yy + yz * yz)
    if n >= 1e-3:
        yx, yy, yz = yx / n, yy / n, yz / n
        xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx
    else:  # b_x = b_n⊥ × b_z, b_n⊥ = (−s, c, 0)
        xx, xy, xz = c * zz, s * zz, -s * zy - c * zx
        n = math.sqrt(xx * xx + xy * xy + xz * xz)
        xx, xy, xz = xx / n, xy / n, xz / n
        yx, yy, yz = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
    return (xx, xy, xz), (yx, yy, yz), (zx, zy, zz)


def _floats(v: Any) -> list[float] | None:
    """A 3-vector as plain floats (``tolist`` is the fast way out of numpy)."""
    if v is None:
        return None
    out = v.tolist() if hasattr(v, "tolist") else list(v)
    return [float(x) for x in out]


class Controller:
    """Position/attitude controller and mixer; ``update`` returns rotor speed commands or ``None`` (off).

    ``dt`` is the controller period (s), used by the integrator and by the yaw-rate integration.
    """

    def __init__(
        self, params: VehicleParams, gains: ControllerGains | None = None, *, dt: float = 0.001
    ) -> None:
        self.p = params
        self.g = gains if gains is not None else ControllerGains()
        self.dt = float(dt)
        b, lb, d = params.thrust_factor, params.thrust_factor * params.arm_length_m, params.drag_factor
        self._inv_b, self._inv_lb, self._inv_d = 1.0 / b, 1.0 / lb, 1.0 / d
        self._lo = params.rotor_speed_min_radps**2
        self._hi = params.rotor_speed_max_radps**2
        g = self.g
        self._kp = (g.kp_xy, g.kp_xy, g.kp_z)
        self._kd = (g.kd_xy, g.kd_xy, g.kd_z)
        self._ki = (g.ki_xy, g.ki_xy, g.ki_z)
        self._kv = (g.kv_xy, g.kv_xy, g.kv_z)
        self._icap = tuple(g.i_limit_mps2 / k if k > 0 else 0.0 for k in self._ki)
        self._tan_tilt = math.tan(g.max_tilt_rad)
        self._min_r22 = 0.5 * math.cos(g.max_tilt_rad)
        self._target: PositionTarget | None = None
        self._tvals: tuple[list[float] | None, ...] = (None, None, None)
        self.reset()

    def reset(self) -> None:
        """Forget integrators, latched yaw and attitude."""
        self.integral = [0.0, 0.0, 0.0]
        self.yaw_hold: float | None = None
        self.rotor_cmd: list[float] | None = None
        self.saturated = False
        # setpoints of the last update (for telemetry: ATTITUDE_TARGET, POSITION_TARGET_LOCAL_NED)
        self.q_sp: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
        self.rate_sp: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.thrust_sp_n = 0.0
        self.acc_sp: tuple[float, float, float] = (0.0, 0.0, 0.0)

    # ------------------------------------------------------------------------------------------
    def update(
        self,
        target: Target,
        pos: Sequence[float],
        vel: Sequence[float],
        q: Sequence[float],
        omega: Sequence[float],
        *,
        landed: bool = False,
    ) -> list[float] | None:
        """Rotor speed commands (rad/s, rotors 1-4) for ``target`` from the (estimated) state."""
        qw, qx, qy, qz = q
        yaw_now = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        if isinstance(target, MotorsOff):
            self.reset()
            return None
        qd: tuple[float, float, float, float] | None
        if isinstance(target, PositionTarget):
            thrust, qd, wd = self._position(target, pos, vel, q, yaw_now, landed)
        elif isinstance(target, AttitudeTarget):
            self.integral = [0.0, 0.0, 0.0]
            self.yaw_hold = None
            thrust, qd, wd = self._attitude_target(target, q)
        else:  # pragma: no cover - Target is a closed union
            raise TypeError(f"unknown target {target!r}")
        tau = self._attitude(q, omega, qd, wd)
        self.thrust_sp_n = thrust
        self.rate_sp = wd
        cmd = self.mix(thrust, tau)
        self.rotor_cmd = cmd
        return cmd

    # -- position --------------------------------------------------------------------------------
    def _position(
        self,
        t: PositionTarget,
        pos: Sequence[float],
        vel: Sequence[float],
        q: Sequence[float],
        yaw_now: float,
        landed: bool,
    ) -> tuple[float, tuple[float, float, float, float], tuple[float, float, float]]:
        g, p = self.g, self.p
        if t is not self._target:  # convert the target's arrays once, not every step
            self._target = t
            self._tvals = (_floats(t.pos_ned_m), _floats(t.vel_ned_mps), _floats(t.acc_ned_mps2))
        pd, vel_d, acc_d = self._tvals
        a = [0.0, 0.0, 0.0] if acc_d is None else list(acc_d)
        kp, kd, ki, kv, cap = self._kp, self._kd, self._ki, self._kv, self._icap
        lim = g.max_accel_mps2
        if pd is not None:
            vd = (0.0, 0.0, 0.0) if vel_d is None else vel_d
            band, vband = g.i_band_m, g.i_vel_band_mps
            integ = self.integral
            frozen = self.saturated
            for i in range(3):
                e = pd[i] - pos[i]
                if landed:
                    integ[i] = 0.0
                elif ki[i] > 0.0 and not frozen and -band < e < band and -vband < vd[i] - vel[i] < vband:
                    ii = integ[i] + e * self.dt
                    integ[i] = cap[i] if ii > cap[i] else -cap[i] if ii < -cap[i] else ii
                fb = kp[i] * e + kd[i] * (vd[i] - vel[i]) + ki[i] * integ[i]
                a[i] += lim if fb > lim else -lim if fb < -lim else fb
        else:
            self.integral = [0.0, 0.0, 0.0]
            # velocity-only target: hold it; nothing commanded: brake; acceleration only: feed it forward
            if vel_d is not None or acc_d is None:
                vd = (0.0, 0.0, 0.0) if vel_d is None else vel_d
                for i in range(3):
                    fb = kv[i] * (vd[i] - vel[i])
                    a[i] += lim if fb > lim else -lim if fb < -lim else fb
        self.acc_sp = (a[0], a[1], a[2])
        # thrust force wanted (world NED): m·a − m·g·e_z + k·v
        m = p.mass_kg
        k = p.linear_drag_coeff
        Fx = m * a[0] + k * vel[0]
        Fy = m * a[1] + k * vel[1]
        Fz = m * (a[2] - p.gravity_mps2) + k * vel[2]
        Fz = min(Fz, -0.05 * p.weight_n)  # never ask for thrust pointing down
        h = math.hypot(Fx, Fy)
        hmax = -Fz * self._tan_tilt
        if h > hmax:
            Fx, Fy = Fx * hmax / h, Fy * hmax / h
        n = math.sqrt(Fx * Fx + Fy * Fy + Fz * Fz)
        bz = (-Fx / n, -Fy / n, -Fz / n)
        # yaw
        if t.yaw_rad is not None:
            self.yaw_hold = float(t.yaw_rad)
        elif self.yaw_hold is None:
            self.yaw_hold = yaw_now
        elif t.yaw_rate_radps is not None:
            self.yaw_hold += float(t.yaw_rate_radps) * self.dt
        bx, by, bz = attitude_from_thrust_axis(bz, self.yaw_hold)
        Rd = ((bx[0], by[0], bz[0]), (bx[1], by[1], bz[1]), (bx[2], by[2], bz[2]))
        qd = quat_from_matrix(Rd)
        self.q_sp = qd
        # eq. 10 with tilt compensation: vertical demand over the current cos φ·cos θ
        qx, qy = q[1], q[2]
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        r22 = max(r22, self._min_r22)
        thrust = -Fz / r22
        yr = 0.0 if t.yaw_rate_radps is None else float(t.yaw_rate_radps)
        wd = (yr * bx[2], yr * by[2], yr * bz[2])  # world yaw rate in the desired body frame
        return thrust, qd, wd

    def _attitude_target(
        self, t: AttitudeTarget, q: Sequence[float]
    ) -> tuple[float, tuple[float, float, float, float] | None, tuple[float, float, float]]:
        p = self.p
        thrust = p.weight_n if t.thrust_norm is None else float(t.thrust_norm) * p.max_thrust_n
        r = t.body_rate_frd_radps
        wd = (0.0, 0.0, 0.0) if r is None else (float(r[0]), float(r[1]), float(r[2]))
        if t.q_wxyz is None:
            return thrust, None, wd
        w, x, y, z = (float(v) for v in t.q_wxyz)
        n = math.sqrt(w * w + x * x + y * y + z * z)
        qd = (w / n, x / n, y / n, z / n)
        self.q_sp = qd
        return thrust, qd, wd

    # -- attitude (eq. 15) -----------------------------------------------------------------------
    def _attitude(
        self,
        q: Sequence[float],
        omega: Sequence[float],
        qd: tuple[float, float, float, float] | None,
        wd: Sequence[float],
    ) -> tuple[float, float, float]:
        g, p = self.g, self.p
        wx, wy, wz = omega
        if qd is None:  # rate control
            ex = ey = ez = 0.0
            dx, dy, dz = wd
        else:
            aw, ax, ay, az = q
            bw, bx, by, bz = qd
            # q_e = conj(q) ⊗ q_d
            ew = aw * bw + ax * bx + ay * by + az * bz
            ex = aw * bx - ax * bw - ay * bz + az * by
            ey = aw * by + ax * bz - ay * bw - az * bx
            ez = aw * bz - ax * by + ay * bx - az * bw
            if ew < 0.0:
                ew, ex, ey, ez = -ew, -ex, -ey, -ez
            # ω_d (desired body frame) in the current body frame: q_e ⊗ ω_d ⊗ q_e⁻¹
            vx, vy, vz = wd
            tx = 2.0 * (ey * vz - ez * vy)
            ty = 2.0 * (ez * vx - ex * vz)
            tz = 2.0 * (ex * vy - ey * vx)
            dx = vx + ew * tx + (ey * tz - ez * ty)
            dy = vy + ew * ty + (ez * tx - ex * tz)
            dz = vz + ew * tz + (ex * ty - ey * tx)
            ex, ey, ez = 2.0 * ex, 2.0 * ey, 2.0 * ez
        ax_ = g.kp_att_rp * ex + g.kd_att_rp * (dx - wx)
        ay_ = g.kp_att_rp * ey + g.kd_att_rp * (dy - wy)
        az_ = g.kp_att_yaw * ez + g.kd_att_yaw * (dz - wz)
        Ix, Iy, Iz = p.inertia_kgm2
        o = self.rotor_cmd
        hr = 0.0 if o is None else -p.rotor_inertia_kgm2 * (o[0] - o[1] + o[2] - o[3])
        Lx, Ly, Lz = Ix * wx, Iy * wy, Iz * wz + hr
        return (
            Ix * ax_ + (wy * Lz - wz * Ly),
            Iy * ay_ + (wz * Lx - wx * Lz),
            Iz * az_ + (wx * Ly - wy * Lx),
        )

    # -- mixer (eq. 16) --------------------------------------------------------------------------
    def mix(self, thrust_n: float, torque_frd: Sequence[float]) -> list[float]:
        """Rotor speeds (rad/s) for collective thrust (N) and FRD torque (N·m), saturated (see module)."""
        S = thrust_n * self._inv_b * 0.25
        A = torque_frd[0] * self._inv_lb * 0.5  # (Ω4² − Ω2²)/2
        B = -torque_frd[1] * self._inv_lb * 0.5  # (Ω3² − Ω1²)/2, FLU pitch
        C = -torque_frd[2] * self._inv_d * 0.25  # (Ω2² + Ω4² − Ω1² − Ω3²)/4, FLU yaw
        lo, hi = self._lo, self._hi
        span = hi - lo
        sat = False
        # roll/pitch spread: rotors 1, 3 differ by 2B; 2, 4 by 2A; the pairs share S
        m = max(abs(A), abs(B))
        if 2.0 * m > span:
            f = span / (2.0 * m)
            A, B, m = A * f, B * f, m * f
            sat = True
        if S - m < lo:
            S, sat = lo + m, True
        elif S + m > hi:
            S, sat = hi - m, True
        w1, w2, w3, w4 = S - B, S - A, S + B, S + A
        if C != 0.0:  # scale yaw into what is left: rotors 1, 3 get −C, 2, 4 get +C
            room = (
                min(w2 - lo, w4 - lo, hi - w1, hi - w3)
                if C < 0.0
                else min(hi - w2, hi - w4, w1 - lo, w3 - lo)
            )
            room = max(room, 0.0)
            if abs(C) > room:
                C = room if C > 0.0 else -room
                sat = True
            w1, w2, w3, w4 = w1 - C, w2 + C, w3 - C, w4 + C
        self.saturated = sat
        return [
            math.sqrt(min(max(w1, lo), hi)),
            math.sqrt(min(max(w2, lo), hi)),
            math.sqrt(min(max(w3, lo), hi)),
            math.sqrt(min(max(w4, lo), hi)),
        ]
