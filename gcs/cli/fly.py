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
from gcs.exitcode import ExitCode
from gcs.feasibility import mission_vehicle, plan_feasible
from gcs.mission import load_mission
from gcs.planning.fence import check_fence
from gcs.vehicle import Vehicle, load_vehicle
from wire.ports import API_GROUND_PORT

API_PORT = API_GROUND_PORT  # where the bundled vehicle's API link sends (+ instance)
DISCOVERY_WALL_S = 10.0  # how long gcs fly waits for the vehicle's first heartbeat (s of wall time)
LOG_BYTES_PER_S = 120_000  # both logs of a 100 Hz flight together (about 110 kB/s measured), per second
LOG_EXTRA_S = 60.0  # beyond the trajectory: takeoff, transfer, final hold, landing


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
        "--sim-speed", type=_sim_speed, default=1.0, metavar="K|max",
        help="the vehicle's clock runs K times real time ('max': as fast as the machine goes; the bundled "
        "vehicle only): the bundled vehicle runs in lockstep, paced so; with --connect, a SITL started with "
        "a speed-up (ArduPilot --speedup K, PX4_SIM_SPEED_FACTOR=K)",
    )  # fmt: skip
    p.add_argument(
        "--lockstep", choices=("on", "off"), default="on",
        help="the bundled vehicle's time advances only as gcs grants it, so a flight is the same at any "
        "speed and load (default on); off: it runs on its own clock, as a real vehicle does",
    )  # fmt: skip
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
    p.add_argument("--realtime", choices=("auto", "off"), default="auto",
                   help="auto (default): SCHED_FIFO for the setpoint loop in real-time flights")  # fmt: skip
    p.add_argument("--vehicle-fence", choices=("upload", "off"), default="upload",
                   help="upload (default): a mission's cylinder fence is set on the vehicle for the flight "
                   "(PX4 GF_MAX_HOR_DIST/GF_MAX_VER_DIST, ArduPilot FENCE_*; read back, restored after "
                   "landing)")  # fmt: skip
    p.add_argument("--failsafe", choices=("land", "keep"), default="land",
                   help="land (default): for the flight, the vehicle lands by itself when gcs's heartbeats "
                   "or setpoints stop (ArduPilot FS_GCS_ENABLE, GUID_TIMEOUT; PX4 "
                   "COM_OBL_RC_ACT), restored after landing; keep: the vehicle's own failsafes")  # fmt: skip
    p.add_argument("--ready-timeout", type=float, default=120.0,
                   help="wait this long (s) for the vehicle to be ready to arm (default 120; a SITL "
                   "needs about 40 s after boot)")  # fmt: skip
    p.add_argument("--vehicle", type=Path,
                   help="the vehicle file that describes this vehicle (mass, thrust, drag): its drag enters "
                   "the feed-forward and the bundled vehicle flies it; without one (nor the mission's "
                   "vehicle:) gcs plans with the default file and assumes no drag, which the disturbance "
                   "observer then finds")  # fmt: skip
    p.add_argument("--observer", choices=("on", "off"), default="on",
                   help="on (default): attitude mode flies the disturbance observer's estimate of the "
                   "disturbance, thrust scale and drag; off: the PD outer loop alone")  # fmt: skip
    p.add_argument("--scenario", type=Path,
                   help="bundled vehicle: a scenario file (wind, battery sag, another vehicle, ...; "
                   "docs/sim.md) it flies")  # fmt: skip
    p.add_argument("--sim-arg", action="append", default=[], metavar="ARG",
                   help="bundled vehicle: one more argument for `gcs sim` (repeat it: --sim-arg=--wind "
                   "--sim-arg=0,3,0)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(run=run)


def vehicle_model(vehicle: Vehicle, *, where: str, drag_known: bool, observer: bool) -> str:
    """What the setpoints' model is, for the summary. The file's air drag enters the feed-forward only when
    the file describes the vehicle (``--vehicle``, the mission's ``vehicle:``, the bundled vehicle flying
    its own file): measured on ArduCopter SITL (square, attitude mode), the default file's drag made the
    copter lead by up to 20 cm on a 2.4 m/s leg, none made it lag by as much. Otherwise none is assumed and
    the disturbance observer estimates it in flight."""
    drag = f"drag {vehicle.linear_drag_coeff:g} N·s/m from the file" if drag_known else "no drag assumed"
    found = "; the disturbance observer corrects it in flight" if observer else "; no observer"
    return f"{vehicle.name} ({where}), {drag}{found}"


def _scenario_vehicle(args: argparse.Namespace) -> bool:
    """Whether the bundled vehicle is told to fly a vehicle file of its own (a scenario's or a --sim-arg),
    checked before anything starts: a bad scenario is a located error (exit 2)."""
    named = any(a == "--vehicle" or a.startswith("--vehicle=") for a in args.sim_arg)
    if args.scenario is None:
        return named
    from sim.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        raise FlyUsageError(f"--scenario: {exc}") from None
    return named or scenario.vehicle is not None


class FlyUsageError(GcsError):
    exit_code = ExitCode.USAGE


def _default_log(mission_name: str) -> Path:
    stamp = dt.datetime.now(tz=dt.UTC).strftime("%Y%m%dT%H%M%SZ")
    return Path("flights") / f"{stamp}-{mission_name}.mcap"


def _preflight_logs(log_path: Path, *, default: bool, vehicle_log: Path | None, need_bytes: int) -> None:
    """Refuse an unusable log path before anything starts or connects (RecorderError, exit 1): nothing
    is left behind. The default folder (``flights/``) is created; an explicit one must exist."""
    from gcs.recorder.writer import RecorderError, check_log_path

    if default and not log_path.parent.exists():
        try:
            log_path.parent.mkdir(parents=True)
        except OSError as exc:
            why = exc.strerror or exc
            raise RecorderError(f"{log_path}: cannot create {log_path.parent}: {why}") from None
    check_log_path(log_path, need_bytes=need_bytes)
    if vehicle_log is not None:
        check_log_path(vehicle_log)


class _FlightLog:
    """The recorder behind the flight's callbacks. The first failed write (disk full, ...) aborts the
    flight once — hold, then land, exit ``ExitCode.LOG_FAILED`` — and later writes are dropped, so the landing
    is not disturbed by the log; :meth:`note` (events after the flight) never aborts."""

    def __init__(self, rec: Any) -> None:
        self.rec = rec
        self.failed: Exception | None = None

    def write(self, topic: str, schema: str, msg: dict[str, Any]) -> None:
        from gcs.offboard.flight import FlightAborted

        if self._write(topic, schema, msg):
            return
        raise FlightAborted(f"{self.failed}; holding, then landing", ExitCode.LOG_FAILED)

    def note(self, topic: str, schema: str, msg: dict[str, Any]) -> None:
        self._write(topic, schema, msg)

    def _write(self, topic: str, schema: str, msg: dict[str, Any]) -> bool:
        from gcs.recorder import RecorderError

        if self.failed is not None:
            return True
        try:
            self.rec.write(topic, schema, msg)
        except RecorderError as exc:
            self.failed = exc
            return False
        return True


def _discovery_timeout_s(bundled: bool, lockstep: bool, speed: float) -> float:
    """How long the flight waits for the vehicle's first heartbeat, on its clock. A bundled vehicle starts
    as a process (seconds of imports, in wall time): 10 s of it, whatever the clock's speed (at 5x, 10 s of
    flight time were 2 s: a loaded machine missed it); in lockstep its clock waits for it anyway (the link
    gives up after its own wall-clock limit)."""
    if lockstep or not bundled:
        return DISCOVERY_WALL_S
    return DISCOVERY_WALL_S * max(speed, 1.0)


def _sim_speed(text: str) -> float:
    if text.strip().lower() == "max":
        return math.inf
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number or 'max', got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a positive number or 'max', got {text!r}")
    return value


def run(args: argparse.Namespace) -> int:
    from pymavlink.dialects.v20 import common as mavlink

    from gcs.link import MavlinkSession, open_transport, parse_connection
    from gcs.link.lockstep import LockstepLink
    from gcs.link.transport import UdpTransport
    from gcs.offboard.flight import Flight, FlightAborted, FlightOptions
    from gcs.offboard.realtime import request_realtime
    from gcs.recorder import Recorder
    from gcs.recorder import messages as m
    from gcs.recorder.plan_log import record_plan

    if not (args.rate > 0 and math.isfinite(args.rate)):
        sys.stderr.write("gcs fly: --rate must be positive\n")
        return ExitCode.USAGE
    if not (args.ready_timeout > 0 and math.isfinite(args.ready_timeout)):
        sys.stderr.write("gcs fly: --ready-timeout must be positive\n")
        return ExitCode.USAGE
    from gcs.cli.sim import read_signing_key

    key = read_signing_key(args.signing_key) if args.signing_key else None
    if args.require_signing and key is None:
        sys.stderr.write("gcs fly: --require-signing needs --signing-key\n")
        return ExitCode.USAGE
    bundled = args.connect is None
    lockstep = bundled and args.lockstep == "on"
    if math.isinf(args.sim_speed) and not lockstep:
        raise FlyUsageError("--sim-speed max is for the bundled vehicle in lockstep: a vehicle on its own "
                            "clock runs at a speed it was started with (give that number)")  # fmt: skip
    if not bundled and (args.scenario is not None or args.sim_arg):
        raise FlyUsageError("--scenario and --sim-arg are for the bundled vehicle; with --connect the "
                            "vehicle is what it is")  # fmt: skip
    mission = load_mission(args.mission)
    model_file = args.vehicle or mission.vehicle_path
    vehicle = load_vehicle(args.vehicle) if args.vehicle else mission_vehicle(mission)
    own_vehicle = bundled and _scenario_vehicle(args)
    # The file describes the vehicle when the user says so, or when the bundled vehicle flies that file.
    drag_known = model_file is not None or (bundled and not own_vehicle)
    traj, report = plan_feasible(mission, vehicle)
    check_fence(traj, mission.fence)  # a trajectory leaving the mission's fence is not flown (exit 3)
    if not report.feasible:
        raise InfeasibleTrajectory("; ".join(c.describe() for c in report.violations()))
    corridor = mission.planner.corridor
    max_error = args.max_error or (corridor.width_m if corridor and corridor.width_m else 1.0)
    log_path = args.log or _default_log(mission.name)
    vehicle_log = log_path.with_name(log_path.stem + "-vehicle.mcap") if bundled else None
    need = int(2 * LOG_BYTES_PER_S * (traj.duration + LOG_EXTRA_S) * max(1.0, args.rate / 100.0))  # 2× margin
    _preflight_logs(log_path, default=args.log is None, vehicle_log=vehicle_log, need_bytes=need)
    sim_proc: subprocess.Popen[bytes] | None = None
    connect = args.connect or f"udpin:127.0.0.1:{API_PORT + args.instance}"
    transport: Any = None
    clock: Clock
    if lockstep:  # the link is the clock: bound before the vehicle starts, so nothing it says is lost
        transport = LockstepLink(UdpTransport(parse_connection(connect)), speed=args.sim_speed)
        clock = transport
    else:
        clock = ScaledClock(args.sim_speed) if args.sim_speed != 1.0 else WallClock()
    rec = Recorder(log_path, clock=clock, metadata={"mission": mission.name, "source": mission.source})
    log = _FlightLog(rec)
    session: Any = None
    summary: Any = None
    code = 0
    try:
        record_plan(rec, traj, mission)

        def tap(direction: str, msg: Any) -> None:
            log.write(f"/mavlink/{direction}", "gcs.MavlinkMessage", m.mavlink_record(direction, msg))

        record = log.write
        if vehicle_log is not None:
            sim_args = ["--signing-key", str(args.signing_key)] if key is not None else []
            sim_args += ["--require-signing"] if args.require_signing else []
            if model_file is not None and not own_vehicle:  # the bundled vehicle is the one described
                sim_args += ["--vehicle", str(model_file)]
            sim_args += ["--scenario", str(args.scenario)] if args.scenario is not None else []
            sim_args += ["--lockstep"] if lockstep else []
            sim_args += list(args.sim_arg)
            # In lockstep gcs paces the vehicle; its own --speed is for after a release (gcs gone)
            own_speed = 1.0 if math.isinf(args.sim_speed) else args.sim_speed
            sim_proc = subprocess.Popen(
                [sys.executable, "-m", "gcs.cli.main", "sim", "--instance", str(args.instance), "--speed",
                 str(own_speed), "--record", str(vehicle_log), *sim_args],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                start_new_session=True,  # Ctrl-C in the terminal is gcs's to handle: land, then stop it
            )  # fmt: skip
        if transport is None:
            transport = open_transport(parse_connection(connect))
        # The bundled vehicle of --instance i is system 1 + i: fly that one, whoever else is on the port.
        sysid = args.sysid if args.sysid is not None else (1 + args.instance if bundled else None)
        session = MavlinkSession(transport, clock=clock, target_sysid=sysid, tap=tap)
        if key is not None:
            session.setup_signing(key)
        upload = args.vehicle_fence == "upload"
        options = FlightOptions(
            mode=args.mode, rate_hz=args.rate, max_error_m=max_error, land=not args.no_land,
            discovery_timeout_s=_discovery_timeout_s(bundled, lockstep, args.sim_speed),
            vehicle_fence=mission.fence if upload else None, failsafe=args.failsafe == "land",
            ready_timeout_s=args.ready_timeout, estimate_disturbance=args.observer == "on",
            drag_known=drag_known,
        )  # fmt: skip
        tty = sys.stderr.isatty()

        def status(line: str) -> None:
            if tty:
                sys.stderr.write("\r" + line)
                sys.stderr.flush()

        where = ("--vehicle" if args.vehicle else "the mission's vehicle file" if mission.vehicle_path
                 else "the default file")  # fmt: skip
        where += ", flown by the bundled vehicle" if bundled and not own_vehicle else ""
        model = vehicle_model(vehicle, where=where, drag_known=drag_known,
                              observer=args.observer == "on" and args.mode == "attitude")  # fmt: skip
        flight = Flight(session, traj, vehicle, options, clock, record=record, status=status)
        flight.summary.vehicle_model = model
        flight.event("info", f"vehicle model: {model}")
        # Faster than real time the loop runs flat out (it may never sleep): no real-time class for it then.
        if args.realtime == "auto" and args.sim_speed == 1.0 and not lockstep:
            flight.summary.realtime = request_realtime()
            flight.event("info", flight.summary.realtime)
        try:
            summary = flight.run()
            log.note("/events", "foxglove.Log", m.log(clock.now_ns(), "info", "flight completed", "gcs.fly"))
        except KeyboardInterrupt:
            reason = FlightAborted("interrupted (Ctrl-C): holding, then landing", ExitCode.INTERRUPTED)
            flight.abort(reason)
            summary, code = flight.summary, reason.exit_code
        except FlightAborted as reason:
            sys.stderr.write(("\n" if tty else "") + f"gcs fly: {reason}\n")  # past the live line
            flight.abort(reason)  # ExitCode.LOG_FAILED: the vehicle is fine; abort holds, then lands
            log.note("/events", "foxglove.Log", m.log(clock.now_ns(), "error", str(reason), "gcs.fly"))
            summary, code = flight.summary, reason.exit_code
        flight.restore()  # parameters and fence, once landed and disarmed; noted in the summary otherwise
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
        try:
            rec.close()
        except GcsError as exc:  # reported below with the summary (the file is repairable up to the failure)
            log.failed = log.failed or exc
    if log.failed is not None:
        sys.stderr.write(f"gcs fly: {log.failed} (what was written: gcs log repair {log_path})\n")
        code = code or ExitCode.LOG_FAILED
    summary.log = str(log_path)
    if session is not None:  # the vehicle's own warnings and errors, as it said them last
        summary.vehicle_messages = session.recent_statustext(-math.inf, mavlink.MAV_SEVERITY_WARNING)[-20:]
    info = summary.as_dict()
    if log.failed is not None:
        info["log_error"] = str(log.failed)
    if session is not None:
        info["link"] = session.counters()  # what gcs received and dropped (other systems, bad data, ...)
    if args.json:
        sys.stdout.write(json.dumps(info) + "\n")
    else:
        sys.stdout.write(
            f"result    {info['result']}\n"
            f"tracking  RMS {info['rms_error_m'] * 100:.1f} cm, max {info['max_error_m'] * 100:.1f} cm"
            " (the vehicle's reported position against the plan, every phase)\n"
            f"{_phases_line(info['phases'])}"
            f"{_end_line(info)}"
            f"duration  {info['duration_s']:.2f} s   setpoints {info['setpoints']}"
            f" at {info['rate_hz']:.1f} Hz, period error p50 {info['period_p50_ms']:.2f} ms,"
            f" p99 {info['period_p99_ms']:.2f} ms\n"
            f"modes     {' → '.join(info['modes'])}\n"
            f"log       {info['log']}\n"
        )
        fence = info["vehicle_fence"]
        if fence is not None:
            told = ", ".join(f"{k} = {v:g}" for k, v in fence["set"].items()) or "nothing set"
            state = " (restored)" if fence["restored"] else (" (not restored)" if fence["set"] else "")
            sys.stdout.write(f"fence     on the vehicle: {told}{state}\n")
            for note in fence["notes"]:
                sys.stdout.write(f"          {note}\n")
    return code


def _phases_line(phases: dict[str, dict[str, Any]]) -> str:
    parts = [f"{name} {p['rms_error_m'] * 100:.1f}/{p['max_error_m'] * 100:.1f} cm"
             for name, p in phases.items() if p["samples"]]  # fmt: skip
    return f"phases    {', '.join(parts)} (RMS/max)\n" if parts else ""


def _end_line(info: dict[str, Any]) -> str:
    if not math.isnan(info["landing_error_m"]):
        return f"landed    {info['landing_error_m'] * 100:.1f} cm from the final waypoint\n"
    if not math.isnan(info["hold_error_m"]):
        return f"holding   within {info['hold_error_m'] * 100:.1f} cm of the final waypoint\n"
    return ""
