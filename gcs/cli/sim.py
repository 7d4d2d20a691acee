"""``gcs sim``: run the bundled vehicle (the paper's quadrotor) behind a PX4-SITL-like MAVLink endpoint."""

from __future__ import annotations

import argparse
import errno
import math
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from gcs.cli import live
from gcs.exitcode import ExitCode


def add_parser(sub: argparse._SubParsersAction) -> None:
    from sim.scenario import add_scenario_arguments

    p = sub.add_parser("sim", help="run the bundled simulated vehicle (PX4-like MAVLink over UDP)",
                       description=__doc__)  # fmt: skip
    p.add_argument(
        "--instance", type=int, default=0, help="shifts ports and sysid like PX4 multi-instance SITL"
    )
    p.add_argument("--speed", type=float, default=1.0, help="simulated time runs SPEED times real time")
    p.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    p.add_argument("--bind", default="127.0.0.1",
                   help="address to bind, MAVLink and --live (default loopback only)")  # fmt: skip
    p.add_argument(
        "--signing-key", type=Path, help="file with the 32-byte MAVLink 2 key as 64 hex characters"
    )
    p.add_argument("--require-signing", action="store_true", help="reject unsigned commands and setpoints")
    p.add_argument(
        "--vehicle",
        type=Path,
        help="vehicle file (default: the packaged 0.468 kg quadrotor; wins over a scenario's)",
    )
    p.add_argument(
        "--home", type=_home, metavar="LAT,LON,ALT", help="the vehicle's home: WGS-84 degrees and metres "
        "above mean sea level (default PX4 SITL's, 47.397742,8.545594,488); gcs fly gives the mission's",
    )  # fmt: skip
    p.add_argument("--count", type=int, default=1, metavar="N",
                   help="N vehicles, instances --instance … --instance+N-1 (ports and system ids as PX4 "
                   "multi-instance SITL), one process each, --spacing apart east of --home")  # fmt: skip
    p.add_argument("--spacing", type=float, default=2.0, metavar="M",
                   help="with --count: metres between neighbours' homes, east (default 2)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no start-up banner (ports, connection strings)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise and of a scenario's wind")
    p.add_argument(
        "--record", type=Path, help="write ground truth, estimate, wind and all MAVLink to this MCAP file"
    )
    p.add_argument(
        "--record-epoch-ns", type=int, metavar="NS", help="the log's time of simulated time 0, Unix-epoch "
        "nanoseconds (default: the start); gcs fly gives its flight log's, so both logs share one time base",
    )  # fmt: skip
    p.add_argument(
        "--lockstep", action="store_true", help="simulated time advances only as the ground station grants "
        "it (SYSTEM_TIME time_boot_ms; what gcs fly does), so a flight is the same at any speed; after 5 s "
        "without a grant the vehicle runs on its clock (--speed)",
    )  # fmt: skip
    live.add_live_argument(p, "what --record records (ground truth, estimate, wind, MAVLink)")
    add_scenario_arguments(p)
    p.set_defaults(run=run)


def banner(instance: int, bind: str, *, lockstep: bool, speed: float) -> str:
    """What ``gcs sim`` says at start: its system id, its ports and how each tool connects to it."""
    from wire.ports import api_ports, gcs_ports, sysid

    api_vehicle, api_ground = api_ports(instance)
    gcs_vehicle, gcs_ground = gcs_ports(instance)
    clock = "lockstep (time as a ground station grants it)" if lockstep else f"{speed:g}x real time"
    qgc = ("connects by itself (it listens on UDP 14550)" if gcs_ground == 14550
           else f"add a UDP comm link on port {gcs_ground}")  # fmt: skip
    return (
        f"gcs sim: instance {instance}, system id {sysid(instance)}, listening on {bind}, {clock}\n"
        f"  API link: the vehicle sends to UDP {api_ground}, listens on {api_vehicle}\n"
        f"    gcs fly MISSION --connect udpin:127.0.0.1:{api_ground}\n"
        f'    MAVSDK: System().connect(system_address="udpin://0.0.0.0:{api_ground}")\n'
        f"  GCS link: the vehicle sends to UDP {gcs_ground}, listens on {gcs_vehicle}\n"
        f"    QGroundControl: {qgc}\n"
        f"    MAVProxy: mavproxy.py --master=udpin:127.0.0.1:{gcs_ground}\n"
    )


def _home(text: str) -> tuple[float, float, float]:
    """``--home LAT,LON,ALT``: three finite numbers, latitude in [-90, 90], longitude in [-180, 180]."""
    parts = text.split(",")
    try:
        lat, lon, alt = (float(x) for x in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT (three numbers), got {text!r}") from None
    if not all(math.isfinite(x) for x in (lat, lon, alt)) or abs(lat) > 90 or abs(lon) > 180:
        raise argparse.ArgumentTypeError(f"expected latitude in [-90, 90] and longitude in [-180, 180] "
                                         f"degrees and a finite altitude, got {text!r}")  # fmt: skip
    return lat, lon, alt


MAX_COUNT = 64  # instances ports stay below 65535 and a 2-core box is long saturated before


MAX_INSTANCE = 254  # system id 1 + i: MAVLink's are 1..255


def run(args: argparse.Namespace) -> int:
    last = args.instance + max(args.count, 1) - 1
    if not (args.instance >= 0 and last <= MAX_INSTANCE):
        sys.stderr.write(f"gcs sim: --instance must be 0 to {MAX_INSTANCE} (system id 1 + instance, at most "
                         f"255), got {args.instance if args.instance < 0 else last}\n")  # fmt: skip
        return ExitCode.USAGE
    if args.count != 1:
        return run_many(args)
    return run_one(args)


def _child_argv(argv: list[str], k: int, args: argparse.Namespace) -> list[str]:
    """``gcs sim`` arguments of vehicle ``k`` of ``--count``: the user's, less the fleet's own options, with
    its instance, its home and (with --record) its own log."""
    import pymap3d

    drop_value = {"--count", "--spacing", "--instance", "--home", "--record"}
    out: list[str] = []
    skip = False
    for a in argv:
        if skip:
            skip = False
            continue
        name = a.split("=", 1)[0]
        if name in drop_value:
            skip = "=" not in a
            continue
        out.append(a)
    home = args.home or (47.397742, 8.545594, 488.0)
    lat, lon, alt = pymap3d.ned2geodetic(0.0, k * args.spacing, 0.0, *home)
    where = f"{float(lat):.9f},{float(lon):.9f},{float(alt):.3f}"
    out += ["--instance", str(args.instance + k), "--home", where, "--quiet"]
    if args.record is not None:
        rec = Path(args.record)
        out += ["--record", str(rec.with_name(f"{rec.stem}-{args.instance + k}{rec.suffix}"))]
    return out


def run_many(args: argparse.Namespace) -> int:
    """``--count N``: N vehicles, one ``gcs sim`` process each (measured best: one process per vehicle keeps
    each vehicle's step on its own core when there is one, and one vehicle's stall off the others), stopped
    together on SIGTERM or Ctrl-C; the first that fails stops the rest and gives the exit code."""
    import subprocess
    import time

    if not 1 <= args.count <= MAX_COUNT:
        sys.stderr.write(f"gcs sim: --count must be 1 to {MAX_COUNT}, got {args.count}\n")
        return ExitCode.USAGE
    if not (math.isfinite(args.spacing) and args.spacing >= 0):
        sys.stderr.write(f"gcs sim: --spacing must be a finite number >= 0, got {args.spacing}\n")
        return ExitCode.USAGE
    if args.live is not None:
        sys.stderr.write("gcs sim: --live serves one vehicle: run each with its own --instance and --live\n")
        return ExitCode.USAGE
    argv = sys.argv[sys.argv.index("sim") + 1 :] if "sim" in sys.argv else []
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda signum, frame: stop.set())
    if not args.quiet:
        for k in range(args.count):
            sys.stderr.write(banner(args.instance + k, args.bind, lockstep=args.lockstep, speed=args.speed))
            sys.stderr.write(f"  home: {k * args.spacing:g} m east of the first\n")
        sys.stderr.flush()
    procs = [subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "sim", *_child_argv(argv, k, args)])
             for k in range(args.count)]  # fmt: skip
    code = 0
    try:
        while not stop.is_set():
            done = [p.returncode for p in procs if p.poll() is not None]
            if done:
                code = next((c for c in done if c), 0)
                break
            time.sleep(0.1)
    except KeyboardInterrupt:
        code = ExitCode.OK
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        deadline = time.monotonic() + 10.0
        for p in procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    return code


def run_one(args: argparse.Namespace) -> int:
    from gcs.link.keys import read_signing_key
    from sim.runner import SimConfig
    from sim.runner import run as run_sim
    from sim.scenario import ScenarioError, scenario_from_args

    if not (args.speed > 0 and math.isfinite(args.speed)):
        sys.stderr.write(f"gcs sim: --speed must be a positive number, got {args.speed}\n")
        return ExitCode.USAGE
    key = read_signing_key(args.signing_key) if args.signing_key else None
    if args.require_signing and key is None:
        sys.stderr.write("gcs sim: --require-signing needs --signing-key\n")
        return ExitCode.USAGE
    try:
        scenario = scenario_from_args(args)  # --vehicle is one of its options
    except ScenarioError as exc:
        sys.stderr.write(f"gcs sim: {exc}\n")
        return ExitCode.USAGE
    config = SimConfig(
        instance=args.instance,
        bind=args.bind,
        duration_s=args.duration,
        signing_key=key,
        require_signing=args.require_signing,
        seed=args.seed,
        scenario=scenario,
        lockstep=args.lockstep,
        **({} if args.home is None else dict(zip(("home_lat_deg", "home_lon_deg", "home_alt_m"), args.home,
                                                 strict=True))),
    )  # fmt: skip
    status = sys.stderr if sys.stderr.isatty() else None  # a one-line status, refreshed, on a terminal
    # SIGTERM ends the loop between steps (within 50 ms), never inside one: what was sent is recorded.
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda signum, frame: stop.set())
    server = live.start("sim", args.live, args.bind)  # before the vehicle: a port in use is refused here
    if not args.quiet:
        sys.stderr.write(banner(args.instance, args.bind, lockstep=args.lockstep, speed=args.speed))
        sys.stderr.flush()
    try:
        if args.record is None and server is None:
            run_sim(config, clock_or_speed=args.speed, stop_event=stop, status=status)
            return ExitCode.OK
        from gcs.clock import ScaledClock
        from gcs.recorder import Recorder

        clock = ScaledClock(args.speed)
        meta = {"source": "gcs sim", "speed": str(args.speed)}
        rec: Any
        if args.record is not None:
            rec = Recorder(args.record, clock=clock, metadata=meta, live=server)
        else:  # served live, nothing recorded
            from gcs.recorder.live import LiveFeed

            assert server is not None
            rec = LiveFeed(server, clock=clock)
        with rec:
            start_ns = clock.now_ns() if args.record_epoch_ns is None else args.record_epoch_ns
            hooks = _RecordingHooks(rec, start_ns)
            run_sim(config, clock_or_speed=args.speed, on_mavlink=hooks.mavlink, on_truth=hooks.truth,
                    on_ready=hooks.ready, status=status, stop_event=stop)  # fmt: skip
    except OSError as exc:
        if exc.errno not in (errno.EADDRINUSE, errno.EADDRNOTAVAIL, errno.EACCES):
            raise
        sys.stderr.write(f"gcs sim: cannot bind {args.bind} for instance {args.instance}: {exc.strerror} "
                         "(another vehicle on these ports? try --instance N)\n")  # fmt: skip
        return ExitCode.FAILED
    finally:
        if server is not None:
            server.stop()
    return ExitCode.OK


def _vector(v: Any) -> list[float]:
    return [float(x) for x in v]


class _RecordingHooks:
    """Turns the simulator's callbacks into recorder messages (sim imports nothing from gcs)."""

    def __init__(self, rec: Any, start_ns: int) -> None:
        from pymavlink.dialects.v20 import common as mavlink

        self.rec = rec
        self.start_ns = start_ns
        self.sim: Any = None
        self.last_truth_s = 0.0
        self.codec = mavlink.MAVLink(None)
        self.codec.robust_parsing = True
        self.failed: Exception | None = None
        self._next_model_s = -math.inf

    def _write(self, topic: str, schema: str, msg: dict[str, Any], t_ns: int) -> None:
        """A failed recording (disk full, ...) stops the recording, never the vehicle: it may be flying."""
        from gcs.recorder import RecorderError

        if self.failed is not None:
            return
        try:
            self.rec.write(topic, schema, msg, t_ns)
        except RecorderError as exc:
            self.failed = exc
            sys.stderr.write(f"gcs sim: recording stopped, the vehicle goes on: {exc}\n")

    def ready(self, sim: Any) -> None:
        self.sim = sim

    def _now_ns(self) -> int:
        # Simulated time, anchored at the wall-clock start: the log shows the vehicle's own timeline even
        # when the simulation cannot keep up with the requested speed.
        return self.start_ns + round(self.last_truth_s * 1e9)

    def mavlink(self, direction: str, link: str, raw: bytes) -> None:
        from gcs.recorder import messages as m

        for msg in self.codec.parse_buffer(raw) or []:
            if msg.get_type() == "BAD_DATA":
                continue
            # The vehicle's view: what it received is "in", what it sent is "out".
            record = m.mavlink_record("in" if direction == "rx" else "out", msg)
            topic = "/sim/mavlink/in" if direction == "rx" else "/sim/mavlink/out"
            self._write(topic, "gcs.MavlinkMessage", record, self._now_ns())
        del link

    def truth(self, truth: Any) -> None:
        from gcs.clock import stamp
        from gcs.recorder import messages as m

        self.last_truth_s = float(truth.t_s)
        t_ns = self.start_ns + round(truth.t_s * 1e9)
        msg = {
            "timestamp": stamp(t_ns),
            "pos_m": [float(x) for x in truth.pos_ned_m],
            "vel_mps": [float(x) for x in truth.vel_ned_mps],
            "q_wxyz": [float(x) for x in truth.q_wxyz],
            "body_rate_radps": [float(x) for x in truth.omega_frd_radps],
            "rotor_speed_radps": [float(x) for x in truth.rotor_speed_radps],
            "frame": "ned",
        }
        self._write("/sim/truth", "gcs.GroundTruth", msg, t_ns)
        self._write("/sim/truth/pose", "foxglove.PoseInFrame",
                       m.pose_in_frame(t_ns, m.NED_FRAME, truth.pos_ned_m, truth.q_wxyz), t_ns)  # fmt: skip
        if self.sim is not None:
            est = self.sim.vehicle.estimate
            self._write("/sim/estimate", "gcs.StateEstimate", {
                "timestamp": stamp(t_ns),
                "pos_ned_m": [float(x) for x in est.pos_ned_m],
                "vel_ned_mps": [float(x) for x in est.vel_ned_mps],
                "q_wxyz": [float(x) for x in est.q_wxyz],
                "body_rate_radps": [float(x) for x in est.omega_frd_radps],
                "cov_diag": [float(x) for x in est.cov_diag],
            }, t_ns)  # fmt: skip
            self._wind(t_ns)
        # the frame tree (gcs.recorder.scene): map → map_ned → base_link_truth, at the truth's rate, and
        # the true vehicle's model frame-locked to it once a second
        from gcs.recorder import scene

        tf = scene.frame_transforms(t_ns, (scene.TRUTH_FRAME, truth.pos_ned_m, truth.q_wxyz))
        self._write(scene.TOPIC_TF, "foxglove.FrameTransforms", tf, t_ns)
        if truth.t_s >= self._next_model_s and self.sim is not None:
            self._next_model_s = truth.t_s + 1.0
            arm = float(self.sim.vehicle.params.arm_length_m)
            model = scene.vehicle_model(t_ns, scene.TRUTH_FRAME, arm, None, ghost=True)
            self._write("/sim/truth/model", "foxglove.SceneUpdate", model, t_ns)

    def _wind(self, t_ns: int) -> None:
        """The air the vehicle flies in (``/sim/wind``), when its scenario has any wind."""
        from gcs.clock import stamp

        wind = getattr(getattr(self.sim.vehicle, "dynamics", None), "wind", None)
        if wind is None or not hasattr(wind, "air_ned_mps"):
            return
        self._write("/sim/wind", "gcs.Wind", {
            "timestamp": stamp(t_ns),
            "air_vel_mps": _vector(wind.air_ned_mps),
            "mean_mps": _vector(wind.mean_ned_mps),
            "turbulence_mps": _vector(wind.turbulence_ned_mps),
            "gust_mps": _vector(wind.gust_ned_mps),
            "frame": "ned",
        }, t_ns)  # fmt: skip
