"""Certified interval bounds of the flatness quantities (gcs/flat_bounds.py) and the pruned feasibility check.

Every bound is compared with the flat state (gcs/flatness.py) on a dense grid inside its interval, on seeded
random aggressive trajectories in both frames and on a vehicle with unequal inertias; the pruned check is
compared with the check that evaluates every sample.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from gcs.feasibility import check_feasibility
from gcs.flat_bounds import centred_rows, flat_enclosures, flat_inputs
from gcs.flatness import trajectory_state
from gcs.mission import Limits
from gcs.planning import Trajectory, Waypoints, plan_waypoints
from gcs.planning.analysis import all_breaks
from gcs.planning.extrema import bernstein_upper, max_of_groups
from gcs.vehicle import Vehicle, default_vehicle

VEHICLE = default_vehicle()
LOPSIDED = replace(VEHICLE, inertia_kgm2=(0.003, 0.007, 0.009), name="lopsided")


def _random_trajectory(seed: int, frame: str = "enu", scale_m: float = 2.0) -> Trajectory:
    rng = np.random.default_rng(seed)
    n = 7
    pos = np.cumsum(rng.normal(size=(n, 3)) * scale_m, axis=0)
    pos[:, 2] = np.abs(pos[:, 2]) + 3.0
    yaw = rng.uniform(-3.0, 3.0, n)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.8, 3.0, n - 1))])
    yaw_method = "min_jerk" if seed % 3 else "min_snap"
    return plan_waypoints(Waypoints(times, pos, yaw, np.zeros(n, dtype=bool)), method="min_snap",
                          yaw_method=yaw_method, frame=frame)  # fmt: skip


def test_centred_rows_re_expand_the_polynomial_exactly() -> None:
    rng = np.random.default_rng(7)
    coeffs = rng.normal(size=(20, 8))
    centre, half = rng.uniform(0, 1, 20), rng.uniform(0.01, 0.5, 20)
    e = centred_rows(coeffs, centre, half)
    sigma = np.linspace(-1.0, 1.0, 11)
    for i in range(20):
        reference = Polynomial(coeffs[i])(centre[i] + half[i] * sigma)
        np.testing.assert_allclose(Polynomial(e[i])(sigma), reference, rtol=1e-12, atol=1e-12)


def test_bernstein_bound_is_above_every_sample_and_tight_at_the_ends() -> None:
    rng = np.random.default_rng(11)
    coeffs = rng.normal(size=(200, 13))
    s = np.linspace(0.0, 1.0, 10_001)
    values = np.stack([Polynomial(c)(s) for c in coeffs])
    upper = bernstein_upper(coeffs)
    assert np.all(upper >= values.max(axis=1))
    linear = np.array([[1.0, 2.0], [3.0, -1.0]])  # Bernstein coefficients of a line are its end values
    np.testing.assert_allclose(bernstein_upper(linear), [3.0, 3.0], rtol=1e-12)


def test_max_of_groups_matches_a_dense_search() -> None:
    rng = np.random.default_rng(5)
    groups = [rng.normal(size=(50, 9)), rng.normal(size=(30, 13)), rng.normal(size=(1, 5))]
    s = np.linspace(0.0, 1.0, 200_001)
    for g, (value, row, at) in zip(groups, max_of_groups(groups), strict=True):
        dense = np.stack([Polynomial(c)(s) for c in g])
        assert value >= dense.max() - 1e-12
        assert value == pytest.approx(dense.max(), abs=1e-6)
        assert Polynomial(g[row])(at) == pytest.approx(value, abs=1e-12)


@pytest.mark.parametrize("frame", ["enu", "ned"])
@pytest.mark.parametrize("vehicle", [VEHICLE, LOPSIDED], ids=["default", "lopsided"])
def test_bounds_hold_on_a_dense_grid_inside_every_interval(frame: str, vehicle: Vehicle) -> None:
    per_interval, k = 60, 8
    worst: dict[str, float] = {}
    valid_count = 0
    for seed in range(12):
        traj = _random_trajectory(seed, frame)
        br = all_breaks(traj)
        mid = (br[:-1, None] + np.diff(br)[:, None] * ((np.arange(k) + 0.5) / k)).reshape(-1)
        half = np.repeat(np.diff(br) * 0.5 / k, k)
        centre = trajectory_state(traj, mid, vehicle)
        enc = flat_enclosures(
            flat_inputs(traj, mid, half),
            traj.frame,
            vehicle,
            body_rate_centre_radps=np.linalg.norm(centre.body_rate_radps, axis=1),
            tilt_centre_rad=centre.tilt_rad,
            rotor_sq_centre=centre.rotor_speed_sq,
            body_accel_centre_radps2=np.linalg.norm(centre.body_accel_radps2, axis=1),
        )
        u = np.linspace(-1.0, 1.0, per_interval)  # the interval's ends included
        t = (mid[:, None] + half[:, None] * u[None, :]).reshape(-1)
        st = trajectory_state(traj, t, vehicle)
        rows = mid.size

        def per(x: np.ndarray, rows: int = rows) -> np.ndarray:
            return x.reshape(rows, per_interval, *x.shape[1:])

        ok = enc.valid
        valid_count += int(ok.sum())
        sq = per(st.rotor_speed_sq)
        rate = per(np.linalg.norm(st.body_rate_radps, axis=1))
        turn = rate + per(np.abs(traj.yaw(t, 1)))
        margins = {
            "thrust_hi": enc.thrust_hi_n - per(st.thrust_n).max(axis=1),
            "thrust_lo": per(st.thrust_n).min(axis=1) - enc.thrust_lo_n,
            "tilt": enc.tilt_hi_rad - per(st.tilt_rad).max(axis=1),
            "body_rate": enc.body_rate_hi_radps - rate.max(axis=1),
            "rotor_hi": enc.rotor_sq_hi - sq.max(axis=(1, 2)),
            "rotor_lo": sq.min(axis=(1, 2)) - enc.rotor_sq_lo,
            "turn": enc.turn_hi_radps - turn.max(axis=1),
        }
        for name, m in margins.items():
            if ok.any():
                worst[name] = min(worst.get(name, math.inf), float(m[ok].min()))
    assert valid_count > 300  # the bounds apply to most of these intervals
    assert all(v >= 0.0 for v in worst.values()), worst


def test_steep_or_falling_intervals_prove_nothing() -> None:
    # A drop faster than gravity: thrust through zero, where no attitude bound can hold.
    waypoints = Waypoints(np.array([0.0, 0.6]), np.array([[0.0, 0.0, 10.0], [0.0, 0.0, 2.0]]),
                          np.zeros(2), np.ones(2, dtype=bool))  # fmt: skip
    traj = plan_waypoints(waypoints, method="min_snap", yaw_method="min_jerk")
    mid = np.array([0.15, 0.3])
    inputs = flat_inputs(traj, mid, np.array([0.15, 0.15]))
    zero = np.zeros(2)
    enc = flat_enclosures(inputs, "enu", VEHICLE, body_rate_centre_radps=zero, tilt_centre_rad=zero,
                          rotor_sq_centre=np.zeros((2, 4)), body_accel_centre_radps2=zero)  # fmt: skip
    assert not enc.valid.any()
    assert np.all(np.isinf(enc.rotor_sq_hi))
    assert np.all(np.isinf(enc.tilt_hi_rad))


def _walk(n: int, seed: int, step_s: float) -> Trajectory:
    rng = np.random.default_rng(seed)
    steps = rng.normal(size=(n - 1, 3))
    steps = 3.0 * steps / np.linalg.norm(steps, axis=1)[:, None]
    steps[:, 2] *= 0.3
    pos = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)]) + np.array([0.0, 0.0, 5.0])
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(step_s, 3 * step_s, n - 1))])
    return plan_waypoints(Waypoints(times, pos, rng.uniform(-np.pi, np.pi, n), np.zeros(n, dtype=bool)),
                          method="min_snap", yaw_method="min_jerk")  # fmt: skip


@pytest.mark.parametrize(
    "traj",
    [_walk(60, 1, 1.0), _walk(60, 2, 3.0), _random_trajectory(3), _random_trajectory(4, "ned")],
    ids=["walk-fast", "walk-slow", "random-enu", "random-ned"],
)
def test_pruned_check_finds_the_extremes_of_every_sample(traj: Trajectory) -> None:
    limits = Limits(velocity_mps=3.0, tilt_rad=math.radians(25.0), body_rate_radps=math.radians(120.0))
    pruned = {c.name: c for c in check_feasibility(traj, VEHICLE, limits).checks}
    every = {c.name: c for c in check_feasibility(traj, VEHICLE, limits, prune=False).checks}
    for name in ("speed_mps", "accel_mps2", "jerk_mps3", "yaw_rate_dps"):
        assert pruned[name] == every[name], name
    for name in ("tilt_deg", "thrust_frac", "thrust_frac_min", "body_rate_dps", "rotor_speed_radps",
                 "rotor_speed_min_radps"):  # fmt: skip
        p, e = pruned[name], every[name]
        assert (p.peak, p.t_s) == (e.peak, e.t_s), name  # the same extreme sample
        assert 0.0 <= p.error_bound <= e.error_bound + 1e-12, name  # its samples are a subset of every one


@pytest.mark.parametrize("seed", [53, 83, 201, 401])
def test_long_pieces_and_jumping_derivatives_keep_the_certified_bounds_usable(seed: int) -> None:
    """Robustness cases the sampled check planned and a first certified one refused: 10,000 s pieces
    (per-sample errors that grew with the square of a 150 s spacing: tilt ±1e6°) and min_accel plans whose
    jerk jumps at every waypoint. Planned now, and every independent check of the robustness rig passes."""
    from rig.planner_robustness import generate_case, run_case

    result = run_case(generate_case(seed), hang_s=300.0)
    assert result.outcome == "ok", f"seed {seed}: {result.outcome}: {result.detail}"
    assert not result.failed
