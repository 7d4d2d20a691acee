"""Figures 9 and 10 and ``gcs log plot`` of a real flight of the bundled vehicle (lockstep, seeded): what
they draw is recomputed here from the logs' messages, with alignments of its own.

The figures' flight (``gcs.figures.fly_for_figures``, the mission of missions/paper/fig9_tracking.yaml) is
flown once for the module. Independently of gcs/recorder/series.py, the vehicle's log is put on the flight's
clock by two other routes: the flight's clock from the lockstep grants gcs sent (SYSTEM_TIME: Unix time and
the vehicle time granted, so their difference is the clock's epoch, to the microsecond) and the vehicle
log's from its estimate, by value (the estimate in each LOCAL_POSITION_NED it sent is one of its
``/sim/estimate`` samples: that sample's log time less the message's boot time, the most common value).
"""

from __future__ import annotations

import shutil
from collections import Counter
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.figure import Figure

import gcs.figures as figures
from gcs.flightlog import vehicle_log_path
from gcs.mission import Mission, load_mission
from gcs.offboard.flight import FlightSummary
from gcs.planning.trajectory import Trajectory
from gcs.recorder.merge import merge_logs
from gcs.recorder.plot import plot_log
from gcs.recorder.reader import iter_records
from gcs.recorder.series import FlightSeries, load_flight

REPO = Path(__file__).resolve().parents[2]
FIG9 = REPO / "missions" / "paper" / "fig9_tracking.yaml"
MS = 1_000_000


@dataclass
class Flown:
    mission: Mission
    summary: FlightSummary
    log: Path
    vehicle_log: Path
    series: FlightSeries


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Flown:
    mission = load_mission(FIG9)
    summary = figures.fly_for_figures(mission, tmp_path_factory.mktemp("flown"))
    assert summary.result == "completed"
    assert summary.log is not None
    log = Path(summary.log)
    return Flown(mission, summary, log, vehicle_log_path(log), load_flight(log))


def _records(path: Path, topic: str) -> list[tuple[int, Any]]:
    return [(r.log_time_ns, r.decoded()) for r in iter_records(path) if r.topic == topic]


def _enu(ned: np.ndarray) -> np.ndarray:
    return np.column_stack([ned[:, 1], ned[:, 0], -ned[:, 2]])


def _flight_epoch(log: Path) -> int:
    """The flight clock's epoch from the grants: Unix time less granted vehicle time, one value (µs)."""
    epochs = {
        d["fields"]["time_unix_usec"] * 1000 - d["fields"]["time_boot_ms"] * MS
        for _, d in _records(log, "/mavlink/out")
        if d["name"] == "SYSTEM_TIME"
    }
    assert len(epochs) == 1
    return epochs.pop()


def _vehicle_epoch(vehicle_log: Path) -> int:
    """The vehicle log's epoch from its estimate's values (see the module)."""
    seen: dict[tuple[float, ...], list[int]] = {}
    for t, d in _records(vehicle_log, "/sim/estimate"):
        seen.setdefault(tuple(np.float32(d["pos_ned_m"]).tolist()), []).append(t)
    votes: Counter[int] = Counter()
    for _, d in _records(vehicle_log, "/sim/mavlink/out"):
        if d["name"] == "LOCAL_POSITION_NED":
            f = d["fields"]
            times = seen.get(tuple(np.float32([f["x"], f["y"], f["z"]]).tolist()), [])
            if len(times) == 1:  # a moving estimate: one sample has it
                votes[times[0] - f["time_boot_ms"] * MS] += 1
    (epoch, n), *_ = votes.most_common(1)
    assert n > 500
    return epoch


@dataclass
class Truth:
    t_ns: np.ndarray  # flight clock
    pos: np.ndarray  # mission frame (ENU), mission origin
    vel: np.ndarray


@pytest.fixture(scope="module")
def truth(flown: Flown) -> Truth:
    offset = _flight_epoch(flown.log) - _vehicle_epoch(flown.vehicle_log)
    rows = _records(flown.vehicle_log, "/sim/truth")
    assert {d["frame"] for _, d in rows} == {"ned"}
    origin = np.array(flown.summary.origin_ned_m)
    pos = np.array([d["pos_m"] for _, d in rows]) - origin
    vel = np.array([d["vel_mps"] for _, d in rows])
    return Truth(np.array([t for t, _ in rows]) + offset, _enu(pos), _enu(vel))


def _plan(flown: Flown) -> Trajectory:
    traj = flown.series.trajectory
    assert traj is not None
    # the plan in the log is the plan of the mission
    t = np.linspace(0, 12, 97)
    np.testing.assert_allclose(traj.position(t), figures._plan(flown.mission).position(t), atol=1e-9)
    return traj


def _lines(fig: Figure, ylabel: str) -> dict[str, Any]:
    (ax,) = [a for a in fig.axes if a.get_ylabel() == ylabel]
    return {ln.get_label(): ln for ln in ax.lines if not ln.get_label().startswith("_")}


def _xy(line: Any) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(line.get_xdata(), dtype=float), np.asarray(line.get_ydata(), dtype=float)


def test_truth_is_placed_on_the_flights_clock(flown: Flown, truth: Truth) -> None:
    s = flown.series
    assert s.vehicle_path == flown.vehicle_log
    assert s.truth is not None
    assert s.truth_offset_ns is not None
    # the same offset, to the microsecond the grants carry
    assert abs(s.truth_offset_ns - (truth.t_ns[0] - _records(flown.vehicle_log, "/sim/truth")[0][0])) <= 1000
    assert s.truth.t_ns.size == truth.t_ns.size
    np.testing.assert_allclose(s.truth.t_ns - truth.t_ns, 0, atol=1000)
    flying = truth.t_ns >= s.start_ns  # once gcs streams, the origin is where the summary says
    np.testing.assert_allclose(s.truth.pos[flying], truth.pos[flying], atol=1e-9)
    np.testing.assert_allclose(s.truth.vel, truth.vel, atol=1e-12)


def test_the_plan_starts_where_gcs_judged_the_flight(flown: Flown) -> None:
    """gcs's /tracking_error in the trajectory phase is the reported position less the plan at the
    report's vehicle time less the start: recomputed from the reports with the series' start."""
    s, traj = flown.series, _plan(flown)
    assert s.plan_start_ns is not None
    epoch = _flight_epoch(flown.log)
    boot_ms, error = None, None
    worst, judged = 0.0, 0
    for r in iter_records(flown.log):
        if r.topic == "/mavlink/in" and (d := r.decoded())["name"] == "LOCAL_POSITION_NED":
            boot_ms = d["fields"]["time_boot_ms"]
        elif r.topic == "/tracking_error":
            error = r.decoded()
        elif r.topic == "/telemetry":
            if error is not None and error["phase"] == "trajectory" and boot_ms is not None:
                t = traj.start_time + (epoch + boot_ms * MS - s.plan_start_ns) / 1e9
                pos = np.array(r.decoded()["pos_ned_m"]) - error["pos_error_m"]
                worst = max(worst, float(np.abs(_enu(pos[None])[0] - traj.position(t)).max()))
                judged += 1
            error = None
    assert judged > 500
    assert worst < 1e-5  # the microsecond of the grants, at 2.5 m/s
    assert 0 <= s.lead_ns <= 50 * MS  # gcs samples the plan ahead by about a round trip


def _tracked_truth(flown: Flown, truth: Truth) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s, traj = flown.series, _plan(flown)
    assert s.plan_start_ns is not None
    keep = (truth.t_ns >= s.plan_start_ns) & (truth.t_ns <= s.plan_start_ns + round(traj.duration * 1e9))
    t = traj.start_time + (truth.t_ns[keep] - s.plan_start_ns) / 1e9
    return t, truth.pos[keep], truth.vel[keep]


def test_figure_9_tracking_error_is_the_plan_less_the_truth(flown: Flown, truth: Truth) -> None:
    fig = figures.fig9(flown.mission, flown.series)
    (line,) = [ln for ln in fig.axes[2].lines if ln.get_label().startswith("|reference − truth|")]
    x, y = _xy(line)
    t, pos, _ = _tracked_truth(flown, truth)
    traj = _plan(flown)
    assert t.size > 500  # 12 s of truth at 50 Hz
    np.testing.assert_allclose(x, t, atol=2e-6)
    err = np.linalg.norm(traj.position(t) - pos, axis=1)
    np.testing.assert_allclose(y, err, atol=1e-5)
    rms = float(np.sqrt(np.mean(err**2)))
    assert f"RMS {rms * 100:.1f} cm, max {err.max() * 100:.1f} cm" in line.get_label()
    # the bundled vehicle tracks the square to about 1 cm RMS; a loose regression bound
    assert rms < 0.05
    assert err.max() < 0.10
    # and the truth's error is of the size gcs judged from the estimate
    judged = flown.summary.phases["trajectory"]["rms_error_m"]
    assert 0.5 * judged < rms < 2 * judged


def test_figure_10_is_the_plan_and_the_truth_against_time(flown: Flown, truth: Truth) -> None:
    fig = figures.fig10(flown.mission, flown.series)
    traj = _plan(flown)
    t, pos, vel = _tracked_truth(flown, truth)
    for k, (p_label, v_label) in enumerate(zip(
        ("position x (east) [m]", "position y (north) [m]", "position z (up) [m]"),
        ("velocity vx [m/s]", "velocity vy [m/s]", "velocity vz [m/s]"), strict=True,
    )):  # fmt: skip
        for label, derivative, flown_as in ((p_label, 0, pos), (v_label, 1, vel)):
            lines = _lines(fig, label)
            x, y = _xy(lines["reference"])
            np.testing.assert_allclose(y, traj.position(x, derivative)[:, k], atol=1e-12)
            assert x[0] == traj.start_time
            assert x[-1] == traj.end_time
            x, y = _xy(lines["flown (ground truth)"])
            np.testing.assert_allclose(x, t, atol=2e-6)
            np.testing.assert_allclose(y, flown_as[:, k], atol=1e-9)
            assert "estimate (the vehicle's)" in lines


def _setpoints(log: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows = _records(log, "/setpoint")
    return (np.array([t for t, _ in rows]), np.array([d["t_traj_s"] for _, d in rows]),
            _enu(np.array([d["pos_ned_m"] for _, d in rows])))  # fmt: skip


def test_log_plot_of_the_flight(flown: Flown, truth: Truth) -> None:
    fig = plot_log(flown.log)  # the vehicle's log beside it: its truth too
    traj = _plan(flown)
    t_sp, t_traj, sp_pos = _setpoints(flown.log)
    first, last = t_sp[0], t_sp[-1]
    # one time axis for every panel, from the first setpoint to the last
    time_axes = [a for a in fig.axes if a.name != "3d"]
    (limits,) = {a.get_xlim() for a in time_axes}
    assert limits == (0.0, pytest.approx((last - first) / 1e9))
    lines = _lines(fig, "x (east) [m]")
    assert set(lines) == {"reference", "estimate", "truth"}
    for a, b in combinations(lines.values(), 2):
        assert a.get_color() != b.get_color()
        assert a.get_linestyle() != b.get_linestyle()
    # the reference is the setpoints, applied a constant lead after they were sent; in the trajectory phase
    # they are the plan at their trajectory time, which runs with the flight's clock from the plan's start
    x, y = _xy(lines["reference"])
    np.testing.assert_allclose(y, sp_pos[:, 0])
    phase = (t_traj > 0) & (t_traj < traj.duration)
    phase &= np.linalg.norm(traj.position(np.clip(t_traj, 0, traj.duration)) - sp_pos, axis=1) < 1e-9
    assert phase.sum() > 1000  # 12 s at 100 Hz
    np.testing.assert_allclose(y[phase], traj.position(t_traj[phase])[:, 0], atol=1e-9)
    lead = x - (t_sp - first) / 1e9
    assert np.ptp(lead) < 1e-9
    assert 0 <= lead[0] <= 0.05
    starts = x[phase] - t_traj[phase]  # when the plan's time 0 applies, s from the first setpoint
    assert flown.series.plan_start_ns is not None
    np.testing.assert_allclose(starts, (flown.series.plan_start_ns - first) / 1e9, atol=2e-3)
    # the truth, on the flight's clock, from the first setpoint to the last
    x, y = _xy(lines["truth"])
    inside = (truth.t_ns >= first) & (truth.t_ns <= last)
    np.testing.assert_allclose(x, (truth.t_ns[inside] - first) / 1e9, atol=2e-6)
    np.testing.assert_allclose(y, truth.pos[inside, 0], atol=1e-9)
    # the setpoint rate over its moving window is the rate flown, steadily
    (rate_line,) = _lines(fig, "setpoint\nrate [Hz]").values()
    x, rate = _xy(rate_line)
    steady = (x > 2.0) & (x < x.max() - 1.0)
    assert steady.sum() > 1000
    np.testing.assert_allclose(rate[steady], flown.summary.rate_hz, rtol=0.02)
    assert fig._suptitle is not None
    title = fig._suptitle.get_text().splitlines()
    assert title[0] == "paper-fig9-tracking · vehicle default · attitude mode · completed"
    assert title[1].startswith("flight.mcap + flight-vehicle.mcap · tracking RMS ")


def test_the_truth_comes_from_vehicle_or_a_merged_log(flown: Flown, tmp_path: Path) -> None:
    beside = _xy(_lines(plot_log(flown.log), "z (up) [m]")["truth"])
    alone = tmp_path / "alone.mcap"  # no vehicle log beside it
    shutil.copy(flown.log, alone)
    assert set(_lines(plot_log(alone), "z (up) [m]")) == {"reference", "estimate"}
    given = _xy(_lines(plot_log(alone, flown.vehicle_log), "z (up) [m]")["truth"])
    merged = []  # gcs log merge's, with the vehicle's times moved onto the flight's, and as recorded
    for align in (True, False):
        out = tmp_path / f"merged-{align}.mcap"
        merge_logs(flown.log, flown.vehicle_log, out, align=align)
        series = load_flight(out)
        assert series.vehicle_path == out
        assert series.truth_offset_ns is not None
        if not align:
            assert series.truth_offset_ns == flown.series.truth_offset_ns
        merged.append(_xy(_lines(plot_log(out), "z (up) [m]")["truth"]))
    for x, y in (given, *merged):
        np.testing.assert_allclose(x, beside[0], atol=1e-9)
        np.testing.assert_allclose(y, beside[1], atol=1e-12)


def test_figures_9_and_10_share_one_flight(flown: Flown, monkeypatch: pytest.MonkeyPatch) -> None:
    flights: list[Path] = []

    def fly(mission: Mission, folder: Path, *, status: Any = None) -> FlightSummary:
        log = folder / "flight.mcap"
        shutil.copy(flown.log, log)
        shutil.copy(flown.vehicle_log, vehicle_log_path(log))
        flights.append(folder)
        return FlightSummary(result="completed", log=str(log))

    monkeypatch.setattr(figures, "fly_for_figures", fly)
    monkeypatch.setattr(figures, "_FLOWN", {})
    found = figures.find_missions(FIG9.parent)
    assert found["fig9"] == found["fig10"] == FIG9
    nine, ten = figures.render("fig9", FIG9), figures.render("fig10", FIG9)
    assert len(flights) == 1
    assert not flights[0].exists()  # the temporary folder is gone: the series was read before
    # what they show is that flight
    direct = figures.fig9(flown.mission, flown.series)
    for a, b in zip(nine.axes[2].lines, direct.axes[2].lines, strict=True):
        np.testing.assert_array_equal(a.get_ydata(), b.get_ydata())
    vz = _lines(ten, "velocity vz [m/s]")
    assert set(vz) == {"reference", "estimate (the vehicle's)", "flown (ground truth)"}
    vz_direct = _lines(figures.fig10(flown.mission, flown.series), "velocity vz [m/s]")
    label = "flown (ground truth)"
    np.testing.assert_array_equal(vz[label].get_ydata(), vz_direct[label].get_ydata())
