"""``python -m sim``: the bundled vehicle behind a PX4-SITL-like MAVLink endpoint (docs/sim-mavlink.md)."""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
from types import FrameType

from sim.mavlink import load_key
from sim.runner import SimConfig, run
from sim.scenario import ScenarioError, add_scenario_arguments, scenario_from_args


def _speed(text: str) -> float:
    if text.lower() in ("inf", "max"):
        return math.inf
    value = float(text)
    if not value > 0 or math.isnan(value):
        raise argparse.ArgumentTypeError("speed must be > 0 (or 'max')")
    return value


LOCKSTEP_HELP = (
    "simulated time advances only as the ground station grants it (SYSTEM_TIME time_boot_ms), so a "
    "flight is the same at any speed; after 5 s without a grant the vehicle runs on its clock"
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sim", description=__doc__)
    p.add_argument("--instance", type=int, default=0, help="instance i: ports + i, sysid 1 + i (default 0)")
    p.add_argument("--speed", type=_speed, default=1.0, help="simulated seconds per real second, or 'max'")
    p.add_argument("--duration", type=float, default=None, help="stop after this many simulated seconds")
    p.add_argument("--bind", default="127.0.0.1", help="address the UDP links bind to (default 127.0.0.1)")
    p.add_argument("--remote", default="127.0.0.1", help="host the links send to until a peer talks")
    p.add_argument("--signing-key", metavar="FILE", help="file with a 32-byte key as 64 hex characters")
    p.add_argument("--require-signing", action="store_true", help="reject unsigned messages (needs a key)")
    p.add_argument(
        "--vehicle",
        metavar="FILE",
        help="vehicle YAML (default: the bundled 0.468 kg model; wins over a scenario's)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the noise generators (sensors, a scenario's wind)"
    )
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="initial parameter")
    p.add_argument("--quiet", action="store_true", help="no status line")
    p.add_argument("--lockstep", action="store_true", help=LOCKSTEP_HELP)
    add_scenario_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not 0 <= args.instance <= 253:
        print("python -m sim: --instance must be 0..253", file=sys.stderr)
        return 2
    if args.require_signing and not args.signing_key:
        print("python -m sim: --require-signing needs --signing-key FILE", file=sys.stderr)
        return 2
    key = None
    if args.signing_key:
        try:
            key = load_key(args.signing_key)
        except (OSError, ValueError) as exc:
            print(f"python -m sim: {exc}", file=sys.stderr)
            return 2
    params: dict[str, float] = {}
    for item in args.param:
        name, sep, value = item.partition("=")
        try:
            params[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            print(f"python -m sim: --param expects NAME=VALUE, got {item!r}", file=sys.stderr)
            return 2
    try:
        scenario = scenario_from_args(args)  # --vehicle is one of its options
    except ScenarioError as exc:
        print(f"python -m sim: {exc}", file=sys.stderr)
        return 2
    config = SimConfig(
        instance=args.instance,
        bind=args.bind,
        remote_host=args.remote,
        duration_s=args.duration,
        signing_key=key,
        require_signing=args.require_signing,
        seed=args.seed,
        params=params,
        scenario=scenario,
        lockstep=args.lockstep,
        status_interval_s=0.0 if args.quiet else 1.0,
    )
    stop = threading.Event()

    def _stop(signum: int, frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    try:
        run(config, clock_or_speed=args.speed, stop_event=stop, status=None if args.quiet else sys.stderr)
    except OSError as exc:
        print(
            f"python -m sim: {exc} (is another instance using these ports? try --instance)", file=sys.stderr
        )
        return 1
    except ValueError as exc:
        print(f"python -m sim: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
