"""Entry point of the ``gcs`` command: dispatch to subcommands, turn typed errors into exit codes.

Exit codes are :class:`gcs.exitcode.ExitCode`: 0 success; 1 I/O or other gcs error; 2 invalid input
(mission, arguments); 3 the mission is valid but cannot be planned; 4 and up, a flight's (docs/flying.md).
The subcommands are thin: ``gcs plan`` and ``gcs fly`` are :func:`gcs.plan` and :func:`gcs.fly` (docs/api.md)
with arguments and printing.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence

from gcs import __version__
from gcs.cli import export, figures, fly, log, plan, relay, sim
from gcs.errors import GcsError, MissionError
from gcs.exitcode import ExitCode


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gcs",
        description="Plan waypoint missions into minimum-snap trajectories and fly them over MAVLink.",
    )
    parser.add_argument("--version", action="version", version=f"gcs {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    plan.add_parser(sub)
    fly.add_parser(sub)
    export.add_parser(sub)
    figures.add_parser(sub)
    log.add_parser(sub)
    sim.add_parser(sub)
    relay.add_parser(sub)
    return parser


def _exit_on_sigterm(signum: int, frame: object) -> None:
    # A normal exit unwinds every `with` block: recorders finish their files with summary and index.
    raise SystemExit(128 + signum)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    try:
        code: int = args.run(args)
    except MissionError as exc:
        sys.stderr.write(
            f"gcs {args.command}: invalid mission ({len(exc.issues)} problem"
            f"{'s' if len(exc.issues) != 1 else ''}):\n"
        )
        for issue in exc.issues:
            sys.stderr.write(f"  {issue}\n")
        return exc.exit_code
    except GcsError as exc:
        sys.stderr.write(f"gcs {args.command}: {exc}\n")
        return exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write(f"gcs {args.command}: interrupted\n")
        return ExitCode.INTERRUPTED
    return code


if __name__ == "__main__":
    sys.exit(main())
