"""The disturbance observer: position, velocity and what the model does not explain (filterpy Kalman filter).

Attitude-mode setpoints are the model's thrust and attitude for an acceleration. A real vehicle differs from
its file — mass (another battery), hover thrust (a mis-set ``MPC_THR_HOVER``, a sagging battery), air drag,
wind — and a PD outer loop alone leaves a position error of Δa/kp for a steady force error (0.3 m for 13 %
of the weight). This filter estimates, in the world frame (NED, mission origin):

    ṗ = v,    v̇ = s·u + g·e_z + d − c·v_ref

where ``u`` is the specific thrust gcs commanded (N/kg, NED: the normalised thrust sent × the thrust model's
full thrust / the model mass, along the commanded body −z), known, piecewise constant between setpoints,
applied at the vehicle time the setpoint reaches it; ``s`` the **thrust scale** (true thrust / the thrust
model's: 1/s is how far the hover thrust is off); ``c`` the **linear drag per mass** (1/s; air drag
−k·v with c = k/m) on the **reference** velocity gcs flies, known with the command; ``d`` the
**disturbance acceleration** (m/s²: wind's force, anything else). With the estimated velocity instead the
model is bilinear (c·v) and the extended filter biased: on a noisy 2.1 m/s circle with the drag exactly
known, ĉ drifted from 0.53 to 1.8 /s in 16 s while d̂ = (ĉ − c)·v grew to 2.5 m/s² to hide it; noise-free
it stayed exact. The vehicle tracks the reference to a few cm/s, and c·(v − v_ref) is then a small extra
damping the outer loop absorbs. Given the inputs the model is linear: a Kalman filter (filterpy's
``KalmanFilter``), 11 states, measured position and velocity (LOCAL_POSITION_NED).

While gcs is not commanding (the autopilot's own take-off, hold, landing) ``u`` is unknown: the filter is
then the constant-acceleration filter of :mod:`gcs.offboard.estimator` (d is the acceleration, white-jerk
noise) and s, c are frozen. :meth:`engage` (gcs starts commanding, in the air) resets d to 0 and s, c to
their priors; :meth:`release` returns to the free model. While a command saturates (thrust clipped, the
outer-loop correction at its limit) d, s and c do not move (anti-windup).

Observability: in a steady hover s and d_z are one quantity. Worse, with the command built from the
estimate (u_z = −(g + d̂_z)/ŝ) every pair on the line ŝ = s·(1 + d̂_z/g) explains the hover exactly, and two
random walks drift along it without bound (measured: ŝ reached its 0.5 clamp with d̂_z = −3.6 m/s² in 16 s
on a vehicle that had neither). So d_z is **mean-reverting** (Ornstein-Uhlenbeck, time constant
``disturbance_z_tau_s``): a vertical transient (a gust's vertical part, ground effect) is d_z, anything
lasting is the thrust scale s — a vertical wind that lasts is flown as a thrust error, which it is to the
vehicle. Likewise c is seen only when the velocity changes; its random walk is slow.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter

FloatArray = np.ndarray
N_STATES = 11
P, V, D = slice(0, 3), slice(3, 6), slice(6, 9)
S, C = 9, 10
MAX_SUBSTEP_S = 0.01  # the mean and covariance are propagated in steps no longer than this
# Beyond this without a report the model is not integrated on (a prediction is held there; the next report
# restarts position and velocity from itself): a 3 s link gap at 250 Hz would otherwise cost 300 substeps
# per setpoint. gcs flies without the estimate after 0.5 s of silence anyway (flight.TELEMETRY_STALE_S).
MAX_GAP_S = 0.5
_DIAG = np.diag_indices(N_STATES)
FREE_ACCEL_PRIOR_MPS2 = 1.0  # σ of the acceleration when the autopilot takes over
# (specific thrust commanded, NED N/kg; the reference velocity, NED m/s); None: not commanding
Input = tuple[float, float, float, float, float, float] | None


@dataclass(frozen=True)
class DisturbanceConfig:
    """Noise, priors and limits of the observer (SI units; psd = continuous spectral density).

    The process noises set how fast the estimates follow: ``disturbance_psd`` 2 (m/s²)²/s lets d move by
    about 1.4 m/s² per √s — a gust of 2 m/s on the default vehicle is 1 m/s² in one second."""

    pos_sigma_m: float = 0.02
    vel_sigma_mps: float = 0.05
    accel_psd: float = 0.5  # unmodelled acceleration (attitude lag, noise) while commanding, m²/s³
    free_jerk_psd: float = 20.0  # the constant-acceleration model while not commanding, m²/s⁵
    disturbance_psd: float = 10.0  # d_x, d_y random walk, (m/s²)²/s (gusts: see docs/flying.md)
    disturbance_z_psd: float = 0.5  # d_z's noise, (m/s²)²/s (mean-reverting, see below)
    disturbance_z_tau_s: float = 2.0  # d_z reverts to 0 with this time constant: lasting is s
    scale_psd: float = 0.003  # s's random walk, 1/s
    drag_psd: float = 0.03  # c's random walk, 1/s³
    disturbance_prior_mps2: float = 0.5  # σ of d at engage
    scale_prior: float = 0.1  # σ of s at engage (1 ± 0.1 after the hover thrust is measured or read)
    # σ of c at engage, whether or not a vehicle file gives its mean: files are often wrong (measured on the
    # square with the bundled vehicle flying 3× the file's drag, RMS / max: σ 0.3 /s 7.1 / 14.8 cm, 0.5
    # 5.4 / 11.9, 1.0 3.2 / 6.9; with the file right, 1.0 costs nothing: 1.0 / 2.4 cm against 1.1 / 2.5)
    drag_prior_sd_per_s: float = 1.0
    input_delay_s: float = 0.0  # the vehicle realises a command this much after it arrives
    scale_range: tuple[float, float] = (0.5, 2.0)
    drag_range_per_s: tuple[float, float] = (0.0, 3.0)


@dataclass(frozen=True)
class Correction:
    """What the setpoints use of the estimate: d (NED, m/s²), s, c (1/s)."""

    disturbance_ned_mps2: FloatArray
    thrust_scale: float
    drag_per_mass_per_s: float


class DisturbanceFilter:
    """Position, velocity, disturbance, thrust scale and drag from position/velocity reports and the
    commands gcs sent. ``drag_prior_per_s``: c's prior mean (the vehicle file's k/m when the file
    describes the vehicle, else 0)."""

    def __init__(
        self,
        config: DisturbanceConfig | None = None,
        *,
        drag_prior_per_s: float = 0.0,
        gravity_mps2: float = 9.81,
    ) -> None:
        self.cfg = config or DisturbanceConfig()
        self.g = gravity_mps2
        self.drag0 = float(drag_prior_per_s)
        self.kf = KalmanFilter(dim_x=N_STATES, dim_z=6)
        self.kf.H = np.zeros((6, N_STATES))
        self.kf.H[0:3, P] = np.eye(3)
        self.kf.H[3:6, V] = np.eye(3)
        self.kf.R = np.diag([self.cfg.pos_sigma_m**2] * 3 + [self.cfg.vel_sigma_mps**2] * 3)
        self.kf.x = np.zeros(N_STATES)
        self.kf.x[S] = 1.0
        self.kf.x[C] = self.drag0
        self.t: float | None = None
        self.updates = 0
        self.engaged = False
        self.engaged_at_s: float | None = None
        # (vehicle time from which it applies, specific thrust NED or None: not commanding, saturated)
        self._inputs: deque[tuple[float, Input, bool]] = deque()

    # -- commands ----------------------------------------------------------------------------------
    def engage(self, t: float, disturbance_ned_mps2: FloatArray | None = None) -> None:
        """gcs starts commanding (in the air): d to ``disturbance_ned_mps2`` (what the autopilot leaned
        against in its hover; default 0), s to 1, c to its prior, with their prior spreads."""
        x = self.kf.x
        x[D] = 0.0 if disturbance_ned_mps2 is None else disturbance_ned_mps2
        x[S] = 1.0
        x[C] = self.drag0
        cfg = self.cfg
        d_sd = cfg.disturbance_prior_mps2
        c_sd = cfg.drag_prior_sd_per_s
        self._reset_states(((6, d_sd), (7, d_sd), (8, d_sd), (S, cfg.scale_prior), (C, c_sd)))
        self.engaged = True
        self.engaged_at_s = t
        self._inputs.clear()

    def _reset_states(self, spreads: tuple[tuple[int, float], ...]) -> None:
        """These states uncorrelated with the rest, with these standard deviations."""
        p = self.kf.P
        for i, sd in spreads:
            p[i, :] = 0.0
            p[:, i] = 0.0
            p[i, i] = sd * sd

    def command(
        self, t_apply: float, specific_thrust_ned: FloatArray, vel_ref_ned_mps: FloatArray,
        saturated: bool = False,
    ) -> None:  # fmt: skip
        """A command that the vehicle applies from vehicle time ``t_apply`` (s) on, flying the reference
        velocity ``vel_ref_ned_mps`` (the drag's regressor)."""
        if not self.engaged:
            return
        u = (float(specific_thrust_ned[0]), float(specific_thrust_ned[1]), float(specific_thrust_ned[2]),
             float(vel_ref_ned_mps[0]), float(vel_ref_ned_mps[1]), float(vel_ref_ned_mps[2]))  # fmt: skip
        self._push(t_apply + self.cfg.input_delay_s, u, saturated)

    def release(self, t: float) -> None:
        """gcs stops commanding at vehicle time ``t`` (the autopilot flies): back to the free model."""
        if not self.engaged:
            return
        self._push(t, None, False)
        self.engaged = False
        self.kf.x[D] = 0.0  # d is the acceleration again: the autopilot holds
        self._reset_states(
            ((6, FREE_ACCEL_PRIOR_MPS2), (7, FREE_ACCEL_PRIOR_MPS2), (8, FREE_ACCEL_PRIOR_MPS2))
        )

    def _push(self, t: float, u: Input, saturated: bool) -> None:
        q = self._inputs
        while q and q[-1][0] >= t:  # a later command replaces any it overtakes (a shorter lead)
            q.pop()
        q.append((t, u, saturated))

    def _segments(self, t0: float, t1: float) -> list[tuple[float, float, Input, bool]]:
        """(start, end, input, saturated) pieces covering [t0, t1]: the input in effect is the last one
        from at or before each instant (none before the first: the free model)."""
        q = self._inputs
        current: Input = None
        sat = False
        i = 0
        while i < len(q) and q[i][0] <= t0:
            current, sat = q[i][1], q[i][2]
            i += 1
        out = []
        t = t0
        while t < t1:
            end = min(q[i][0], t1) if i < len(q) else t1
            if end > t:
                out.append((t, end, current, sat))
            t = end
            if i < len(q) and q[i][0] <= t1:
                current, sat = q[i][1], q[i][2]
                i += 1
        return out

    def _prune(self) -> None:
        q = self._inputs
        while len(q) > 1 and self.t is not None and q[1][0] <= self.t:
            q.popleft()

    # -- the model ---------------------------------------------------------------------------------
    def _step_mean(self, x: FloatArray, dt: float, u: Input) -> FloatArray:
        """The mean over ``dt`` with input ``u`` (None: free, d is the acceleration); midpoint rule."""
        x = x.copy()
        if u is None:
            acc = x[D]
            x[P] += x[V] * dt + 0.5 * acc * dt * dt
            x[V] += acc * dt
            return x
        x[8] *= math.exp(-dt / self.cfg.disturbance_z_tau_s)
        uv = np.asarray(u)
        acc = x[S] * uv[:3] + x[D] - x[C] * uv[3:]
        acc[2] += self.g
        x[P] += x[V] * dt + 0.5 * acc * dt * dt
        x[V] += acc * dt
        return x

    def _transition(self, dt: float, u: Input) -> tuple[FloatArray, FloatArray]:
        """Φ ≈ I + A·dt + A²·dt²/2 of the model (linear in the state for given inputs), and the
        discretised process noise: white jerk on (p, v, d) per axis, white acceleration on (p, v) while
        commanding, random walks of s and c. Scalar writes: this runs for every substep of every report."""
        cfg = self.cfg
        a = np.zeros((N_STATES, N_STATES))
        q = np.zeros((N_STATES, N_STATES))
        j5, j4, j3, j2 = dt**5 / 20, dt**4 / 8, dt**3 / 6, dt**2 / 2
        w3 = dt**3 / 3
        commanding = u is not None
        if u is None:
            psd_d = (cfg.free_jerk_psd,) * 3
        else:
            psd_d = (cfg.disturbance_psd, cfg.disturbance_psd, cfg.disturbance_z_psd)
            a[8, 8] = -1.0 / cfg.disturbance_z_tau_s
            q[S, S] = cfg.scale_psd * dt
            q[C, C] = cfg.drag_psd * dt
        white = cfg.accel_psd
        for k in range(3):
            p, v, d = k, 3 + k, 6 + k
            a[p, v] = a[v, d] = 1.0
            if u is not None:
                a[v, S] = u[k]
                a[v, C] = -u[3 + k]
            c = psd_d[k]
            q[p, p] = c * j5 + (white * w3 if commanding else 0.0)
            q[p, v] = q[v, p] = c * j4 + (white * j2 if commanding else 0.0)
            q[v, v] = c * w3 + (white * dt if commanding else 0.0)
            q[p, d] = q[d, p] = c * j3
            q[v, d] = q[d, v] = c * j2
            q[d, d] = c * dt
        ad = a * dt
        phi = ad + 0.5 * (ad @ ad)
        phi[_DIAG] += 1.0
        return phi, q

    # -- the filter --------------------------------------------------------------------------------
    def update(self, t: float, pos_ned_m: FloatArray, vel_ned_mps: FloatArray) -> None:
        """Fuse a report taken at vehicle time ``t`` (s); out-of-order ones are ignored."""
        kf = self.kf
        if self.t is None:
            kf.x[P] = pos_ned_m
            kf.x[V] = vel_ned_mps
            kf.P = np.diag([self.cfg.pos_sigma_m**2] * 3 + [self.cfg.vel_sigma_mps**2] * 3 + [4.0] * 3
                           + [self.cfg.scale_prior**2, self.cfg.drag_prior_sd_per_s**2])  # fmt: skip
            self.t = t
            self.updates = 1
            return
        if t < self.t:
            return
        if t - self.t > MAX_GAP_S:  # after a telemetry gap: start again from the report, keep d, s, c
            kf.x[P], kf.x[V] = pos_ned_m, vel_ned_mps
            self._reset_states(tuple((i, self.cfg.pos_sigma_m) for i in range(3))
                               + tuple((i, self.cfg.vel_sigma_mps) for i in range(3, 6)))  # fmt: skip
            self.t = t
            self.updates += 1
            self._prune()
            return
        before = kf.x.copy()
        saturated = False
        for t_a, t_b, u, sat in self._segments(self.t, t):
            saturated = saturated or sat
            n = max(1, math.ceil((t_b - t_a) / MAX_SUBSTEP_S - 1e-9))
            h = (t_b - t_a) / n
            for _ in range(n):
                phi, q = self._transition(h, u)
                x_next = self._step_mean(kf.x, h, u)
                kf.predict(F=phi, Q=q)
                kf.x = x_next
        kf.update(np.concatenate([pos_ned_m, vel_ned_mps]))
        x = kf.x
        if saturated:  # anti-windup: d, s, c do not move while a command saturates
            x[6:] = before[6:]
        elif not self.engaged:  # not commanding: s and c are not observed (d is the acceleration)
            x[9:] = before[9:]
        lo, hi = self.cfg.scale_range
        x[S] = min(max(x[S], lo), hi)
        lo, hi = self.cfg.drag_range_per_s
        x[C] = min(max(x[C], lo), hi)
        self.t = t
        self.updates += 1
        self._prune()

    def predict_to(self, t: float) -> tuple[FloatArray, FloatArray]:
        """(position, velocity) extrapolated to vehicle time ``t`` with the commands known, the filter
        unchanged (the last command is assumed to go on)."""
        if self.t is None:
            raise RuntimeError("no measurement yet")
        x = self.kf.x
        for t_a, t_b, u, _ in self._segments(self.t, min(t, self.t + MAX_GAP_S)):
            n = max(1, math.ceil((t_b - t_a) / MAX_SUBSTEP_S - 1e-9))
            h = (t_b - t_a) / n
            for _ in range(n):
                x = self._step_mean(x, h, u)
        return x[P].copy(), x[V].copy()

    # -- what it found -----------------------------------------------------------------------------
    @property
    def position_std_m(self) -> FloatArray:
        return np.sqrt(np.diag(self.kf.P)[0:3])

    @property
    def disturbance_ned_mps2(self) -> FloatArray:
        return self.kf.x[D].copy()

    @property
    def thrust_scale(self) -> float:
        return float(self.kf.x[S])

    @property
    def drag_per_mass_per_s(self) -> float:
        return float(self.kf.x[C])

    @property
    def std(self) -> dict[str, float | list[float]]:
        sd = np.sqrt(np.diag(self.kf.P))
        return {"disturbance_mps2": sd[D].tolist(), "thrust_scale": float(sd[S]),
                "drag_per_mass_per_s": float(sd[C])}  # fmt: skip

    def correction(self) -> Correction | None:
        """The estimate the setpoints use, or None while gcs is not commanding."""
        if not self.engaged:
            return None
        return Correction(self.disturbance_ned_mps2, self.thrust_scale, self.drag_per_mass_per_s)
