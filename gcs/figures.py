"""The paper's figures 2–10, rendered from the missions in ``missions/paper/``.

Each renderer takes the figure's mission and returns a matplotlib Figure; :func:`find_missions` finds the
missions by their file name prefix (``fig2_*.yaml`` ...). ``swing`` is the figure of merit of figure 2:
the largest deviation from the straight-line (linear-in-time) interpolation.

Figures 2–8 are plans. Figures 9 and 10 are a flight: the paper's minimum-snap trajectory through waypoints
tracked by a quadrotor and its controller. Its mission (``fig9_tracking.yaml``, figure 10 shares it) is
flown once per process (:func:`flown`, cached) on the bundled vehicle — lockstep, as fast as the machine
goes, a fixed seed, so the figures are the same on any machine — and read back from its two logs
(:mod:`gcs.recorder.series`): the plan, gcs's telemetry (the vehicle's estimate) and the simulator's ground
truth on the flight's clock.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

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

if TYPE_CHECKING:
    from gcs.offboard.flight import FlightSummary
    from gcs.recorder.series import FlightSeries, Samples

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


# -- figures 9 and 10: a flight -----------------------------------------------------------------------
FLIGHT_SEED = 0  # the bundled vehicle's sensor noise (gcs sim --seed)
# Instances 200..249 (ports 14740 + ..., systems 201..250): not the default instance 0 of a gcs fly or gcs
# sim of the user's, nor the test suite's rigs (17..199); the first whose ports are free.
FLIGHT_INSTANCES = (200, 50)
FLIGHT_TRIES = 3  # a free instance taken by another process before the vehicle binds it: the next one
_FLOWN: dict[Mission, FlightSeries] = {}


def fly_for_figures(
    mission: Mission, folder: Path, *, status: Callable[[str], None] | None = None
) -> FlightSummary:
    """Fly ``mission`` on the bundled vehicle as figures 9 and 10 need it: lockstep, as fast as the machine
    goes, seed :data:`FLIGHT_SEED`, on a free instance of :data:`FLIGHT_INSTANCES`, with ``gcs fly``'s
    default options. Returns the flight's summary; its log is ``folder/flight.mcap`` (``summary.log``), the
    vehicle's ``flight-vehicle.mcap`` beside it. Raises ``gcs.FlightAborted`` when it did not complete."""
    from gcs.bundled import free_instance
    from gcs.fly_api import FlightAborted, SimOptions, fly
    from gcs.link.errors import LinkError, LinkTimeout

    log = folder / "flight.mcap"
    start, span = FLIGHT_INSTANCES
    for attempt in range(FLIGHT_TRIES):
        instance = free_instance(start, span=span - (start - FLIGHT_INSTANCES[0]))
        sim = SimOptions(instance=instance, speed=math.inf, lockstep=True, args=("--seed", str(FLIGHT_SEED)))
        if status is not None:
            status(f"flying {mission.name} on the bundled vehicle (instance {instance}, lockstep, seed "
                   f"{FLIGHT_SEED}) for figures 9 and 10")  # fmt: skip
        try:
            return fly(mission, sim=sim, recorder=log)
        except LinkError as exc:  # gcs's port was taken meanwhile (not a link lost in flight: that aborts)
            if isinstance(exc, LinkTimeout) or attempt == FLIGHT_TRIES - 1:
                raise
        except FlightAborted as exc:  # the vehicle's were: it never spoke (it exits when it cannot bind)
            never_heard = isinstance(exc.__cause__, LinkTimeout) and not (exc.summary and exc.summary.modes)
            if not never_heard or attempt == FLIGHT_TRIES - 1:
                raise
        start = instance + 1
    raise AssertionError("unreachable")


def flown(mission: Mission, *, status: Callable[[str], None] | None = None) -> FlightSeries:
    """The flight of ``mission`` for figures 9 and 10, read back from its logs: flown once per process
    (:func:`fly_for_figures`, in a temporary folder removed after reading), then from the cache."""
    from gcs.recorder.series import load_flight

    if mission not in _FLOWN:
        with tempfile.TemporaryDirectory(prefix="gcs-figures-") as folder:
            summary = fly_for_figures(mission, Path(folder), status=status)
            assert summary.log is not None
            _FLOWN[mission] = load_flight(summary.log)
    return _FLOWN[mission]


def _phase(flight: FlightSeries) -> tuple[Trajectory, int, int]:
    """The plan, and the trajectory phase's span on the flight's clock (ns)."""
    traj, start = flight.trajectory, flight.plan_start_ns
    if traj is None or start is None or flight.truth is None:
        raise PlanningError(f"{flight.path}: the flight has no trajectory phase with ground truth to show")
    return traj, start, start + round(traj.duration * 1e9)


def tracked(flight: FlightSeries, which: str = "truth") -> tuple[FloatArray, FloatArray, FloatArray]:
    """The trajectory phase of ``flight`` as ``which`` (``truth`` or ``estimate``) saw it: the plan's time
    of each sample (s), its position (n, 3) and its error against the plan, |plan(t) − position| (m)."""
    traj, start, end = _phase(flight)
    samples: Samples | None = flight.truth if which == "truth" else flight.estimate
    if samples is None:
        raise PlanningError(f"{flight.path}: no {which} in the flight's logs")
    s = samples.between(start, end)
    t = flight.trajectory_time(s.t_ns)
    assert t is not None
    t = np.clip(t, traj.start_time, traj.end_time)
    return t, s.pos, np.linalg.norm(traj.position(t) - s.pos, axis=1)


def _flight_caption(flight: FlightSeries) -> str:
    return (f"the bundled vehicle ({flight.vehicle or '?'}), {flight.mode} setpoints, lockstep, seed "
            f"{FLIGHT_SEED} — {flight.result}")  # fmt: skip


def fig9(mission: Mission, flight: FlightSeries | None = None) -> Figure:
    """The path through the waypoints — planned, flown (ground truth) and as the vehicle estimated it —
    in 3-D and from above, and the tracking error against the plan over the trajectory."""
    from gcs.recorder.plot import STYLE

    flight = flight if flight is not None else flown(mission)
    traj, _, _ = _phase(flight)
    fig = Figure(figsize=(13, 8), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=[1.25, 1])
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    top = fig.add_subplot(grid[0, 1])
    err_ax = fig.add_subplot(grid[1, 1])
    t = dense_times(traj, 200)
    p = traj.position(t)
    w = traj.position(traj.waypoint_times)
    ax3.plot(p[:, 0], p[:, 1], p[:, 2], label=f"reference ({traj.method})", **STYLE["reference"])
    top.plot(p[:, 0], p[:, 1], label=f"reference ({traj.method})", **STYLE["reference"])
    errors = {}
    for which in ("estimate", "truth"):
        tt, pos, err = tracked(flight, which)
        errors[which] = err
        name = "flown (ground truth)" if which == "truth" else "estimate (the vehicle's)"
        ax3.plot(pos[:, 0], pos[:, 1], pos[:, 2], label=name, **STYLE[which])
        top.plot(pos[:, 0], pos[:, 1], label=name, **STYLE[which])
        rms, peak = float(np.sqrt(np.mean(err**2))) * 100, float(err.max()) * 100
        err_ax.plot(tt, err, label=f"|reference − {which}|: RMS {rms:.1f} cm, max {peak:.1f} cm",
                    **STYLE[which])  # fmt: skip
    ax3.scatter(w[:, 0], w[:, 1], w[:, 2], color="k", s=24, depthshade=False, label="waypoints")
    top.plot(w[:, 0], w[:, 1], "ko", ms=5)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend(fontsize=8, loc="upper left")
    ax3.set_title("Figure 9 — minimum-snap trajectory through waypoints, tracked by a quadrotor")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m]")
    top.grid(alpha=0.3)
    top.set_title("from above", fontsize=9)
    for tw in traj.waypoint_times:
        err_ax.axvline(tw, color="0.85", lw=0.8, zorder=0)
    err_ax.set_xlim(traj.start_time, traj.end_time)
    err_ax.set_ylim(0, 1.2 * max(float(e.max()) for e in errors.values()))
    err_ax.set_xlabel("t [s] (trajectory time)")
    err_ax.set_ylabel("tracking error [m]")
    err_ax.grid(alpha=0.3)
    err_ax.legend(fontsize=8, loc="upper left")
    err_ax.set_title(_flight_caption(flight), fontsize=9)
    return fig


def fig10(mission: Mission, flight: FlightSeries | None = None) -> Figure:
    """Position and velocity of the flight of figure 9 against time: planned, flown (ground truth) and as
    the vehicle estimated it."""
    from gcs.recorder.plot import STYLE

    flight = flight if flight is not None else flown(mission)
    traj, start, end = _phase(flight)
    fig = Figure(figsize=(13, 8), layout="constrained")
    axes = [[fig.add_subplot(3, 2, 2 * row + col + 1) for col in range(2)] for row in range(3)]
    t = dense_times(traj, 200)
    ref = (traj.position(t), traj.position(t, 1))
    flown_as = {}
    for which in ("estimate", "truth"):
        samples = flight.truth if which == "truth" else flight.estimate
        assert samples is not None
        s = samples.between(start, end)
        tt = flight.trajectory_time(s.t_ns)
        assert tt is not None
        flown_as[which] = (tt, s.pos, s.vel)
    names = ("x", "y", "z") if traj.frame != "enu" else ("x (east)", "y (north)", "z (up)")
    for row in range(3):
        for col, (unit, kind) in enumerate((("m", "position"), ("m/s", "velocity"))):
            ax = axes[row][col]
            ax.plot(t, ref[col][:, row], label="reference", **STYLE["reference"])
            for which, (tt, pos, vel) in flown_as.items():
                label = "flown (ground truth)" if which == "truth" else "estimate (the vehicle's)"
                ax.plot(tt, (pos, vel)[col][:, row], label=label, **STYLE[which])
            for tw in traj.waypoint_times:
                ax.axvline(tw, color="0.85", lw=0.8, zorder=0)
            ax.set_xlim(traj.start_time, traj.end_time)
            ax.set_ylabel(f"{kind} {names[row] if col == 0 else 'v' + 'xyz'[row]} [{unit}]")
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8, loc="best")
    axes[0][0].set_title("position", fontsize=9)
    axes[0][1].set_title("velocity", fontsize=9)
    fig.suptitle("Figure 10 — position and velocity profiles of the tracked trajectory of figure 9\n"
                 f"{_flight_caption(flight)}", fontsize=11)  # fmt: skip
    for col in range(2):
        axes[2][col].set_xlabel("t [s] (trajectory time)")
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
# Figures of a flight: rendered from the flight of their mission (flown once per process, :func:`flown`)
FLOWN_RENDERERS: dict[str, Callable[[Mission, FlightSeries], Figure]] = {"fig9": fig9, "fig10": fig10}
SHARED_MISSIONS = {"fig10": "fig9"}  # figure 10 is the flight of figure 9


def _number(figure_id: str) -> int:
    return int(figure_id[3:]) if figure_id[3:].isdigit() else 0


def find_missions(directory: Path) -> dict[str, Path]:
    """Map figure id → mission file for every ``figN_*.yaml`` in ``directory`` that has a renderer (and
    figure 10 → figure 9's), in figure order."""
    found: dict[str, Path] = {}
    for path in sorted(directory.glob("fig*.yaml")):
        key = path.stem.split("_", 1)[0]
        if key in RENDERERS or key in FLOWN_RENDERERS:
            found[key] = path
    for key, source in SHARED_MISSIONS.items():
        if key not in found and source in found:
            found[key] = found[source]
    return dict(sorted(found.items(), key=lambda kv: _number(kv[0])))


def render(figure_id: str, mission_path: Path, *, status: Callable[[str], None] | None = None) -> Figure:
    """Figure ``figure_id`` of its mission; figures 9 and 10 fly it first, once (``status``: told so)."""
    if figure_id in FLOWN_RENDERERS:
        mission = load_mission(mission_path)
        return FLOWN_RENDERERS[figure_id](mission, flown(mission, status=status))
    if figure_id not in RENDERERS:
        known = ", ".join([*RENDERERS, *FLOWN_RENDERERS])
        raise PlanningError(f"no renderer for {figure_id}; known: {known}")
    return RENDERERS[figure_id](load_mission(mission_path))
