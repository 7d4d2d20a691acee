"""``gcs plan MISSION``: plan a mission, print a summary, write the trajectory, samples and plot."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Collection
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from gcs.cli.output import write_atomic, write_text_atomic
from gcs.errors import InfeasibleTrajectory
from gcs.exitcode import ExitCode
from gcs.mission import METHODS

if TYPE_CHECKING:
    from gcs.mission import Mission
    from gcs.planning import Trajectory
    from gcs.planning.polynomial import FloatArray
    from gcs.vehicle import Vehicle

# Flatness columns of --csv: attitude quaternion (w, x, y, z; body → mission frame), collective thrust (N),
# body rates p, q, r (rad/s, body FLU for ENU missions, FRD for NED).
# attitude (body → mission frame, w x y z), collective thrust, body rates (roll, pitch, yaw)
FLATNESS_COLUMNS = ("qw", "qx", "qy", "qz", "thrust_n", "p_radps", "q_radps", "r_radps")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="plan a mission into a trajectory", description=__doc__)
    p.add_argument(
        "mission", type=Path, help="mission file: YAML, QGroundControl .plan or .waypoints; or a fleet file"
    )
    p.add_argument("--method", choices=METHODS, help="override the mission's planner.method")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--out", type=Path, metavar="PLAN.json", help="write the trajectory as JSON")
    p.add_argument("--csv", type=Path, metavar="SAMPLES.csv", help="write samples as CSV")
    p.add_argument("--dt", type=float, default=0.01, help="CSV sample step, s (default 0.01)")
    p.add_argument("--plot", type=Path, metavar="PLAN.png", help="plot path and derivatives")
    p.add_argument("--log", type=Path, metavar="PLAN.mcap", help="write the plan to an MCAP file (Foxglove)")
    p.add_argument(
        "--no-scale", action="store_true", help="check the limits without scaling time; exit 3 on a violation"
    )
    p.add_argument(
        "--no-feasibility", action="store_true", help="plan only: no vehicle, no limits (any method plans)"
    )
    p.add_argument(
        "--resolve",
        choices=("delay",),
        help="a fleet's conflicts: delay vehicles' starts until every pair keeps separation_m",
    )
    p.set_defaults(run=run)


def print_summary(info: dict[str, Any], out: TextIO, bad: Collection[str] = ()) -> None:
    """The summary for a person; ``bad``: the limits marked VIOLATED."""
    from gcs.planning.minderiv import ORDER_NAMES

    k = info["cost_derivative"]["position"]
    what = ORDER_NAMES.get(k, {1: "velocity"}.get(k, f"derivative {k}"))
    timing = "given" if info["timed"] else f"allocated ({info['time_allocation']})"
    lines = [
        f"mission   {info['mission']}  ({info['source']}, frame {info['frame'].upper()})",
        f"method    {info['method']} (yaw: {info['yaw_method']})",
        f"waypoints {info['waypoints']}  segments {info['segments']}  times {timing}",
        *_speed_and_hold_lines(info),
        f"duration  {info['total_time_s']:.3f} s"
        + (
            f"  (segment times scaled x{info['time_scale']:.4f} to meet the limits)"
            if abs(info["time_scale"] - 1.0) > 1e-12
            else ""
        ),
        "cost      ∫{}² dt  x {x:.6g}  y {y:.6g}  z {z:.6g}  yaw {yaw:.6g}".format(what, **info["cost"]),
    ]
    if info["corridor"]:
        c = info["corridor"]
        lines.append(
            f"corridor  verified max violation {c['max_violation_m'] * 1e3:.3f} mm  ({c['solves']} solves, "
            f"{c['osqp_iterations']} OSQP iterations, {c['active_set_iterations']} active-set steps, "
            f"{c['constraint_rows']} rows, {c['pieces']} pieces)"
        )
    if info["guide_weight"]:
        lines.append(f"guide     β = {info['guide_weight']:g}")
    if info["fence"]:
        f = info["fence"]
        lines.append(f"fence     inside the {f['description']}; closest {f['clearance_m']:.3f} m to its "
                     f"{f['closest_face']} (t={f['closest_t_s']:.3f} s)")  # fmt: skip
    pk, bounds = info["peaks"], info["bounds"]
    if bounds:
        from gcs.feasibility import LIMITS  # bounds come from a feasibility report: it is imported

        lines.append("limits    peak (at t) vs bound")
        for name, (unit, kind, _, label) in LIMITS.items():
            bound = bounds.get(name)
            mark = "" if bound is None else ("ok" if name not in bad else "VIOLATED")
            bound_txt = "—" if bound is None else f"{'≤' if kind == 'max' else '≥'} {bound:.4g}"
            lines.append(f"  {label:<20} {pk[name]:>10.4g} {unit:<14} (t={info['peak_times_s'][name]:7.3f} s)"
                         f"  {bound_txt:<10} {mark}")  # fmt: skip
    else:
        lines.append(
            f"peaks     speed {pk['speed_mps']:.3f} m/s (t={pk['speed_t_s']:.2f} s)  "
            f"accel {pk['accel_mps2']:.3f} m/s² (t={pk['accel_t_s']:.2f} s)  "
            f"yaw rate {pk['yaw_rate_dps']:.1f} °/s"
        )
    lines.append(f"feasible  {info['feasible']}" if info["feasible"] is not None else "feasible  not checked")
    for v in info["violations"]:
        lines.append(f"violation {v}")
    lines.append(f"solved in {info['solve_ms']:.3f} ms  (feasibility checks {info['feasibility_ms']:.3f} ms, "
                 f"time scaling {info['scaling_ms']:.3f} ms)")  # fmt: skip
    out.write("\n".join(lines) + "\n")


def _speed_and_hold_lines(info: dict[str, Any]) -> list[str]:
    """The waypoints' own speeds and holds, where set: ``speeds    waypoints[2] 4 m/s, ...``."""
    lines = []
    for key, field, unit in (("speeds", "speed_mps", "m/s"), ("holds", "hold_s", "s")):
        if info[key]:
            each = ", ".join(f"waypoints[{e['waypoint']}] {e[field]:g} {unit}" for e in info[key])
            lines.append(f"{key:<9} {each}")
    return lines


def csv_block(traj: Trajectory, t_s: FloatArray, vehicle: Vehicle | None) -> FloatArray:
    """The CSV's rows at times ``t_s``: :data:`CSV_COLUMNS`, then with a vehicle :data:`FLATNESS_COLUMNS`."""
    import numpy as np

    from gcs.flatness import trajectory_state
    from gcs.planning.analysis import sample_table

    table = sample_table(traj, t_s)
    if vehicle is None:
        return table
    state = trajectory_state(traj, t_s, vehicle)
    return np.hstack([table, state.quaternion, state.thrust_n[:, None], state.body_rate_radps])


def format_rows(table: FloatArray) -> str:
    """Rows as ``np.savetxt(fmt="%.17g", delimiter=",")`` writes them, byte for byte, only faster."""
    if table.shape[0] == 0:
        return ""
    row_fmt = ",".join(["%.17g"] * table.shape[1]) + "\n"
    return "".join([row_fmt % tuple(row) for row in table.tolist()])


def _continue_hemisphere(block: FloatArray, quat: slice, last_quat: FloatArray | None) -> FloatArray:
    """Flip a block's quaternion columns ``quat`` to stay in the previous block's hemisphere, as one
    whole-trajectory ``quaternion_wxyz(continuous=True)`` would (each block starts with w >= 0)."""
    q = block[:, quat]
    if last_quat is not None and q.shape[0] and float(q[0] @ last_quat) < 0.0:
        block[:, quat] = -q
    return block


def write_csv(
    path: Path, traj: Trajectory, dt_s: float, vehicle: Vehicle | None, *, chunk_rows: int | None = None
) -> None:
    """Samples on a ``dt_s`` grid with every waypoint time; with a vehicle, the flatness columns too.

    Streamed: ``chunk_rows`` grid points (default :data:`CSV_CHUNK_ROWS`) are evaluated and written at
    a time, so memory stays bounded however long the trajectory; the file is the same for any chunk size.
    """
    from gcs.planning.analysis import CSV_CHUNK_ROWS, CSV_COLUMNS, sample_time_chunks

    columns = list(CSV_COLUMNS) + (list(FLATNESS_COLUMNS) if vehicle is not None else [])
    quat = slice(len(CSV_COLUMNS), len(CSV_COLUMNS) + 4)

    def write(tmp: Path) -> None:
        last_quat: FloatArray | None = None
        with tmp.open("w", encoding="utf-8", newline="") as fh:
            fh.write(",".join(columns) + "\n")
            for t_s in sample_time_chunks(traj, dt_s, chunk_rows or CSV_CHUNK_ROWS):
                block = csv_block(traj, t_s, vehicle)
                if vehicle is not None and t_s.size:
                    block = _continue_hemisphere(block, quat, last_quat)
                    last_quat = block[-1, quat].copy()
                fh.write(format_rows(block))

    write_atomic(path, write)


def write_plan_log(path: Path, traj: Trajectory, mission: Mission, info: dict[str, Any]) -> None:
    """The plan as an MCAP file, written beside and renamed into place (nothing half-written on failure)."""
    from gcs.clock import WallClock
    from gcs.recorder import Recorder
    from gcs.recorder.plan_log import record_plan

    summary = (f"planned {traj.method} for {mission.name}: {traj.segment_count} segments, "
               f"{traj.duration:.2f} s, feasible {info['feasible']}")  # fmt: skip

    def write(tmp: Path) -> None:
        with Recorder(
            tmp, clock=WallClock(), metadata={"mission": mission.name, "source": mission.source}
        ) as rec:
            record_plan(rec, traj, mission, summary)

    write_atomic(path, write)


def run(args: argparse.Namespace) -> int:
    from gcs.fleet.loader import is_fleet_file
    from gcs.plan_api import plan
    from gcs.planning import Trajectory

    if not args.dt > 0:
        sys.stderr.write(f"gcs plan: --dt must be > 0, got {args.dt}\n")
        return ExitCode.USAGE
    if is_fleet_file(args.mission):
        from gcs.cli.fleet import run_fleet

        return run_fleet(args)
    if args.resolve:
        sys.stderr.write("gcs plan: --resolve is for a fleet file (a YAML file with 'vehicles:')\n")
        return ExitCode.USAGE
    p = plan(args.mission, method=args.method, scale=not args.no_scale, feasibility=not args.no_feasibility)
    info = p.summary()
    if p.feasible is False:
        assert p.report is not None
        if args.json:
            sys.stdout.write(json.dumps(info) + "\n")
        else:
            print_summary(info, sys.stdout, bad=[c.name for c in p.report.violations()])
        raise InfeasibleTrajectory(
            "the trajectory breaks its limits (--no-scale): " + "; ".join(info["violations"])
        )
    traj = p.trajectory
    if args.out:
        traj_with_info = Trajectory(
            traj.x, traj.y, traj.z, traj.yaw, traj.waypoint_times, traj.frame, traj.method,
            traj.yaw_method, {**traj.metadata, "cost": info["cost"]},
        )  # fmt: skip
        write_text_atomic(args.out, traj_with_info.to_json(indent=None) + "\n")
    if args.csv:
        write_csv(args.csv, traj, args.dt, None if args.no_feasibility else p.vehicle)
    if args.log:
        write_plan_log(args.log, traj, p.mission, info)
    if args.plot:
        from gcs.plotting import plot_trajectory, save_figure

        fig = plot_trajectory(traj, mission=p.mission)
        fmt = args.plot.suffix.lstrip(".").lower() or "png"
        write_atomic(args.plot, lambda tmp: save_figure(fig, tmp, fmt=fmt))
    if args.json:
        sys.stdout.write(json.dumps(info) + "\n")
    else:
        print_summary(info, sys.stdout)
    return ExitCode.OK
