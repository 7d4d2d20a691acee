"""Plots of trajectories, drawn with matplotlib's object API (no pyplot global state)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.axes3d import Axes3D

from gcs.mission import Corridor, Mission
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


def plot_trajectory(traj: Trajectory, title: str = "", mission: Mission | None = None) -> Figure:
    """3-D path with waypoints, and position, velocity, acceleration, jerk and snap against time.

    With the ``mission``, the straight path between waypoints and the corridors are drawn too (tubes as
    translucent cylinders, boxes as wire frames).
    """
    fig = Figure(figsize=(13, 9), layout="constrained")
    grid = fig.add_gridspec(5, 2, width_ratios=[1.15, 1])
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    t = dense_times(traj, 48)
    p = traj.position(t)
    wp = traj.position(traj.waypoint_times)
    ax3.plot(p[:, 0], p[:, 1], p[:, 2], color="tab:blue", lw=1.6, label=traj.method)
    ax3.scatter(wp[:, 0], wp[:, 1], wp[:, 2], color="k", s=22, depthshade=False, label="waypoints")
    if mission is not None:
        ax3.plot(wp[:, 0], wp[:, 1], wp[:, 2], "k--", lw=0.8, label="straight path")
        for i in range(wp.shape[0] - 1):
            corridor = mission.segment_corridor(i)
            if corridor is not None:
                _draw_corridor(ax3, wp[i], wp[i + 1], corridor)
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


def _draw_corridor(ax: Axes3D, a: np.ndarray, b: np.ndarray, corridor: Corridor) -> None:
    """A tube as a translucent cylinder around a→b; a box as its wire frame (unbounded axes span a→b)."""
    if corridor.width_m is not None:
        d = b - a
        length = float(np.linalg.norm(d))
        if length == 0:
            return
        d = d / length
        helper = np.eye(3)[int(np.argmin(np.abs(d)))]
        u = np.cross(d, helper)
        u /= np.linalg.norm(u)
        v = np.cross(d, u)
        theta = np.linspace(0, 2 * np.pi, 24)
        along = np.array([0.0, length])
        ring = corridor.width_m * (np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v)
        pts = a[None, None, :] + along[:, None, None] * d + ring[None, :, :]
        ax.plot_surface(pts[..., 0], pts[..., 1], pts[..., 2], color="tab:green", alpha=0.12, linewidth=0)
        return
    assert corridor.box is not None
    lo = [bx[0] if bx is not None else min(a[k], b[k]) for k, bx in enumerate(corridor.box)]
    hi = [bx[1] if bx is not None else max(a[k], b[k]) for k, bx in enumerate(corridor.box)]
    for i, j in ((0, 1), (0, 2), (1, 2)):
        k = 3 - i - j
        for ci in (lo[i], hi[i]):
            for cj in (lo[j], hi[j]):
                seg = np.zeros((2, 3))
                seg[:, i], seg[:, j], seg[:, k] = ci, cj, (lo[k], hi[k])
                ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="tab:green", lw=0.6, alpha=0.7)
