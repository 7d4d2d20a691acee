"""``gcs log plot``: a flight log's reference, estimate and ground truth on one time axis.

Read with :func:`gcs.recorder.series.load_flight`: the reference is what gcs commanded (``/setpoint``), at
the time it applies on the vehicle (sent, plus the lead gcs samples the plan ahead by); the estimate is the
telemetry gcs received (the vehicle's own estimate); the truth is the simulator's (``/sim/truth``), from
the vehicle's log (``vehicle``, else the file itself when it has it, a merged log, else the sibling
``<stem>-vehicle.mcap``) placed on the flight's clock. Every time panel shares one axis starting at the
first setpoint: position and velocity per axis, speed, tracking error (|reference − estimate| and
|reference − truth|), thrust (commanded, and the autopilot's ATTITUDE_TARGET) and the setpoint rate over a
moving window. A plan log (no setpoints) shows its plan on the plan's own time. A log with neither a plan
nor setpoints (a vehicle's log alone, an empty one) is refused.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from gcs.planning.analysis import dense_times
from gcs.recorder.reader import LogError
from gcs.recorder.series import FlightSeries, Samples, load_flight, moving_rate

# One colour and one line style each, pairwise distinct: told apart in colour, in grey and where they overlap
STYLE: dict[str, dict[str, Any]] = {
    "reference": {"color": "black", "linestyle": "-", "linewidth": 1.6},
    "estimate": {"color": "tab:orange", "linestyle": "--", "linewidth": 1.2},
    "truth": {"color": "tab:blue", "linestyle": "-.", "linewidth": 1.2},
}
RATE_STYLE: dict[str, Any] = {"color": "tab:purple", "linestyle": "-", "linewidth": 1.0}
RATE_WINDOW_S = 1.0  # the setpoint rate: setpoints in the last second, per second


def plot_log(path: str | Path, vehicle: str | Path | None = None) -> Figure:
    """The figure of a flight or plan log (see the module); :class:`LogError` for nothing to plot."""
    flight = load_flight(path, vehicle)
    if flight.trajectory is None and flight.setpoints is None:
        name = Path(path).name
        if flight.truth is not None:
            raise LogError(f"{path}: nothing to plot: a vehicle's log (ground truth, no plan or "
                           f"setpoints); plot its flight's log with it: gcs log plot FLIGHT.mcap "
                           f"--vehicle {name}")  # fmt: skip
        raise LogError(f"{path}: nothing to plot: no planned trajectory (/plan/trajectory) and no setpoints "
                       "(/setpoint)")  # fmt: skip
    return plot_flight(flight)


def _rms_cm(err: np.ndarray) -> str:
    return f"{np.sqrt(np.mean(err**2)) * 100:.1f} cm" if err.size else "—"


def _error(ref_t: np.ndarray, ref_pos: np.ndarray, s: Samples) -> tuple[np.ndarray, np.ndarray]:
    """|reference − samples| at the samples' times within the reference's span (reference interpolated)."""
    keep = (s.t_ns >= ref_t[0]) & (s.t_ns <= ref_t[-1])
    t = s.t_ns[keep]
    ref = np.column_stack([np.interp(t, ref_t, ref_pos[:, k]) for k in range(3)])
    return t, np.linalg.norm(s.pos[keep] - ref, axis=1)


def _clip_to_judged(ax: Axes, flight: FlightSeries, t0: int) -> None:
    """The error panel's scale: the errors while gcs judged the flight (its phases), not a landing's."""
    if not flight.tracking_t_ns.size or not ax.lines:
        return
    until = (int(flight.tracking_t_ns.max()) - t0) / 1e9
    judged = [np.asarray(line.get_ydata())[np.asarray(line.get_xdata()) <= until] for line in ax.lines]
    peak = max((float(y.max()) for y in judged if y.size), default=0.0)
    beyond = max(float(np.max(line.get_ydata())) for line in ax.lines)
    if peak > 0 and beyond > 1.25 * peak:
        ax.set_ylim(0, 1.25 * peak)
        ax.text(0.01, 0.96, f"after gcs stopped judging (landing): up to {beyond:.2f} m, off scale",
                ha="left", va="top", transform=ax.transAxes, fontsize=7, color="0.35")  # fmt: skip


def _title(flight: FlightSeries, rms: str | None) -> str:
    if flight.setpoints is None:
        traj = flight.trajectory
        assert traj is not None
        return f"{flight.mission} · plan only ({traj.method}, {traj.duration:.2f} s)\n{flight.path.name}"
    head = (f"{flight.mission} · vehicle {flight.vehicle or '?'} · {flight.mode} mode · "
            f"{flight.result}")  # fmt: skip
    files = flight.path.name
    if flight.truth is not None and flight.vehicle_path is not None and flight.vehicle_path != flight.path:
        files += f" + {flight.vehicle_path.name}"
    if rms is not None:
        files += f" · tracking RMS {rms} (truth, trajectory phase)"
    lines = [head, files, *flight.notes]
    return "\n".join(lines)


def plot_flight(flight: FlightSeries) -> Figure:
    """The figure of what :func:`load_flight` read (a plan or setpoints at least)."""
    fig = Figure(figsize=(17, 11), layout="constrained")
    grid = fig.add_gridspec(5, 3, width_ratios=[1.25, 1, 1])
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    first = fig.add_subplot(grid[0, 1])
    pos_axes = [first, *(fig.add_subplot(grid[k, 1], sharex=first) for k in (1, 2))]
    vel_axes = [fig.add_subplot(grid[k, 2], sharex=first) for k in range(3)]
    err_ax = fig.add_subplot(grid[3, 1], sharex=first)
    rate_ax = fig.add_subplot(grid[4, 1], sharex=first)
    speed_ax = fig.add_subplot(grid[3, 2], sharex=first)
    thrust_ax = fig.add_subplot(grid[4, 2], sharex=first)
    traj = flight.trajectory
    rms: str | None = None
    series: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # name -> (t s, pos, vel)
    if flight.setpoints is None:  # a plan: its own time
        assert traj is not None
        t = dense_times(traj, 32)
        series["reference"] = (t, traj.position(t), traj.position(t, 1))
        x_range = (traj.start_time, traj.end_time)
        for ax in (err_ax, rate_ax, thrust_ax):
            ax.text(0.5, 0.5, "no setpoints: a plan, not a flight", ha="center", va="center",
                    transform=ax.transAxes, color="0.4")  # fmt: skip
    else:
        sp = flight.setpoints
        t0, t_end = sp.t_ns[0], sp.t_ns[-1]

        def secs(t_ns: np.ndarray) -> np.ndarray:
            return (t_ns - t0) / 1e9

        ref_t = flight.reference_t_ns()
        series["reference"] = (secs(ref_t), sp.pos, sp.vel)
        for name, s in (("estimate", flight.estimate), ("truth", flight.truth)):
            if s is not None:
                w = s.between(int(t0), int(t_end))
                series[name] = (secs(w.t_ns), w.pos, w.vel)
                te, err = _error(ref_t, sp.pos, w)
                err_ax.plot(secs(te), err, label=f"|reference − {name}|", **STYLE[name])
                if name == "truth":
                    tt = flight.trajectory_time(te)
                    if tt is not None and traj is not None:
                        rms = _rms_cm(err[(tt >= traj.start_time) & (tt <= traj.end_time)])
        thrust_label = "commanded" if "position" not in sp.modes else "feed-forward (position mode: not sent)"
        thrust_ax.plot(secs(ref_t), sp.thrust, label=f"reference: {thrust_label}", **STYLE["reference"])
        if flight.reported_thrust.size:
            keep = (flight.reported_thrust_t_ns >= t0) & (flight.reported_thrust_t_ns <= t_end)
            thrust_ax.plot(secs(flight.reported_thrust_t_ns[keep]), flight.reported_thrust[keep],
                           label="autopilot (ATTITUDE_TARGET)", **STYLE["estimate"])  # fmt: skip
        _clip_to_judged(err_ax, flight, t0)
        if flight.plan_start_ns is not None and traj is not None:  # the trajectory phase, shaded
            span = secs(np.array([flight.plan_start_ns, flight.plan_start_ns + round(traj.duration * 1e9)]))
            for ax in (*pos_axes, *vel_axes, err_ax, rate_ax, speed_ax, thrust_ax):
                ax.axvspan(span[0], span[1], color="0.93", zorder=0, lw=0)
        rt, rate = moving_rate(sp.t_ns, RATE_WINDOW_S)
        rate_ax.plot(secs(rt), rate, label=f"setpoints in {RATE_WINDOW_S:g} s / {RATE_WINDOW_S:g} s",
                     **RATE_STYLE)  # fmt: skip
        if rate.size:
            rate_ax.set_ylim(0, max(float(rate.max()) * 1.15, 1.0))
        x_range = (0.0, float(secs(np.array([t_end]))[0]))
    for name, (t, p, v) in series.items():
        style = STYLE[name]
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], label=name, **style)
        for k in range(3):
            pos_axes[k].plot(t, p[:, k], label=name, **style)
            vel_axes[k].plot(t, v[:, k], label=name, **style)
        speed_ax.plot(t, np.linalg.norm(v, axis=1), label=name, **style)
    if traj is not None:
        wp = traj.position(traj.waypoint_times)
        ax3.scatter(wp[:, 0], wp[:, 1], wp[:, 2], color="k", s=16, depthshade=False, label="waypoints")
    axes_x = "xyz" if flight.frame != "enu" else ("x (east)", "y (north)", "z (up)")
    for k, name in enumerate(axes_x):
        pos_axes[k].set_ylabel(f"{name} [m]")
        vel_axes[k].set_ylabel(f"v{'xyz'[k]} [m/s]")
    err_ax.set_ylabel("tracking\nerror [m]")
    rate_ax.set_ylabel("setpoint\nrate [Hz]")
    speed_ax.set_ylabel("speed [m/s]")
    thrust_ax.set_ylabel("thrust\n[0..1]")
    time_axes: list[Axes] = [*pos_axes, *vel_axes, err_ax, rate_ax, speed_ax, thrust_ax]
    for ax in time_axes:
        ax.grid(alpha=0.3)
    first.set_xlim(*x_range)  # shared: every time panel
    xlabel = "t [s] from the first setpoint" if flight.setpoints is not None else "t [s] (plan time)"
    for ax in (rate_ax, thrust_ax):
        ax.set_xlabel(xlabel)
    for ax in (first, err_ax, rate_ax, thrust_ax):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper right")
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend(fontsize=8, loc="upper left")
    fig.suptitle(_title(flight, rms), fontsize=10)
    return fig
