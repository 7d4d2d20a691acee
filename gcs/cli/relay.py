"""``gcs relay``: a fault-injecting UDP relay between gcs and a vehicle (loss, delay, jitter, duplication,
reordering, corruption; seeded; each direction on its own).

It binds the address the vehicle sends to (``--listen``, default PX4 SITL's API port ``127.0.0.1:14540+i``)
and forwards to where gcs listens (``--gcs``, default ``127.0.0.1:24540+i``); gcs's replies go back to the
vehicle. Then: ``gcs fly MISSION --connect udpin:127.0.0.1:24540``. Runs until Ctrl-C / SIGTERM or
``--duration``; prints the counters at the end.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from types import FrameType
from typing import TYPE_CHECKING, Any

from gcs.exitcode import ExitCode

if TYPE_CHECKING:
    from gcs.relay import Faults

API_PORT = 14540
GCS_OFFSET = 10000  # gcs's default port behind the relay: 24540 + i


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("relay", help="fault-injecting UDP relay between gcs and a vehicle",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("--instance", type=int, default=0, help="vehicle instance i: default ports + i")
    p.add_argument("--listen", help="HOST:PORT the vehicle sends to, bound here (default 127.0.0.1:14540+i)")
    p.add_argument("--gcs", help="HOST:PORT where gcs listens, udpin (default 127.0.0.1:24540+i)")
    both = p.add_argument_group("faults, both directions (per datagram)")
    both.add_argument("--loss", type=float, default=0.0, help="probability a datagram is lost")
    both.add_argument("--delay-ms", type=float, default=0.0, help="added one-way delay, ms")
    both.add_argument("--jitter-ms", type=float, default=0.0,
                      help="plus a uniform 0..JITTER ms (order is kept unless --reorder)")  # fmt: skip
    both.add_argument("--duplicate", type=float, default=0.0, help="probability a datagram is sent twice")
    both.add_argument("--reorder", type=float, default=0.0,
                      help="probability a datagram is held back --reorder-ms and overtaken")  # fmt: skip
    both.add_argument("--reorder-ms", type=float, default=5.0, help="extra hold of a reordered datagram, ms")
    both.add_argument(
        "--corrupt", type=float, default=0.0, help="probability bytes of a datagram are flipped"
    )
    both.add_argument("--corrupt-bytes", type=int, default=1, help="bytes flipped per corrupted datagram")
    p.add_argument("--up", metavar="SPEC", default="",
                   help="gcs → vehicle overrides, e.g. loss=0.2,delay_ms=50,jitter_ms=20,dup=0.01,"
                        "reorder=0.1,reorder_ms=10,corrupt=1%%")  # fmt: skip
    p.add_argument("--down", metavar="SPEC", default="", help="vehicle → gcs overrides (same keys)")
    p.add_argument("--seed", type=int, default=0, help="seed of the fault decisions")
    p.add_argument("--sim-speed", type=float, default=1.0,
                   help="the vehicle runs K× real time: the times above are its time")  # fmt: skip
    p.add_argument("--duration", type=float, help="stop after this many (wall) seconds")
    p.add_argument("--json", action="store_true", help="print the counters as one JSON object")
    p.set_defaults(run=run)


def _faults(args: argparse.Namespace) -> tuple[Faults, Faults]:
    from gcs.relay import Faults, FaultSpecError, parse_faults  # numpy: not for --help

    both = Faults(
        loss=args.loss,
        delay_s=args.delay_ms * 1e-3,
        jitter_s=args.jitter_ms * 1e-3,
        duplicate=args.duplicate,
        reorder=args.reorder,
        reorder_s=args.reorder_ms * 1e-3,
        corrupt=args.corrupt,
        corrupt_bytes=args.corrupt_bytes,
    )
    up, down = parse_faults(args.up, both), parse_faults(args.down, both)
    if not (args.sim_speed > 0 and args.sim_speed < float("inf")):
        raise FaultSpecError(f"--sim-speed must be a positive number, got {args.sim_speed}")
    return up.scaled_in_time(1.0 / args.sim_speed), down.scaled_in_time(1.0 / args.sim_speed)


def run(args: argparse.Namespace) -> int:
    from gcs.relay import FaultSpecError, Relay, parse_address

    up, down = _faults(args)
    listen = parse_address(args.listen) if args.listen else ("127.0.0.1", API_PORT + args.instance)
    gcs = parse_address(args.gcs) if args.gcs else ("127.0.0.1", API_PORT + GCS_OFFSET + args.instance)
    if args.duration is not None and not args.duration > 0:
        raise FaultSpecError("--duration must be > 0")
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    tty = sys.stderr.isatty()
    relay = Relay(listen, gcs, up=up, down=down, seed=args.seed)
    try:
        relay.start()
        sys.stderr.write(f"gcs relay: vehicle → {listen[0]}:{listen[1]} ⇄ gcs {gcs[0]}:{gcs[1]}  "
                         f"up [{up.describe()}]  down [{down.describe()}]  seed {args.seed}\n")  # fmt: skip
        deadline = None if args.duration is None else time.monotonic() + args.duration
        while not stop.is_set():
            if deadline is not None and time.monotonic() >= deadline:
                break
            stop.wait(1.0 if deadline is None else max(0.0, min(1.0, deadline - time.monotonic())))
            if relay.error is not None:
                sys.stderr.write(f"\ngcs relay: relay thread failed: {relay.error!r}\n")
                return ExitCode.FAILED
            if tty:
                sys.stderr.write("\r" + _status(relay.snapshot()))
                sys.stderr.flush()
    finally:
        relay.stop()
        for s, handler in previous.items():
            signal.signal(s, handler)
    stats = relay.snapshot()
    if tty:
        sys.stderr.write("\n")
    if args.json:
        sys.stdout.write(json.dumps(stats) + "\n")
    else:
        for direction in ("up", "down"):
            c = stats[direction]
            sys.stdout.write(f"{direction:<5} " + " ".join(f"{k} {v}" for k, v in c.items()) + "\n")
    return ExitCode.OK


def _status(stats: dict[str, Any]) -> str:
    u, d = stats["up"], stats["down"]
    return " | ".join(
        f"{name} {c['received']} in, {c['lost']} lost, {c['corrupted']} corrupt, {c['duplicated']} dup"
        for name, c in (("up", u), ("down", d))
    )
