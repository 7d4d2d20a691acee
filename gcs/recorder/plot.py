"""``gcs log plot``: planned vs flown path, per-axis positions, tracking error and setpoint rate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from gcs.planning.analysis import dense_times
from gcs.planning.trajectory import Trajectory
from gcs.recorder.reader import LogError, iter_records


def plot_log(path: str | Path) -> Figure:
    """Whatever the file has: the planned trajectory, poses (flown), tracking error, setpoint timing."""
    traj: Trajectory | None = None
    poses: dict[str, list[tuple[float, float, float, float]]] = {}
    errors: list[tuple[float, float]] = []
    setpoints: list[float] = []
    commanded: list[tuple[float, float, float, float]] = []
    frames: dict[str, str] = {}
    t0: int | None = None
    for rec in iter_records(path):
        t0 = rec.log_time_ns if t0 is None else min(t0, rec.log_time_ns)
        if rec.schema == "gcs.Trajectory" and traj is None:
            traj = Trajectory.from_dict(rec.decoded())
        elif rec.schema == "foxglove.PoseInFrame":
            msg = rec.decoded()
            p = msg["pose"]["position"]
            poses.setdefault(rec.topic, []).append((rec.log_time_ns, p["x"], p["y"], p["z"]))
            frames[rec.topic] = msg["frame_id"]
        elif rec.schema == "gcs.Setpoint":
            sp = rec.decoded()["pos_ned_m"]
            commanded.append((rec.log_time_ns, *sp))
        elif rec.schema == "gcs.TrackingError":
            errors.append((rec.log_time_ns, rec.decoded()["norm_m"]))
        if rec.schema == "gcs.Setpoint":
            setpoints.append(rec.log_time_ns)
    if traj is None and not poses:
        raise LogError(f"{path}: nothing to plot (no gcs.Trajectory and no foxglove.PoseInFrame messages)")
    start = t0 or 0
    fig = Figure(figsize=(13, 9), layout="constrained")
    grid = fig.add_gridspec(5, 2, width_ratios=[1.15, 1])
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    axes_t = [fig.add_subplot(grid[k, 1]) for k in range(5)]
    if traj is not None:
        t = dense_times(traj, 32)
        p = traj.position(t)
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color="tab:blue", lw=1.4, label="planned")
        wp = traj.position(traj.waypoint_times)
        ax3.scatter(wp[:, 0], wp[:, 1], wp[:, 2], color="k", s=16, label="waypoints")
        if not commanded:  # a plan only: its own time axis; a flight shows what was commanded, when
            for k, name in enumerate("xyz"):
                axes_t[k].plot(t, p[:, k], color="tab:blue", lw=1.2, label=f"planned {name}")
    mission_frame = traj.frame if traj is not None else "enu"

    def to_mission(arr: np.ndarray, frame_id: str) -> np.ndarray:
        """NED poses (``map_ned``) shown in an ENU mission's frame: x = east, y = north, z = up."""
        if frame_id == "map_ned" and mission_frame == "enu":
            arr = arr.copy()
            arr[:, 1], arr[:, 2], arr[:, 3] = arr[:, 2].copy(), arr[:, 1].copy(), -arr[:, 3]
        return arr

    if commanded:
        arr = to_mission(np.array(commanded, dtype=float), "map_ned")
        tt = (arr[:, 0] - start) / 1e9
        for k in range(3):
            axes_t[k].plot(tt, arr[:, k + 1], color="tab:green", lw=1.0, label="commanded")
    for topic, rows in poses.items():
        arr = to_mission(np.array(rows, dtype=float), frames.get(topic, ""))
        tt = (arr[:, 0] - start) / 1e9
        ax3.plot(arr[:, 1], arr[:, 2], arr[:, 3], lw=1.0, label=topic)
        for k in range(3):
            axes_t[k].plot(tt, arr[:, k + 1], lw=1.0, ls="--", label=topic)
    for k, name in enumerate("xyz"):
        axes_t[k].set_ylabel(f"{name} [m]")
        axes_t[k].grid(alpha=0.3)
        axes_t[k].legend(fontsize=7, loc="upper right")
    if errors:
        e = np.array(errors, dtype=float)
        axes_t[3].plot((e[:, 0] - start) / 1e9, e[:, 1], color="tab:red", lw=1.0)
    axes_t[3].set_ylabel("tracking\nerror [m]")
    axes_t[3].grid(alpha=0.3)
    if len(setpoints) > 2:
        s = np.sort(np.array(setpoints, dtype=float))
        rate = 1e9 / np.diff(s)
        axes_t[4].plot((s[1:] - start) / 1e9, rate, color="tab:purple", lw=0.6)
    axes_t[4].set_ylabel("setpoint\nrate [Hz]")
    axes_t[4].set_xlabel("t [s] (from the first message)")
    axes_t[4].grid(alpha=0.3)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend(fontsize=8, loc="upper left")
    ax3.set_title(Path(path).name)
    return fig
