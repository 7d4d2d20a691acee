"""``gcs plan MISSION``: plan a mission, print a summary, write the trajectory, samples and plot."""

from __future__ import annotations

import argparse
import io
import json
import sys
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from gcs.cli.output import write_atomic, write_text_atomic
from gcs.mission import METHODS, Mission, load_mission
from gcs.planning import COST_ORDER, Trajectory, plan_mission, trajectory_cost
from gcs.planning.analysis import CSV_COLUMNS, Peaks, peaks, sample_table, sample_times
from gcs.planning.minderiv import ORDER_NAMES


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="plan a mission into a trajectory", description=__doc__)
    p.add_argument("mission", type=Path, help="mission YAML file")
    p.add_argument("--method", choices=METHODS, help="override the mission's planner.method")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--out", type=Path, metavar="PLAN.json", help="write the trajectory as JSON")
    p.add_argument("--csv", type=Path, metavar="SAMPLES.csv", help="write samples as CSV")
    p.add_argument("--dt", type=float, default=0.01, help="CSV sample step, s (default 0.01)")
    p.add_argument("--plot", type=Path, metavar="PLAN.png", help="plot path and derivatives")
    p.set_defaults(run=run)


def summary(mission: Mission, traj: Trajectory, solve_ms: float, pk: Peaks) -> dict[str, Any]:
    """The facts ``gcs plan`` reports, JSON-compatible."""
    limits = mission.planner.limits
    warnings = []
    if limits.velocity_mps is not None and pk.speed_mps > limits.velocity_mps * (1 + 1e-9):
        warnings.append(
            f"peak speed {pk.speed_mps:.3f} m/s at t={pk.speed_t_s:.2f} s exceeds "
            f"planner.limits.velocity {limits.velocity_mps:g} m/s"
        )
    if limits.acceleration_mps2 is not None and pk.accel_mps2 > limits.acceleration_mps2 * (1 + 1e-9):
        warnings.append(
            f"peak acceleration {pk.accel_mps2:.3f} m/s² at t={pk.accel_t_s:.2f} s exceeds "
            f"planner.limits.acceleration {limits.acceleration_mps2:g} m/s²"
        )
    return {
        "mission": mission.name,
        "source": mission.source,
        "frame": mission.frame,
        "method": traj.method,
        "yaw_method": traj.yaw_method,
        "waypoints": int(traj.waypoint_times.size),
        "segments": traj.segment_count,
        "timed": mission.timed,
        "durations_s": traj.durations.tolist(),
        "total_time_s": traj.duration,
        "solve_ms": solve_ms,
        "cost": trajectory_cost(traj),
        "cost_derivative": {"position": COST_ORDER[traj.method], "yaw": COST_ORDER[traj.yaw_method]},
        "peaks": {
            "speed_mps": pk.speed_mps,
            "speed_t_s": pk.speed_t_s,
            "accel_mps2": pk.accel_mps2,
            "accel_t_s": pk.accel_t_s,
            "yaw_rate_dps": float(np.degrees(pk.yaw_rate_radps)),
        },
        "warnings": warnings,
    }


def print_summary(info: dict[str, Any], out: TextIO) -> None:
    k = info["cost_derivative"]["position"]
    what = ORDER_NAMES.get(k, {1: "velocity"}.get(k, f"derivative {k}"))
    pk = info["peaks"]
    timing = "given" if info["timed"] else "allocated"
    lines = [
        f"mission   {info['mission']}  ({info['source']}, frame {info['frame'].upper()})",
        f"method    {info['method']} (yaw: {info['yaw_method']})",
        f"waypoints {info['waypoints']}  segments {info['segments']}  times {timing}",
        f"duration  {info['total_time_s']:.3f} s",
        f"peaks     speed {pk['speed_mps']:.3f} m/s (t={pk['speed_t_s']:.2f} s)  "
        f"accel {pk['accel_mps2']:.3f} m/s² (t={pk['accel_t_s']:.2f} s)  "
        f"yaw rate {pk['yaw_rate_dps']:.1f} °/s",
        "cost      ∫{}² dt  x {x:.6g}  y {y:.6g}  z {z:.6g}  yaw {yaw:.6g}".format(what, **info["cost"]),
        f"solved in {info['solve_ms']:.3f} ms",
    ]
    for w in info["warnings"]:
        lines.append(f"warning   {w}")
    out.write("\n".join(lines) + "\n")


def write_csv(path: Path, traj: Trajectory, dt_s: float) -> None:
    table = sample_table(traj, sample_times(traj, dt_s))

    def write(tmp: Path) -> None:
        buf = io.StringIO()
        np.savetxt(buf, table, delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt="%.17g")
        tmp.write_text(buf.getvalue(), encoding="utf-8")

    write_atomic(path, write)


def run(args: argparse.Namespace) -> int:
    if not args.dt > 0:
        sys.stderr.write(f"gcs plan: --dt must be > 0, got {args.dt}\n")
        return 2
    mission = load_mission(args.mission)
    started = time.perf_counter()
    traj = plan_mission(mission, method=args.method)
    solve_ms = (time.perf_counter() - started) * 1e3
    info = summary(mission, traj, solve_ms, peaks(traj))
    if args.out:
        traj_with_info = Trajectory(
            traj.x, traj.y, traj.z, traj.yaw, traj.waypoint_times, traj.frame, traj.method,
            traj.yaw_method, {**traj.metadata, "cost": info["cost"]},
        )  # fmt: skip
        write_text_atomic(args.out, traj_with_info.to_json(indent=None) + "\n")
    if args.csv:
        write_csv(args.csv, traj, args.dt)
    if args.plot:
        from gcs.plotting import plot_trajectory, save_figure

        fig = plot_trajectory(traj)
        fmt = args.plot.suffix.lstrip(".").lower() or "png"
        write_atomic(args.plot, lambda tmp: save_figure(fig, tmp, fmt=fmt))
    if args.json:
        sys.stdout.write(json.dumps(info) + "\n")
    else:
        print_summary(info, sys.stdout)
    return 0
