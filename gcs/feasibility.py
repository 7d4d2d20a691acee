"""Dynamic feasibility: every limit checked on the whole trajectory, and time scaling to meet them.

Limits on derivatives of position and yaw are polynomial: their peaks are found piece by piece and refined
to the true extremum (pieces whose Bernstein bound cannot reach the best end value are skipped). Limits that
need differential flatness (tilt, thrust, body rate, rotor speeds) are the extremes of a dense grid of
samples, each peak with an error bound for what lies between samples. Certified interval bounds
(:mod:`gcs.flat_bounds`) decide which samples can matter — only those are evaluated — and bound what lies
between them; where those bounds prove nothing (steep tilt, thrust near zero), the samples are refined
where the attitude turns fast and the error bounds come from the rates at the samples. A limit holds when
peak + error bound is within it.

Scaling: stretching every segment time by ``k`` divides velocity by k, acceleration by k², jerk by k³;
tilt, thrust and rotor speeds follow the acceleration. Where the method's plan is the same path re-timed
(:func:`gcs.planning.planner.stretch_invariant`), candidates are re-timed, not solved again; the stretch
comes from those laws, a secant on the nonlinear limits and a safeguarded bracket, to 0.1 %: the shortest
uniformly scaled trajectory that meets every limit, fully checked. Timed missions are only ever slowed
down (their times are the user's); untimed ones may also be sped up.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, fields, replace

import numpy as np

from gcs.errors import InfeasibleTrajectory
from gcs.flat_bounds import FlatEnclosure, bounds_apply, flat_enclosures, flat_inputs, flat_inputs_regular
from gcs.flatness import FlatnessSingularity, FlatOutputs, LimitState, limit_state
from gcs.mission import Limits, Mission
from gcs.mission.loader import MAX_TIME_S
from gcs.planning.analysis import all_breaks, dense_times, norm_sq_rows, peak_norm
from gcs.planning.extrema import max_of_groups, max_on_unit_interval, product_rows
from gcs.planning.polynomial import FloatArray, PiecewisePolynomial
from gcs.planning.trajectory import Trajectory
from gcs.vehicle import Vehicle, default_vehicle, load_vehicle

SAMPLES_PER_PIECE = 64
MAX_SAMPLE_TURN_RAD = 0.1  # attitude turn between flatness samples, at most (where tilt is moderate)
MIN_SAMPLE_TURN_RAD = 0.005  # ... and the finest spacing asked for, near horizontal thrust
MAX_FLATNESS_SAMPLES = 20_000
SCALE_TOLERANCE = 1e-3
MAX_FLIGHT_S = MAX_TIME_S  # the longest a scaled plan may last: as long as a mission's times may run
_MAX_SEARCH_STEPS = 80  # checks the time-scaling search makes at most before its bisection

# name: (unit, kind, exponent of the time scale it follows, description)
LIMITS: dict[str, tuple[str, str, int, str]] = {
    "speed_mps": ("m/s", "max", 1, "speed"),
    "accel_mps2": ("m/s²", "max", 2, "acceleration"),
    "jerk_mps3": ("m/s³", "max", 3, "jerk"),
    "yaw_rate_dps": ("°/s", "max", 1, "yaw rate"),
    "tilt_deg": ("°", "max", 2, "tilt"),
    "thrust_frac": ("of max thrust", "max", 2, "thrust"),
    "thrust_frac_min": ("of max thrust", "min", 2, "minimum thrust"),
    "body_rate_dps": ("°/s", "max", 1, "body rate"),
    "rotor_speed_radps": ("rad/s", "max", 2, "rotor speed"),
    "rotor_speed_min_radps": ("rad/s", "min", 2, "minimum rotor speed"),
}


@dataclass(frozen=True)
class LimitCheck:
    """One limit on the whole trajectory: its extreme value, when, the bound, and the sampling error bound."""

    name: str
    peak: float
    t_s: float
    bound: float | None
    error_bound: float = 0.0

    @property
    def kind(self) -> str:
        return LIMITS[self.name][1]

    @property
    def ok(self) -> bool:
        if self.bound is None:
            return True
        if self.kind == "max":
            return self.peak + self.error_bound <= self.bound * (1 + 1e-9)
        return self.peak - self.error_bound >= self.bound * (1 - 1e-9)

    def describe(self) -> str:
        unit, kind, _, what = LIMITS[self.name]
        rel = "above" if kind == "max" else "below"
        return (
            f"{what} {self.peak:.4g} {unit} at t={self.t_s:.3f} s is {rel} its limit {self.bound:.4g} {unit}"
            if self.bound is not None
            else f"{what} {self.peak:.4g} {unit} at t={self.t_s:.3f} s"
        )


@dataclass(frozen=True)
class FeasibilityReport:
    """Every limit's check; ``scale`` is the factor applied to the segment times (1 when none)."""

    checks: tuple[LimitCheck, ...]
    scale: float = 1.0

    @property
    def feasible(self) -> bool:
        return all(c.ok for c in self.checks)

    def violations(self) -> list[LimitCheck]:
        return [c for c in self.checks if not c.ok]

    def peaks(self) -> dict[str, float]:
        return {c.name: c.peak for c in self.checks}

    def bounds(self) -> dict[str, float | None]:
        return {c.name: c.bound for c in self.checks}

    def peak_times(self) -> dict[str, float]:
        return {c.name: c.t_s for c in self.checks}

    def error_bounds(self) -> dict[str, float]:
        return {c.name: c.error_bound for c in self.checks}


def mission_vehicle(mission: Mission) -> Vehicle:
    """The vehicle a mission names (its ``vehicle:`` file), or the packaged default."""
    return load_vehicle(mission.vehicle_path) if mission.vehicle_path else default_vehicle()


def bounds_for(limits: Limits, vehicle: Vehicle) -> dict[str, float | None]:
    """Each limit's bound in the units of :data:`LIMITS`.

    Physical limits always apply: rotor speeds within the vehicle's range, tilt at most 90° (thrust with an
    upward component). The others apply only when the mission sets them.
    """
    deg = math.degrees
    max_thrust = vehicle.max_thrust_n
    return {
        "speed_mps": limits.velocity_mps,
        "accel_mps2": limits.acceleration_mps2,
        "jerk_mps3": limits.jerk_mps3,
        "yaw_rate_dps": deg(limits.yaw_rate_radps) if limits.yaw_rate_radps is not None else None,
        # Beyond 90° the thrust points down: no multirotor follows that, whatever else it allows.
        "tilt_deg": deg(limits.tilt_rad) if limits.tilt_rad is not None else 90.0,
        "thrust_frac": limits.thrust_max_frac,
        "thrust_frac_min": limits.thrust_min_frac,
        "body_rate_dps": deg(limits.body_rate_radps) if limits.body_rate_radps is not None else None,
        "rotor_speed_radps": min(vehicle.rotor_speed_max_radps, limits.rotor_speed_max_radps or math.inf),
        "rotor_speed_min_radps": max(vehicle.rotor_speed_min_radps, limits.rotor_speed_min_radps or 0.0)
        if max_thrust > 0
        else None,
    }


def _yaw_rate_peak(yaw: PiecewisePolynomial) -> tuple[float, float]:
    """Exact max |yaw'| (rad/s) and its time, piece by piece."""
    if yaw.degree < 1:
        return 0.0, float(yaw.breaks[0])
    j = np.arange(1, yaw.degree + 1)
    dc = yaw.coeffs[:, 1:] * j / yaw.durations[:, None]
    hi, s_hi = max_on_unit_interval(dc, overall=True)  # only the largest of each is needed exactly
    lo, s_lo = max_on_unit_interval(-dc, overall=True)
    vals = np.maximum(hi, lo)
    i = int(np.argmax(vals))
    s = s_hi[i] if hi[i] >= lo[i] else s_lo[i]
    return float(vals[i]), float(yaw.breaks[i] + s * yaw.durations[i])


def _polynomial_checks(traj: Trajectory, t: FloatArray, bounds: dict[str, float | None]) -> list[LimitCheck]:
    """Speed, acceleration, jerk and yaw rate: exact maxima of |d^k pos|² and yaw'² per piece, every piece
    that may hold one searched in one pass (:func:`max_of_groups`)."""
    names = (("speed_mps", 1), ("accel_mps2", 2), ("jerk_mps3", 3))
    rows = [norm_sq_rows(traj, k) for _, k in names]
    yaw = traj.yaw
    yaw_sq = None
    if yaw.degree >= 1:
        j = np.arange(1, yaw.degree + 1)
        dc = yaw.coeffs[:, 1:] * j / yaw.durations[:, None]
        yaw_sq = product_rows(dc, dc)
    if any(r is None for r in rows) or yaw_sq is None:  # axes on different pieces: as before
        checks = []
        for name, k in names:
            value, at = peak_norm(traj, k, t)
            checks.append(LimitCheck(name, value, at, bounds[name]))
        yaw_rate, yaw_t = _yaw_rate_peak(traj.yaw)
        checks.append(LimitCheck("yaw_rate_dps", math.degrees(yaw_rate), yaw_t, bounds["yaw_rate_dps"]))
        return checks
    groups = [r for r in rows if r is not None] + [yaw_sq]
    found = max_of_groups(groups)
    checks = []
    for (name, _), (value, row, s) in zip(names, found[:3], strict=True):
        at = float(traj.x.breaks[row] + s * traj.x.durations[row])
        checks.append(LimitCheck(name, math.sqrt(max(value, 0.0)), at, bounds[name]))
    value, row, s = found[3]
    at = float(yaw.breaks[row] + s * yaw.durations[row])
    checks.append(
        LimitCheck("yaw_rate_dps", math.degrees(math.sqrt(max(value, 0.0))), at, bounds["yaw_rate_dps"])
    )
    return checks


def _interval_error(rate: FloatArray, t: FloatArray) -> FloatArray:
    """Bound on how far a quantity can exceed its samples between them, from its rate at the samples.

    On [t_i, t_i+1], |f(t) − max(f_i, f_i+1)| ≤ r̂ Δt / 2 with r̂ the larger adjacent |rate|, widened by the
    change of rate across the interval (a second-order term) — returned per sample as the larger bound of
    the two intervals it touches.
    """
    dt = np.diff(t)
    r = np.abs(rate)
    r_hat = np.maximum(r[:-1], r[1:]) + np.abs(np.diff(r))
    per_interval = r_hat * dt / 2.0
    out = np.zeros_like(t)
    out[:-1] = per_interval
    out[1:] = np.maximum(out[1:], per_interval)
    return out


FLATNESS_CHUNK_SAMPLES = 50_000  # samples whose flat state is held at once (the check streams through them)
_HALO = 2  # neighbours each side a sample's error bound reads (its rate's gradient, then the intervals)


@dataclass(frozen=True)
class _Extreme:
    """One limit over some samples: the extreme sampled value and its time, and ``reach``, how far the
    quantity can go between the samples (the largest value + error bound of any of them; the smallest
    value − error bound for a minimum)."""

    value: float
    t_s: float
    reach: float

    def error(self) -> float:
        return abs(self.reach - self.value)


@dataclass(frozen=True)
class _FlatExtremes:
    """The flatness limits' extremes over some samples (the first sample wins ties, as ``argmax`` does)."""

    tilt_rad: _Extreme
    thrust_max: _Extreme
    thrust_min: _Extreme
    body_rate_radps: _Extreme
    rotor_sq_max: _Extreme
    rotor_sq_min: _Extreme

    def merged(self, later: _FlatExtremes) -> _FlatExtremes:
        """These and ``later`` (samples after these): the larger (smaller) value, the earlier on ties."""

        def hi(a: _Extreme, b: _Extreme) -> _Extreme:
            best = b if b.value > a.value else a
            return _Extreme(best.value, best.t_s, max(a.reach, b.reach))

        def lo(a: _Extreme, b: _Extreme) -> _Extreme:
            best = b if b.value < a.value else a
            return _Extreme(best.value, best.t_s, min(a.reach, b.reach))

        return _FlatExtremes(
            hi(self.tilt_rad, later.tilt_rad),
            hi(self.thrust_max, later.thrust_max),
            lo(self.thrust_min, later.thrust_min),
            hi(self.body_rate_radps, later.body_rate_radps),
            hi(self.rotor_sq_max, later.rotor_sq_max),
            lo(self.rotor_sq_min, later.rotor_sq_min),
        )


_NONE = _Extreme(math.nan, math.nan, math.nan)
_NO_EXTREMES = _FlatExtremes(_NONE, _NONE, _NONE, _NONE, _NONE, _NONE)


def _state(traj: Trajectory, vehicle: Vehicle, t: FloatArray, first_index: int) -> LimitState:
    """:func:`gcs.flatness.limit_state` at ``t``, a slice starting at sample ``first_index`` of the whole; a
    singularity names its sample in the whole."""
    try:
        return limit_state(FlatOutputs.from_trajectory(traj, t), vehicle)
    except FlatnessSingularity as exc:
        raise FlatnessSingularity(
            str(exc), index=exc.index + first_index, time_s=exc.time_s, kind=exc.kind
        ) from None


@dataclass(frozen=True)
class _SampleRates:
    """Per evaluated sample, certified bounds around it (the largest over the coarse intervals of it and its
    two neighbours; NaN where no bound holds: the sampled rates alone are used there) on how fast the rates
    of tilt, thrust and body rate change, and on the rate of Ω²; and the ranges of those intervals (a cap
    on any error bound: ±inf where none)."""

    tilt: FloatArray
    thrust: FloatArray
    body_rate: FloatArray
    rotor_sq: FloatArray
    tilt_cap: FloatArray
    thrust_cap_hi: FloatArray
    thrust_cap_lo: FloatArray
    body_rate_cap: FloatArray
    rotor_sq_cap_hi: FloatArray
    rotor_sq_cap_lo: FloatArray


def _pair_reach(
    values: FloatArray,
    rate: FloatArray,
    rate_change: FloatArray,
    cap: FloatArray,
    sampled_rate: FloatArray,
    t: FloatArray,
    pairs: np.ndarray,
    to_break: np.ndarray,
    kind: str,
) -> float:
    """How far the quantity can go on the sample intervals ``pairs`` (left ends, local indices: each pair
    is samples j and j + 1, neighbours in the full grid), the larger (smaller, for a minimum) of their
    values included.

    Certified where both ends have bounds: with r the exact rate at each end and A a bound on how fast it
    changes (zero where ``rate`` is itself a bound over the interval), the quantity moves at most
    s/2·max(r) + A·s²/8 from the nearer end (the rate at distance d from an end is at most r + A·d). An
    interval that ends at a break is measured from its left end alone, over the whole gap: the next
    piece's derivatives may make the quantity jump there. Never beyond the intervals' certified range
    ``cap``. Elsewhere (NaN bounds) the sampled rates give it, as with dense sampling alone
    (:func:`_interval_error`)."""
    if pairs.size == 0:
        return -math.inf if kind == "max" else math.inf
    j, k = pairs, pairs + 1
    gap = t[k] - t[j]
    sign = 1.0 if kind == "max" else -1.0
    v_j, v_k = sign * values[j], sign * values[k]
    r_j, r_k = np.abs(rate[j]), np.abs(rate[k])
    both = np.maximum(r_j, r_k) * gap / 2.0 + np.maximum(rate_change[j], rate_change[k]) * gap**2 / 8.0
    left = r_j * gap + rate_change[j] * gap**2 / 2.0
    top = np.maximum(v_j, v_k)
    certified = np.where(to_break, np.maximum(v_j + left, v_k), top + both)
    ceiling = np.maximum(sign * cap[j], sign * cap[k])
    certified = np.maximum(np.minimum(certified, ceiling), top)
    s_j, s_k = np.abs(sampled_rate[j]), np.abs(sampled_rate[k])
    heuristic = top + (np.maximum(s_j, s_k) + np.abs(s_k - s_j)) * gap / 2.0
    bounded = ~(np.isnan(rate_change[j]) | np.isnan(rate_change[k]) | np.isnan(rate[j]) | np.isnan(rate[k]))
    return float(sign * np.max(np.where(bounded, certified, heuristic)))


def _chunk_extremes(
    state: LimitState,
    t: FloatArray,
    inner: np.ndarray,
    pairs: np.ndarray,
    to_break: np.ndarray,
    rates: _SampleRates,
) -> _FlatExtremes | None:
    """The extremes over the samples ``inner`` (a mask) of ``t``, and their reach over the sample intervals
    ``pairs`` (:func:`_pair_reach`); ``t`` holds the neighbours those read. None when no sample is inner.

    The rates at the samples are exact (tilt: |(p, q)|, thrust: |Ṫ|, body rate: ‖ω̇‖); ``rates`` bounds how
    fast they change, and the rate of Ω² directly.
    """
    if not inner.any():
        return None
    ti = t[inner]
    omega = np.linalg.norm(state.body_rate_radps, axis=1)
    pq = np.linalg.norm(state.body_rate_radps[:, :2], axis=1)
    omega_dot = np.linalg.norm(state.body_accel_radps2, axis=1)
    sq = state.rotor_speed_sq
    sq_rate = np.gradient(sq, t, axis=0) if t.size > 1 else np.zeros_like(sq)

    def extreme(values: FloatArray, kind: str, reach: float) -> _Extreme:
        v = values[inner]
        i = int(np.argmax(v)) if kind == "max" else int(np.argmin(v))
        return _Extreme(float(v[i]), float(ti[i]), reach)

    def reach(values: FloatArray, rate: FloatArray, change: FloatArray, cap: FloatArray, sampled: FloatArray,
              kind: str) -> float:  # fmt: skip
        found = _pair_reach(values, rate, change, cap, sampled, t, pairs, to_break, kind)
        v = values[inner]
        return max(found, float(np.max(v))) if kind == "max" else min(found, float(np.min(v)))

    t_rate = state.thrust_rate_nps
    zero = np.where(np.isnan(rates.rotor_sq), np.nan, 0.0)  # Ω²'s rate bound holds over the interval
    rotor_hi = max(reach(sq[:, m], rates.rotor_sq, zero, rates.rotor_sq_cap_hi, sq_rate[:, m], "max")
                   for m in range(4))  # fmt: skip
    rotor_lo = min(reach(sq[:, m], rates.rotor_sq, zero, rates.rotor_sq_cap_lo, sq_rate[:, m], "min")
                   for m in range(4))  # fmt: skip
    speed_sq = sq[inner]
    rows = np.arange(speed_sq.shape[0])
    return _FlatExtremes(
        extreme(state.tilt_rad, "max", reach(state.tilt_rad, pq, rates.tilt, rates.tilt_cap, pq, "max")),
        extreme(
            state.thrust_n,
            "max",
            reach(state.thrust_n, t_rate, rates.thrust, rates.thrust_cap_hi, t_rate, "max"),
        ),
        extreme(
            state.thrust_n,
            "min",
            reach(state.thrust_n, t_rate, rates.thrust, rates.thrust_cap_lo, t_rate, "min"),
        ),
        extreme(
            omega, "max", reach(omega, omega_dot, rates.body_rate, rates.body_rate_cap, omega_dot, "max")
        ),
        _Extreme(
            float(np.max(speed_sq)),
            float(ti[int(np.argmax(speed_sq[rows, np.argmax(speed_sq, axis=1)]))]),
            rotor_hi,
        ),
        _Extreme(
            float(np.min(speed_sq)),
            float(ti[int(np.argmin(speed_sq[rows, np.argmin(speed_sq, axis=1)]))]),
            rotor_lo,
        ),
    )


def _turn_and_tilt(state: LimitState, traj: Trajectory, t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per sample: how fast the attitude turns (body rate + yaw rate, rad/s) and the tilt (rad)."""
    return np.linalg.norm(state.body_rate_radps, axis=1) + np.abs(traj.yaw(t, 1)), state.tilt_rad


def _sweep(
    traj: Trajectory,
    vehicle: Vehicle,
    t: FloatArray,
    live: np.ndarray,
    br: FloatArray,
    chunk: int,
    rates: _SampleRates,
    *,
    turns: bool = True,
    rough: FloatArray | None = None,
) -> tuple[_FlatExtremes, FloatArray, FloatArray]:
    """One pass over the samples ``t`` where ``live`` (a mask of ``t``), in chunks of ``chunk`` evaluated
    samples: the extremes over the live samples, and per piece of ``br`` the fastest turn and the largest
    tilt among them (zeros unless ``turns``). ``rough``: the breaks where a limit's quantity may jump (default
    every break). ``rates`` (for every sample of ``t``) holds certified rate
    bounds; a live sample without them (NaN) is evaluated with ``_HALO`` neighbours each side, whose
    sampled rates bound its error instead."""
    n_pieces = br.size - 1
    top_rate, top_tilt = np.zeros(n_pieces), np.zeros(n_pieces)
    sampled = live & (
        np.isnan(rates.tilt) | np.isnan(rates.thrust) | np.isnan(rates.body_rate) | np.isnan(rates.rotor_sq)
    )
    keep = live.copy()  # the live samples, their neighbours, and two each side where rates are sampled
    keep[:-1] |= live[1:]
    keep[1:] |= live[:-1]
    for k in range(1, _HALO + 1):
        keep[:-k] |= sampled[k:]
        keep[k:] |= sampled[:-k]
    index = np.flatnonzero(keep)
    te, inner_all = t[index], live[index]
    # The sample intervals to bound: between neighbours in t, at least one end live.
    counted = (np.diff(index) == 1) & (inner_all[:-1] | inner_all[1:])
    ends_at_break = np.isin(te[1:], br if rough is None else rough)
    found: _FlatExtremes | None = None
    for a in range(0, te.size, chunk):
        b = min(a + chunk, te.size)
        lo, hi = max(a - _HALO, 0), min(b + _HALO, te.size)
        tc = te[lo:hi]
        inner = np.zeros(tc.size, dtype=bool)
        inner[a - lo : b - lo] = inner_all[a:b]
        if not inner.any():
            continue
        state = _state(traj, vehicle, tc, lo)
        if turns:
            turn, tilt = _turn_and_tilt(state, traj, tc)
            piece = np.clip(np.searchsorted(br, tc[inner], side="right") - 1, 0, n_pieces - 1)
            np.maximum.at(top_rate, piece, turn[inner])
            np.maximum.at(top_tilt, piece, tilt[inner])
        at = index[lo:hi]
        here_rates = _SampleRates(*(getattr(rates, f.name)[at] for f in fields(_SampleRates)))
        left = np.arange(a, min(b, te.size - 1))  # each interval once: in the chunk holding its left end
        left = left[counted[left]]
        here = _chunk_extremes(state, tc, inner, left - lo, ends_at_break[left], here_rates)
        if here is not None:
            found = here if found is None else found.merged(here)
    if found is None:  # only the pass over the unproven pieces can find nothing live: its extremes are unused
        found = _NO_EXTREMES
    return found, top_rate, top_tilt


def _refined_times(
    t: FloatArray, br: FloatArray, top_rate: FloatArray, top_tilt: FloatArray
) -> FloatArray | None:
    """``t`` with more samples in every piece where the attitude turns more between two of them than the
    heading construction can be trusted to change smoothly; None when no piece needs more.

    Thrust nearly horizontal (tilt 88°, at speed against drag) and a heading sweeping past the thrust's
    azimuth make the body spin about the thrust axis for a moment (r ∝ 1/|b_z × b_n|, down to 1/cos tilt):
    on a 9000 s piece with 64 samples those spikes fell between samples, and a plan with negative rotor
    speeds was accepted (scripts/planner_robustness.py). So each piece gets at least one sample per ``δ``
    of turn (yaw rate + body rate, sampled), with ``δ`` half the smallest cos(tilt) on the piece, within
    [``MIN_SAMPLE_TURN_RAD``, ``MAX_SAMPLE_TURN_RAD``]; at most ``MAX_FLATNESS_SAMPLES`` in all.
    """
    n_pieces = br.size - 1
    piece = np.clip(np.searchsorted(br, t, side="right") - 1, 0, n_pieces - 1)
    step = np.clip(0.5 * np.cos(np.minimum(top_tilt, math.pi / 2)), MIN_SAMPLE_TURN_RAD, MAX_SAMPLE_TURN_RAD)
    counts = np.bincount(piece, minlength=n_pieces)
    want = np.ceil(np.diff(br) * top_rate / step)
    if not np.any(want > counts):
        return None
    want = np.maximum(want, counts)
    if want.sum() > MAX_FLATNESS_SAMPLES:  # share the budget in proportion, never below the base density
        want = np.maximum(counts, np.floor(want * MAX_FLATNESS_SAMPLES / want.sum()))
    return np.unique(np.concatenate([_even_in_pieces(br, want.astype(np.int64)), t]))


def _even_in_pieces(br: FloatArray, count: np.ndarray) -> FloatArray:
    """``count[i]`` evenly spaced times in each piece ``[br[i], br[i+1])``, its start included, all pieces
    at once: ``br[i] + Δ_i · k / count[i]`` for k = 0 … count[i] − 1."""
    piece = np.repeat(np.arange(count.size), count)
    k = np.arange(piece.size) - np.repeat(np.cumsum(count) - count, count)
    n = count[piece].astype(float)
    return np.asarray(br[piece] + np.diff(br)[piece] * k.astype(float) / n)


INTERVALS_PER_PIECE = 8  # the coarse pass: a centre sample and certified bounds per eighth of a piece
_PRUNE_MARGIN = 1e-9


@dataclass
class _Coarse:
    """The coarse pass: per interval (piece-major, ``INTERVALS_PER_PIECE`` per piece) the certified ranges,
    and the extremes found at the interval centres (attained values)."""

    enclosure: FlatEnclosure
    tilt_rad: float
    thrust_max_n: float
    thrust_min_n: float
    body_rate_radps: float
    rotor_sq_max: float
    rotor_sq_min: float

    def live(self) -> np.ndarray:
        """Intervals where some limit's peak may be: its certified range reaches what a centre attained (or
        the range proves nothing). Everywhere else the dense samples could not change any extreme."""
        e = self.enclosure

        def above(bound: FloatArray, found: float) -> np.ndarray:
            return np.asarray(bound >= found - _PRUNE_MARGIN * abs(found))

        def below(bound: FloatArray, found: float) -> np.ndarray:
            return np.asarray(bound <= found + _PRUNE_MARGIN * abs(found))

        return np.asarray(
            ~e.valid
            | above(e.tilt_hi_rad, self.tilt_rad)
            | above(e.thrust_hi_n, self.thrust_max_n)
            | below(e.thrust_lo_n, self.thrust_min_n)
            | above(e.body_rate_hi_radps, self.body_rate_radps)
            | above(e.rotor_sq_hi, self.rotor_sq_max)
            | below(e.rotor_sq_lo, self.rotor_sq_min)
        )


def _coarse_pass(traj: Trajectory, vehicle: Vehicle, br: FloatArray, chunk: int) -> _Coarse:
    """Certified ranges of every flatness quantity on each interval, with the flat state at its centre.

    The centres are samples of the dense grid (``dense_times``: 64 per piece, the centre of interval j is
    sample 8j + 4), so what they attain, the dense pass attains too (to rounding: the centre values come
    from the re-expanded coefficients, within a hair of the dense evaluation, which the pruning margin
    covers).
    """
    k = INTERVALS_PER_PIECE
    dur = np.diff(br)
    frac = (np.arange(k) + 0.5) / k
    t_all = (br[:-1, None] + dur[:, None] * frac[None, :]).reshape(-1)
    half_all = np.repeat(dur * (0.5 / k) * (1.0 + 1e-9), k)  # a hair wider: the intervals overlap, no gaps
    parts: list[FlatEnclosure] = []
    ext = {"tilt": -np.inf, "tmax": -np.inf, "tmin": np.inf, "rate": -np.inf, "rmax": -np.inf, "rmin": np.inf}
    per_chunk = max(1, chunk // k)  # pieces per chunk
    for a in range(0, dur.size, per_chunk):
        b = min(a + per_chunk, dur.size)
        inputs = flat_inputs_regular(traj, br, k, slice(a, b))
        if inputs is None:
            inputs = flat_inputs(traj, t_all[a * k : b * k], half_all[a * k : b * k])
        pc, yc = inputs.pos.centre, inputs.yaw.centre
        flat = FlatOutputs(
            pos_m=pc[:, :, 0], vel_mps=pc[:, :, 1], acc_mps2=pc[:, :, 2], jerk_mps3=pc[:, :, 3],
            snap_mps4=pc[:, :, 4], yaw_rad=yc[:, 0], yaw_rate_radps=yc[:, 1], yaw_acc_radps2=yc[:, 2],
            frame="ned" if traj.frame == "ned" else "enu", t_s=inputs.t_mid_s,
        )  # fmt: skip
        try:
            state = limit_state(flat, vehicle)
        except FlatnessSingularity as exc:
            raise FlatnessSingularity(
                str(exc), index=exc.index + a * k, time_s=exc.time_s, kind=exc.kind
            ) from None
        rate = np.linalg.norm(state.body_rate_radps, axis=1)
        parts.append(
            flat_enclosures(
                inputs,
                traj.frame,
                vehicle,
                body_rate_centre_radps=rate,
                tilt_centre_rad=state.tilt_rad,
                rotor_sq_centre=state.rotor_speed_sq,
                body_accel_centre_radps2=np.linalg.norm(state.body_accel_radps2, axis=1),
            )
        )
        ext["tilt"] = max(ext["tilt"], float(np.max(state.tilt_rad)))
        ext["tmax"] = max(ext["tmax"], float(np.max(state.thrust_n)))
        ext["tmin"] = min(ext["tmin"], float(np.min(state.thrust_n)))
        ext["rate"] = max(ext["rate"], float(np.max(rate)))
        ext["rmax"] = max(ext["rmax"], float(np.max(state.rotor_speed_sq)))
        ext["rmin"] = min(ext["rmin"], float(np.min(state.rotor_speed_sq)))
    enclosure = FlatEnclosure(
        *(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(FlatEnclosure))
    )
    return _Coarse(enclosure, ext["tilt"], ext["tmax"], ext["tmin"], ext["rate"], ext["rmax"], ext["rmin"])


def _interval_of(t: FloatArray, br: FloatArray) -> np.ndarray:
    """The coarse interval (piece-major) holding each time of ``t``."""
    k = INTERVALS_PER_PIECE
    piece = np.clip(np.searchsorted(br, t, side="right") - 1, 0, br.size - 2)
    sub = np.clip(np.floor((t - br[piece]) / (br[piece + 1] - br[piece]) * k), 0, k - 1).astype(np.int64)
    return np.asarray(piece * k + sub)


def _rough_breaks(traj: Trajectory) -> FloatArray:
    """The breaks where a flatness limit's quantity may jump: where position's derivatives up to snap or
    yaw's up to its acceleration do (by more than 1e-9 of their size), from each piece's own coefficients.
    Elsewhere the quantities are continuous and an interval ending at the break is bounded from both ends."""
    rough: list[FloatArray] = []
    for axis, top in ((traj.x, 4), (traj.y, 4), (traj.z, 4), (traj.yaw, 2)):
        if axis.coeffs.shape[0] < 2:
            continue
        jumps = np.zeros(axis.coeffs.shape[0] - 1, dtype=bool)
        for k in range(top + 1):
            start, end = axis.boundary_values(k)
            size = max(float(np.max(np.abs(start))), float(np.max(np.abs(end))), 1e-300)
            jumps |= np.abs(end[:-1] - start[1:]) > 1e-9 * size
        rough.append(axis.breaks[1:-1][jumps])
    return np.unique(np.concatenate(rough)) if rough else np.zeros(0)


def _no_rates(t: FloatArray) -> _SampleRates:
    nan, inf = np.full(t.size, np.nan), np.full(t.size, np.inf)
    return _SampleRates(nan, nan, nan, nan, inf, inf, -inf, inf, inf, -inf)


def _sample_rates(t: FloatArray, br: FloatArray, enc: FlatEnclosure) -> _SampleRates:
    """:class:`_SampleRates` of the times ``t`` from the coarse intervals' certified rate bounds."""
    at = _interval_of(t, br)

    def around(per_interval: FloatArray, pick: np.ufunc = np.maximum) -> FloatArray:
        v = per_interval[at]  # NaN stays NaN: a neighbour without a bound leaves the sample without one
        out = v.copy()
        out[1:] = pick(out[1:], v[:-1])
        out[:-1] = pick(out[:-1], v[1:])
        return np.asarray(out)

    return _SampleRates(
        around(enc.pq_rate_hi_radps2),
        around(enc.thrust_accel_hi_nps2),
        around(enc.body_jerk_hi_radps3),
        around(enc.rotor_sq_rate_hi),
        around(enc.tilt_hi_rad),
        around(enc.thrust_hi_n),
        around(enc.thrust_lo_n, np.minimum),
        around(enc.body_rate_hi_radps),
        around(enc.rotor_sq_hi),
        around(enc.rotor_sq_lo, np.minimum),
    )


def _flatness_extremes(
    traj: Trajectory,
    vehicle: Vehicle,
    t: FloatArray,
    chunk: int = FLATNESS_CHUNK_SAMPLES,
    *,
    prune: bool = True,
) -> _FlatExtremes:
    """The flatness limits' extremes on ``t``, never holding more than ``chunk`` samples' flat state at once.

    A coarse pass (:func:`_coarse_pass`) bounds every quantity and its rate on each eighth of a piece with
    certified ranges (:mod:`gcs.flat_bounds`). Only the samples of intervals whose ranges reach what the
    coarse centres attained are evaluated (``prune`` False evaluates every one: the same extremes), and
    what lies between them is bounded from the certified rates (:func:`_pair_reach`).

    Where the bounds prove nothing (tilt beyond 60°, thrust near zero, degrees the bounds do not take), the
    samples are as before: refined where the attitude turns fast (:func:`_refined_times`) and error bounds
    from rates at the samples, which only hold where the samples are dense against the attitude's motion.
    """
    br = all_breaks(traj)
    if not bounds_apply(traj):
        every = np.ones(t.size, dtype=bool)
        found, top_rate, top_tilt = _sweep(traj, vehicle, t, every, br, chunk, _no_rates(t))
        t_fine = _refined_times(t, br, top_rate, top_tilt)
        if t_fine is None:
            return found
        return _sweep(traj, vehicle, t_fine, np.ones(t_fine.size, dtype=bool), br, chunk, _no_rates(t_fine))[
            0
        ]
    coarse = _coarse_pass(traj, vehicle, br, chunk)
    enc = coarse.enclosure
    live_intervals = coarse.live() if prune else np.ones(enc.valid.size, dtype=bool)
    k = INTERVALS_PER_PIECE
    # Pieces the bounds cover need no refinement: their error bounds do not depend on the spacing being
    # fine against the attitude's motion. The others are sampled first, as before.
    unproven = np.asarray(~enc.valid.reshape(-1, k).all(axis=1))

    def live_samples(times: FloatArray) -> np.ndarray:
        return np.asarray(live_intervals[_interval_of(times, br)])

    times = t
    if unproven.any():  # their turn rates from every sample, as the refinement was made for
        in_unproven = unproven[_interval_of(t, br) // k]
        _, top_rate, top_tilt = _sweep(traj, vehicle, t, in_unproven, br, chunk, _no_rates(t))
        t_fine = _refined_times(t, br, np.where(unproven, top_rate, 0.0), np.where(unproven, top_tilt, 0.0))
        times = t if t_fine is None else t_fine
    rates = _sample_rates(times, br, enc)
    rough = _rough_breaks(traj)
    return _sweep(traj, vehicle, times, live_samples(times), br, chunk, rates, turns=False, rough=rough)[0]


def check_feasibility(
    traj: Trajectory,
    vehicle: Vehicle,
    limits: Limits,
    *,
    samples_per_piece: int = SAMPLES_PER_PIECE,
    chunk_samples: int = FLATNESS_CHUNK_SAMPLES,
    prune: bool = True,
) -> FeasibilityReport:
    """Check every limit of ``limits`` (and the vehicle's own) on the whole of ``traj``.

    The flatness limits are those of ``samples_per_piece`` samples per piece (refined where the attitude
    turns fast), of which only those that certified interval bounds cannot rule out are evaluated
    (``prune`` False evaluates them all: the same extremes, slower). They stream through the samples
    ``chunk_samples`` at a time: the same report for any chunk size, in memory bounded by it.
    """
    bounds = bounds_for(limits, vehicle)
    t = dense_times(traj, samples_per_piece)
    checks = _polynomial_checks(traj, t, bounds)

    ex = _flatness_extremes(traj, vehicle, t, chunk_samples, prune=prune)
    max_thrust = vehicle.max_thrust_n
    for name, e, scale in (
        ("tilt_deg", ex.tilt_rad, 180.0 / math.pi),
        ("thrust_frac", ex.thrust_max, 1.0 / max_thrust),
        ("thrust_frac_min", ex.thrust_min, 1.0 / max_thrust),
        ("body_rate_dps", ex.body_rate_radps, 180.0 / math.pi),
    ):
        checks.append(LimitCheck(name, e.value * scale, e.t_s, bounds[name], e.error() * scale))

    def root(v: float) -> float:  # a negative Ω² needs a negative speed: below any minimum
        return math.copysign(math.sqrt(abs(v)), v)

    top, bottom = ex.rotor_sq_max, ex.rotor_sq_min
    checks.append(LimitCheck("rotor_speed_radps", root(top.value), top.t_s, bounds["rotor_speed_radps"],
                             root(top.reach) - root(top.value)))  # fmt: skip
    low = bounds["rotor_speed_min_radps"]
    checks.append(LimitCheck("rotor_speed_min_radps", root(bottom.value), bottom.t_s, low,
                             root(bottom.value) - root(bottom.reach)))  # fmt: skip
    return FeasibilityReport(tuple(checks))


_EXACT_LAWS = frozenset({"speed_mps", "accel_mps2", "jerk_mps3", "yaw_rate_dps"})  # peak ∝ k^-exponent
_LAW_SLACK = 1e-9  # relative: how exactly a retimed plan's peaks follow their law (rounding of its times)


def _ratio(c: LimitCheck) -> float | None:
    """How far ``c`` is from its bound, as (peak + error) / bound (bound / (peak − error) for a minimum):
    > 1 violated; None when unbounded."""
    if c.bound is None or c.bound <= 0:
        return None
    if c.kind == "max":
        return (c.peak + c.error_bound) / c.bound if c.peak > 0 else 0.0
    low = c.peak - c.error_bound
    return c.bound / low if low > 0 else 2.0


def _law_estimates(
    k: float, rep: FeasibilityReport, seen: dict[float, FeasibilityReport]
) -> tuple[float, float, str | None, bool]:
    """From the check at stretch ``k``: the stretch factor that puts the most binding limit on its bound by
    the fixed laws (:data:`LIMITS` exponents); the same with each nonlinear limit's exponent measured
    between this check and the nearest other one (a secant in log k, log ratio; the law's where it cannot be
    measured); the limit that binds by the latter; and whether that limit stalls (its measured exponent
    under a quarter of its law's: a bound it approaches only slowly, or never, as the stretch grows)."""
    others = [kk for kk in seen if kk != k]
    near = min(others, key=lambda kk: abs(math.log(kk / k))) if others else None
    fixed, secant, binding, stalled = 0.0, 0.0, None, False
    for c, c_near in zip(rep.checks, seen[near].checks if near is not None else rep.checks, strict=True):
        r = _ratio(c)
        if r is None or r <= 0:
            continue
        expo = float(LIMITS[c.name][2])
        measured, stall = expo, False
        r_near = _ratio(c_near)
        if (
            near is not None
            and c.name not in _EXACT_LAWS
            and r_near is not None
            and r_near > 0
            and abs(math.log(k / near)) > 1e-4
        ):
            slope = -math.log(r / r_near) / math.log(k / near)
            if math.isfinite(slope) and 0.05 * expo <= slope <= 20.0 * expo:
                measured = slope
            stall = not slope >= 0.25 * expo
        fixed = max(fixed, r ** (1.0 / expo))
        f_secant = r ** (1.0 / measured)
        if f_secant > secant:
            secant, binding, stalled = f_secant, c.name, stall
    return (fixed or 1.0), (secant or 1.0), binding, stalled


def scale_to_limits(
    plan: Callable[[FloatArray], Trajectory],
    durations: FloatArray,
    check: Callable[[Trajectory], FeasibilityReport],
    *,
    allow_speedup: bool,
    min_stretch: float = 0.0,
    tolerance: float = SCALE_TOLERANCE,
    first: tuple[Trajectory, FeasibilityReport] | None = None,
    exact_laws: bool = False,
    counts: dict[str, int] | None = None,
) -> tuple[Trajectory, FeasibilityReport]:
    """The shortest uniform stretch ``k · durations`` whose plan passes ``check``.

    ``plan(durations)`` builds the trajectory; with ``allow_speedup`` False, ``k >= 1``, else
    ``k >= min_stretch`` (the speed-up that keeps every segment at its floor, ``min_segment_time``).
    ``first``: ``plan(durations)`` and its check, when the caller has them (k = 1 is not planned again).
    ``exact_laws``: ``plan`` re-times one solution (:func:`gcs.planning.planner.retimed`), so speed,
    acceleration, jerk and yaw rate follow k^-1, k^-2, k^-3, k^-1 exactly: a stretch below the one those
    laws give is infeasible without a check. ``counts`` gets "plans" and "checks" added.
    Raises :class:`InfeasibleTrajectory` when no stretch helps (a limit that even hovering breaks).

    The search: from each check, the stretch that puts the binding limit on its bound — by the laws, with
    each nonlinear limit's exponent measured between two checks (a secant in log k, log ratio), aimed a
    quarter tolerance past it — until a feasible stretch is within the tolerance of an infeasible one
    (checked, or certified by an exact law), or is feasible with its binding limit within half the
    tolerance by both the fixed law and the secant; bisection on the full check otherwise. The returned
    plan is the one checked.
    """
    tally = counts if counts is not None else {}
    cache: dict[float, tuple[Trajectory, FeasibilityReport]] = {} if first is None else {1.0: first}

    def attempt(k: float) -> tuple[Trajectory, FeasibilityReport]:
        if k not in cache:
            tr = plan(durations * k)
            tally["plans"] = tally.get("plans", 0) + 1
            rep = check(tr)
            tally["checks"] = tally.get("checks", 0) + 1
            cache[k] = (tr, rep)
        return cache[k]

    def reports() -> dict[float, FeasibilityReport]:
        return {kk: v[1] for kk, v in cache.items()}

    def feasible(k: float) -> bool:
        return attempt(k)[1].feasible

    def done(k: float) -> tuple[Trajectory, FeasibilityReport]:
        tr, rep = attempt(k)
        return tr, FeasibilityReport(rep.checks, k)

    def exact_floor(k: float, rep: FeasibilityReport) -> float:
        """Below this stretch an exact-law limit is broken (0 when none certifies anything)."""
        if not exact_laws:
            return 0.0
        out = 0.0
        for c in rep.checks:
            r = _ratio(c)
            if c.name in _EXACT_LAWS and r is not None and r > 1.0:
                out = max(out, k * r ** (1.0 / LIMITS[c.name][2]) * (1.0 - _LAW_SLACK))
        return out

    floor = 1.0 if not allow_speedup else min(max(min_stretch, 0.0), 1.0)
    total = float(np.sum(durations))
    k = 1.0
    feasible_k = math.inf  # the shortest stretch checked feasible
    infeasible_k = floor if allow_speedup else 0.0  # the longest known infeasible (checked or certified)
    widths: list[float] = []  # log width of the bracket after each step that had one
    for _ in range(_MAX_SEARCH_STEPS):
        rep = attempt(k)[1]
        if rep.feasible:
            feasible_k = min(feasible_k, k)
        else:
            infeasible_k = max(infeasible_k, k)
        infeasible_k = max(infeasible_k, exact_floor(k, rep))
        f_fixed, f_secant, binding, stalled = _law_estimates(k, rep, reports())
        if math.isfinite(feasible_k):
            if feasible_k <= floor or feasible_k <= infeasible_k * (1.0 + tolerance):
                return done(feasible_k)
            if rep.feasible and k == feasible_k and min(f_fixed, f_secant) > 1.0 - tolerance / 2:
                return done(k)
        k_next = max(k * f_secant * (1.0 + tolerance / 4), floor)
        if not math.isfinite(feasible_k):
            if not math.isfinite(k_next) or stalled or k_next <= k:
                k_next = 2.0 * max(k, infeasible_k)  # the laws see no way up, or a slow one: grow
                if k_next * total > MAX_FLIGHT_S:
                    break
            elif k_next * total > MAX_FLIGHT_S:  # refuse now, before the stretch overflows
                raise InfeasibleTrajectory(
                    f"meeting the limits needs {k_next * total:.3g} s ({k_next:.3g}x the times), more than "
                    f"the {MAX_FLIGHT_S:.0f} s a mission may last; give the waypoints more time or relax the "
                    "limits: " + "; ".join(v.describe() for v in rep.violations())
                )
            elif k_next <= infeasible_k:
                k_next = infeasible_k * (1.0 + tolerance / 4)  # just past what an exact law rules out
        else:
            # Safeguarded: inside the bracket, and halving its (log) width at least every second step; a
            # binding minimum whose margin is undefined (a negative rotor speed) gives no estimate.
            low = infeasible_k if infeasible_k > 0 else feasible_k / 2.0
            width = math.log(feasible_k / low)
            widths.append(width)
            slow = len(widths) >= 3 and width > 0.5 * widths[-3]
            undefined = binding is not None and LIMITS[binding][1] == "min" and _ratio_undefined(rep, binding)
            margin = 1.0 + tolerance / 4
            if slow or undefined or not low * margin < k_next < feasible_k / margin:
                k_next = math.sqrt(low * feasible_k)
        if k_next in cache:
            break
        k = k_next
    if not math.isfinite(feasible_k):
        what = "; ".join(v.describe() for v in attempt(k)[1].violations())
        raise InfeasibleTrajectory(f"no time scaling meets the limits (even {k:.3g}x the times): {what}")
    lo, hi = infeasible_k, feasible_k
    if lo <= 0:
        lo = hi / 2.0
        while feasible(lo) and lo > 1e-3 * hi:
            hi, lo = lo, lo / 2.0
    if not allow_speedup and hi <= 1.0:
        return done(1.0)
    while hi / lo > 1.0 + tolerance:
        mid = math.sqrt(lo * hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return done(hi)


def _ratio_undefined(rep: FeasibilityReport, name: str) -> bool:
    """Whether the minimum ``name`` is at or below zero (less its error bound): :func:`_ratio` is then a
    stand-in, no margin."""
    c = next(c for c in rep.checks if c.name == name)
    return c.peak - c.error_bound <= 0


@dataclass
class PlanTimings:
    """Where the planning time went, ms of wall clock (``gcs plan --json``: ``solve_ms`` ...).

    ``solve_ms``: planning the mission at its own (or allocated) times; ``feasibility_ms``: every check
    against the limits (of the first plan and of each time-scaling candidate), the jump check and the
    fence check; ``scaling_ms``: the time-scaling search less its checks (its re-solves, if any).
    """

    solve_ms: float = 0.0
    feasibility_ms: float = 0.0
    scaling_ms: float = 0.0
    scaling_plans: int = 0  # trajectories the scaling made (re-timed or solved again)
    scaling_solves: int = 0  # ... of them solved again (the method is not invariant under a stretch)
    scaling_checks: int = 0  # full checks the scaling ran (the first plan's not counted)


def _ms_since(started: float) -> float:
    return (time.perf_counter() - started) * 1e3


def plan_feasible(
    mission: Mission,
    vehicle: Vehicle,
    *,
    scale: bool = True,
    method: str | None = None,
    timings: PlanTimings | None = None,
    retime: bool = True,
) -> tuple[Trajectory, FeasibilityReport]:
    """Plan ``mission`` and make it feasible for ``vehicle`` by time scaling (unless ``scale`` is False).

    Untimed missions treat their fastest segment speed (``planner.speed`` and the waypoints' ``speed``) as
    their top speed (with ``limits.velocity``), and may be sped up as well as slowed down to the shortest
    time within the limits; timed ones are only slowed down. Holds keep their length: scaling stretches
    the moving segments only. ``timings``, when given, gets the time of each part added to it.

    Where the method is invariant under the stretch (:func:`gcs.planning.planner.stretch_invariant`), each
    stretch is the first plan re-timed (:func:`gcs.planning.planner.retimed`), not solved again; ``retime``
    False solves every stretch again (as before re-timing; for comparison).
    """
    from gcs.planning.planner import (
        Waypoints,
        constraining_specs,
        mission_waypoints,
        plan_waypoints,
        retimed,
        stretch_invariant,
    )

    spent = timings if timings is not None else PlanTimings()
    started = time.perf_counter()
    cfg = mission.planner
    chosen = method or cfg.method
    wp = mission_waypoints(mission, chosen)  # untimed: allocated, optimised with time_allocation: optimize
    specs = constraining_specs(mission)
    limits = cfg.limits
    if not mission.timed:
        fastest = max(mission.segment_speeds_mps())
        top = min(v for v in (fastest, limits.velocity_mps) if v is not None)
        limits = replace(limits, velocity_mps=top)
    durations = np.diff(wp.times)
    holds = wp.hold_segments()

    def times_for(d: FloatArray) -> FloatArray:
        d = np.where(holds, durations, d)  # a hold lasts what the mission says, whatever the scaling
        return np.concatenate([[wp.times[0]], wp.times[0] + np.cumsum(d)])

    def solve(d: FloatArray) -> Trajectory:
        return plan_waypoints(
            Waypoints(times=times_for(d), pos=wp.pos, yaw=wp.yaw, stops=wp.stops, origin=wp.origin),
            method=chosen,
            yaw_method=cfg.yaw_method,
            frame=mission.frame,
            accel_limit_mps2=limits.acceleration_mps2,
            segments=specs,
            metadata={"mission": mission.name, "source": mission.source},
        )

    first = solve(durations)
    spent.solve_ms += _ms_since(started)
    invariant = retime and stretch_invariant(chosen, cfg.yaw_method, segments=specs, holds=holds,
                                             accel_limit_mps2=limits.acceleration_mps2)  # fmt: skip

    def plan(d: FloatArray) -> Trajectory:
        spent.scaling_plans += 1
        if invariant:
            stretch = np.where(holds, 1.0, d / durations)
            tr = retimed(first, times_for(d), stretch)
            if tr is not None:
                return tr
        spent.scaling_solves += 1
        return solve(d)

    def check(tr: Trajectory) -> FeasibilityReport:
        check_started = time.perf_counter()
        try:
            return check_feasibility(tr, vehicle, limits)
        finally:
            spent.feasibility_ms += _ms_since(check_started)

    started = time.perf_counter()
    _refuse_jumps(first)
    spent.feasibility_ms += _ms_since(started)
    first_report = check(first)
    if not scale:
        return first, first_report
    started = time.perf_counter()
    if invariant and not first_report.feasible:
        _refuse_hover_breach(first, vehicle, limits)
    spent.feasibility_ms += _ms_since(started)
    # Sped up (untimed), no segment may get shorter than the floor its allocation respected.
    min_stretch = cfg.min_segment_time_s / float(np.min(durations[~holds]))
    started, checks_before = time.perf_counter(), spent.feasibility_ms
    counts: dict[str, int] = {}
    traj, report = scale_to_limits(plan, durations, check, allow_speedup=not mission.timed,
                                   min_stretch=min_stretch, first=(first, first_report),
                                   exact_laws=invariant, counts=counts)  # fmt: skip
    spent.scaling_checks += counts.get("checks", 0)
    spent.scaling_ms += max(0.0, _ms_since(started) - (spent.feasibility_ms - checks_before))
    if traj.duration > MAX_FLIGHT_S:
        # A plan this long is no flight (and sampling it for --csv would never end): scaling that far only
        # happens for plans whose derivatives are absurd for their times.
        raise InfeasibleTrajectory(
            f"meeting the limits needs {traj.duration:.3g} s ({report.scale:.3g}x the times), more than the "
            f"{MAX_FLIGHT_S:.0f} s a mission may last; give the waypoints more time or relax the limits"
        )
    return traj, report


def _refuse_hover_breach(traj: Trajectory, vehicle: Vehicle, limits: Limits) -> None:
    """Refuse at once a thrust limit that the plan breaks at rest, where no stretch changes it.

    At an end of the trajectory where velocity and acceleration are exactly zero, the thrust is the
    weight (f = m (a + g) + k v, gcs/flatness.py) — for every stretch of a re-timed plan too, whose
    derivatives there are those zeros divided by powers of k. A thrust bound that excludes the weight is
    then broken by every stretch: the search would otherwise check one stretch after another up to
    ``MAX_FLIGHT_S`` before refusing (seconds on a tight-corridor mission).
    """
    bounds = bounds_for(limits, vehicle)
    hover = vehicle.weight_n / vehicle.max_thrust_n if vehicle.max_thrust_n > 0 else math.nan
    top, bottom = bounds["thrust_frac"], bounds["thrust_frac_min"]
    broken = (top is not None and hover > top * (1 + 1e-9)) or (
        bottom is not None and hover < bottom * (1 - 1e-9)
    )
    if not broken:
        return
    for t in (traj.start_time, traj.end_time):
        v, a = traj.position(np.array([t]), 1), traj.position(np.array([t]), 2)
        if not (np.all(v == 0.0) and np.all(a == 0.0)):
            continue
        bound = top if top is not None and hover > top * (1 + 1e-9) else bottom
        rel = "above" if bound is top else "below"
        raise InfeasibleTrajectory(
            f"no time scaling meets the limits (at rest, t={t:.3f} s, the thrust is the weight at any "
            f"stretch): thrust {hover:.4g} of max thrust is {rel} its limit {bound:.4g} of max thrust"
        )


JUMP_REL_TOL = 1e-7  # of the derivative's largest value on the axis
JUMP_ROUNDING_TOL = 1e-9  # of the rounding scale of the derivative at the knot


def derivative_jumps(traj: Trajectory) -> tuple[float, float, float, float]:
    """Largest jump of velocity (m/s) and acceleration (m/s²) between pieces, and where (s).

    A difference counts as a jump when it exceeds both ``JUMP_REL_TOL`` of the derivative's largest value
    on the axis and ``JUMP_ROUNDING_TOL`` of what rounding can produce at that knot. Both tests are free of
    the time scale (they run before scaling: with an absolute floor an LSPB plan whose jumps were below it
    at k = 1 was sped up and accepted with an acceleration step as large as its peak) and of where the
    frame's origin is: a piece's derivative coefficients carry errors of the order of eps times the largest
    of them, which its k-th derivative multiplies by up to deg^k / τ^k (the solvers work relative to the
    first waypoint; before they did, a C³ trajectory 50 km from the origin was refused as "not flyable").
    Both found by scripts/planner_robustness.py.
    """
    out = []
    for k in (1, 2):
        worst, at = 0.0, traj.start_time
        for axis in (traj.x, traj.y, traj.z):
            start, end = axis.boundary_values(k)
            if start.size < 2 or axis.degree < 1:
                continue
            jump = np.abs(end[:-1] - start[1:])
            scale = max(float(np.max(np.abs(start))), float(np.max(np.abs(end))))
            rounding = (
                np.max(np.abs(axis.coeffs[:, 1:]), axis=1) * float(axis.degree) ** k / axis.durations**k
            )
            knot_rounding = np.maximum(rounding[:-1], rounding[1:])
            real = (jump > JUMP_REL_TOL * scale) & (jump > JUMP_ROUNDING_TOL * knot_rounding)
            if not real.any():
                continue
            i = int(np.argmax(np.where(real, jump, -1.0)))
            if jump[i] > worst:
                worst, at = float(jump[i]), float(axis.breaks[i + 1])
        out.extend([worst, at])
    return out[0], out[1], out[2], out[3]


def _refuse_jumps(traj: Trajectory) -> None:
    """A jump in velocity needs infinite thrust; one in acceleration an instant change of tilt."""
    dv, tv, da, ta = derivative_jumps(traj)
    if dv > 0 or da > 0:
        what = (f"velocity jumps by {dv:.3g} m/s at t={tv:.3f} s" if dv > 0
                else f"acceleration jumps by {da:.3g} m/s² at t={ta:.3f} s")  # fmt: skip
        raise InfeasibleTrajectory(
            f"method '{traj.method}' is not flyable: {what} (no vehicle can follow that: it needs "
            "continuous velocity and acceleration); use quintic, septic, min_jerk or min_snap, or "
            "--no-feasibility to plan it anyway"
        )
