"""Scenario wind (world NED, m/s): a steady mean, Dryden turbulence and discrete "1-cosine" gusts.

**Dryden turbulence**, the continuous model of MIL-F-8785C / MIL-HDBK-1797 in its low-altitude form,
as shaping filters of white noise::

    H_u(s) = σ_u·sqrt(2·L_u/(π·V)) / (1 + (L_u/V)·s)
    H_v(s) = σ_v·sqrt(L_v/(π·V)) · (1 + √3·(L_v/V)·s) / (1 + (L_v/V)·s)²       (H_w: the same with L_w, σ_w)

    L_w = h,  L_u = L_v = h / (0.177 + 0.000823·h)^1.2,  σ_u = σ_v = σ,  σ_w = σ·(0.177 + 0.000823·h)^0.4

(h in feet inside the formulas; the lengths are converted to metres). The spectra are one-sided in
ω (rad/s): ∫₀^∞ |H(jω)|² dω = σ², which is what driving each filter with white noise of two-sided
intensity π gives. V is the mean wind speed (the turbulence is frozen in the air mass and carried past
the vehicle by the mean wind, Taylor's hypothesis; the vehicle's own motion is neglected), at least
:data:`CALM_AIRSPEED_FLOOR_MPS` so that a calm mean wind still has finite length scales. u lies along the
mean wind's horizontal direction (north when it is calm), v 90° to its right (horizontal), w down.

Each filter is discretised exactly over its update period h_w: x ← Φ·x + chol(Q_d)·n with Φ = e^(A·h_w)
and Q_d = ∫₀^h_w e^(As)·B·π·Bᵀ·e^(Aᵀs) ds, both from one matrix exponential (Van Loan 1978, scipy's
``expm``); P, the stationary covariance, solves A·P + P·Aᵀ + π·B·Bᵀ = 0. The state starts drawn from
P, so the turbulence is stationary from t = 0. The wind is advanced every ``update_period_s`` (default
10 ms: every 10th physics step at 1 kHz) and held in between: the samples are exact, and the spectra's
corner frequencies V/(2π·L) (0.1 Hz for w at V = 3 m/s, 5 m; 1 Hz at 30 m/s) lie far below the 50 Hz
Nyquist rate of that grid (above them the spectra fall as 1/ω²).

**Gusts**: "1-cosine" gusts of amplitude A, v(t) = A/2·(1 − cos(2π·t/T)) for 0 <= t <= T after their
start, in a uniformly random horizontal direction, starting as a Poisson process of mean interval T_i
(exponential intervals); gusts that overlap add up.

Every random number comes from an injected ``numpy.random.Generator`` (one for the turbulence, one for
the gusts).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

FT_PER_M = 1.0 / 0.3048
CALM_AIRSPEED_FLOOR_MPS = 1.0
"""V used by the Dryden filters when the mean wind is slower (a calm day still has turbulence)."""
NOISE_INTENSITY = math.pi
"""Two-sided intensity of the white noise driving the shaping filters (one-sided spectra in ω)."""
_BLOCK = 1000  # updates' worth of normal deviates drawn per Generator call
_StateSpace = tuple[np.ndarray, np.ndarray, np.ndarray]  # (A, B, C)


@dataclass(frozen=True)
class DrydenScales:
    """Intensities (m/s) and length scales (m) of the three turbulence axes, and the V (m/s) they use."""

    sigma_u_mps: float
    sigma_v_mps: float
    sigma_w_mps: float
    length_u_m: float
    length_v_m: float
    length_w_m: float
    airspeed_mps: float


def dryden_low_altitude(sigma_horizontal_mps: float, height_m: float, mean_speed_mps: float) -> DrydenScales:
    """MIL-F-8785C low-altitude scales at ``height_m`` (below 1000 ft) for horizontal intensity σ."""
    if not 0.0 < height_m <= 1000.0 / FT_PER_M:
        raise ValueError(
            f"turbulence_height_m: the low-altitude form holds for 0 < h <= 304.8 m, got {height_m}"
        )
    f = 0.177 + 0.000823 * height_m * FT_PER_M
    length_uv_m = height_m / f**1.2
    return DrydenScales(
        sigma_u_mps=sigma_horizontal_mps,
        sigma_v_mps=sigma_horizontal_mps,
        sigma_w_mps=sigma_horizontal_mps * f**0.4,
        length_u_m=length_uv_m,
        length_v_m=length_uv_m,
        length_w_m=height_m,
        airspeed_mps=max(mean_speed_mps, CALM_AIRSPEED_FLOOR_MPS),
    )


def longitudinal_filter(sigma_mps: float, length_m: float, airspeed_mps: float) -> _StateSpace:
    """(A, B, C) of H_u(s) = σ·sqrt(2L/(πV)) / (1 + T·s), T = L/V."""
    T = length_m / airspeed_mps
    K = sigma_mps * math.sqrt(2.0 * length_m / (math.pi * airspeed_mps))
    return np.array([[-1.0 / T]]), np.array([[1.0]]), np.array([[K / T]])


def transverse_filter(sigma_mps: float, length_m: float, airspeed_mps: float) -> _StateSpace:
    """(A, B, C) of H(s) = σ·sqrt(L/(πV))·(1 + √3·T·s)/(1 + T·s)², T = L/V (controllable canonical form)."""
    T = length_m / airspeed_mps
    K = sigma_mps * math.sqrt(length_m / (math.pi * airspeed_mps))
    A = np.array([[0.0, 1.0], [-1.0 / T**2, -2.0 / T]])
    return A, np.array([[0.0], [1.0]]), np.array([[K / T**2, K * math.sqrt(3.0) / T]])


class ShapingFilter:
    """y = C·x of dx = A·x·dt + B·dW (intensity ``NOISE_INTENSITY``), sampled exactly every ``h`` s."""

    def __init__(self, A: np.ndarray, B: np.ndarray, C: np.ndarray, h: float) -> None:
        from scipy.linalg import expm, solve_continuous_lyapunov  # ~300 ms: only when there is turbulence

        self.n = A.shape[0]
        BQB = NOISE_INTENSITY * (B @ B.T)
        P = solve_continuous_lyapunov(A, -BQB)
        # Van Loan: expm([[-A, BQBᵀ], [0, Aᵀ]]·h) = [[·, Φ⁻¹·Q_d], [0, Φᵀ]]
        E = expm(np.block([[-A, BQB], [np.zeros_like(A), A.T]]) * h)
        Phi = E[self.n :, self.n :].T
        Qd = Phi @ E[: self.n, self.n :]
        self.stationary_cov = P
        self.transition = Phi
        self.noise_cov = Qd
        self.variance = float((C @ P @ C.T)[0, 0])
        self._phi = Phi.tolist()
        self._chol = _cholesky(Qd).tolist()
        self._chol_p = _cholesky(P).tolist()
        self._c = C[0].tolist()
        self.x = [0.0] * self.n

    def start(self, normals: Sequence[float]) -> float:
        """Draw the state from the stationary distribution (``n`` normal deviates); the output."""
        L = self._chol_p
        self.x = [sum(L[i][j] * normals[j] for j in range(i + 1)) for i in range(self.n)]
        return self.output()

    def step(self, normals: Sequence[float]) -> float:
        """Advance one period h with ``n`` normal deviates; the output."""
        x, Phi, L = self.x, self._phi, self._chol
        if self.n == 1:
            self.x = [Phi[0][0] * x[0] + L[0][0] * normals[0]]
        else:
            n0, n1 = normals[0], normals[1]
            self.x = [
                Phi[0][0] * x[0] + Phi[0][1] * x[1] + L[0][0] * n0,
                Phi[1][0] * x[0] + Phi[1][1] * x[1] + L[1][0] * n0 + L[1][1] * n1,
            ]
        return self.output()

    def output(self) -> float:
        return sum(c * v for c, v in zip(self._c, self.x, strict=True))


def _cholesky(Q: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of a covariance (symmetrised; zero where it is numerically zero)."""
    Q = 0.5 * (Q + Q.T)
    if np.all(np.abs(Q) < 1e-300):
        return np.zeros_like(Q)
    return np.linalg.cholesky(Q)


class DrydenTurbulence:
    """The three Dryden axes, sampled every ``h`` s, as a world-NED vector (module docstring)."""

    def __init__(
        self, scales: DrydenScales, mean_ned_mps: Sequence[float], h: float, rng: np.random.Generator
    ) -> None:
        s, V = scales, scales.airspeed_mps
        self.scales = scales
        self.h = float(h)
        self.filters = (
            ShapingFilter(*longitudinal_filter(s.sigma_u_mps, s.length_u_m, V), self.h),
            ShapingFilter(*transverse_filter(s.sigma_v_mps, s.length_v_m, V), self.h),
            ShapingFilter(*transverse_filter(s.sigma_w_mps, s.length_w_m, V), self.h),
        )
        n, e = float(mean_ned_mps[0]), float(mean_ned_mps[1])
        chi = math.atan2(e, n) if math.hypot(n, e) > 0.0 else 0.0
        self.cos_chi, self.sin_chi = math.cos(chi), math.sin(chi)
        self.rng = rng
        self._noise: list[float] = []
        self._i = 0
        self.uvw_mps = tuple(f.start(self._normals(f.n)) for f in self.filters)

    def _normals(self, k: int) -> list[float]:
        if self._i + k > len(self._noise):
            self._noise = self.rng.standard_normal(5 * _BLOCK).tolist()
            self._i = 0
        i = self._i
        self._i = i + k
        return self._noise[i : i + k]

    def step(self) -> tuple[float, float, float]:
        """Advance by h; (u, v, w) along the mean wind, to its right, down (m/s)."""
        self.uvw_mps = tuple(f.step(self._normals(f.n)) for f in self.filters)
        return self.uvw_mps  # type: ignore[return-value]

    def ned_mps(self) -> tuple[float, float, float]:
        """The current turbulence in world NED."""
        u, v, w = self.uvw_mps
        c, s = self.cos_chi, self.sin_chi
        return (c * u - s * v, s * u + c * v, w)


@dataclass(frozen=True)
class Gust:
    """One 1-cosine gust: start time (s, the wind's clock) and horizontal direction (rad from north)."""

    t_start_s: float
    direction_rad: float


class OneCosineGusts:
    """Discrete 1-cosine gusts arriving as a Poisson process (module docstring); ``arrivals`` logs them."""

    def __init__(
        self, amplitude_mps: float, duration_s: float, mean_interval_s: float, rng: np.random.Generator
    ) -> None:
        if not (amplitude_mps >= 0 and duration_s > 0 and mean_interval_s > 0):
            raise ValueError("gusts: amplitude >= 0, duration > 0 and mean interval > 0 expected")
        self.amplitude_mps = float(amplitude_mps)
        self.duration_s = float(duration_s)
        self.mean_interval_s = float(mean_interval_s)
        self.rng = rng
        self.arrivals: list[Gust] = []
        self._active: list[tuple[float, float, float]] = []  # (start, cos, sin)
        self._next_s = float(rng.exponential(self.mean_interval_s))

    def sample(self, t_s: float) -> tuple[float, float, float]:
        """The gust velocity (world NED, m/s) at ``t_s`` (non-decreasing between calls)."""
        while self._next_s <= t_s:
            direction = float(self.rng.uniform(0.0, 2.0 * math.pi))
            self.arrivals.append(Gust(self._next_s, direction))
            self._active.append((self._next_s, math.cos(direction), math.sin(direction)))
            self._next_s += float(self.rng.exponential(self.mean_interval_s))
        T = self.duration_s
        self._active = [g for g in self._active if t_s - g[0] <= T]
        n = e = 0.0
        for t0, c, s in self._active:
            v = 0.5 * self.amplitude_mps * (1.0 - math.cos(2.0 * math.pi * (t_s - t0) / T))
            n += v * c
            e += v * s
        return (n, e, 0.0)


class ScenarioWind:
    """Air velocity = mean + Dryden turbulence + gusts (world NED, m/s), the ``Dynamics`` wind interface.

    ``advance(dt)`` is called once per physics step; every ``update_period_s`` (rounded to whole steps)
    the turbulence is advanced and the gusts are evaluated, and the sum is held until the next update.
    ``mean_ned_mps``, ``turbulence_ned_mps`` and ``gust_ned_mps`` are the parts of the current value.
    """

    def __init__(
        self,
        mean_ned_mps: Sequence[float],
        *,
        turbulence_mps: float = 0.0,
        turbulence_height_m: float = 5.0,
        turbulence_rng: np.random.Generator | None = None,
        gusts: OneCosineGusts | None = None,
        update_period_s: float = 0.01,
    ) -> None:
        mean = tuple(float(v) for v in mean_ned_mps)
        if len(mean) != 3:
            raise ValueError("mean_ned_mps: expected three components (north, east, down)")
        if turbulence_mps > 0 and turbulence_rng is None:
            raise ValueError("turbulence_rng: turbulence needs a numpy Generator")
        if not update_period_s > 0:
            raise ValueError(f"update_period_s: must be > 0, got {update_period_s}")
        self.steady: tuple[float, float, float] = (mean[0], mean[1], mean[2])
        self.mean_ned_mps = self.steady
        self.turbulence_mps = float(turbulence_mps)
        self.turbulence_height_m = float(turbulence_height_m)
        self.turbulence_rng = turbulence_rng
        self.gusts = gusts
        self.update_period_s = float(update_period_s)
        self.turbulence: DrydenTurbulence | None = None
        self.turbulence_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.gust_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.air_ned_mps = self.steady
        self._dt = 0.0
        self._every = 1
        self._calls = 0

    def _start(self, dt: float) -> None:
        self._dt = dt
        self._every = max(1, round(self.update_period_s / dt))
        if self.turbulence_mps > 0:
            assert self.turbulence_rng is not None
            speed = math.sqrt(sum(v * v for v in self.steady))
            scales = dryden_low_altitude(self.turbulence_mps, self.turbulence_height_m, speed)
            self.turbulence = DrydenTurbulence(scales, self.steady, self._every * dt, self.turbulence_rng)
            self.turbulence_ned_mps = self.turbulence.ned_mps()

    def advance(self, dt: float) -> tuple[float, float, float]:
        """The air velocity over the next physics step of ``dt`` s (the same dt every call)."""
        if self._calls == 0:
            self._start(dt)
        elif dt != self._dt:
            raise ValueError(f"ScenarioWind: dt changed from {self._dt} to {dt}")
        k = self._calls
        self._calls = k + 1
        if k % self._every:
            return self.air_ned_mps
        if self.turbulence is not None and k > 0:
            self.turbulence.step()
            self.turbulence_ned_mps = self.turbulence.ned_mps()
        if self.gusts is not None:
            self.gust_ned_mps = self.gusts.sample(k * dt)
        m, t, g = self.steady, self.turbulence_ned_mps, self.gust_ned_mps
        self.air_ned_mps = (m[0] + t[0] + g[0], m[1] + t[1] + g[1], m[2] + t[2] + g[2])
        return self.air_ned_mps
