"""The simulated vehicle: dynamics + sensors + estimator + controller, stepped at the physics rate.

Every physics step (``dt``, default 1 ms), at time t: a position/velocity fix taken at t is fused when
one is due (``SensorConfig.pos_rate_hz``), the IMU is sampled, the controller computes rotor commands
**from the estimate** at t (estimated position and velocity, AHRS attitude, gyro rates), the Kalman
filter predicts to t + dt with the accelerometer reading, and the dynamics advance one RK4 step to
t + dt. So ``estimate`` and ``truth`` always refer to the same instant. ``control_decimation = n``
runs the IMU, prediction and controller every n-th step instead (commands held in between).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sim.controller import Controller
from sim.dynamics import Dynamics, Wind, rotation_matrix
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
        wind: Wind | None = None,
        dt: float = 0.001,
        *,
        sensors: SensorConfig | None = None,
        estimator: EstimatorConfig | None = None,
        control_decimation: int = 1,
    ) -> None:
        if control_decimation < 1:
            raise ValueError(f"control_decimation: must be >= 1, got {control_decimation}")
        self.params = params
        self.gains = gains if gains is not None else ControllerGains()
        self.dt = float(dt)
        self.decimation = int(control_decimation)
        ctrl_dt = self.dt * self.decimation
        self.sensor_config = sensors if sensors is not None else SensorConfig()
        self.dynamics = Dynamics(params, dt=self.dt, wind=wind)
        self.sensors = Sensors(self.sensor_config, rng)
        self.estimator = Estimator(self.sensor_config, ctrl_dt, estimator, params.gravity_mps2)
        self.controller = Controller(params, self.gains, dt=ctrl_dt)
        fix_steps = round(1.0 / (self.sensor_config.pos_rate_hz * self.dt))
        self._fix_steps = max(1, fix_steps)
        self._ctrl_dt = ctrl_dt
        self._cmd: list[float] | None = None
        self._gyro: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._k = 0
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
        import math

        h = self.params.hover_rotor_speed_radps if hovering else 0.0
        q = (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))
        self.dynamics.reset(pos_ned_m, vel_ned_mps, q, (0.0, 0.0, 0.0), (h, h, h, h))
        p = tuple(float(v) for v in pos_ned_m)
        v = tuple(float(x) for x in vel_ned_mps)
        self.estimator.reset((p[0], p[1], p[2]), (v[0], v[1], v[2]))
        self.controller.reset()
        self._cmd = [h] * 4 if hovering else None
        self._k = 0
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
            self._estimate = self.estimator.estimate(self.t_s, self.dynamics.s[6:10], self._gyro)
        return self._estimate

    @property
    def landed(self) -> bool:
        return self.dynamics.landed

    def step(self, target: Target) -> None:
        """Advance one physics step (``dt``) flying ``target``."""
        dyn = self.dynamics
        k = self._k
        if k % self.decimation == 0:
            est = self.estimator
            if k % self._fix_steps == 0:  # a fix taken now, fused into the estimate of now
                p, v = self.sensors.position(dyn)
                est.update(p, v)
            gyro, acc = self.sensors.imu(dyn, self._ctrl_dt)
            self._gyro = gyro
            q = dyn.s[6:10]
            if isinstance(target, MotorsOff):
                self.controller.reset()
                self._cmd = None
            else:
                self._cmd = self.controller.update(target, est.pos, est.vel, q, gyro, landed=dyn.landed)
            est.predict(acc, rotation_matrix(q))  # to the end of the step, where truth will be
        dyn.step(self._cmd)
        self._k = k + 1
        self._truth = self._estimate = None

    def advance(self, duration_s: float, target: Target) -> None:
        """Step for ``duration_s`` (rounded to whole steps) with a constant target."""
        for _ in range(round(duration_s / self.dt)):
            self.step(target)
