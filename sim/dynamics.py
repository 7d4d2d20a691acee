"""The paper's nonlinear quadrotor model (eqs. 1-9) in world NED / body FRD, fixed-step RK4.

State: position and velocity (world NED), attitude quaternion w, x, y, z (body FRD → world NED, normalised
after every step), body rates ω (FRD) and the four rotor speeds Ω (rad/s). Per rotor thrust b·Ω² along
body −z and reaction torque d·Ω²; eq. 7 gives the torque about the paper's FLU axes, (l·U2, l·U3, U4),
which is (l·U2, −l·U3, −U4) about FRD (the same mapping as ``gcs.flatness``):

    τ_x = l·b(Ω4² − Ω2²)    τ_y = l·b(Ω1² − Ω3²)    τ_z = d(Ω1² + Ω3² − Ω2² − Ω4²)      (FRD)

Newton-Euler (eqs. 3-6) with the rotor gyroscopic term of eq. 9 and linear drag against the air:

    m·v̇ = −T·R·e_z + m·g·e_z − k·(v − w_air)
    I·ω̇ = τ − ω × (I·ω + h_r),   h_r = −I_r·(Ω1 − Ω2 + Ω3 − Ω4)·e_z   (rotors 1, 3 spin CCW from above)
    q̇ = ½ q ⊗ (0, ω),   Ω̇_i = (Ω_cmd,i − Ω_i) / τ_m

Commands are clipped to [Ω_min, Ω_max]; disarmed (``step(None)``) every rotor is at 0 at once. With a
:class:`BatterySag` the rotor speed a command gives falls as sqrt(s), s the thrust scale after so much
armed time, so thrust and reaction torque for a command fall by s (the controller is not told).
Ground: the plane z = 0 (NED, z >= 0 is below ground). The vehicle cannot sink below it; touching it
kills the downward velocity, and while the upward thrust component is below the weight it rests there:
velocity and body rates zero, attitude levelled to its yaw, ``landed`` true. Enough thrust lifts it off.

The inner loop is plain Python floats: for 3-vectors that is several times faster than numpy.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sim.interfaces import TruthState
from sim.params import VehicleParams

_BLOCK = 1024  # normal deviates drawn per Generator call (batched: one call per 1024 steps)


class Wind:
    """Air velocity (world NED, m/s): a steady vector plus Ornstein-Uhlenbeck gusts per axis.

    The gust g of each axis follows dg = −g/τ_g·dt + σ·sqrt(2/τ_g)·dW (stationary standard deviation σ),
    discretised exactly: g ← a·g + σ·sqrt(1 − a²)·n, a = exp(−dt/τ_g), n ~ N(0, 1) from ``rng``.
    """

    def __init__(
        self,
        steady_ned_mps: Sequence[float] = (0.0, 0.0, 0.0),
        gust_sd_mps: float | Sequence[float] = 0.0,
        gust_time_constant_s: float = 2.0,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.steady = tuple(float(v) for v in steady_ned_mps)
        if len(self.steady) != 3:
            raise ValueError("steady_ned_mps: expected three components (north, east, down)")
        sd = (gust_sd_mps,) * 3 if isinstance(gust_sd_mps, int | float) else tuple(gust_sd_mps)
        self.gust_sd = tuple(float(v) for v in sd)
        if len(self.gust_sd) != 3 or any(v < 0 for v in self.gust_sd):
            raise ValueError("gust_sd_mps: expected one or three values >= 0")
        if gust_time_constant_s <= 0:
            raise ValueError("gust_time_constant_s: must be > 0")
        if any(self.gust_sd) and rng is None:
            raise ValueError("rng: gusts need a numpy Generator (randomness is always injected)")
        self.tau = float(gust_time_constant_s)
        self.rng = rng
        self.gust = [0.0, 0.0, 0.0]
        self._noise: list[float] = []
        self._i = 0
        self._dt = -1.0
        self._a = 0.0
        self._c = (0.0, 0.0, 0.0)

    @property
    def gusty(self) -> bool:
        return any(self.gust_sd)

    def advance(self, dt: float) -> tuple[float, float, float]:
        """Advance the gusts by dt and return the air velocity."""
        if self.gusty:
            if dt != self._dt:
                self._dt = dt
                self._a = math.exp(-dt / self.tau)
                r = math.sqrt(1.0 - self._a * self._a)
                self._c = (self.gust_sd[0] * r, self.gust_sd[1] * r, self.gust_sd[2] * r)
            if self._i + 3 > len(self._noise):
                assert self.rng is not None
                self._noise = self.rng.standard_normal(3 * _BLOCK).tolist()
                self._i = 0
            n, i, a, c, g = self._noise, self._i, self._a, self._c, self.gust
            g[0] = a * g[0] + c[0] * n[i]
            g[1] = a * g[1] + c[1] * n[i + 1]
            g[2] = a * g[2] + c[2] * n[i + 2]
            self._i = i + 3
        s, g = self.steady, self.gust
        return (s[0] + g[0], s[1] + g[1], s[2] + g[2])


class WindModel(Protocol):
    """What :class:`Dynamics` needs of a wind: the air velocity (world NED, m/s) before the first step and
    over each step (``advance`` is called once per physics step). :class:`Wind` and
    ``sim.wind.ScenarioWind`` are two."""

    @property
    def steady(self) -> Sequence[float]: ...

    def advance(self, dt: float) -> Sequence[float]: ...


@dataclass(frozen=True)
class BatterySag:
    """A sagging battery: the thrust (and reaction torque) the motors give for a command is scaled by
    s(t) = 1 − ``fraction``·min(1, t/``over_s``), t the armed (motors running) time; ``over_s`` = 0 sags
    at once. The physics realises it as rotor speeds sqrt(s) times the command's."""

    fraction: float
    over_s: float = 60.0

    def __post_init__(self) -> None:
        if not (0.0 <= self.fraction < 1.0 and math.isfinite(self.over_s) and self.over_s >= 0.0):
            raise ValueError(f"BatterySag: fraction in [0, 1) and over_s >= 0 expected, got {self}")

    def thrust_scale(self, armed_s: float) -> float:
        """s after ``armed_s`` seconds of armed time."""
        if self.over_s <= 0.0 or armed_s >= self.over_s:
            return 1.0 - self.fraction
        return 1.0 - self.fraction * armed_s / self.over_s


def rotation_matrix(q: Sequence[float]) -> list[list[float]]:
    """Body → world rotation matrix (rows) of a unit quaternion w, x, y, z."""
    w, x, y, z = q
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]


def yaw_of(q: Sequence[float]) -> float:
    """Z-Y-X Euler yaw (rad, NED: clockwise from north seen from above) of a quaternion w, x, y, z."""
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _make_rk4(p: VehicleParams) -> Callable[..., list[float]]:
    """One RK4 step of the 17-float state, constants bound in the closure (fast local lookups)."""
    m_inv = 1.0 / p.mass_kg
    g = p.gravity_mps2
    km = p.linear_drag_coeff / p.mass_kg
    b = p.thrust_factor
    lb = p.arm_length_m * p.thrust_factor
    d = p.drag_factor
    Ix, Iy, Iz = p.inertia_kgm2
    iIx, iIy, iIz = 1.0 / Ix, 1.0 / Iy, 1.0 / Iz
    Ir = p.rotor_inertia_kgm2
    tau_m = p.motor_time_constant_s
    lag = 1.0 / tau_m if tau_m > 0 else 0.0

    def f(s: list[float], c: Sequence[float], air: Sequence[float]) -> tuple[float, ...]:
        _, _, _, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz, o1, o2, o3, o4 = s
        s1, s2, s3, s4 = o1 * o1, o2 * o2, o3 * o3, o4 * o4
        tm = b * (s1 + s2 + s3 + s4) * m_inv
        # thrust along −b_z: −(third column of R)
        ax = -tm * 2.0 * (qx * qz + qw * qy) - km * (vx - air[0])
        ay = -tm * 2.0 * (qy * qz - qw * qx) - km * (vy - air[1])
        az = -tm * (1.0 - 2.0 * (qx * qx + qy * qy)) + g - km * (vz - air[2])
        Lx = Ix * wx
        Ly = Iy * wy
        Lz = Iz * wz - Ir * (o1 - o2 + o3 - o4)
        dwx = (lb * (s4 - s2) - (wy * Lz - wz * Ly)) * iIx
        dwy = (lb * (s1 - s3) - (wz * Lx - wx * Lz)) * iIy
        dwz = (d * (s1 + s3 - s2 - s4) - (wx * Ly - wy * Lx)) * iIz
        return (
            vx,
            vy,
            vz,
            ax,
            ay,
            az,
            -0.5 * (qx * wx + qy * wy + qz * wz),
            0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy - qx * wz + qz * wx),
            0.5 * (qw * wz + qx * wy - qy * wx),
            dwx,
            dwy,
            dwz,
            (c[0] - o1) * lag,
            (c[1] - o2) * lag,
            (c[2] - o3) * lag,
            (c[3] - o4) * lag,
        )

    def rk4(s: list[float], c: Sequence[float], air: Sequence[float], h: float) -> list[float]:
        h2 = 0.5 * h
        k1 = f(s, c, air)
        k2 = f([a + h2 * r for a, r in zip(s, k1, strict=True)], c, air)
        k3 = f([a + h2 * r for a, r in zip(s, k2, strict=True)], c, air)
        k4 = f([a + h * r for a, r in zip(s, k3, strict=True)], c, air)
        h6 = h / 6.0
        return [
            a + h6 * (r1 + 2.0 * (r2 + r3) + r4) for a, r1, r2, r3, r4 in zip(s, k1, k2, k3, k4, strict=True)
        ]

    return rk4


class Dynamics:
    """Rigid body + rotors of :mod:`sim.dynamics`, integrated with fixed-step RK4 (default 1 kHz).

    ``step(rotor_cmd)`` advances one step with the commanded rotor speeds (rad/s, rotors 1-4, clipped to
    [Ω_min, Ω_max], held over the step) or ``None`` for motors off. ``wind`` supplies the air velocity,
    ``battery`` (optional) scales the rotors' response to commands with the armed time ``armed_s``.
    """

    def __init__(
        self,
        params: VehicleParams,
        *,
        dt: float = 0.001,
        wind: WindModel | None = None,
        battery: BatterySag | None = None,
    ) -> None:
        if not dt > 0:
            raise ValueError(f"dt: must be > 0, got {dt}")
        self.params = params
        self.dt = float(dt)
        self.wind = wind
        self.battery = battery
        self.armed_s = 0.0
        self._rk4 = _make_rk4(params)
        self._om_min = params.rotor_speed_min_radps
        self._om_max = params.rotor_speed_max_radps
        tau = params.motor_time_constant_s
        self._decay = math.exp(-self.dt / tau) if tau > 0 else 0.0
        self.air: Sequence[float] = tuple(wind.steady) if wind is not None else (0.0, 0.0, 0.0)
        self.steps = 0
        self.t0 = 0.0
        self.reset()

    # -- state -----------------------------------------------------------------------------------
    def reset(
        self,
        pos_ned_m: Sequence[float] = (0.0, 0.0, 0.0),
        vel_ned_mps: Sequence[float] = (0.0, 0.0, 0.0),
        q_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
        omega_frd_radps: Sequence[float] = (0.0, 0.0, 0.0),
        rotor_speed_radps: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
        t_s: float = 0.0,
    ) -> None:
        """Set the state; on or below the ground with too little thrust it starts landed. The battery (if
        any) starts full: ``armed_s`` = 0."""
        q = [float(v) for v in q_wxyz]
        n = math.sqrt(sum(v * v for v in q))
        self.s: list[float] = [
            *(float(v) for v in pos_ned_m),
            *(float(v) for v in vel_ned_mps),
            *(v / n for v in q),
            *(float(v) for v in omega_frd_radps),
            *(float(v) for v in rotor_speed_radps),
        ]
        if len(self.s) != 17:
            raise ValueError(
                "reset: expected position (3), velocity (3), quaternion (4), rates (3), rotors (4)"
            )
        self.t0 = float(t_s)
        self.steps = 0
        self.armed_s = 0.0
        self.armed = any(self.s[13:17])
        self.landed = False
        self._contact()

    @property
    def t_s(self) -> float:
        return self.t0 + self.steps * self.dt

    @property
    def thrust_n(self) -> float:
        """Collective thrust b·ΣΩ² of the actual rotor speeds, N."""
        o = self.s[13:17]
        return self.params.thrust_factor * (o[0] * o[0] + o[1] * o[1] + o[2] * o[2] + o[3] * o[3])

    def truth(self) -> TruthState:
        s = self.s
        return TruthState(
            t_s=self.t_s,
            pos_ned_m=np.array(s[0:3]),
            vel_ned_mps=np.array(s[3:6]),
            q_wxyz=np.array(s[6:10]),
            omega_frd_radps=np.array(s[10:13]),
            rotor_speed_radps=np.array(s[13:17]),
            landed=self.landed,
        )

    def specific_force_frd(self, R: list[list[float]] | None = None) -> tuple[float, float, float]:
        """What an ideal accelerometer reads, m/s² body FRD: (thrust + drag [+ ground reaction]) / m.

        ``R``: the current rotation matrix, if the caller has it already."""
        s = self.s
        if self.landed:  # the ground holds the weight: −g along world z, level body
            g = self.params.gravity_mps2
            return (0.0, 0.0, -g)
        km = self.params.linear_drag_coeff / self.params.mass_kg
        a = self.air
        dx, dy, dz = -km * (s[3] - a[0]), -km * (s[4] - a[1]), -km * (s[5] - a[2])
        # world → body: Rᵀ·d
        if R is None:
            R = rotation_matrix(s[6:10])
        return (
            R[0][0] * dx + R[1][0] * dy + R[2][0] * dz,
            R[0][1] * dx + R[1][1] * dy + R[2][1] * dz,
            R[0][2] * dx + R[1][2] * dy + R[2][2] * dz - self.thrust_n / self.params.mass_kg,
        )

    # -- stepping ----------------------------------------------------------------------------------
    def step(self, rotor_cmd: Sequence[float] | None) -> None:
        """Advance one step of ``dt`` with rotor speed commands (rad/s) or ``None`` (motors off)."""
        s = self.s
        if rotor_cmd is None:
            self.armed = False
            s[13] = s[14] = s[15] = s[16] = 0.0
            c: Sequence[float] = (0.0, 0.0, 0.0, 0.0)
        else:
            self.armed = True
            lo, hi = self._om_min, self._om_max
            c = [lo if v < lo else hi if v > hi else v for v in rotor_cmd]
            if self.battery is not None:
                r = math.sqrt(self.battery.thrust_scale(self.armed_s))
                c = [r * v for v in c]
            self.armed_s += self.dt
        if self.wind is not None:
            self.air = self.wind.advance(self.dt)
        if self.landed and not self._lifts(c):
            # resting: only the motors move (exact first-order lag)
            k = self._decay
            for i in range(4):
                s[13 + i] = c[i] + (s[13 + i] - c[i]) * k
        else:
            if self._decay == 0.0:  # ideal motors
                s[13:17] = c
            s = self._rk4(s, c, self.air, self.dt)
            qw, qx, qy, qz = s[6:10]
            n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            s[6], s[7], s[8], s[9] = qw * n, qx * n, qy * n, qz * n
            self.s = s
            self.landed = False
            if s[2] >= 0.0:
                self._contact()
        self.steps += 1

    def _lifts(self, c: Sequence[float]) -> bool:
        """Whether the rotors (after this step's lag) push up harder than the weight (level on the ground)."""
        k = self._decay
        b = self.params.thrust_factor
        t = 0.0
        for i in range(4):
            o = c[i] + (self.s[13 + i] - c[i]) * k
            t += b * o * o
        return t > self.params.weight_n

    def _contact(self) -> None:
        s = self.s
        if s[2] < 0.0:
            return
        s[2] = 0.0
        if s[5] > 0.0:
            s[5] = 0.0
        R22 = 1.0 - 2.0 * (s[7] * s[7] + s[8] * s[8])
        if self.thrust_n * R22 <= self.params.weight_n:  # rests: stop, level out keeping the yaw
            psi = yaw_of(s[6:10])
            s[3] = s[4] = s[5] = 0.0
            s[6], s[7], s[8], s[9] = math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)
            s[10] = s[11] = s[12] = 0.0
            self.landed = True
