"""Planner robustness: seeded random missions through `gcs plan`'s path, every result checked independently,
and one regression test for each bug the 10,000-case run (scripts/planner_robustness.py) found."""

from __future__ import annotations

import ctypes
import itertools
import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
from numpy.polynomial import polynomial as npoly

from gcs.errors import InfeasibleTrajectory, PlanningError
from gcs.feasibility import check_feasibility, derivative_jumps, plan_feasible
from gcs.flatness import trajectory_state
from gcs.mission import Corridor, Limits, parse_mission
from gcs.planning import (
    SegmentSpec,
    Trajectory,
    mission_waypoints,
    plan_corridor,
    plan_mission,
    plan_waypoints,
)
from gcs.planning import corridor as corridor_module
from gcs.planning.analysis import dense_times
from gcs.planning.corridor import _c_stdout_silenced, _capsule_excess, _tube_frame
from gcs.planning.extrema import max_on_unit_interval
from gcs.planning.interpolation import global_polynomial, lspb
from gcs.planning.polynomial import PiecewisePolynomial
from gcs.vehicle import default_vehicle
from rig.planner_robustness import (
    VEHICLE,
    check_trajectory,
    expected_durations,
    generate_case,
    run_case,
)

CASES = 200
FIRST_SEED = 900_001  # not the script's default range: the two runs cover different missions


# ------------------------------------------------------------------------------------------------ property
def test_random_missions_refuse_only_with_typed_errors_and_every_plan_passes_the_checks() -> None:
    # hang_s catches a planner that never returns, not a slow machine (how long cases take is the
    # script's report: python scripts/planner_robustness.py; tests assert no wall-clock bound)
    results = [run_case(generate_case(seed), hang_s=300.0) for seed in range(FIRST_SEED, FIRST_SEED + CASES)]
    failures = [f"seed {r.seed}: {r.outcome}: {r.detail}" for r in results if r.failed]
    assert not failures, "\n".join(failures)
    outcomes = Counter(r.outcome.split(":")[0] for r in results)
    # Not vacuous: most cases plan and are checked, and the refusals are of several kinds.
    assert outcomes["ok"] >= 0.35 * CASES, outcomes
    assert outcomes["refused MissionError"] > 0, outcomes
    assert outcomes["refused InfeasibleTrajectory"] > 0, outcomes
    checked = [r for r in results if r.outcome == "ok"]
    assert sum(r.metrics.corridor_excess_m > -math.inf for r in checked) >= 10  # corridors were checked
    assert sum(r.metrics.limit_ratio > 0 for r in checked) >= 20  # limits were checked
    assert max(r.metrics.limit_ratio for r in checked) > 0.99  # scaled plans sit on a limit


def _simple_mission(extra: str = "") -> str:
    return f"""planner:
  method: min_snap
  speed: 2.0
{extra}waypoints:
  - {{x: 0, y: 0, z: 1, yaw_deg: 0}}
  - {{x: 3, y: 1, z: 1.5, yaw_deg: 90}}
  - {{x: 4, y: 4, z: 1, yaw_deg: 350}}
  - {{x: 1, y: 5, z: 2, yaw_deg: 10}}
"""


def _with_axis(traj: Trajectory, name: str, axis: PiecewisePolynomial) -> Trajectory:
    return replace(traj, **{name: axis})


def test_the_independent_checks_catch_broken_trajectories() -> None:
    mission = parse_mission(_simple_mission("  corridor: {width: 0.3}\n  limits: {velocity: 1.5}\n"))
    traj, report = plan_feasible(mission, VEHICLE)
    assert not check_trajectory(mission, traj, "scale", report, VEHICLE).failures
    # Times: the trapezoid allocation, recomputed independently, times the reported scale.
    want = expected_durations(mission) * report.scale
    np.testing.assert_allclose(np.diff(traj.waypoint_times), want, rtol=1e-12)

    c = traj.x.coeffs.copy()
    c[1, 0] += 1e-6  # a waypoint missed by a micrometre (and position no longer continuous)
    broken = _with_axis(traj, "x", PiecewisePolynomial(traj.x.breaks, c))
    bad = check_trajectory(mission, broken, "scale", report, VEHICLE).failures
    assert any("waypoint 1 x" in f for f in bad)

    c = traj.y.coeffs.copy()
    c[1, 1] += 1e-4  # velocity jumps at the first knot, positions untouched
    c[1, 2] -= 1e-4
    broken = _with_axis(traj, "y", PiecewisePolynomial(traj.y.breaks, c))
    bad = check_trajectory(mission, broken, "scale", report, VEHICLE).failures
    assert any("y: derivative 1 jumps" in f for f in bad)

    narrow = replace(mission, planner=replace(mission.planner, corridor=Corridor(width_m=1e-3)))
    bad = check_trajectory(narrow, traj, "scale", report, VEHICLE).failures
    assert any("leaves its corridor" in f for f in bad)

    tight = replace(mission, planner=replace(mission.planner, limits=Limits(velocity_mps=1.4)))
    assert any("speed" in f for f in check_trajectory(tight, traj, "scale", report, VEHICLE).failures)
    limits = replace(mission.planner.limits, tilt_rad=math.radians(0.5), body_rate_radps=math.radians(1.0))
    tilted = replace(mission, planner=replace(mission.planner, limits=limits))
    bad = check_trajectory(tilted, traj, "scale", report, VEHICLE).failures
    assert any("tilt" in f for f in bad)


# -------------------------------------------------------------------------------------------- regressions
def test_optimised_allocation_never_retimes_a_timed_mission() -> None:
    """Bug: plan_feasible replaced a timed mission's own times by optimised ones."""
    text = """planner: {method: min_snap, time_allocation: optimize, time_weight: 1.0}
waypoints:
  - {x: 0, y: 0, z: 1, t: 0}
  - {x: 3, y: 0, z: 1, t: 9.0}
  - {x: 3, y: 3, z: 1, t: 9.5}
  - {x: 0, y: 3, z: 1, t: 30.0}
"""
    traj, report = plan_feasible(parse_mission(text), VEHICLE)
    assert report.scale >= 1.0
    want = np.array([0.0, 9.0, 9.5, 30.0]) * report.scale
    np.testing.assert_allclose(traj.waypoint_times, want, rtol=1e-12)


def test_no_feasibility_plans_use_the_optimised_allocation_too() -> None:
    """Bug: `gcs plan --no-feasibility` (plan_mission) ignored time_allocation: optimize."""
    base = parse_mission(_simple_mission())
    optimised = replace(base, planner=replace(base.planner, time_allocation="optimize", time_weight=3.0))
    trapezoid = np.diff(plan_mission(base).waypoint_times)
    durations = np.diff(plan_mission(optimised).waypoint_times)
    np.testing.assert_allclose(trapezoid, expected_durations(base), rtol=1e-12)
    assert np.max(np.abs(durations / trapezoid - 1.0)) > 0.05
    # The optimised durations are what plan_feasible scales, unscaled here (no limits: scale 1 is allowed).
    scaled, report = plan_feasible(optimised, VEHICLE, scale=False)
    np.testing.assert_allclose(np.diff(scaled.waypoint_times), durations, rtol=1e-12)
    assert report.scale == 1.0


def test_the_largest_of_two_nearly_equal_humps_is_found() -> None:
    """Bug: only the best grid sample was refined; here the grid ranks the lower hump first."""
    c = np.array([22.87508711, -167.33639987, 1759.9257468, -5299.66118773, 6035.83529874, -2320.26642566])
    s = np.linspace(0.0, 1.0, 2_000_001)
    dense = npoly.polyval(s, c)
    value, at = max_on_unit_interval(c[None, :])
    assert value[0] >= dense.max() - 1e-12
    assert value[0] <= dense.max() + 1e-9  # and never above the truth
    assert abs(at[0] - s[np.argmax(dense)]) < 1e-5
    assert dense.max() - npoly.polyval(1.0, c) > 0.01  # the end sample (the grid's best) is 1 cm lower


def test_max_on_unit_interval_matches_a_dense_grid_on_random_polynomials(rng: np.random.Generator) -> None:
    s = np.linspace(0.0, 1.0, 100_001)
    for degree in (3, 7, 14):
        c = rng.normal(size=(100, degree + 1)) * 10.0 ** rng.uniform(-2, 3, size=(100, 1))
        value, at = max_on_unit_interval(c)
        dense = np.stack([npoly.polyval(s, row) for row in c]).max(axis=1)
        scale = np.abs(c).sum(axis=1)
        assert np.all(value >= dense - 1e-12 * scale)
        np.testing.assert_allclose(npoly.polyval(at, c.T, tensor=False), value, rtol=1e-12, atol=1e-12)


# A piece that leaves its start waypoint backwards and returns within a few grid steps (a hairpin), x along
# the tube, y across it: its largest distance from the segment sits on the "behind the start" branch.
_BACKWARDS = np.array([
    [0.0, -0.29549198245045893, 22.95491982450459, -103.29713921027066, 275.4590378940551, -482.0533163145964,
     578.4639795775156, -482.0533163145964, 275.4590378940551, -103.29713921027066, 22.95491982450459,
     -2.295491982450459, 0.0, 0.0],
    [0.0, 0.004161993933224423, -0.04578193326546866, 0.22890966632734328, -0.6867289989820299,
     1.3734579979640598, -1.9228411971496835, 1.9228411971496835, -1.3734579979640598, 0.6867289989820299,
     -0.22890966632734328, 0.04578193326546866, -0.004161993933224423, 0.0],
    np.zeros(14).tolist(),
])  # fmt: skip


def _distance_to_segment(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    u = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.asarray(np.linalg.norm(points - (a + u[:, None] * ab), axis=1))


def test_a_tube_excursion_behind_the_segment_start_is_measured_exactly() -> None:
    """Bug: the tube check refined its best sample on that sample's branch only, and missed 1.7 mm here."""
    coeffs = 2.0 * _BACKWARDS  # x = 4 s + the excursion: along the segment (0,0,0) → (4,0,0)
    a, b = np.zeros(3), np.array([4.0, 0.0, 0.0])
    s = np.linspace(0.0, 1.0, 400_001)
    points = np.stack([npoly.polyval(s, c) for c in coeffs], axis=1)
    true = float(np.max(_distance_to_segment(points, a, b)))
    width = true - 1.5e-3  # the piece leaves the tube by 1.5 mm: more than the 1 mm tolerance
    d, _, _, length = _tube_frame(a, b)
    lengths, widths = np.array([length]), np.array([width])
    excess, s_at, _, _ = _capsule_excess(coeffs[:, None, :], a[None], d[None], lengths, widths)
    assert excess[0] == pytest.approx(1.5e-3, abs=1e-9)
    assert s_at[0] < 0.1  # near the start, behind it


def test_a_plan_far_from_the_origin_is_not_refused_as_unflyable() -> None:
    """Bug: solved in absolute coordinates 50 km from the origin, rounding made a C³ plan's acceleration
    jump by 1e-7 of its peak, and plan_feasible refused it as 'not flyable'."""
    origin = np.array([-26250.7, 45226.6, -53687.3])
    rel = np.array([[0, 0, 0], [0.04, -0.05, 0.0], [0.04, -0.05, 5e-4], [0.5, 0.2, -0.3], [-0.4, -3.7, -0.2],
                    [-1.8, 0.4, 2.0], [-1.8, 0.4, 2.01]])  # fmt: skip
    wps = "\n".join(f"  - {{x: {p[0]!r}, y: {p[1]!r}, z: {p[2]!r}}}" for p in (origin + rel).tolist())
    planner = "planner:\n  method: min_snap\n  speed: 9.0\n  corridor: {width: 1.4, samples: 7}\n"
    text = f"{planner}  guide: {{weight: 13.9, samples: 7}}\nwaypoints:\n{wps}\n"
    traj, report = plan_feasible(parse_mission(text), VEHICLE)
    assert report.feasible
    for k in (1, 2):
        for axis in (traj.x, traj.y, traj.z):
            start, end = axis.boundary_values(k)
            assert np.max(np.abs(end[:-1] - start[1:])) <= 1e-8 * max(np.abs(start).max(), np.abs(end).max())


def test_lspb_jumps_are_found_whatever_the_time_scale() -> None:
    """Bug: an absolute floor in the jump test let LSPB's acceleration steps through when they were small
    at the unscaled times; the plan was then sped up and accepted."""
    times = np.array([0.0, 10.0, 20.0])
    values = np.array([[0.0, 0.0, 1.0], [1e-6, 0.0, 1.0], [2e-6, 1e-6, 1.0]])
    x, y, z = lspb(times, values)
    yaw = PiecewisePolynomial(times, np.zeros((2, 2)))
    traj = Trajectory(x, y, z, yaw, times, method="lspb")
    _, _, da, _ = derivative_jumps(traj)
    assert da > 0
    with pytest.raises(InfeasibleTrajectory, match="not flyable"):
        plan_feasible(parse_mission("""planner: {method: lspb, speed: 50}
waypoints:
  - {x: 0, y: 0, z: 1}
  - {x: 0.00001, y: 0, z: 1}
  - {x: 0.00002, y: 0.00001, z: 1}
"""), VEHICLE)  # fmt: skip


def test_a_smooth_trajectory_with_tiny_pieces_has_no_jumps() -> None:
    # One cubic cut into 1 ms pieces: continuous in every derivative; rounding only.
    breaks = np.linspace(0.0, 0.02, 21)
    cubic = npoly.Polynomial([0.0, 0.3, 2.0, -1.0])
    pieces = [cubic(npoly.Polynomial([t0, t1 - t0])).coef for t0, t1 in itertools.pairwise(breaks)]
    ax = PiecewisePolynomial(breaks, np.array(pieces))  # p(t0 + τ s) in s, piece by piece
    traj = Trajectory(ax, ax, ax, PiecewisePolynomial(breaks, np.zeros((20, 1))), breaks, method="min_snap")
    assert derivative_jumps(traj) == (0.0, 0.0, 0.0, 0.0)


def test_dense_times_stay_increasing_when_axes_break_an_ulp_apart() -> None:
    """Bug: an LSPB yaw break at t0 + T/3 and a guided position knot at t0 + T·3/9 differ by an ulp; the
    piece between got 64 identical sample times and the rotor-rate gradient divided by zero."""
    t1 = 7257.933138860292 / 3.0
    x = PiecewisePolynomial(np.array([0.0, t1, 7257.933138860292]), np.array([[0.0, 1.0], [1.0, 1.0]]))
    yaw = PiecewisePolynomial(np.array([0.0, np.nextafter(t1, np.inf), 7257.933138860292]),
                              np.array([[0.0, 0.1], [0.1, 0.1]]))  # fmt: skip
    z = PiecewisePolynomial(x.breaks, np.array([[1.0, 0.0], [1.0, 0.0]]))
    traj = Trajectory(x, x, z, yaw, np.array([0.0, 7257.933138860292]))
    t = dense_times(traj)
    assert np.all(np.diff(t) > 0)
    assert t[0] == 0.0
    assert t[-1] == 7257.933138860292
    check_feasibility(traj, VEHICLE, Limits())  # warnings are errors here: no division by zero


def test_lspb_velocity_is_continuous_at_huge_times() -> None:
    """Bug: blends were built on nominal durations, the pieces evaluated on rounded break times: at t = 2e8
    s velocity jumped by 2e-9 of itself."""
    times = np.array([2e8, 2e8 + 40.0, 2e8 + 80.0])
    (ax,) = lspb(times, np.array([[0.0], [1.0], [3.0]]))
    start, end = ax.boundary_values(1)
    assert np.max(np.abs(end[:-1] - start[1:])) <= 1e-13 * np.max(np.abs(start))
    values_start, values_end = ax.boundary_values(0)
    np.testing.assert_allclose(values_end[:-1], values_start[1:], atol=1e-12)


def test_global_polynomial_refuses_times_it_cannot_represent() -> None:
    """Bug: through times 1e-3 s next to 1e4 s the global polynomial's pieces missed their waypoints by
    millimetres to metres, silently."""
    values = np.cos(np.arange(7.0))[:, None]
    with pytest.raises(PlanningError, match="global_poly cannot be computed accurately"):
        global_polynomial(np.array([0.0, 1e-3, 2e-3, 1e4, 1e4 + 1e-3, 1e4 + 2e-3, 2e4]), values)
    with pytest.raises(PlanningError, match="exactly singular"):  # was numpy's LinAlgError, untyped
        global_polynomial(np.array([0.0, 1e-11, 1.0, 1e6]), values[:4])
    (ok,) = global_polynomial(np.array([0.0, 1.0, 2.5, 3.0, 4.0, 4.5, 6.0]), values)
    start, end = ok.boundary_values(0)
    np.testing.assert_allclose(start, values[:-1, 0], atol=1e-12)
    np.testing.assert_allclose(end, values[1:, 0], atol=1e-12)


def test_time_optimisation_stays_finite() -> None:
    """Bug: unbounded above, L-BFGS-B tried log-times whose exp overflowed (a warning, then a refusal)."""
    text = """frame: ned
planner:
  method: min_snap
  yaw_method: linear
  speed: 13.888666884646472
  min_segment_time: 0.44480269050721594
  time_allocation: optimize
  time_weight: 0.7361557758500863
waypoints:
  - {x: -12798.656130263436, y: -50278.9567765396, z: 3225.4607803432737, yaw_deg: -3.453438925329566}
  - {x: -12794.464854080436, y: -50282.774243959255, z: 3235.068774702924, yaw_deg: 170.338314841835}
  - {x: -12795.097703738047, y: -50282.70950972782, z: 3236.265630498414, yaw_deg: 362.61653604185204}
  - {x: -12798.131303438337, y: -50282.39920262294, z: 3242.0028246942547, yaw_deg: 543.1987770274488}
  - {x: -12798.072656932787, y: -50282.26614555361, z: 3242.019122823214, yaw_deg: 718.1918107701825}
  - {x: -12801.145231791903, y: -50289.50855458342, z: 3247.252366035668, yaw_deg: 906.5568409177258}
  - {x: -12801.160677937798, y: -50294.89072008818, z: 3242.1529894770692, yaw_deg: 1074.321441213675}
"""
    durations = np.diff(plan_mission(parse_mission(text)).waypoint_times)
    assert np.all(np.isfinite(durations))
    assert np.all(durations >= 0.44480269050721594 * (1 - 1e-12))


def test_c_level_output_is_silenced_around_the_qp_solver(capfd: pytest.CaptureFixture[str]) -> None:
    """Bug: OSQP's C code printed 'ERROR in osqp_solve: Failed rho update' to stdout (breaks --json)."""
    libc = ctypes.CDLL(None)
    with _c_stdout_silenced():
        libc.printf(b"ERROR in osqp_solve: Failed rho update\n")
    libc.printf(b"after\n")
    libc.fflush(None)
    assert capfd.readouterr().out == "after\n"


_TIMES = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
_POS = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0.5], [0, 0, 0]], dtype=float)
_STOPS = np.zeros(5, dtype=bool)


def _tube(width: float, samples: int) -> list[SegmentSpec]:
    return [SegmentSpec(Corridor(width_m=width, samples=samples), samples=samples)] * 4


def _worst_tube_distance(axes: list[PiecewisePolynomial], scale: float = 1.0) -> float:
    t = np.linspace(0.0, 4.0 * scale, 80_001)
    p = np.stack([a(t) for a in axes], axis=1)
    seg = np.clip(np.searchsorted(_TIMES * scale, t, side="right") - 1, 0, 3)
    return max(float(np.max(_distance_to_segment(p[seg == i], _POS[i], _POS[i + 1]))) for i in range(4))


def test_a_failed_qp_guess_falls_back_to_the_exact_active_set_method(monkeypatch: pytest.MonkeyPatch) -> None:
    """Bug: an unusable OSQP status was a refusal, though OSQP only names a starting working set."""
    axes, report = plan_corridor(_TIMES, _POS, _STOPS, 4, _tube(0.05, 4))
    assert report.solver == "osqp"

    original = corridor_module.osqp.OSQP.solve

    def failing(self: object, *args: object, **kwargs: object) -> object:
        res = original(self, *args, **kwargs)

        class _Info:
            status = "unsolved"
            iter = res.info.iter

        class _Result:
            info = _Info()
            x = None
            y = None

        return _Result()

    monkeypatch.setattr(corridor_module.osqp.OSQP, "solve", failing)
    fallback, report2 = plan_corridor(_TIMES, _POS, _STOPS, 4, _tube(0.05, 4))
    for a, b in zip(axes, fallback, strict=True):
        np.testing.assert_allclose(a.coeffs, b.coeffs, atol=1e-7)
    assert report2.max_violation_m <= 1e-3
    assert _worst_tube_distance(fallback) <= 0.05 + 1e-3


def test_a_corridor_plan_is_the_same_at_any_time_scale() -> None:
    """Bug: solved in raw units, a plan stretched 1e4 or 1e7 times (slow missions, tight jerk limits) had its
    scaled constraint rows below the solver's tolerances and was refused ('cannot be kept inside')."""
    axes, report = plan_corridor(_TIMES, _POS, _STOPS, 4, _tube(0.05, 4))
    assert report.solves > 1  # the corridor is active and needed the continuous-time check
    for k in (1e4, 1e7):
        stretched, rep_k = plan_corridor(_TIMES * k, _POS, _STOPS, 4, _tube(0.05, 4))
        for a, b in zip(axes, stretched, strict=True):
            np.testing.assert_allclose(a.coeffs, b.coeffs, atol=1e-8)  # normalised-time coefficients
            np.testing.assert_array_equal(b.breaks[[0, -1]], _TIMES[[0, -1]] * k)
        assert rep_k.max_violation_m <= 1e-3
        assert _worst_tube_distance(stretched, k) <= 0.05 + 1e-3


@pytest.mark.parametrize("width", [4e-4, 2e-4])
def test_a_tube_narrower_than_the_cut_inset_stays_solvable(width: float) -> None:
    """Bug: continuous-time cuts were set 0.5 mm inside the tube, beyond the segment itself for tubes
    narrower than that: the rows became inconsistent and the plan was refused."""
    axes, report = plan_corridor(_TIMES, _POS, _STOPS, 4, _tube(width, 2))
    assert report.solves > 1
    assert _worst_tube_distance(axes) <= width + 1e-3


def test_corridor_solutions_are_exact_at_the_waypoints_far_from_the_origin() -> None:
    origin = np.array([9e5, -9e5, 1e3])
    axes, _ = plan_corridor(_TIMES, _POS + origin, _STOPS, 4, _tube(0.05, 4))
    near, _ = plan_corridor(_TIMES, _POS, _STOPS, 4, _tube(0.05, 4))
    for a, (ax, ax0) in enumerate(zip(axes, near, strict=True)):
        start, end = ax.boundary_values(0)
        np.testing.assert_array_equal(start, (_POS + origin)[:-1, a])  # the waypoint itself, exactly
        np.testing.assert_allclose(end, (_POS + origin)[1:, a], rtol=0, atol=1e-9)
        np.testing.assert_allclose(ax.coeffs[:, 1:], ax0.coeffs[:, 1:], atol=1e-9)  # translation invariant


def test_a_scaled_plan_longer_than_a_mission_may_last_is_refused() -> None:
    """Bug: a tight jerk limit on a 1 ms segment scaled a timed mission to 1e20 s and called it feasible
    (and `--csv` would then sample it forever)."""
    text = """planner: {method: min_snap, limits: {jerk: 0.1}}
waypoints:
  - {x: 0, y: 0, z: 1, t: 0}
  - {x: 5, y: 0, z: 1, t: 0.001}
  - {x: 5, y: 5, z: 1, t: 10}
"""
    with pytest.raises(InfeasibleTrajectory, match="more than the 1000000 s a mission may last"):
        plan_feasible(parse_mission(text), default_vehicle())
    traj, report = plan_feasible(parse_mission(text.replace("t: 0.001", "t: 5")), default_vehicle())
    assert report.feasible
    assert 10.0 < traj.duration <= 1e6


def test_flatness_limits_see_spikes_between_sparse_samples() -> None:
    """Bug: 64 samples on a 9000 s piece missed the body spinning about a nearly horizontal thrust axis
    each time the heading swept past it; a plan whose rotor speeds go negative was reported feasible."""
    text = """planner:
  method: min_snap
  yaw_method: min_jerk
  limits: {rotor_speed: {min: 200.0, max: 900.0}}
waypoints:
  - {x: -18.617948757799383, y: -6.647399334673697, z: 2.5333572372869426, yaw_deg: 123.38644576751392,
     t: 0.0}
  - {x: -7.286271484159846, y: -12.085828437372637, z: -17.09728229688413, yaw_deg: -62.3414717820915,
     t: 0.17451604832372503}
  - {x: -7.132341513541112, y: -12.159704282207887, z: -17.363945712524398, yaw_deg: -248.29872980283665,
     t: 8.87202278305631}
"""
    mission = parse_mission(text)
    wp = mission_waypoints(mission)
    k = 1014.1738998284725  # the stretch the acceleration limit of the original case asked for
    traj = plan_waypoints(replace(wp, times=wp.times * k), method="min_snap", yaw_method="min_jerk")
    report = check_feasibility(traj, VEHICLE, mission.planner.limits)
    t = np.linspace(traj.start_time, traj.end_time, 300_001)
    lowest_sq = float(np.min(trajectory_state(traj, t, VEHICLE).rotor_speed_sq))
    assert lowest_sq < 0  # the truth, independently: some rotor would have to spin backwards
    low = next(c for c in report.checks if c.name == "rotor_speed_min_radps")
    assert not low.ok
    assert low.peak - low.error_bound <= math.copysign(math.sqrt(-lowest_sq), -1.0)


def test_a_qp_solver_that_refuses_its_setup_is_a_planning_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """Bug: OSQP's setup raised OSQPException (code 4, 'non-convex': P indefinite in double precision for
    extreme segment times) straight through `gcs plan` — a traceback, not a typed refusal."""
    exc_type = corridor_module._OSQP_ERRORS[0]

    def refuse(self: object, *args: object, **kwargs: object) -> None:
        raise exc_type(4)

    monkeypatch.setattr(corridor_module.osqp.OSQP, "setup", refuse)
    with pytest.raises(PlanningError, match="lost accuracy"):
        plan_corridor(_TIMES, _POS, _STOPS, 4, _tube(0.05, 4))


def test_guided_pieces_stay_continuous_late_in_a_long_mission() -> None:
    """Bug: virtual knots were laid out with nominal piece durations T/pieces while the trajectory is
    evaluated on the rounded knot times; at t = 1e5 s on 0.14 ms pieces (and with absolute coordinates in
    the coefficients) jerk jumped by 2e-7 of its peak, velocity by 1e-10."""
    times = np.array([0.0, 1e-3, 1.0, 2.0]) + 1e5
    pos = np.array([[0, 0, 0], [1e-3, 0, 0], [1, 1, 0], [2, 0, 0.5]], dtype=float)
    specs = [SegmentSpec(None, guide_weight=5.0, pieces=7, samples=1)] * 3
    axes, _ = plan_corridor(times, pos, np.zeros(4, dtype=bool), 4, specs)
    for k, tol in ((1, 1e-12), (2, 1e-11), (3, 1e-10)):  # C³ by construction (shared knot data)
        for ax in axes:
            start, end = ax.boundary_values(k)
            assert np.max(np.abs(end[:-1] - start[1:])) <= tol * max(np.abs(start).max(), np.abs(end).max())


def test_a_poor_starting_working_set_is_cleaned_in_few_solves(monkeypatch: pytest.MonkeyPatch) -> None:
    """Bug: from a working set with many wrong-sign multipliers (OSQP stopped early), rows were dropped one
    per Schur factorisation — 23 s for a 27-segment guided corridor, 13 min for 500 waypoints."""
    axes, _ = plan_corridor(_TIMES, _POS, _STOPS, 4, _tube(0.05, 8))
    original = corridor_module.osqp.OSQP.solve
    rng = np.random.default_rng(7)

    def every_row_active(self: object, *args: object, **kwargs: object) -> object:
        res = original(self, *args, **kwargs)
        res.y[:] = rng.choice([-1.0, 1.0], size=res.y.size)  # every row named, half with the wrong sign
        return res

    monkeypatch.setattr(corridor_module.osqp.OSQP, "solve", every_row_active)
    again, report2 = plan_corridor(_TIMES, _POS, _STOPS, 4, _tube(0.05, 8))
    for a, b in zip(axes, again, strict=True):
        np.testing.assert_allclose(a.coeffs, b.coeffs, atol=1e-7)  # the same exact optimum
    assert report2.constraint_rows > 100
    assert report2.active_set_iterations <= 30  # dropping one wrong row per solve took 47 here
