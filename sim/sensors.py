"""Noisy onboard sensors, all randomness from an injected ``numpy.random.Generator``.

* IMU (sampled at the controller rate): gyro ω + b_g + n_g and accelerometer f + b_a + n_a, where f is the
  specific force in body FRD (thrust, drag and — on the ground — the ground reaction, over m; at rest it
  reads (0, 0, −g)). n ~ N(0, σ²) per sample; the biases start at N(0, σ_b0²) and random-walk,
  b ← b + σ_rw·sqrt(Δt)·N(0, 1).
* Position and velocity (GNSS- or motion-capture-like, world NED) at ``pos_rate_hz``: truth + N(0, σ²).

Deviates are drawn in blocks (one Generator call per few hundred samples), so a run is a pure function
of the seed and the sequence of calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from sim.dynamics import Dynamics

_BLOCK = 4096


@dataclass(frozen=True)
class SensorConfig:
    """Noise levels and rates. Defaults: a motion-capture-like position fix; ``gnss()`` for outdoors."""

    pos_sd_m: float = 0.02
    vel_sd_mps: float = 0.05
    pos_rate_hz: float = 50.0
    gyro_sd_radps: float = 0.003
    gyro_bias_sd_radps: float = 0.002  # initial bias
    gyro_bias_rw_radps_sqrt_s: float = 1.0e-4
    accel_sd_mps2: float = 0.05
    accel_bias_sd_mps2: float = 0.02  # initial bias
    accel_bias_rw_mps2_sqrt_s: float = 1.0e-3

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{f.name}: must be a finite number >= 0, got {v!r}")
        if self.pos_rate_hz <= 0:
            raise ValueError(f"pos_rate_hz: must be > 0, got {self.pos_rate_hz}")

    @classmethod
    def gnss(cls) -> SensorConfig:
        """An outdoor GNSS receiver: 0.5 m, 0.1 m/s at 10 Hz."""
        return cls(pos_sd_m=0.5, vel_sd_mps=0.1, pos_rate_hz=10.0)

    @classmethod
    def ideal(cls) -> SensorConfig:
        """No noise, no bias (the estimator still filters)."""
        return cls(
            pos_sd_m=0.0,
            vel_sd_mps=0.0,
            gyro_sd_radps=0.0,
            gyro_bias_sd_radps=0.0,
            gyro_bias_rw_radps_sqrt_s=0.0,
            accel_sd_mps2=0.0,
            accel_bias_sd_mps2=0.0,
            accel_bias_rw_mps2_sqrt_s=0.0,
        )


class Sensors:
    """Samples the :class:`~sim.dynamics.Dynamics` truth with noise (see the module docstring)."""

    def __init__(self, config: SensorConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        c = config
        self.gyro_bias = (rng.standard_normal(3) * c.gyro_bias_sd_radps).tolist()
        self.accel_bias = (rng.standard_normal(3) * c.accel_bias_sd_mps2).tolist()
        self._n: list[float] = []
        self._i = 0

    def _normals(self, k: int) -> tuple[list[float], int]:
        if self._i + k > len(self._n):
            self._n = self.rng.standard_normal(_BLOCK).tolist()
            self._i = 0
        i = self._i
        self._i = i + k
        return self._n, i

    def imu(
        self, dyn: Dynamics, dt: float, R: list[list[float]] | None = None
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(gyro rad/s, accelerometer m/s²), body FRD; advances the bias random walks by ``dt``.

        ``R``: the true rotation matrix now, if the caller has it."""
        c = self.config
        n, i = self._normals(12)
        bg, ba = self.gyro_bias, self.accel_bias
        rg = c.gyro_bias_rw_radps_sqrt_s * math.sqrt(dt)
        ra = c.accel_bias_rw_mps2_sqrt_s * math.sqrt(dt)
        for j in range(3):
            bg[j] += rg * n[i + 6 + j]
            ba[j] += ra * n[i + 9 + j]
        s = dyn.s
        sg, sa = c.gyro_sd_radps, c.accel_sd_mps2
        f = dyn.specific_force_frd(R)
        gyro = (s[10] + bg[0] + sg * n[i], s[11] + bg[1] + sg * n[i + 1], s[12] + bg[2] + sg * n[i + 2])
        acc = (f[0] + ba[0] + sa * n[i + 3], f[1] + ba[1] + sa * n[i + 4], f[2] + ba[2] + sa * n[i + 5])
        return gyro, acc

    def position(self, dyn: Dynamics) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(position m, velocity m/s), world NED."""
        c = self.config
        n, i = self._normals(6)
        s = dyn.s
        sp, sv = c.pos_sd_m, c.vel_sd_mps
        return (
            (s[0] + sp * n[i], s[1] + sp * n[i + 1], s[2] + sp * n[i + 2]),
            (s[3] + sv * n[i + 3], s[4] + sv * n[i + 4], s[5] + sv * n[i + 5]),
        )
