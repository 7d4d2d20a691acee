"""The simulated vehicle: dynamics + sensors + estimator + controller, stepped at the physics rate.

At every control tick t (see ``control_decimation``): a position/velocity fix taken at t is fused when
one is due (``SensorConfig.pos_rate_hz``), the IMU is sampled, the controller computes rotor commands
**from the estimate** at t (estimated position and velocity, AHRS attitude, gyro rates), the Kalman
filter predicts to the next tick with the accelerometer reading. Every physics step (``dt``, default
1 ms) the dynamics advance one RK4 step with the last rotor commands.

``control_decimation = n`` (default 2) runs the IMU, the prediction and the controller every n-th physics
step, at 1/(n·dt) (default 500 Hz, like a PX4 rate loop), holding the rotor commands in between; the
physics stays at 1/dt. The estimate then runs up to (n − 1)·dt ahead of the truth between control ticks;
``estimate.t_s`` is the instant it refers to. With n = 1 (every step, 1 kHz) the estimate and the truth
always refer to the same instant; tracking is about the same (3.4–3.9 cm RMS on the test trajectory,
depending on the noise draw) and the vehicle runs 24× instead of 35× real time (``benchmarks/sim.py``).

``sensor_latency_s`` delays the position/velocity fixes: a fix taken (of the truth) at tick t is fused
at the first control tick at or after t + latency (the latency is rounded to whole control ticks), as if
it were of then — uncompensated, so the estimate lags the truth. The noise draws do not change.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from sim.controller import Controller
from sim.dynamics import BatterySag, Dynamics, WindModel, rotation_matrix
from sim.estimator import Estimator, EstimatorConfig
from sim.interfaces import Estimate, MotorsOff, Target, TruthState
from sim.params import ControllerGains, VehicleParams
from sim.sensors import SensorConfig, Sensors


class SimVehicle:
    """One simulated quadrotor. ``rng`` feeds every noise source (sensors; the wind has its own)."""

    def __init__(
        self,
        params: VehicleParams,
        gains: ControllerGains | None,
        rng: np.random.Generator,
        wind: WindModel | None = None,
        dt: float = 0.001,
        *,
        sensors: SensorConfig | None = None,
        estimator: EstimatorConfig | None = None,
        control_decimation: int = 2,
        battery: BatterySag | None = None,
        sensor_latency_s: float = 0.0,
    ) -> None:
        if control_decimation < 1:
            raise ValueError(f"control_decimation: must be >= 1, got {control_decimation}")
        if not (math.isfinite(sensor_latency_s) and sensor_latency_s >= 0.0):
            raise ValueError(f"sensor_latency_s: must be a finite number >= 0, got {sensor_latency_s}")
        self.params = params
        self.gains = gains if gains is not None else ControllerGains()
        self.dt = float(dt)
        self.decimation = int(control_decimation)
        ctrl_dt = self.dt * self.decimation
        self.sensor_config = sensors if sensors is not None else SensorConfig()
        self.dynamics = Dynamics(params, dt=self.dt, wind=wind, battery=battery)
        self.sensors = Sensors(self.sensor_config, rng)
        self.estimator = Estimator(self.sensor_config, ctrl_dt, estimator, params.gravity_mps2)
        self.controller = Controller(params, self.gains, dt=ctrl_dt)
        # fixes arrive on control ticks: their period is rounded to whole ticks
        ticks = max(1, round(1.0 / (self.sensor_config.pos_rate_hz * ctrl_dt)))
        self._fix_steps = ticks * self.decimation
        self._latency_steps = round(sensor_latency_s / ctrl_dt) * self.decimation
        self.sensor_latency_s = self._latency_steps * self.dt  # as applied (whole control ticks)
        self._fixes: deque[tuple[int, tuple[tuple[float, float, float], tuple[float, float, float]]]] = (
            deque()
        )
        self._ctrl_dt = ctrl_dt
        self._cmd: list[float] | None = None
        self._gyro: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._k = 0
        self._kf_step = 0  # the physics step the filter's state refers to
        self._truth: TruthState | None = None
        self._estimate: Estimate | None = None

    def reset(
        self,
        pos_ned_m: Sequence[float] = (0.0, 0.0, 0.0),
        yaw_rad: float = 0.0,
        *,
        vel_ned_mps: Sequence[float] = (0.0, 0.0, 0.0),
        hovering: bool = False,
    ) -> None:
        """Place the vehicle (level, at rest or ``hovering`` with rotors at hover speed); the estimator
        restarts at that state with its initial covariance."""
        h = self.params.hover_rotor_speed_radps if hovering else 0.0
        q = (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))
        self.dynamics.reset(pos_ned_m, vel_ned_mps, q, (0.0, 0.0, 0.0), (h, h, h, h))
        p = tuple(float(v) for v in pos_ned_m)
        v = tuple(float(x) for x in vel_ned_mps)
        self.estimator.reset((p[0], p[1], p[2]), (v[0], v[1], v[2]))
        self.controller.reset()
        self._cmd = [h] * 4 if hovering else None
        self._k = 0
        self._kf_step = 0
        self._fixes.clear()
        self._truth = self._estimate = None

    @property
    def t_s(self) -> float:
        return self.dynamics.t_s

    @property
    def truth(self) -> TruthState:
        """Ground truth now (built once per step; the arrays are fresh copies)."""
        if self._truth is None:
            self._truth = self.dynamics.truth()
        return self._truth

    @property
    def estimate(self) -> Estimate:
        """The onboard estimate now (built once per step)."""
        if self._estimate is None:
            t = self.dynamics.t0 + self._kf_step * self.dt
            self._estimate = self.estimator.estimate(t, self.dynamics.s[6:10], self._gyro)
        return self._estimate

    @property
    def rotor_command_radps(self) -> list[float] | None:
        """The controller's last rotor speed commands (rad/s; None: motors off), before the physics'
        clipping and battery."""
        return None if self._cmd is None else list(self._cmd)

    @property
    def landed(self) -> bool:
        return self.dynamics.landed

    def step(self, target: Target) -> None:
        """Advance one physics step (``dt``) flying ``target``."""
        dyn = self.dynamics
        k = self._k
        if k % self.decimation == 0:
            est = self.estimator
            if k % self._fix_steps == 0:  # a fix taken now, fused into the estimate of now (or later)
                self._fixes.append((k + self._latency_steps, self.sensors.position(dyn)))
            while self._fixes and self._fixes[0][0] <= k:
                p, v = self._fixes.popleft()[1]
                est.update(p, v)
            q = dyn.s[6:10]
            R = rotation_matrix(q)
            gyro, acc = self.sensors.imu(dyn, self._ctrl_dt, R)
            self._gyro = gyro
            if isinstance(target, MotorsOff):
                self.controller.reset()
                self._cmd = None
            else:
                self._cmd = self.controller.update(target, est.pos, est.vel, q, gyro, landed=dyn.landed)
            est.predict(acc, R)  # to the next control tick
            self._kf_step = k + self.decimation
        dyn.step(self._cmd)
        self._k = k + 1
        self._truth = self._estimate = None

    def advance(self, duration_s: float, target: Target) -> None:
        """Step for ``duration_s`` (rounded to whole steps) with a constant target."""
        for _ in range(round(duration_s / self.dt)):
            self.step(target)
