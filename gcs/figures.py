"""The paper's figures 2–6, rendered from the missions in ``missions/paper/``.

Each renderer takes the figure's mission and returns a matplotlib Figure; :func:`render_all` finds the
missions by their file name prefix (``fig2_*.yaml`` ...). ``swing`` is the figure of merit of figure 2:
the largest deviation from the straight-line (linear-in-time) interpolation.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from gcs.errors import PlanningError
from gcs.mission import Mission, load_mission
from gcs.planning import (
    SegmentSpec,
    Trajectory,
    mission_waypoints,
    plan_axes,
    plan_waypoints,
    segment_specs,
)
from gcs.planning.analysis import dense_times
from gcs.planning.polynomial import FloatArray, PiecewisePolynomial
from gcs.planning.runge import global_through_virtual, swing_from_line, virtual_times

_STYLE = {
    "linear": ("k", "-"),
    "lspb": ("tab:purple", "-"),
    "cubic": ("tab:blue", "-"),
    "quintic": ("tab:orange", "-"),
    "septic": ("tab:red", "-"),
    "min_accel": ("tab:blue", "-"),
    "min_jerk": ("tab:orange", "-"),
    "min_snap": ("tab:red", "-"),
    "global_poly": ("tab:gray", "--"),
}
_LABEL = {
    "linear": "linear",
    "lspb": "linear + parabolic blends",
    "cubic": "cubic (3rd)",
    "quintic": "quintic (5th)",
    "septic": "septic (7th)",
    "min_accel": "cubic spline, min accel (3rd)",
    "min_jerk": "quintic spline, min jerk (5th)",
    "min_snap": "septic spline, min snap (7th)",
    "global_poly": "one global polynomial",
}


def axis_1d(mission: Mission, method: str, column: int = 0) -> PiecewisePolynomial:
    """Plan one position column of ``mission`` with ``method``."""
    wp = mission_waypoints(mission)
    (pp,) = plan_axes(method, wp.times, wp.pos[:, column : column + 1], wp.stops)
    return pp


def swing(pp: PiecewisePolynomial, samples_per_segment: int = 400) -> float:
    """Largest |p(t) - linear interpolation(t)| over the span (same units as p)."""
    s = np.linspace(0.0, 1.0, samples_per_segment)
    br = pp.breaks
    t = np.unique((br[:-1, None] + np.diff(br)[:, None] * s[None, :]).reshape(-1))
    knots = pp(br)
    return float(np.max(np.abs(pp(t) - np.interp(t, br, knots))))


def _time_axis(pp: PiecewisePolynomial, n: int = 1500) -> FloatArray:
    return np.linspace(pp.breaks[0], pp.breaks[-1], n)


def fig2(mission: Mission) -> Figure:
    fig = Figure(figsize=(11, 8), layout="constrained")
    panels = (
        ("at rest at every waypoint", ("linear", "cubic", "quintic", "septic")),
        ("continuous optimal splines", ("linear", "min_accel", "min_jerk", "min_snap", "global_poly")),
    )
    wp = mission_waypoints(mission)
    for row, (title, methods) in enumerate(panels):
        ax = fig.add_subplot(2, 1, row + 1)
        for m in methods:
            pp = axis_1d(mission, m)
            t = _time_axis(pp)
            colour, ls = _STYLE[m]
            label = _LABEL[m] if m == "linear" else f"{_LABEL[m]} — swing {swing(pp):.2f} m"
            ax.plot(t, pp(t), color=colour, ls=ls, lw=1.5, label=label)
        ax.plot(wp.times, wp.pos[:, 0], "ko", ms=5)
        ax.set_title(f"Figure 2 — interpolation with polynomials of growing order ({title})")
        ax.set_ylabel("x [m]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    ax.set_xlabel("t [s]")
    return fig


def fig3(mission: Mission) -> Figure:
    fig = Figure(figsize=(11, 9), layout="constrained")
    axes = [fig.add_subplot(3, 1, k + 1) for k in range(3)]
    accel_limit = mission.planner.limits.acceleration_mps2
    wp = mission_waypoints(mission)
    for m in ("linear", "lspb", "cubic", "quintic", "septic"):
        (pp,) = plan_axes(m, wp.times, wp.pos[:, :1], wp.stops, accel_limit)
        t = _time_axis(pp)
        colour, ls = _STYLE[m]
        for k, ax in enumerate(axes):
            ax.plot(t, pp(t, k), color=colour, ls=ls, lw=1.5, label=_LABEL[m])
    for ax, name in zip(axes, ("position [m]", "velocity [m/s]", "acceleration [m/s²]"), strict=True):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[0].set_title("Figure 3 — interpolation methods for a single segment")
    axes[0].legend(fontsize=8, loc="upper left")
    axes[-1].set_xlabel("t [s]")
    return fig


def _profiles(traj: Trajectory, title: str, orders: int) -> Figure:
    names = ("position [m]", "velocity [m/s]", "acceleration [m/s²]", "jerk [m/s³]", "snap [m/s⁴]")
    fig = Figure(figsize=(11, 2.2 * orders + 1), layout="constrained")
    t = dense_times(traj, 200)
    for k in range(orders):
        ax = fig.add_subplot(orders, 1, k + 1)
        values = traj.position(t, k)
        ax.plot(t, values[:, 0], color="tab:red", lw=1.4, label="x")
        ax.plot(t, values[:, 1], color="tab:green", lw=1.4, label="y")
        if k == 0:
            wt = traj.waypoint_times
            wpos = traj.position(wt)
            ax.plot(wt, wpos[:, 0], "o", color="tab:red", ms=4)
            ax.plot(wt, wpos[:, 1], "o", color="tab:green", ms=4)
            ax.set_title(title)
            ax.legend(fontsize=8)
        for tw in traj.waypoint_times:
            ax.axvline(tw, color="0.85", lw=0.8, zorder=0)
        ax.set_ylabel(names[k])
        ax.grid(alpha=0.3)
    ax.set_xlabel("t [s]")
    return fig


def _plan(mission: Mission) -> Trajectory:
    return plan_waypoints(
        mission_waypoints(mission), method=mission.planner.method, yaw_method=mission.planner.yaw_method
    )


def fig4(mission: Mission) -> Figure:
    traj = _plan(mission)
    fig = Figure(figsize=(12, 6), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=[1.2, 1])
    ax = fig.add_subplot(grid[:, 0])
    t = dense_times(traj, 200)
    p = traj.position(t)
    w = traj.position(traj.waypoint_times)
    ax.plot(p[:, 0], p[:, 1], color="tab:red", lw=1.6, label=f"{traj.method} path")
    ax.plot(w[:, 0], w[:, 1], "k--o", lw=0.8, ms=5, label="waypoints")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Figure 4 — 2-D trajectory as two 1-D problems")
    for row, (col, name) in enumerate(((0, "x"), (1, "y"))):
        axr: Axes = fig.add_subplot(grid[row, 1])
        axr.plot(t, p[:, col], color="tab:red", lw=1.4)
        axr.plot(traj.waypoint_times, w[:, col], "ko", ms=4)
        axr.set_ylabel(f"{name}(t) [m]")
        axr.grid(alpha=0.3)
    axr.set_xlabel("t [s]")
    return fig


def fig5(mission: Mission) -> Figure:
    return _profiles(_plan(mission), "Figure 5 — optimal minimum-jerk trajectory (5th order)", 4)


def fig6(mission: Mission) -> Figure:
    return _profiles(_plan(mission), "Figure 6 — optimal minimum-snap trajectory (7th order)", 5)


def _tube_outline(ax: Axes, a: FloatArray, b: FloatArray, width: float) -> None:
    """Draw the 2-D footprint of a tube corridor (a capsule) around segment a→b."""
    d = b[:2] - a[:2]
    length = float(np.linalg.norm(d))
    if length == 0:
        return
    d = d / length
    nrm = np.array([-d[1], d[0]])
    theta = np.linspace(0, np.pi, 30)
    start_cap = a[:2] + width * (
        np.cos(theta + np.pi / 2)[:, None] * d + np.sin(theta + np.pi / 2)[:, None] * nrm
    )
    end_cap = b[:2] + width * (
        np.cos(theta - np.pi / 2)[:, None] * d + np.sin(theta - np.pi / 2)[:, None] * nrm
    )
    outline = np.vstack([a[:2] + width * nrm, start_cap, a[:2] - width * nrm, b[:2] - width * nrm, end_cap,
                         b[:2] + width * nrm, a[:2] + width * nrm])  # fmt: skip
    ax.fill(outline[:, 0], outline[:, 1], color="tab:green", alpha=0.12, lw=0)
    ax.plot(outline[:, 0], outline[:, 1], color="tab:green", lw=0.6, alpha=0.6)


def _corridor_panel(ax: Axes, mission: Mission) -> None:
    wp = mission_waypoints(mission)
    for i in range(wp.pos.shape[0] - 1):
        corridor = mission.segment_corridor(i)
        if corridor is not None and corridor.width_m is not None:
            _tube_outline(ax, wp.pos[i], wp.pos[i + 1], corridor.width_m)
    ax.plot(wp.pos[:, 0], wp.pos[:, 1], "k--", lw=0.8, label="straight path")
    ax.plot(wp.pos[:, 0], wp.pos[:, 1], "ko", ms=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)


def _xy(traj: Trajectory) -> FloatArray:
    return traj.position(dense_times(traj, 100))[:, :2]


def _plan_with(mission: Mission, *, corridor: bool, guide: float | None) -> Trajectory:
    specs = segment_specs(mission)
    specs = [
        SegmentSpec(
            corridor=s.corridor if corridor else None,
            guide_weight=(guide if guide is not None else s.guide_weight),
            pieces=max(s.pieces, mission.planner.guide.samples if mission.planner.guide else 8)
            if (guide if guide is not None else s.guide_weight) > 0
            else 1,
            samples=s.samples,
        )
        for s in specs
    ]
    return plan_waypoints(mission_waypoints(mission), method=mission.planner.method,
                          yaw_method=mission.planner.yaw_method, segments=specs)  # fmt: skip


def fig7(mission: Mission) -> Figure:
    fig = Figure(figsize=(11, 7), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    _corridor_panel(ax, mission)
    free = _plan_with(mission, corridor=False, guide=0.0)
    held = _plan_with(mission, corridor=True, guide=0.0)
    report = held.metadata.get("corridor", {})
    width = mission.planner.corridor.width_m if mission.planner.corridor else None
    ax.plot(*_xy(free).T, color="tab:gray", lw=1.3, ls=":", label="min snap, no corridor")
    viol = report.get("max_violation_m", 0.0) if isinstance(report, dict) else 0.0
    ax.plot(*_xy(held).T, color="tab:red", lw=1.6,
            label=f"min snap in a {width} m tube (verified violation {viol * 1e3:.2f} mm)")  # fmt: skip
    ax.set_title("Figure 7 — minimum-snap trajectory with corridor constraints")
    ax.legend(fontsize=8, loc="upper left")
    return fig


def fig8(mission: Mission) -> Figure:
    fig = Figure(figsize=(11, 11), layout="constrained")
    ax = fig.add_subplot(2, 1, 1)
    _corridor_panel(ax, mission)
    colours = ("tab:red", "tab:orange", "tab:olive", "tab:cyan", "tab:blue")
    for beta, colour in zip((0.0, 1.0, 10.0, 100.0, 1000.0), colours, strict=True):
        traj = _plan_with(mission, corridor=True, guide=beta)
        ax.plot(*_xy(traj).T, color=colour, lw=1.4, label=f"β = {beta:g}")
    ax.set_title("Figure 8 — guided polynomials: the guide weight β shapes the trajectory")
    ax.legend(fontsize=8, loc="upper left")
    axr = fig.add_subplot(2, 1, 2)
    wp = mission_waypoints(mission)
    samples = 5
    y = wp.pos[:, 1]
    t = np.linspace(wp.times[0], wp.times[-1], 3000)
    runge = global_through_virtual(wp.times, y, samples)
    guided = global_through_virtual(wp.times, y, samples, guide_weight=10.0)
    virtual = virtual_times(wp.times, samples)
    axr.plot(t, np.interp(t, wp.times, y), "k--", lw=0.8, label="straight path ℓ(t)")
    axr.plot(
        virtual, np.interp(virtual, wp.times, y), "o", color="tab:green", ms=3, label="virtual waypoints"
    )
    axr.plot(t, runge(t), color="tab:gray", lw=1.2,
             label=f"one polynomial through real + virtual waypoints (degree {runge.degree}), "
             f"swing {swing_from_line(runge, wp.times, y):.1f} m")  # fmt: skip
    axr.plot(t, guided(t), color="tab:blue", lw=1.5,
             label=f"same degree, guided β = 10: swing {swing_from_line(guided, wp.times, y):.2f} m",
             )  # fmt: skip
    axr.plot(wp.times, y, "ko", ms=5)
    lim = 1.5 * (np.ptp(y) + 1.0)
    axr.set_ylim(float(np.min(y)) - lim, float(np.max(y)) + lim)
    axr.set_xlabel("t [s]")
    axr.set_ylabel("y [m]")
    axr.set_title("Runge's phenomenon from virtual waypoints, removed by guiding")
    axr.grid(alpha=0.3)
    axr.legend(fontsize=8, loc="upper left")
    return fig


RENDERERS: dict[str, Callable[[Mission], Figure]] = {
    "fig2": fig2,
    "fig3": fig3,
    "fig4": fig4,
    "fig5": fig5,
    "fig6": fig6,
    "fig7": fig7,
    "fig8": fig8,
}


def find_missions(directory: Path) -> dict[str, Path]:
    """Map figure id → mission file for every ``figN_*.yaml`` in ``directory`` that has a renderer."""
    found: dict[str, Path] = {}
    for path in sorted(directory.glob("fig*.yaml")):
        key = path.stem.split("_", 1)[0]
        if key in RENDERERS:
            found[key] = path
    return found


def render(figure_id: str, mission_path: Path) -> Figure:
    if figure_id not in RENDERERS:
        raise PlanningError(f"no renderer for {figure_id}; known: {', '.join(RENDERERS)}")
    return RENDERERS[figure_id](load_mission(mission_path))
