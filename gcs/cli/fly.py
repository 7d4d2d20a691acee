"""``gcs fly MISSION``: plan, connect, fly the trajectory with offboard setpoints, land, record everything.

Without ``--connect`` it starts the bundled vehicle (``gcs sim``) as a subprocess on loopback and flies that.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from gcs.clock import Clock, ScaledClock, WallClock
from gcs.errors import GcsError, InfeasibleTrajectory
from gcs.feasibility import mission_vehicle, plan_feasible
from gcs.mission import load_mission

API_PORT = 14540


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fly", help="fly a mission over MAVLink (the bundled vehicle by default)", description=__doc__
    )
    p.add_argument("mission", type=Path)
    p.add_argument(
        "--connect", help="connection string (udpin:0.0.0.0:14540, udpout:..., tcp:..., /dev/...:baud)"
    )
    p.add_argument("--mode", choices=("attitude", "position"), default="attitude", help="setpoint type")
    p.add_argument("--rate", type=float, default=100.0, help="setpoint rate, Hz (default 100)")
    p.add_argument(
        "--sim-speed", type=float, default=1.0, help="run the bundled vehicle this many times real time"
    )
    p.add_argument("--instance", type=int, default=0, help="bundled vehicle instance (ports +i, sysid 1+i)")
    p.add_argument("--sysid", type=int, help="fly only the vehicle with this system id")
    p.add_argument(
        "--max-error", type=float, help="abort beyond this tracking error, m (default: corridor or 1)"
    )
    p.add_argument("--log", type=Path, help="flight log (default flights/<time>-<mission>.mcap)")
    p.add_argument("--no-land", action="store_true", help="stay in HOLD at the end")
    p.add_argument(
        "--signing-key", type=Path, help="sign everything with this MAVLink 2 key (64 hex characters)"
    )
    p.add_argument("--require-signing", action="store_true",
                   help="bundled vehicle: make it reject unsigned traffic (needs --signing-key)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(run=run)


def _default_log(mission_name: str) -> Path:
    stamp = dt.datetime.now(tz=dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    return Path("flights") / f"{stamp}-{mission_name}.mcap"


def run(args: argparse.Namespace) -> int:
    from gcs.link import MavlinkSession, open_transport, parse_connection
    from gcs.offboard.flight import EXIT_INTERRUPTED, Flight, FlightAborted, FlightOptions
    from gcs.recorder import Recorder
    from gcs.recorder import messages as m
    from gcs.recorder.plan_log import record_plan

    if not (args.rate > 0 and args.sim_speed > 0 and math.isfinite(args.sim_speed)):
        sys.stderr.write("gcs fly: --rate and --sim-speed must be positive\n")
        return 2
    from gcs.cli.sim import read_signing_key

    key = read_signing_key(args.signing_key) if args.signing_key else None
    if args.require_signing and key is None:
        sys.stderr.write("gcs fly: --require-signing needs --signing-key\n")
        return 2
    mission = load_mission(args.mission)
    vehicle = mission_vehicle(mission)
    traj, report = plan_feasible(mission, vehicle)
    if not report.feasible:
        raise InfeasibleTrajectory("; ".join(c.describe() for c in report.violations()))
    corridor = mission.planner.corridor
    max_error = args.max_error or (corridor.width_m if corridor and corridor.width_m else 1.0)
    log_path = args.log or _default_log(mission.name)
    if not log_path.parent.exists():
        if args.log is not None:
            raise GcsError(f"{log_path}: folder {log_path.parent} does not exist")
        log_path.parent.mkdir(parents=True)
    bundled = args.connect is None
    clock: Clock = ScaledClock(args.sim_speed) if bundled else WallClock()
    sim_proc: subprocess.Popen[bytes] | None = None
    connect = args.connect or f"udpin:127.0.0.1:{API_PORT + args.instance}"
    rec = Recorder(log_path, clock=clock, metadata={"mission": mission.name, "source": mission.source})
    transport = None
    summary: Any = None
    code = 0
    try:
        record_plan(rec, traj, mission)

        def tap(direction: str, msg: Any) -> None:
            rec.write(f"/mavlink/{direction}", "gcs.MavlinkMessage", m.mavlink_record(direction, msg))

        def record(topic: str, schema: str, msg: dict[str, Any]) -> None:
            rec.write(topic, schema, msg)

        if bundled:
            vehicle_log = log_path.with_name(log_path.stem + "-vehicle.mcap")
            sim_args = ["--signing-key", str(args.signing_key)] if key is not None else []
            sim_args += ["--require-signing"] if args.require_signing else []
            sim_proc = subprocess.Popen(
                [sys.executable, "-m", "gcs.cli.main", "sim", "--instance", str(args.instance), "--speed",
                 str(args.sim_speed), "--record", str(vehicle_log), *sim_args],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )  # fmt: skip
        transport = open_transport(parse_connection(connect))
        session = MavlinkSession(transport, clock=clock, target_sysid=args.sysid, tap=tap)
        if key is not None:
            session.setup_signing(key)
        options = FlightOptions(
            mode=args.mode, rate_hz=args.rate, max_error_m=max_error, land=not args.no_land
        )
        tty = sys.stderr.isatty()

        def status(line: str) -> None:
            if tty:
                sys.stderr.write("\r" + line)
                sys.stderr.flush()

        flight = Flight(session, traj, vehicle, options, clock, record=record, status=status)
        try:
            summary = flight.run()
            rec.write("/events", "foxglove.Log", m.log(clock.now_ns(), "info", "flight completed", "gcs.fly"))
        except KeyboardInterrupt:
            reason = FlightAborted("interrupted (Ctrl-C): holding, then landing", EXIT_INTERRUPTED)
            flight.abort(reason)
            summary, code = flight.summary, reason.exit_code
        except FlightAborted as reason:
            sys.stderr.write(("\n" if tty else "") + f"gcs fly: {reason}\n")  # past the live line
            flight.abort(reason)
            rec.write("/events", "foxglove.Log", m.log(clock.now_ns(), "error", str(reason), "gcs.fly"))
            summary, code = flight.summary, reason.exit_code
        if tty:
            sys.stderr.write("\n")
    finally:
        if transport is not None:
            transport.close()
        if sim_proc is not None:
            sim_proc.send_signal(signal.SIGTERM)
            try:
                sim_proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                sim_proc.kill()
                sim_proc.wait(timeout=5)
        rec.close()
    summary.log = str(log_path)
    info = summary.as_dict()
    if args.json:
        sys.stdout.write(json.dumps(info) + "\n")
    else:
        sys.stdout.write(
            f"result    {info['result']}\n"
            f"tracking  RMS {info['rms_error_m'] * 100:.1f} cm, max {info['max_error_m'] * 100:.1f} cm\n"
            f"duration  {info['duration_s']:.2f} s   setpoints {info['setpoints']}"
            f" at {info['rate_hz']:.1f} Hz, period error p50 {info['period_p50_ms']:.2f} ms,"
            f" p99 {info['period_p99_ms']:.2f} ms\n"
            f"modes     {' → '.join(info['modes'])}\n"
            f"log       {info['log']}\n"
        )
    return code
