"""``gcs log plot`` on logs written here, message by message: what it draws is what the messages say.

The flown logs (reference vs estimate vs the vehicle's ground truth, placed on the flight's clock) are in
tests/integration/test_flown_plots.py.
"""

from __future__ import annotations

import subprocess
import sys
from itertools import combinations
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from gcs.clock import ManualClock, stamp
from gcs.mission import load_mission
from gcs.planning import plan_mission
from gcs.planning.trajectory import Trajectory
from gcs.recorder import Recorder
from gcs.recorder import messages as m
from gcs.recorder.plan_log import record_plan
from gcs.recorder.plot import RATE_WINDOW_S, plot_log
from gcs.recorder.reader import LogError
from gcs.recorder.series import moving_rate

REPO = Path(__file__).resolve().parents[2]
SQUARE = REPO / "missions" / "square.yaml"
RATE_HZ = 250.0
T0_NS = 1_700_000_000_000_000_000


def _enu_to_ned(p: np.ndarray) -> np.ndarray:
    return np.column_stack([p[:, 1], p[:, 0], -p[:, 2]])


def _setpoint(t_ns: int, t_traj: float, pos: np.ndarray, vel: np.ndarray, thrust: float) -> dict[str, object]:
    return {"timestamp": stamp(t_ns), "mode": "attitude", "t_traj_s": t_traj, "pos_ned_m": pos.tolist(),
            "vel_ned_mps": vel.tolist(), "acc_ned_mps2": [0.0, 0.0, 0.0], "yaw_rad": 0.0,
            "yaw_rate_radps": 0.0, "q_wxyz": [1.0, 0.0, 0.0, 0.0], "body_rate_radps": [0.0, 0.0, 0.0],
            "thrust_norm": thrust}  # fmt: skip


def _flight_log(path: Path, rng: np.random.Generator) -> tuple[Trajectory, np.ndarray, np.ndarray]:
    """A flight as gcs writes one (no MAVLink, no vehicle log): the square's plan, setpoints at 250 Hz
    whose log times jitter by up to ±1 ms (as a real-time flight's do), telemetry at 50 Hz 1 cm off the
    plan, the flight's events. Returns the plan and the setpoints' log times and trajectory times."""
    mission = load_mission(SQUARE)
    traj = plan_mission(mission)
    clock = ManualClock(T0_NS)
    n = int(traj.duration * RATE_HZ) + 1
    t_traj = np.arange(n) / RATE_HZ
    t_ns = T0_NS + 2_000_000_000 + np.round(t_traj * 1e9 + rng.uniform(-1e6, 1e6, n)).astype(np.int64)
    pos, vel = _enu_to_ned(traj.position(t_traj)), _enu_to_ned(traj.position(t_traj, 1))
    with Recorder(path, clock=clock, metadata={"mission": "synthetic-square", "source": "test"}) as rec:
        record_plan(rec, traj, mission)
        model = "vehicle model: default (the default file), drag 0.25 N·s/m from the file"
        rec.write("/events", "foxglove.Log", m.log(T0_NS, "info", model, "gcs.flight"), T0_NS)
        for k in range(n):
            thrust = 0.4 + 0.01 * np.sin(t_traj[k])
            sp = _setpoint(int(t_ns[k]), float(t_traj[k]), pos[k], vel[k], thrust)
            rec.write("/setpoint", "gcs.Setpoint", sp, int(t_ns[k]))
        for k in range(0, n, 5):
            tel = {"timestamp": stamp(int(t_ns[k])), "pos_ned_m": (pos[k] + [0.01, 0.0, 0.0]).tolist(),
                   "vel_ned_mps": vel[k].tolist(), "q_wxyz": [1.0, 0.0, 0.0, 0.0],
                   "body_rate_radps": [0.0, 0.0, 0.0], "mode": "OFFBOARD", "armed": True}  # fmt: skip
            rec.write("/telemetry", "gcs.Telemetry", tel, int(t_ns[k]))
        end = int(t_ns[-1]) + 1_000_000
        rec.write("/events", "foxglove.Log", m.log(end, "info", "flight completed", "gcs.fly"), end)
    return traj, t_ns, t_traj


def _lines(fig: Figure, ylabel: str) -> dict[str, tuple[np.ndarray, np.ndarray, str, str]]:
    """label → (x, y, colour, line style) of the lines of the panel with this y label."""
    (ax,) = [a for a in fig.axes if a.get_ylabel() == ylabel]
    return {ln.get_label(): (np.asarray(ln.get_xdata(), dtype=float), np.asarray(ln.get_ydata(), dtype=float),
                             str(ln.get_color()), str(ln.get_linestyle())) for ln in ax.lines}  # fmt: skip


def test_the_setpoint_rate_is_counted_over_a_moving_window(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "flight.mcap"
    _, t_ns, _ = _flight_log(path, rng)
    fig = plot_log(path)
    label = f"setpoints in {RATE_WINDOW_S:g} s / {RATE_WINDOW_S:g} s"
    x, rate, _, _ = _lines(fig, "setpoint\nrate [Hz]")[label]
    # the jitter makes 1/dt anything from 1/(4 ms + 2 ms) to 1/(4 ms − 2 ms): 167..500 Hz
    periods = np.diff(t_ns) / 1e9
    assert (1 / periods).min() < 0.75 * RATE_HZ
    assert (1 / periods).max() > 1.5 * RATE_HZ
    # a window of 1 s holds 250 of them, give or take the one at each edge
    assert rate.size > 0.9 * t_ns.size - RATE_HZ * RATE_WINDOW_S
    np.testing.assert_allclose(rate, RATE_HZ, rtol=2 / (RATE_HZ * RATE_WINDOW_S))
    # each value counts the setpoints within the window ending there, recounted here by brute force
    window = round(RATE_WINDOW_S * 1e9)
    for k in rng.choice(x.size, 20, replace=False):
        t_end = t_ns[0] + round(x[k] * 1e9)
        inside = np.count_nonzero((t_ns > t_end - window) & (t_ns <= t_end))
        assert rate[k] == pytest.approx(inside / RATE_WINDOW_S, abs=1e-9)


def test_moving_rate_of_a_stream_with_a_gap_drops_and_recovers() -> None:
    t = np.concatenate([np.arange(0, 3, 0.01), np.arange(4, 7, 0.01)])  # 100 Hz, 1 s silent in between
    at, rate = moving_rate(np.round(t * 1e9).astype(np.int64), 1.0)
    t_at = at / 1e9
    assert rate[(t_at > 1.5) & (t_at < 2.9)] == pytest.approx(100.0, abs=1.0)
    assert rate[(t_at > 4.0) & (t_at < 4.05)].max() < 10  # just after the gap: the window is nearly empty
    assert rate[(t_at > 5.5)] == pytest.approx(100.0, abs=1.0)


def test_panels_share_a_time_axis_from_the_first_setpoint(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "flight.mcap"
    traj, t_ns, t_traj = _flight_log(path, rng)
    fig = plot_log(path)
    time_axes = [a for a in fig.axes if a.name != "3d"]
    assert len(time_axes) == 10
    (limits,) = {a.get_xlim() for a in time_axes}  # one for all
    assert limits == (0.0, pytest.approx((t_ns[-1] - t_ns[0]) / 1e9))
    # the reference is the setpoints, at their times from the first; they are the plan at their t_traj
    x, y, _, _ = _lines(fig, "x (east) [m]")["reference"]
    np.testing.assert_array_equal(x, (t_ns - t_ns[0]) / 1e9)
    np.testing.assert_allclose(y, traj.position(t_traj)[:, 0], atol=1e-12)
    _, vy, _, _ = _lines(fig, "vy [m/s]")["reference"]
    np.testing.assert_allclose(vy, traj.position(t_traj, 1)[:, 1], atol=1e-12)
    # the estimate: telemetry 1 cm east of the plan, so its tracking error is 1 cm
    _, err, _, _ = _lines(fig, "tracking\nerror [m]")["|reference − estimate|"]
    np.testing.assert_allclose(err, 0.01, atol=1e-6)
    _, thrust, _, _ = _lines(fig, "thrust\n[0..1]")["reference: commanded"]
    np.testing.assert_allclose(thrust, 0.4 + 0.01 * np.sin(t_traj))


def test_reference_and_estimate_differ_in_colour_and_style(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "flight.mcap"
    _flight_log(path, rng)
    lines = _lines(plot_log(path), "z (up) [m]")
    assert set(lines) == {"reference", "estimate"}  # no vehicle log: no truth
    for a, b in combinations(lines.values(), 2):
        assert a[2] != b[2]
        assert a[3] != b[3]


def test_the_title_says_mission_vehicle_mode_and_result(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "flight.mcap"
    _flight_log(path, rng)
    fig = plot_log(path)
    assert fig._suptitle is not None
    head = fig._suptitle.get_text().splitlines()[0]
    assert head == "synthetic-square · vehicle default · attitude mode · completed"


def _gcs(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *map(str, args)], capture_output=True,
                          text=True, cwd=REPO, timeout=120, check=False)  # fmt: skip


def _vehicle_log(path: Path) -> None:
    """What the bundled vehicle records: ground truth and its pose, nothing gcs planned or commanded."""
    with Recorder(path, clock=ManualClock(T0_NS), metadata={"source": "gcs sim"}) as rec:
        for k in range(50):
            t = T0_NS + k * 20_000_000
            truth = {"timestamp": stamp(t), "pos_m": [0.0, 0.0, -1.0], "vel_mps": [0.0, 0.0, 0.0],
                     "q_wxyz": [1.0, 0.0, 0.0, 0.0], "body_rate_radps": [0.0, 0.0, 0.0],
                     "rotor_speed_radps": [900.0] * 4, "frame": "ned"}  # fmt: skip
            rec.write("/sim/truth", "gcs.GroundTruth", truth, t)
            rec.write("/sim/truth/pose", "foxglove.PoseInFrame",
                      m.pose_in_frame(t, m.NED_FRAME, [0.0, 0.0, -1.0], [1.0, 0.0, 0.0, 0.0]), t)  # fmt: skip


def test_a_vehicle_log_alone_is_refused_with_one_line(tmp_path: Path) -> None:
    path = tmp_path / "flight-vehicle.mcap"
    _vehicle_log(path)
    with pytest.raises(LogError, match="nothing to plot"):
        plot_log(path)
    res = _gcs("log", "plot", path, "-o", tmp_path / "p.png")
    assert res.returncode == 1
    assert res.stderr.count("\n") == 1
    assert "nothing to plot" in res.stderr
    assert "--vehicle flight-vehicle.mcap" in res.stderr
    assert not (tmp_path / "p.png").exists()


def test_an_empty_log_is_refused_with_one_line(tmp_path: Path) -> None:
    path = tmp_path / "empty.mcap"
    Recorder(path, clock=ManualClock(T0_NS)).close()
    res = _gcs("log", "plot", path, "-o", tmp_path / "p.png")
    assert res.returncode == 1
    assert res.stderr.count("\n") == 1
    assert "nothing to plot: no planned trajectory" in res.stderr
    assert not (tmp_path / "p.png").exists()


def test_a_missing_vehicle_log_is_refused(tmp_path: Path, rng: np.random.Generator) -> None:
    path = tmp_path / "flight.mcap"
    _flight_log(path, rng)
    res = _gcs("log", "plot", path, "--vehicle", tmp_path / "nope.mcap", "-o", tmp_path / "p.png")
    assert res.returncode == 1
    assert "nope.mcap: no such file" in res.stderr


def test_a_plan_log_is_plotted_on_the_plans_time(tmp_path: Path) -> None:
    path = tmp_path / "plan.mcap"
    mission = load_mission(SQUARE)
    traj = plan_mission(mission)
    with Recorder(path, clock=ManualClock(T0_NS), metadata={"mission": mission.name}) as rec:
        record_plan(rec, traj, mission)
    fig = plot_log(path)
    x, y, _, _ = _lines(fig, "y (north) [m]")["reference"]
    np.testing.assert_allclose(y, traj.position(x)[:, 1], atol=1e-12)
    assert {a.get_xlim() for a in fig.axes if a.name != "3d"} == {(traj.start_time, traj.end_time)}
    assert fig._suptitle is not None
    assert fig._suptitle.get_text().startswith("square · plan only (min_snap, 12.00 s)")
