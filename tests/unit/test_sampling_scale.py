"""Sample times and the streamed CSV: the same as the straightforward computation, in bounded pieces."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from gcs.cli.plan import FLATNESS_COLUMNS, format_rows, write_csv
from gcs.feasibility import plan_feasible
from gcs.flatness import trajectory_state
from gcs.mission import load_mission
from gcs.planning import PiecewisePolynomial, Trajectory
from gcs.planning.analysis import CSV_COLUMNS, sample_table, sample_time_chunks, sample_times
from gcs.vehicle import default_vehicle

REPO = Path(__file__).resolve().parents[2]
SQUARE = REPO / "missions" / "square.yaml"


def _trajectory(waypoint_times: np.ndarray) -> Trajectory:
    """A trajectory spanning ``waypoint_times`` (one constant piece per axis: only its times matter)."""
    axis = PiecewisePolynomial(waypoint_times[[0, -1]], np.zeros((1, 1)))
    return Trajectory(axis, axis, axis, axis, waypoint_times)


def _reference_times(start: float, duration: float, end: float, wt: np.ndarray, dt: float) -> np.ndarray:
    """The definition, point by point: grid points not within the tolerance of a waypoint, and waypoints."""
    tol = 1e-9 * max(1.0, end)
    n = int(np.floor(duration / dt)) + 1
    kept = [start + dt * i for i in range(n) if all(abs(start + dt * i - w) >= tol for w in wt)]
    return np.array(sorted(set(kept) | {float(w) for w in wt}))


def _random_waypoint_times(rng: np.random.Generator, dt: float) -> np.ndarray:
    """Sorted times with some on grid points, some a hair off them, some repeated."""
    start = float(rng.uniform(-5, 5))
    inner = rng.uniform(0.0, 7.0, int(rng.integers(0, 8)))
    on_grid = dt * rng.integers(1, int(7.0 / dt), 3)
    hair = dt * rng.integers(1, int(7.0 / dt), 2) + rng.choice([-1, 1], 2) * 1e-12
    wt = np.concatenate([[0.0, 7.0], inner, on_grid, hair, inner[:2]])  # inner[:2]: duplicates
    return start + np.sort(np.clip(wt, 0.0, 7.0))


@pytest.mark.parametrize("seed", range(40))
def test_sample_times_match_the_definition(seed: int) -> None:
    rng = np.random.default_rng(seed)
    dt = float(rng.choice([0.05, 0.1, 0.25, 0.3, 1.0 / 3.0]))
    wt = _random_waypoint_times(rng, dt)
    traj = _trajectory(np.unique(wt)) if np.unique(wt).size == wt.size else None
    if traj is None:  # a Trajectory wants strictly increasing breaks, but its waypoint times may repeat
        traj = Trajectory(*[_trajectory(np.unique(wt)).x] * 4, wt)
    want = _reference_times(traj.start_time, traj.duration, traj.end_time, wt, dt)
    got = sample_times(traj, dt)
    np.testing.assert_array_equal(got, want)
    assert np.all(np.diff(got) > 0)


@pytest.mark.parametrize("chunk_rows", [1, 2, 3, 7, 64, 10_000])
def test_sample_time_chunks_concatenate_to_the_whole(chunk_rows: int) -> None:
    rng = np.random.default_rng(chunk_rows)
    dt = 0.1
    wt = np.unique(_random_waypoint_times(rng, dt))
    traj = _trajectory(wt)
    chunks = list(sample_time_chunks(traj, dt, chunk_rows))
    np.testing.assert_array_equal(np.concatenate(chunks), sample_times(traj, dt))
    assert all(c.size >= 1 for c in chunks)


def test_sample_time_chunks_refuse_bad_sizes() -> None:
    traj = _trajectory(np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="chunk_rows"):
        next(sample_time_chunks(traj, 0.1, 0))
    with pytest.raises(ValueError, match="dt"):
        sample_times(traj, 0.0)


def test_format_rows_is_what_savetxt_writes() -> None:
    rng = np.random.default_rng(3)
    table = rng.normal(size=(50, 6)) * 10.0 ** rng.integers(-20, 20, (50, 6))
    table[0, 0], table[1, 1], table[2, 2] = -0.0, np.nan, np.inf
    buf = io.StringIO()
    np.savetxt(buf, table, delimiter=",", fmt="%.17g")
    assert format_rows(table) == buf.getvalue()


def _old_csv_text(traj: Trajectory, dt: float, with_vehicle: bool) -> str:
    """What ``gcs plan --csv`` wrote before streaming: every sample at once, through np.savetxt."""
    t = _reference_times(traj.start_time, traj.duration, traj.end_time, traj.waypoint_times, dt)
    table = sample_table(traj, t)
    columns = list(CSV_COLUMNS)
    if with_vehicle:
        state = trajectory_state(traj, t, default_vehicle())
        table = np.hstack([table, state.quaternion, state.thrust_n[:, None], state.body_rate_radps])
        columns += list(FLATNESS_COLUMNS)
    buf = io.StringIO()
    np.savetxt(buf, table, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")
    return buf.getvalue()


@pytest.mark.parametrize("with_vehicle", [False, True])
@pytest.mark.parametrize("chunk_rows", [1, 17, 100_000])
def test_streamed_csv_is_byte_identical_to_the_whole(
    tmp_path: Path, with_vehicle: bool, chunk_rows: int
) -> None:
    mission = load_mission(SQUARE)
    vehicle = default_vehicle()
    traj, _ = plan_feasible(mission, vehicle)
    dt = 0.05
    out = tmp_path / "s.csv"
    write_csv(out, traj, dt, vehicle if with_vehicle else None, chunk_rows=chunk_rows)
    assert out.read_bytes() == _old_csv_text(traj, dt, with_vehicle).encode("utf-8")


def test_streamed_quaternions_keep_one_hemisphere_across_chunks(tmp_path: Path) -> None:
    mission = load_mission(SQUARE)
    vehicle = default_vehicle()
    traj, _ = plan_feasible(mission, vehicle)
    out = tmp_path / "s.csv"
    write_csv(out, traj, 0.05, vehicle, chunk_rows=5)
    q = np.loadtxt(out, delimiter=",", skiprows=1)[:, len(CSV_COLUMNS) : len(CSV_COLUMNS) + 4]
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) >= 0.0)


@pytest.mark.parametrize("chunk_samples", [1, 2, 7, 1000])
def test_feasibility_report_is_the_same_for_any_chunk_size(chunk_samples: int) -> None:
    from gcs.feasibility import check_feasibility

    mission = load_mission(REPO / "missions" / "warehouse.yaml")
    vehicle = default_vehicle()
    traj, _ = plan_feasible(mission, vehicle)
    whole = check_feasibility(traj, vehicle, mission.planner.limits, chunk_samples=10**9)
    chunked = check_feasibility(traj, vehicle, mission.planner.limits, chunk_samples=chunk_samples)
    assert chunked.checks == whole.checks  # exactly: every extreme, its time and its error bound


def test_even_in_pieces_is_the_per_piece_loop() -> None:
    from gcs.feasibility import _even_in_pieces

    rng = np.random.default_rng(5)
    for _ in range(100):
        n = int(rng.integers(1, 30))
        br = np.cumsum(np.r_[rng.uniform(-100, 100), rng.uniform(1e-3, 1e4, n)])
        count = rng.integers(0, 50, n)
        loop = [br[i] + np.diff(br)[i] * np.arange(count[i]) / float(count[i]) for i in range(n)]
        np.testing.assert_array_equal(_even_in_pieces(br, count), np.concatenate(loop))
