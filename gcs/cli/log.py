"""``gcs log``: inspect, check, repair, plot and export MCAP flight logs."""

from __future__ import annotations

import argparse
import datetime as dt
import sys
from pathlib import Path

from gcs.cli.output import write_atomic
from gcs.exitcode import ExitCode
from gcs.recorder import check, export_csv, inspect, repair
from gcs.recorder.reader import LogError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("log", help="inspect, check, repair, plot and export flight logs", description=__doc__)
    logs = p.add_subparsers(dest="log_command", required=True, metavar="ACTION")
    info = logs.add_parser("info", help="duration, times, topics with counts, rates and schemas")
    info.add_argument("file", type=Path)
    info.set_defaults(run=run_info)
    chk = logs.add_parser("check", help="structural check and per-message schema validation")
    chk.add_argument("file", type=Path)
    chk.set_defaults(run=run_check)
    rep = logs.add_parser("repair", help="rewrite an unfinished file into a complete, indexed one")
    rep.add_argument("file", type=Path)
    rep.add_argument("-o", "--out", type=Path, help="output (default FILE.repaired.mcap)")
    rep.set_defaults(run=run_repair)
    plot = logs.add_parser("plot", help="reference vs estimate vs truth: path, position, velocity, tracking "
                           "error, thrust, setpoint rate")  # fmt: skip
    plot.add_argument("file", type=Path)
    plot.add_argument("-o", "--out", type=Path, default=Path("plot.png"))
    plot.add_argument("--vehicle", type=Path, metavar="VEHICLE.mcap",
                      help="the bundled vehicle's log, for its ground truth (default: FILE's own "
                      "/sim/truth, a merged log's, else the sibling <stem>-vehicle.mcap if there is one)",
                      )  # fmt: skip
    plot.set_defaults(run=run_plot)
    exp = logs.add_parser("export", help="a topic's messages flattened to CSV")
    exp.add_argument("file", type=Path)
    exp.add_argument("--topic", required=True)
    exp.add_argument("--csv", type=Path, required=True)
    exp.set_defaults(run=run_export)


def _when(t_ns: int | None) -> str:
    if t_ns is None:
        return "—"
    return dt.datetime.fromtimestamp(t_ns / 1e9, tz=dt.UTC).isoformat(timespec="milliseconds")


def _exists(path: Path) -> None:
    if not path.is_file():
        raise LogError(f"{path}: no such file")


def run_info(args: argparse.Namespace) -> int:
    _exists(args.file)
    info = inspect(args.file)
    state = "finished" if info.finished else f"UNFINISHED (writer did not close it: {info.truncation})"
    lines = [
        f"file      {info.path}",
        f"state     {state}",
        f"messages  {info.messages}",
        f"start     {_when(info.start_ns)}",
        f"end       {_when(info.end_ns)}",
        f"duration  {info.duration_s:.3f} s",
        "topics",
    ]
    width = max((len(c.topic) for c in info.channels), default=5)
    for c in info.channels:
        rate = f"{c.rate_hz:>9.2f} Hz" if info.duration_s > 0 else "        — Hz"
        lines.append(f"  {c.topic:<{width}}  {c.messages:>8}  {rate}  {c.schema}")
    sys.stdout.write("\n".join(lines) + "\n")
    return ExitCode.OK


def run_check(args: argparse.Namespace) -> int:
    _exists(args.file)
    result = check(args.file)
    if result.ok:
        sys.stdout.write(f"{args.file}: ok ({result.messages} messages valid)\n")
        return ExitCode.OK
    sys.stdout.write(f"{args.file}: {len(result.problems)} problem(s)\n")
    for p in result.problems:
        sys.stdout.write(f"  {p}\n")
    return ExitCode.FAILED


def run_repair(args: argparse.Namespace) -> int:
    _exists(args.file)
    out = args.out or args.file.with_suffix(".repaired.mcap")
    result = repair(args.file, out)
    note = f" (reading stopped at: {result.stopped})" if result.stopped else ""
    sys.stdout.write(f"{out}: {result.messages} messages on {result.channels} channels recovered{note}\n")
    return ExitCode.OK


def run_plot(args: argparse.Namespace) -> int:
    _exists(args.file)
    from gcs.plotting import save_figure
    from gcs.recorder.plot import plot_log

    if args.vehicle is not None:
        _exists(args.vehicle)
    fig = plot_log(args.file, args.vehicle)
    fmt = args.out.suffix.lstrip(".").lower() or "png"
    write_atomic(args.out, lambda tmp: save_figure(fig, tmp, fmt=fmt))
    sys.stdout.write(f"{args.out}\n")
    return ExitCode.OK


def run_export(args: argparse.Namespace) -> int:
    _exists(args.file)
    n = export_csv(args.file, args.topic, args.csv)
    sys.stdout.write(f"{args.csv}: {n} rows\n")
    return ExitCode.OK
