"""The ground station's estimate of the vehicle state from telemetry (filterpy Kalman filter).

Telemetry (LOCAL_POSITION_NED: position and velocity) is noisy and arrives late. Per axis a
constant-acceleration Kalman filter (state p, v, a) fuses the measurements; ``predict_to(t)`` extrapolates to
the moment the next setpoint will act, which removes the link latency from the outer loop. Times are the
vehicle's (time_boot_ms) when it sends them, so a faster-than-real-time simulation is filtered the same way.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

FloatArray = np.ndarray


class TelemetryFilter:
    """Position/velocity/acceleration in NED from noisy, delayed position and velocity measurements.

    pos_sigma_m, vel_sigma_mps : measurement noise; accel_psd : white-jerk spectral density (m²/s⁵),
    the process noise of the constant-acceleration model.
    """

    def __init__(
        self, pos_sigma_m: float = 0.02, vel_sigma_mps: float = 0.05, accel_psd: float = 20.0
    ) -> None:
        self.kf = KalmanFilter(dim_x=9, dim_z=6)
        self.kf.H = np.zeros((6, 9))
        for axis in range(3):
            self.kf.H[axis, 3 * axis] = 1.0
            self.kf.H[3 + axis, 3 * axis + 1] = 1.0
        self.kf.R = np.diag([pos_sigma_m**2] * 3 + [vel_sigma_mps**2] * 3)
        self.kf.P *= 100.0
        self.q = accel_psd
        self.t: float | None = None
        self.updates = 0

    def _transition(self, dt: float) -> tuple[FloatArray, FloatArray]:
        f1 = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        # Continuous white jerk, discretised (Bar-Shalom): Q = q [[dt⁵/20, dt⁴/8, dt³/6], ...].
        q1 = self.q * np.array([
            [dt**5 / 20, dt**4 / 8, dt**3 / 6],
            [dt**4 / 8, dt**3 / 3, dt**2 / 2],
            [dt**3 / 6, dt**2 / 2, dt],
        ])  # fmt: skip
        return np.kron(np.eye(3), f1), np.kron(np.eye(3), q1)

    def update(self, t: float, pos_ned_m: FloatArray, vel_ned_mps: FloatArray) -> None:
        """Fuse a measurement taken at vehicle time ``t`` (s); out-of-order ones are ignored."""
        if self.t is None:
            self.kf.x = np.zeros(9)
            for axis in range(3):
                self.kf.x[3 * axis] = pos_ned_m[axis]
                self.kf.x[3 * axis + 1] = vel_ned_mps[axis]
            self.kf.P = np.kron(np.eye(3), np.diag([self.kf.R[0, 0], self.kf.R[3, 3], 4.0]))
            self.t = t
            self.updates = 1
            return
        dt = t - self.t
        if dt < 0:
            return
        if dt > 0:
            f, q = self._transition(dt)
            self.kf.predict(F=f, Q=q)
        self.kf.update(np.concatenate([pos_ned_m, vel_ned_mps]))
        self.t = t
        self.updates += 1

    def predict_to(self, t: float) -> tuple[FloatArray, FloatArray]:
        """(position, velocity) extrapolated to time ``t`` without changing the filter."""
        if self.t is None:
            raise RuntimeError("no measurement yet")
        dt = max(t - self.t, 0.0)
        f, _ = self._transition(dt)
        x = f @ self.kf.x
        return x[0::3].copy(), x[1::3].copy()

    @property
    def position_std_m(self) -> FloatArray:
        return np.sqrt(np.diag(self.kf.P)[0::3])
