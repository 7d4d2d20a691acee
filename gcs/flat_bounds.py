"""Certified enclosures of the flatness quantities over short time intervals, without sampling inside them.

The feasibility check (:mod:`gcs.feasibility`) samples the flat state densely only where a limit's peak can
be; everywhere else it needs a proof that the quantity stays below what the samples found. This module gives
that proof per interval ``[c − h, c + h]`` (a fixed fraction of a piece):

1. **The flat outputs, exactly.** Each axis polynomial is re-expanded about the interval's centre (a Taylor
   shift of its coefficients, :func:`centred_rows`): ``q(c + τ) = Σ e_i (τ/h)^i``. The centre values of
   every derivative are ``k!·e_k/h^k`` and ``|q^(k)(t) − q^(k)(c)| ≤ Σ_{i>k} |e_i|·i!/(i−k)!/h^k`` on the
   whole interval — no remainder term: the polynomial is finite.
2. **Through the flatness map** (the formulas of :func:`gcs.flatness.flat_state`), with vector bounds:
   the thrust vector f = m(a + g·up) + k·v lies in a ball of radius ρ about its centre value f_c, so the
   thrust is within ±ρ of ‖f_c‖ and its direction within θ = asin(ρ/‖f_c‖) of the centre direction (so the
   tilt is within ±θ of the centre tilt). Body rates: |(p, q)| = ‖ḟ⊥‖/T, bounded by the projection's
   change (‖P_z − P_zc‖ = sin θ); |r| ≤ (|ψ̇| + |(p, q)| sin ϑ)/cos ϑ with ϑ the largest tilt (the heading
   constraint's denominator ‖b_z × b_n‖ is at least cos ϑ, for the paper's and the alternate heading alike);
   the angular acceleration from the same formulas term by term; then ‖ω(t) − ω(c)‖ ≤ h·sup‖ω̇‖ (the body
   rate's derivative in the body frame is the angular acceleration). Rotor speeds squared are linear in
   thrust and torque (the mixer), the torque is bounded from the angular acceleration and Euler's equation,
   and the rotors' gyroscopic term by solving its own bound (x = base + 2c·√x).
3. **Where the bounds are no proof** — thrust that may vanish within the interval, or a tilt that may exceed
   60° (near 90° the heading construction switches and the attitude may jump) — the interval is marked
   invalid and the check samples it as before.

Every bound is widened by a relative 1e-9 for rounding. Tests compare each bound with the flat state on a
dense grid of random aggressive trajectories (``tests/unit/test_flat_bounds.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np

from gcs.planning.polynomial import FloatArray, falling_factorials
from gcs.planning.trajectory import Trajectory
from gcs.vehicle import Vehicle

MAX_TILT_FOR_BOUNDS_RAD = math.radians(60.0)
MAX_BOUND_DEGREE = 15  # beyond this the coefficient shift loses accuracy: such pieces are sampled instead
_ROUNDING = 1e-9


def centred_rows(coeffs: FloatArray, centre: FloatArray, half: FloatArray) -> FloatArray:
    """Row ``i`` of ``coeffs`` (R, d+1), a polynomial in s, re-expanded as a polynomial in
    σ = (s − centre[i]) / half[i]: ``p(centre + half·σ) = Σ e_k σ^k`` — the Taylor shift, row-wise."""
    e = np.array(coeffs, dtype=float, copy=True)
    d = e.shape[1] - 1
    x0 = centre[:, None]
    for i in range(d):  # repeated synthetic division by (s − centre)
        for j in range(d - 1, i - 1, -1):
            e[:, j] += x0[:, 0] * e[:, j + 1]
    return e * half[:, None] ** np.arange(d + 1)


@dataclass(frozen=True)
class AxisEnclosure:
    """Per interval: each time derivative's centre value (R, K) and its largest change over the interval."""

    centre: FloatArray
    radius: FloatArray


def axis_enclosures(
    breaks: FloatArray, coeffs: FloatArray, t_mid: FloatArray, half_s: float | FloatArray, up_to: int
) -> AxisEnclosure:
    """Derivatives 0..``up_to`` of one piecewise polynomial (``breaks``, ``coeffs``) about the centres
    ``t_mid`` (R,) of intervals of half-width ``half_s`` that each lie within one of its pieces."""
    idx = np.clip(np.searchsorted(breaks, t_mid, side="right") - 1, 0, coeffs.shape[0] - 1)
    dur = breaks[idx + 1] - breaks[idx]
    centre_s = (t_mid - breaks[idx]) / dur
    half = np.broadcast_to(np.asarray(half_s, dtype=float), t_mid.shape)
    return _enclosure_from_centred(centred_rows(coeffs[idx], centre_s, half / dur), half, up_to)


@cache
def _regular_shifts(degree: int, per_piece: int) -> FloatArray:
    """M[k] with p(c_k + h·σ) = Σ_j σ^j (a @ M[k])_j, c_k = (k + ½)/K, h = (1 + 1e-9)/(2K)."""
    from math import comb

    h = (0.5 / per_piece) * (1.0 + 1e-9)
    out = np.zeros((per_piece, degree + 1, degree + 1))
    for k in range(per_piece):
        c = (k + 0.5) / per_piece
        for i in range(degree + 1):
            for j in range(i + 1):
                out[k, i, j] = comb(i, j) * c ** (i - j) * h**j
    return out


def _enclosure_from_centred(e: FloatArray, half_s: FloatArray, up_to: int) -> AxisEnclosure:
    """Centre values and radii of derivatives 0..``up_to`` from centred coefficients ``e`` (R, d+1)."""
    d = e.shape[1] - 1
    weights, factor = _derivative_weights(d, up_to)
    scale = half_s[:, None] ** np.arange(up_to + 1)
    padded = e[:, : up_to + 1] if d >= up_to else np.pad(e, ((0, 0), (0, up_to - d)))
    return AxisEnclosure(padded * factor / scale, _rows_times(np.abs(e), weights) / scale)


def _rows_times(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a @ b`` for many rows and a small inner size, through einsum's own loops: a threaded BLAS call on
    such shapes spends more CPU waiting for its threads than computing on this busy 2-core machine."""
    return np.asarray(np.einsum("ri,ij->rj", a, b))


@cache
def _derivative_weights(degree: int, up_to: int) -> tuple[FloatArray, FloatArray]:
    """W[i, k] = i!/(i−k)! for i > k (the k-th derivative's radius reads |e_i|·W[i, k]), and k!."""
    weights = np.zeros((degree + 1, up_to + 1))
    factor = np.zeros(up_to + 1)
    for k in range(min(up_to, degree) + 1):
        falling = falling_factorials(degree, k)  # for i = k..degree
        factor[k] = falling[0]
        weights[k + 1 :, k] = falling[1:]
    return weights, factor


@dataclass(frozen=True)
class FlatInputs:
    """The flat outputs at interval centres with their largest change over each interval (R rows)."""

    t_mid_s: FloatArray
    half_s: FloatArray
    pos: AxisEnclosure  # centre (R, 3, 6): derivatives 0..5 per axis; radius (R, 3, 6)
    yaw: AxisEnclosure  # centre (R, 4): yaw and its derivatives 1..3; radius (R, 4)


def flat_inputs(traj: Trajectory, t_mid: FloatArray, half_s: FloatArray) -> FlatInputs:
    """:class:`FlatInputs` of ``traj`` about ``t_mid`` (each interval within one piece of every axis)."""
    axes = [axis_enclosures(a.breaks, a.coeffs, t_mid, half_s, 5) for a in (traj.x, traj.y, traj.z)]
    pos = AxisEnclosure(np.stack([a.centre for a in axes], 1), np.stack([a.radius for a in axes], 1))
    yaw = axis_enclosures(traj.yaw.breaks, traj.yaw.coeffs, t_mid, half_s, 3)
    return FlatInputs(t_mid, np.broadcast_to(half_s, t_mid.shape), pos, yaw)


def flat_inputs_regular(
    traj: Trajectory, breaks: FloatArray, per_piece: int, pieces: slice
) -> FlatInputs | None:
    """:func:`flat_inputs` about the centres of ``per_piece`` equal intervals of each of the pieces
    ``pieces`` of ``breaks``, when every axis has exactly these breaks (else None): the four axes re-expanded
    together, by one fixed change of basis per interval position."""
    axes = traj.axes()
    if not all(np.array_equal(a.breaks, breaks) for a in axes):
        return None
    dur = np.diff(breaks)[pieces]
    d = max(a.degree for a in axes)
    coeffs = np.stack([np.pad(a.coeffs[pieces], ((0, 0), (0, d - a.degree))) for a in axes])  # (4, P, d+1)
    k = per_piece
    shift = _regular_shifts(d, k).transpose(1, 0, 2).reshape(d + 1, k * (d + 1))  # (d+1, K·(d+1))
    e = _rows_times(coeffs.reshape(-1, d + 1), shift).reshape(4, -1, d + 1)  # (4, P·K, d+1)
    half = np.repeat(dur * (0.5 / k) * (1.0 + 1e-9), k)
    up_to = 5
    weights, factor = _derivative_weights(d, up_to)
    scale = half[:, None] ** np.arange(up_to + 1)
    centre = e[:, :, : up_to + 1] * factor / scale if d >= up_to else None
    radius = _rows_times(np.abs(e).reshape(-1, d + 1), weights).reshape(4, -1, up_to + 1) / scale
    if centre is None:
        centre = np.pad(e, ((0, 0), (0, 0), (0, up_to - d))) * factor / scale
    pos = AxisEnclosure(centre[:3].transpose(1, 0, 2), radius[:3].transpose(1, 0, 2))
    yaw = AxisEnclosure(centre[3, :, :4], radius[3, :, :4])
    frac = (np.arange(k) + 0.5) / k
    t_mid = (breaks[:-1][pieces][:, None] + dur[:, None] * frac[None, :]).reshape(-1)
    return FlatInputs(t_mid, half, pos, yaw)


def bounds_apply(traj: Trajectory) -> bool:
    """Whether :func:`flat_enclosures` may be used on ``traj`` (every axis of moderate degree)."""
    return all(a.degree <= MAX_BOUND_DEGREE for a in traj.axes())


@dataclass(frozen=True)
class _Jet:
    """Bounds on |x|, |ẋ| and |ẍ| over an interval (arrays), and the same for sums, products, inverses."""

    d0: FloatArray
    d1: FloatArray
    d2: FloatArray

    def __add__(self, other: _Jet) -> _Jet:
        return _Jet(self.d0 + other.d0, self.d1 + other.d1, self.d2 + other.d2)

    def __mul__(self, other: _Jet) -> _Jet:
        return _Jet(
            self.d0 * other.d0,
            self.d1 * other.d0 + self.d0 * other.d1,
            self.d2 * other.d0 + 2.0 * self.d1 * other.d1 + self.d0 * other.d2,
        )

    def reciprocal(self, low: FloatArray) -> _Jet:
        """1/x for x ≥ ``low`` > 0."""
        return _Jet(1.0 / low, self.d1 / low**2, self.d2 / low**2 + 2.0 * self.d1**2 / low**3)

    def inverse_sqrt(self, low: FloatArray) -> _Jet:
        """x^(−1/2) for x ≥ ``low`` > 0."""
        return _Jet(
            low**-0.5, 0.5 * self.d1 * low**-1.5, 0.75 * self.d1**2 * low**-2.5 + 0.5 * self.d2 * low**-1.5
        )


@dataclass(frozen=True)
class FlatEnclosure:
    """Certified ranges over each interval (R rows); ``valid`` False where they prove nothing.

    thrust_lo_n, thrust_hi_n : collective thrust; tilt_hi_rad : largest tilt; body_rate_hi_radps : ‖ω‖;
    rotor_sq_lo, rotor_sq_hi : smallest and largest Ω_i² of any rotor; turn_hi_radps : ‖ω‖ + |ψ̇|.
    For error bounds between samples (NaN where not ``valid``), how fast the rates can change:
    pq_rate_hi_radps2 ≥ |d|(p, q)|/dt| (the tilt changes at most at |(p, q)|), thrust_accel_hi_nps2 ≥ |T̈|,
    body_jerk_hi_radps3 ≥ ‖ω̈‖ (‖ω‖ changes at most at ‖ω̇‖); and rotor_sq_rate_hi ≥ |dΩ_i²/dt| itself.
    """

    valid: np.ndarray
    thrust_lo_n: FloatArray
    thrust_hi_n: FloatArray
    tilt_hi_rad: FloatArray
    body_rate_hi_radps: FloatArray
    rotor_sq_lo: FloatArray
    rotor_sq_hi: FloatArray
    turn_hi_radps: FloatArray
    pq_rate_hi_radps2: FloatArray
    thrust_accel_hi_nps2: FloatArray
    body_jerk_hi_radps3: FloatArray
    rotor_sq_rate_hi: FloatArray


def flat_enclosures(
    inputs: FlatInputs,
    frame: str,
    vehicle: Vehicle,
    *,
    body_rate_centre_radps: FloatArray,
    tilt_centre_rad: FloatArray,
    rotor_sq_centre: FloatArray,
    body_accel_centre_radps2: FloatArray,
    gyroscopic: bool = True,
) -> FlatEnclosure:
    """Certified ranges of the flatness quantities over each interval of ``inputs``.

    ``body_rate_centre_radps`` (R,) ‖ω‖, ``tilt_centre_rad`` (R,), ``rotor_sq_centre`` (R, 4) Ω_i² and
    ``body_accel_centre_radps2`` (R,) ‖ω̇‖ at the centres come from :func:`gcs.flatness.flat_state`
    evaluated there (they anchor the centred bounds).
    """
    s = 1.0 if frame == "enu" else -1.0
    m, g, kd = vehicle.mass_kg, vehicle.gravity_mps2, vehicle.linear_drag_coeff
    pc, pr = inputs.pos.centre, inputs.pos.radius  # (R, 3, 6)
    h = np.asarray(inputs.half_s, dtype=float)
    up = np.array([0.0, 0.0, s])

    def norm(v: FloatArray) -> FloatArray:
        return np.sqrt(np.einsum("ij,ij->i", v, v))

    def force(k: int) -> tuple[FloatArray, FloatArray]:
        """The k-th derivative of f = m(a + g·up) + kd·v at the centres, and the radius of its ball."""
        centre = m * pc[:, :, k + 2] + kd * pc[:, :, k + 1] + (m * g * up if k == 0 else 0.0)
        return centre, norm(m * pr[:, :, k + 2] + kd * pr[:, :, k + 1])

    (f_c, rho_f), (fd_c, rho_fd), (fdd_c, rho_fdd), (fddd_c, rho_fddd) = (force(k) for k in range(4))
    yc, yr = np.abs(inputs.yaw.centre), inputs.yaw.radius
    psi1, psi2, psi3 = (yc[:, k] + yr[:, k] for k in (1, 2, 3))

    thrust_c = norm(f_c)
    thrust_lo = thrust_c - rho_f
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(thrust_c > 0, rho_f / np.where(thrust_c > 0, thrust_c, 1.0), np.inf)
    theta = np.arcsin(np.clip(ratio, 0.0, 1.0))  # largest angle between f and f_c
    tilt_hi = tilt_centre_rad + theta
    valid = (thrust_lo > 0) & (ratio < 1.0) & (tilt_hi <= MAX_TILT_FOR_BOUNDS_RAD)
    valid &= np.all(np.isfinite(pc), axis=(1, 2)) & np.all(np.isfinite(pr), axis=(1, 2))
    valid &= np.all(np.isfinite(yc), axis=1) & np.all(np.isfinite(yr), axis=1)
    t_lo = np.where(valid, thrust_lo, 1.0)
    cos_t = np.where(valid, np.cos(np.minimum(tilt_hi, MAX_TILT_FOR_BOUNDS_RAD)), 1.0)
    sin_t = np.sqrt(np.maximum(1.0 - cos_t**2, 0.0))

    # Magnitudes over the interval, from the formulas of flat_state term by term. Bounds on a quantity and
    # its first two time derivatives travel together as a _Jet (|x|, |ẋ|, |ẍ| at most).
    z_c = f_c / np.where(thrust_c > 0, thrust_c, 1.0)[:, None]
    fd_perp_c = norm(fd_c - np.einsum("ij,ij->i", fd_c, z_c)[:, None] * z_c)
    fd_hi, fdd_hi, fddd_hi = norm(fd_c) + rho_fd, norm(fdd_c) + rho_fdd, norm(fddd_c) + rho_fddd
    pq = (fd_perp_c + norm(fd_c) * np.sin(theta) + rho_fd) / t_lo  # |(p, q)| = ‖ḟ⊥‖/T
    r0 = (psi1 + pq * sin_t) / cos_t
    acc_xy = fdd_hi / t_lo + 2.0 * fd_hi * pq / t_lo + r0 * pq  # |(ṗ, q̇)|: α_x, α_y of flat_state
    # Within 60° of vertical the heading is the paper's (eq. 24), where r = b3·ψ̇/n² + p·c/n with
    # c = b_z·b_n, n² = 1 − c² ≥ cos²ϑ and b3 = cos(tilt) (from b_y·b_n = 0 differentiated; b_y·b_n⊥ = b3/n).
    w0 = np.hypot(pq, r0)
    b3 = _Jet(np.ones_like(pq), pq, acc_xy + w0 * pq)  # ḃ_z = ω × b_z: only p, q turn it
    yaw_rate_jet = _Jet(psi1, psi2, psi3)
    # c = b_z·b_n about its centre value: ċ = ḃ_z·b_n + b_z·b_n⊥·ψ̇.
    yaw_c = inputs.yaw.centre[:, 0]
    c_centre = np.abs(s * (z_c[:, 0] * np.cos(yaw_c) + z_c[:, 1] * np.sin(yaw_c)))
    c_rate = pq + sin_t * psi1
    c_hi = np.minimum(sin_t, c_centre + h * c_rate)
    c_h = _Jet(c_hi, c_rate, acc_xy + w0 * pq + 2.0 * pq * psi1 + sin_t * psi2 + c_hi * psi1**2)
    n_sq = _Jet(np.ones_like(pq), 2.0 * c_hi * c_h.d1, 2.0 * (c_h.d1**2 + c_hi * c_h.d2))
    cos_sq = np.maximum(1.0 - c_hi**2, cos_t**2)
    inv_n_sq = n_sq.reciprocal(cos_sq)
    inv_n = n_sq.inverse_sqrt(cos_sq)
    p_first = _Jet(pq, acc_xy, np.zeros_like(pq))  # p̈ is bounded below, once α_z is
    r_first = b3 * yaw_rate_jet * inv_n_sq + p_first * c_h * inv_n
    acc_z = r_first.d1  # ṙ
    r = np.minimum(r0, r_first.d0)
    w = np.hypot(pq, r)  # ‖ω‖
    acc = np.hypot(acc_xy, acc_z)  # ‖ω̇‖
    t_dd = pq * fd_hi + fdd_hi  # |T̈|
    acc_xy_d = math.sqrt(2.0) * (
        w * fdd_hi / t_lo + fddd_hi / t_lo + fdd_hi * fd_hi / t_lo**2
        + 2.0 * t_dd * pq / t_lo + 2.0 * fd_hi * acc_xy / t_lo + 2.0 * fd_hi**2 * pq / t_lo**2
        + acc_z * pq + r * acc_xy
    )  # fmt: skip
    acc_z_d = (b3 * yaw_rate_jet * inv_n_sq + _Jet(pq, acc_xy, acc_xy_d) * c_h * inv_n).d2  # r̈
    acc_d = np.hypot(acc_xy_d, acc_z_d)  # ‖ω̈‖

    body_rate_hi = np.minimum.reduce([
        body_rate_centre_radps + h * acc,
        body_rate_centre_radps + h * body_accel_centre_radps2 + 0.5 * h**2 * acc_d,
        w,
    ])  # fmt: skip
    thrust_hi = np.minimum(thrust_c + rho_f, thrust_c + h * fd_hi)
    thrust_lo = np.maximum(thrust_lo, thrust_c - h * fd_hi)
    tilt_hi = np.minimum(tilt_hi, tilt_centre_rad + h * pq)

    ix, iy, iz = (float(v) for v in np.asarray(vehicle.inertia_kgm2, dtype=float).reshape(-1)[:3])
    b, d, arm = vehicle.thrust_factor, vehicle.drag_factor, vehicle.arm_length_m
    i_r = vehicle.rotor_inertia_kgm2 if gyroscopic else 0.0

    def rotor_spread(tau_xy: FloatArray, tau_z: FloatArray) -> FloatArray:
        """The most |Ω_i² − T/4b| (or its rate) that torques (or their rates) of these sizes give."""
        return 0.25 * tau_z / d + 0.5 * tau_xy / (arm * b)

    # From scratch: Ω_i² within T/4b ± the torques' share; Ω_r = Ω1 − Ω2 + Ω3 − Ω4 ≤ 2·max Ω_i, so
    # x ≤ base + 2c·√x  ⇔  √x ≤ c + √(c² + base).
    tau_xy = max(ix, iy) * acc_xy + max(abs(iz - iy), abs(iz - ix)) * pq * r
    tau_z = iz * acc_z + abs(iy - ix) * pq**2 / 2.0
    spread = rotor_spread(tau_xy, tau_z)
    gyro = 0.5 * i_r * pq / (arm * b)
    root = gyro + np.sqrt(gyro**2 + np.maximum(0.25 * thrust_hi / b + spread, 0.0))
    scratch_hi = root**2
    scratch_lo = 0.25 * thrust_lo / b - spread - 2.0 * gyro * root
    # Centred: Ω_i²(t) within Ω_i²(c) ± h·sup|dΩ_i²/dt|, with the gyroscopic rate solved from its own bound
    # (|Ω̇_r| ≤ Σ|dΩ_i²/dt|/(2Ω_min) needs every rotor spinning: Ω_i² ≥ scratch_lo > 0).
    tau_xy_d = max(ix, iy) * acc_xy_d + max(abs(iz - iy), abs(iz - ix)) * (acc_xy * r + pq * acc_z)
    tau_z_d = iz * acc_z_d + abs(iy - ix) * 2.0 * acc_xy * pq
    omega_min = np.sqrt(np.maximum(scratch_lo, 0.0))
    rate0 = fd_hi / (4.0 * b) + rotor_spread(tau_xy_d + i_r * 2.0 * root * acc_xy, tau_z_d)
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(omega_min > 0, 0.5 * i_r * pq / (arm * b) * 2.0 / omega_min, np.inf)
    contract = gain < 0.5
    rate = np.where(contract, rate0 / np.where(contract, 1.0 - gain, 1.0), np.inf)
    centred_hi = np.max(rotor_sq_centre, axis=1) + h * rate
    centred_lo = np.min(rotor_sq_centre, axis=1) - h * rate
    rotor_hi = np.minimum(scratch_hi, centred_hi)
    rotor_lo = np.maximum(scratch_lo, centred_lo)

    widen = 1.0 + _ROUNDING
    inf = np.inf
    return FlatEnclosure(
        valid=valid,
        thrust_lo_n=np.where(valid, thrust_lo / widen, -inf),
        thrust_hi_n=np.where(valid, thrust_hi * widen, inf),
        tilt_hi_rad=np.where(valid, tilt_hi * widen, inf),
        body_rate_hi_radps=np.where(valid, body_rate_hi * widen, inf),
        rotor_sq_lo=np.where(valid, rotor_lo - _ROUNDING * np.abs(rotor_hi), -inf),
        rotor_sq_hi=np.where(valid, rotor_hi * widen, inf),
        turn_hi_radps=np.where(valid, (body_rate_hi + psi1) * widen, inf),
        pq_rate_hi_radps2=np.where(valid, acc_xy * widen, np.nan),  # d(p, q)/dt = (ω̇_x, ω̇_y)
        thrust_accel_hi_nps2=np.where(valid, t_dd * widen, np.nan),
        body_jerk_hi_radps3=np.where(valid, acc_d * widen, np.nan),
        rotor_sq_rate_hi=np.where(valid & np.isfinite(rate), rate * widen, np.nan),
    )
