"""Plots of trajectories, drawn with matplotlib's object API (no pyplot global state)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from gcs.planning.analysis import dense_times
from gcs.planning.trajectory import Trajectory

_DERIVATIVE_LABELS = (
    ("position", "m"),
    ("velocity", "m/s"),
    ("acceleration", "m/s²"),
    ("jerk", "m/s³"),
    ("snap", "m/s⁴"),
)
_AXIS_COLOURS = {"x": "tab:red", "y": "tab:green", "z": "tab:blue"}


def plot_trajectory(traj: Trajectory, title: str = "") -> Figure:
    """3-D path with waypoints, and position, velocity, acceleration, jerk and snap against time."""
    fig = Figure(figsize=(13, 9), layout="constrained")
    grid = fig.add_gridspec(5, 2, width_ratios=[1.15, 1])
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    t = dense_times(traj, 48)
    p = traj.position(t)
    wp = traj.position(traj.waypoint_times)
    ax3.plot(p[:, 0], p[:, 1], p[:, 2], color="tab:blue", lw=1.6, label=traj.method)
    ax3.scatter(wp[:, 0], wp[:, 1], wp[:, 2], color="k", s=22, depthshade=False, label="waypoints")
    for i, w in enumerate(wp):
        ax3.text(w[0], w[1], w[2], f" {i}", fontsize=8)
    span = np.ptp(np.vstack([p, wp]), axis=0)
    ax3.set_box_aspect(tuple(np.maximum(span, 0.2 * span.max() + 1e-9)))
    frame = traj.frame.upper()
    ax3.set_xlabel(f"x [m] ({frame})")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend(loc="upper left", fontsize=8)
    ax3.set_title(title or f"{traj.metadata.get('mission', '')} — {traj.method}")
    for k, (name, unit) in enumerate(_DERIVATIVE_LABELS):
        ax = fig.add_subplot(grid[k, 1])
        values = traj.position(t, k)
        for d, axis in enumerate("xyz"):
            ax.plot(t, values[:, d], color=_AXIS_COLOURS[axis], lw=1.2, label=axis)
        for tw in traj.waypoint_times:
            ax.axvline(tw, color="0.85", lw=0.8, zorder=0)
        ax.set_ylabel(f"{name}\n[{unit}]", fontsize=9)
        ax.grid(alpha=0.3)
        if k == 0:
            ax.legend(loc="upper right", fontsize=8, ncols=3)
        if k == len(_DERIVATIVE_LABELS) - 1:
            ax.set_xlabel("t [s]")
    return fig


def save_figure(fig: Figure, path: str | Path, *, fmt: str = "png", dpi: int = 110) -> None:
    """Render ``fig`` to ``path`` in format ``fmt`` without going through pyplot."""
    fig.savefig(str(path), format=fmt, dpi=dpi)
