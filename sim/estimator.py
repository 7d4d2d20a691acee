"""The onboard position/velocity estimator: a ``filterpy`` Kalman filter driven by the accelerometer.

State x = (p, v, b) world NED (9): position, velocity and the accelerometer bias seen in the world frame
(a random walk; exact while the attitude changes slowly, covered by its process noise otherwise).
Prediction over Δt with the measured acceleration as input, a = R(q̂)·f̃ + g·e_z (f̃ the accelerometer
reading, body FRD)::

    p ← p + Δt·v + ½Δt²·(a − b)        v ← v + Δt·(a − b)        b ← b
    Q = σ_a²·G·Gᵀ per axis (G = (½Δt², Δt)),  max(σ_rw, σ_floor)²·Δt on b

Update with the position and velocity fix (H = I₆, R = diag(σ_p², σ_v²)) whenever one arrives.
``pos_valid`` (an arming check) holds once the position and velocity standard deviations are below
``valid_pos_sd_m`` / ``valid_vel_sd_mps``; the filter starts at the origin (or at ``reset``'s state)
with a large P.

Attitude is not estimated: q̂ is the true attitude (an ideal AHRS) and the body rates are the gyro's
readings, bias included (the rate loop sees a biased gyro, as a real one does).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter

from sim.interfaces import Estimate
from sim.sensors import SensorConfig


@dataclass(frozen=True)
class EstimatorConfig:
    """Thresholds and initial uncertainty of the filter."""

    initial_pos_sd_m: float = 10.0
    initial_vel_sd_mps: float = 2.0
    valid_pos_sd_m: float = 0.3
    valid_vel_sd_mps: float = 0.3
    bias_walk_floor_mps2_sqrt_s: float = 0.01


class Estimator:
    """Position/velocity Kalman filter (``filterpy.kalman.KalmanFilter``), prediction period ``dt``."""

    def __init__(
        self,
        sensors: SensorConfig,
        dt: float,
        config: EstimatorConfig | None = None,
        gravity_mps2: float = 9.81,
    ) -> None:
        self.cfg = config if config is not None else EstimatorConfig()
        self.sensors = sensors
        self.dt = float(dt)
        self.g = float(gravity_mps2)
        kf = KalmanFilter(dim_x=9, dim_z=6, dim_u=3)
        eye = np.eye(3)
        z = np.zeros((3, 3))
        h = self.dt
        kf.F = np.block([[eye, h * eye, -0.5 * h * h * eye], [z, eye, -h * eye], [z, z, eye]])
        kf.B = np.vstack([0.5 * h * h * eye, h * eye, z])
        s = sensors
        qa = max(s.accel_sd_mps2**2, 1e-6)  # white accelerometer noise, per sample
        # bias random walk over one step; at least bias_walk_floor, which also covers the world-frame bias
        # turning with the body (the filter models the bias in the world frame)
        qb = max(s.accel_bias_rw_mps2_sqrt_s, self.cfg.bias_walk_floor_mps2_sqrt_s) ** 2 * h
        G = np.array([[0.5 * h * h], [h]])
        q1 = qa * (G @ G.T)
        Q = np.zeros((9, 9))
        for i in range(3):
            Q[i, i], Q[i, i + 3], Q[i + 3, i], Q[i + 3, i + 3] = q1[0, 0], q1[0, 1], q1[1, 0], q1[1, 1]
            Q[i + 6, i + 6] = qb
        kf.Q = Q
        kf.H = np.hstack([np.eye(6), np.zeros((6, 3))])
        kf.R = np.diag([max(s.pos_sd_m, 1e-4) ** 2] * 3 + [max(s.vel_sd_mps, 1e-4) ** 2] * 3)
        kf.x = np.zeros((9, 1))
        self._P0 = np.diag(
            [self.cfg.initial_pos_sd_m**2] * 3
            + [self.cfg.initial_vel_sd_mps**2] * 3
            + [max(s.accel_bias_sd_mps2, 1e-3) ** 2 * 4.0] * 3
        )
        kf.P = self._P0.copy()
        self.kf = kf
        self._u = np.zeros((3, 1))
        self.pos: list[float] = [0.0, 0.0, 0.0]
        self.vel: list[float] = [0.0, 0.0, 0.0]
        self.updates = 0
        self._valid_p = self.cfg.valid_pos_sd_m**2
        self._valid_v = self.cfg.valid_vel_sd_mps**2

    def reset(
        self, pos: tuple[float, float, float], vel: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ) -> None:
        """Restart from a known state (P back to its initial value)."""
        self.kf.x = np.array([[*pos, *vel, 0.0, 0.0, 0.0]], dtype=float).T
        self.kf.P = self._P0.copy()
        self._sync()

    def predict(self, accel_frd: tuple[float, float, float], R: list[list[float]]) -> None:
        """Propagate by ``dt`` with an accelerometer reading and the attitude (body → world rows)."""
        fx, fy, fz = accel_frd
        u = self._u
        u[0, 0] = R[0][0] * fx + R[0][1] * fy + R[0][2] * fz
        u[1, 0] = R[1][0] * fx + R[1][1] * fy + R[1][2] * fz
        u[2, 0] = R[2][0] * fx + R[2][1] * fy + R[2][2] * fz + self.g
        self.kf.predict(u=u)
        self._sync()

    def update(self, pos: tuple[float, float, float], vel: tuple[float, float, float]) -> None:
        """Fuse a position/velocity fix (world NED)."""
        self.kf.update(np.array([[*pos, *vel]]).T)
        self.updates += 1
        self._sync()

    def _sync(self) -> None:
        x = self.kf.x[:, 0].tolist()
        self.pos = x[0:3]
        self.vel = x[3:6]

    @property
    def cov_diag(self) -> np.ndarray:
        return np.diag(self.kf.P)[:6].copy()

    @property
    def pos_valid(self) -> bool:
        d = np.diag(self.kf.P)
        return bool(d[:3].max() < self._valid_p and d[3:6].max() < self._valid_v)

    def estimate(
        self, t_s: float, q_wxyz: tuple[float, ...] | list[float], omega: tuple[float, float, float]
    ) -> Estimate:
        d = self.kf.P.diagonal()[:6].tolist()
        valid = max(d[0], d[1], d[2]) < self._valid_p and max(d[3], d[4], d[5]) < self._valid_v
        return Estimate(
            t_s=t_s,
            pos_ned_m=np.array(self.pos),
            vel_ned_mps=np.array(self.vel),
            q_wxyz=np.array(q_wxyz, dtype=float),
            omega_frd_radps=np.array(omega, dtype=float),
            pos_valid=valid,
            cov_diag=np.array(d),
        )
