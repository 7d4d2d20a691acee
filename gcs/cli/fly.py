"""``gcs fly MISSION``: plan, connect, fly the trajectory with offboard setpoints, land, record everything.

Without ``--connect`` it starts the bundled vehicle (``gcs sim``) as a subprocess on loopback and flies that.
The flight itself is :func:`gcs.fly` (gcs/fly_api.py); this is its arguments and its printing.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from gcs.cli import live
from gcs.exitcode import ExitCode


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fly", help="fly a mission over MAVLink (the bundled vehicle by default)", description=__doc__
    )
    p.add_argument(
        "mission",
        type=Path,
        help="mission file: YAML, QGroundControl .plan or .waypoints; or a "
        "fleet file (docs/fleets.md), all its vehicles flown from this process",
    )
    p.add_argument(
        "--connect", help="connection string (udpin:0.0.0.0:14540, udpout:..., tcp:..., /dev/...:baud)"
    )
    p.add_argument("--mode", choices=("attitude", "position"), default="attitude", help="setpoint type")
    p.add_argument("--rate", type=float, default=100.0, help="setpoint rate, Hz (default 100)")
    p.add_argument(
        "--sim-speed", type=_sim_speed, default=1.0, metavar="K|max",
        help="the vehicle's clock runs K times real time ('max': as fast as the machine goes, the bundled "
        "vehicle in lockstep only): the bundled vehicle is paced so; with --connect, a SITL started with a "
        "speed-up (ArduPilot --speedup K, PX4_SIM_SPEED_FACTOR=K)",
    )  # fmt: skip
    p.add_argument(
        "--lockstep", choices=("on", "off"), default="on",
        help="on (default): the bundled vehicle's time advances only as gcs grants it, so a flight is the "
        "same at any speed and load; off: it runs on its own clock, as a real vehicle does",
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
                   help="upload (default): the mission's fence is put on the vehicle for the flight: a "
                   "cylinder and ceiling as parameters (PX4 GF_MAX_HOR_DIST/GF_MAX_VER_DIST, ArduPilot "
                   "FENCE_*), a box or polygon as an inclusion polygon by the MAVLink fence protocol; read "
                   "back, restored after landing")  # fmt: skip
    p.add_argument("--upload-mission", nargs="?", const="waypoints", choices=("waypoints", "path"),
                   help="put the plan on the vehicle as its mission for the flight, so QGroundControl and "
                   "MAVProxy show what gcs flies (MAVLink mission protocol: read back, the vehicle's own "
                   "mission restored after landing): its waypoints (the default), or 'path': the trajectory "
                   "as a polyline within 10 cm")  # fmt: skip
    p.add_argument("--on-fault", choices=("continue", "hold-all", "land-all"), default="hold-all",
                   help="a fleet file: when one vehicle's flight fails (link loss, failsafe, tracking), the "
                   "others go on, hold where they are (the default), or land")  # fmt: skip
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
    p.add_argument("--quiet", action="store_true",
                   help="no progress on stderr (phase lines, the live line): errors and the summary "
                   "only")  # fmt: skip
    live.add_live_argument(p, "what the flight log records")
    p.add_argument("--bind", default=live.LOOPBACK, metavar="ADDR",
                   help="the address --live listens on (default 127.0.0.1, this machine only); bound as "
                   "given")  # fmt: skip
    p.set_defaults(run=run)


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
    from gcs.clock import ScaledClock
    from gcs.flightlog import LogFolder
    from gcs.fly_api import FlightAborted, FlyUsageError, ScenarioFileError, SimOptions, default_options, fly
    from gcs.mission import load_mission

    if not (args.rate > 0 and math.isfinite(args.rate)):
        sys.stderr.write("gcs fly: --rate must be positive\n")
        return ExitCode.USAGE
    if not (args.ready_timeout > 0 and math.isfinite(args.ready_timeout)):
        sys.stderr.write("gcs fly: --ready-timeout must be positive\n")
        return ExitCode.USAGE
    from gcs.link.keys import read_signing_key

    key = read_signing_key(args.signing_key) if args.signing_key else None  # refused first (exit 2)
    if args.require_signing and key is None:
        sys.stderr.write("gcs fly: --require-signing needs --signing-key\n")
        return ExitCode.USAGE
    bundled = args.connect is None
    if not bundled and (args.scenario is not None or args.sim_arg):
        raise FlyUsageError("--scenario and --sim-arg are for the bundled vehicle; with --connect the "
                            "vehicle is what it is")  # fmt: skip
    lockstep = bundled and args.lockstep == "on"
    if math.isinf(args.sim_speed) and not lockstep:
        raise FlyUsageError("--sim-speed max is for the bundled vehicle in lockstep: a vehicle on its own "
                            "clock runs at a speed it was started with (give that number)")  # fmt: skip
    if args.bind != live.LOOPBACK and args.live is None:
        raise FlyUsageError("--bind is the address of the live view: give --live too")
    from gcs.fleet.loader import is_fleet_file

    if is_fleet_file(args.mission):
        from gcs.cli import fly_fleet

        return fly_fleet.run(args, _option_changes(args))
    mission = load_mission(args.mission)
    sim = None
    if bundled:
        sim = SimOptions(instance=args.instance, speed=args.sim_speed, scenario=args.scenario,
                         args=tuple(args.sim_arg), require_signing=args.require_signing,
                         lockstep=lockstep)  # fmt: skip
    tty = sys.stderr.isatty()
    talk = Progress(sys.stderr, tty=tty, quiet=args.quiet)
    status, progress = talk.status, talk.phase

    def on_abort(reason: FlightAborted) -> None:
        if reason.exit_code != ExitCode.INTERRUPTED:
            talk.clear()  # past the live line
            sys.stderr.write(f"gcs fly: {reason}\n")

    code: int = ExitCode.OK
    server = live.start("fly", args.live, args.bind)  # before anything flies: a port in use is refused here
    try:
        options = default_options(mission, link=args.connect, sim=sim, vehicle=args.vehicle,
                                  **_option_changes(args))  # fmt: skip
        summary = fly(
            mission, link=args.connect, sim=sim, options=options, vehicle=args.vehicle,
            clock=ScaledClock(args.sim_speed) if not bundled and args.sim_speed != 1.0 else None,
            recorder=args.log or LogFolder(Path("flights")), sysid=args.sysid, signing_key=args.signing_key,
            # Faster than real time the loop runs flat out (it may never sleep), and in lockstep its timing
            # is the vehicle's: no real-time class then.
            realtime=args.realtime == "auto" and args.sim_speed == 1.0 and not lockstep, status=status,
            on_abort=on_abort, live=server, progress=progress,
        )  # fmt: skip
        info = dataclasses.asdict(summary)
    except ScenarioFileError as exc:
        raise FlyUsageError(f"--scenario: {exc}") from None
    except FlightAborted as exc:
        if exc.summary is None:  # before the flight (its log failed at once): no summary to print
            raise
        info, code = dataclasses.asdict(exc.summary), exc.exit_code
    finally:
        if server is not None:  # also on Ctrl-C and SIGTERM (an exit), through this block
            server.stop()
    if server is not None and server.failed is not None:
        sys.stderr.write(f"gcs fly: the live view stopped in flight: {server.failed}\n")
    talk.clear()
    if info.get("log_error") is not None:
        sys.stderr.write(f"gcs fly: {info['log_error']} (what was written: gcs log repair {info['log']})\n")
    if args.json:
        sys.stdout.write(json.dumps(info) + "\n")
    else:
        _print_summary(info)
    return code


class Progress:
    """What ``gcs fly`` says on stderr as the flight goes. On a terminal: a line per phase as it ends, and
    below it one live line, rewritten in place (the trajectory's progress, or while gcs waits the height,
    mode and arming state). Through a pipe or into a file: the phase lines, and the live line as a plain line
    at most once a second of wall time (``min_period_s``). ``quiet``: nothing."""

    def __init__(self, out: TextIO, *, tty: bool, quiet: bool = False, min_period_s: float = 1.0) -> None:
        self.out, self.tty, self.quiet, self.min_period_s = out, tty, quiet, min_period_s
        self._live = False  # a live line is on the terminal
        self._next_s = -math.inf

    def phase(self, line: str) -> None:
        if self.quiet:
            return
        self.clear()
        self.out.write(line + "\n")
        self.out.flush()
        self._next_s = time.monotonic() + self.min_period_s  # no plain live line right behind it

    def status(self, line: str) -> None:
        if self.quiet:
            return
        if self.tty:
            self.out.write("\r\033[K" + line)
            self._live = True
        else:
            now = time.monotonic()
            if now < self._next_s:
                return
            self._next_s = now + self.min_period_s
            self.out.write(line + "\n")
        self.out.flush()

    def clear(self) -> None:
        """The live line off the terminal, so that what follows starts on a clean line."""
        if self._live:
            self.out.write("\r\033[K")
            self.out.flush()
            self._live = False


def _option_changes(args: argparse.Namespace) -> dict[str, Any]:
    """The flight options the flags change from :func:`gcs.default_options`."""
    changes: dict[str, Any] = {
        "mode": args.mode, "rate_hz": args.rate, "land": not args.no_land,
        "failsafe": args.failsafe == "land", "ready_timeout_s": args.ready_timeout,
        "estimate_disturbance": args.observer == "on",
    }  # fmt: skip
    if args.max_error:  # else the corridor's width, or 1 m
        changes["max_error_m"] = args.max_error
    if args.vehicle_fence == "off":  # else the mission's fence is put on the vehicle
        changes["vehicle_fence"] = None
    if args.upload_mission:
        changes["upload_mission"] = args.upload_mission
    return changes


def _print_summary(info: dict[str, Any]) -> None:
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
        if fence.get("polygon"):
            sys.stdout.write(f"          {_list_line(fence['polygon'], 'fence items')}\n")
    mission = info.get("vehicle_mission")
    if mission is not None:
        sys.stdout.write(f"mission   on the vehicle: {_list_line(mission, 'items')}\n")
        for note in mission["notes"]:
            sys.stdout.write(f"          {note}\n")


def _list_line(up: dict[str, Any], what: str) -> str:
    """One vehicle list's line: what went up, whether read back and put back."""
    state = ", ".join(
        word for word, ok in (("read back", up["verified"]), ("restored", up["restored"])) if ok
    )
    return f"{up['items']} {what} uploaded ({state or 'not verified'}; it held {up['before_items']} before)"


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
