"""Entry point of the ``gcs`` command: dispatch to subcommands, turn typed errors into exit codes.

Exit codes are :class:`gcs.exitcode.ExitCode`: 0 success; 1 I/O or other gcs error; 2 invalid input
(mission, arguments); 3 the mission is valid but cannot be planned; 4 and up, a flight's (docs/flying.md).
The subcommands are thin: ``gcs plan`` and ``gcs fly`` are :func:`gcs.plan` and :func:`gcs.fly` (docs/api.md)
with arguments and printing.
"""

from __future__ import annotations

import argparse
import re
import signal
import sys
from collections.abc import Sequence

from gcs import __version__
from gcs.cli import campaign, export, figures, fly, log, plan, relay, sim
from gcs.errors import GcsError, MissionError
from gcs.exitcode import ExitCode

_LITERAL = re.compile(r"``([^`]+)``|:(?:func|class|mod|meth|attr):`~?([^`]+)`")


class PlainHelp(argparse.HelpFormatter):
    """Help text for a terminal: the reST markup of the docstrings it is made of (````x````, ``:func:`x```)
    shown as plain ``x``."""

    def _format_text(self, text: str) -> str:
        return super()._format_text(plain(text))

    def _expand_help(self, action: argparse.Action) -> str:
        return plain(super()._expand_help(action))


def plain(text: str) -> str:
    """``text`` without reST literal and role markup."""
    return _LITERAL.sub(lambda m: m.group(1) or m.group(2), text)


def _parsers(parser: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    """``parser`` and every subcommand parser under it."""
    out = [parser]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                out += _parsers(child)
    return out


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
    campaign.add_parsers(sub)
    for p in _parsers(parser):
        p.formatter_class = PlainHelp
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
            f"gcs {args.command}: invalid {exc.what} ({len(exc.issues)} problem"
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
