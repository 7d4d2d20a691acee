"""``gcs log``: inspect, check, repair, plot, export and merge MCAP flight logs.

Every action reads its file(s) with :mod:`gcs.recorder.reader` first: a file that is not MCAP, is empty or
cannot be read is one located line (``PATH: what, where``) on stderr and exit 1 (``ExitCode.FAILED``, as
for any unreadable log); so is a damaged file for ``info`` and ``export``, after what could be read.
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
from pathlib import Path

from gcs.cli.output import write_atomic
from gcs.exitcode import ExitCode


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("log", help="inspect, check, repair, plot, export and merge flight logs",
                       description=__doc__)  # fmt: skip
    logs = p.add_subparsers(dest="log_command", required=True, metavar="ACTION")
    info = logs.add_parser("info", help="state, duration, topics with counts, rates and schemas")
    info.add_argument("file", type=Path)
    info.set_defaults(run=run_info)
    chk = logs.add_parser("check", help="structural check and per-message schema validation")
    chk.add_argument("file", type=Path)
    chk.set_defaults(run=run_check)
    rep = logs.add_parser("repair", help="rewrite an unfinished or damaged file into a complete, indexed one")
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
    lay = logs.add_parser("layout", help="the Foxglove layout for these logs (3D, map, events, plots)")
    lay.add_argument("-o", "--out", type=Path, help="write it here (default: standard output)")
    lay.set_defaults(run=run_layout)
    exp = logs.add_parser("export", help="a topic's messages flattened to CSV")
    exp.add_argument("file", type=Path)
    exp.add_argument("--topic", required=True)
    exp.add_argument("--csv", type=Path, required=True)
    exp.set_defaults(run=run_export)
    mrg = logs.add_parser(
        "merge", help="a flight log and its bundled vehicle's log as one file, in log-time order",
        description="Merge FLIGHT and VEHICLE (default: FLIGHT's sibling <stem>-vehicle.mcap) into OUT: "
        "every schema, channel, message and metadata record of both, in log-time order. The vehicle log "
        "is stamped by the vehicle's clock, whose epoch differs from the flight log's: the offset is "
        "measured from the MAVLink messages both hold and the vehicle's times are moved onto the flight "
        "log's (--keep-times: as recorded).",
    )  # fmt: skip
    mrg.add_argument("file", type=Path, metavar="FLIGHT")
    mrg.add_argument("vehicle", type=Path, nargs="?", metavar="VEHICLE")
    mrg.add_argument("-o", "--out", type=Path, required=True)
    mrg.add_argument("--keep-times", action="store_true",
                     help="the vehicle log's times as recorded, not moved onto the flight's")  # fmt: skip
    mrg.set_defaults(run=run_merge)


def _when(t_ns: int | None) -> str:
    if t_ns is None:
        return "—"
    return dt.datetime.fromtimestamp(t_ns / 1e9, tz=dt.UTC).isoformat(timespec="milliseconds")


def _exists(path: Path) -> None:
    """The check every action shares: the file exists, is MCAP, and something in it can be read."""
    from gcs.recorder.reader import readable_scan

    readable_scan(path)


def run_info(args: argparse.Namespace) -> int:
    from gcs.recorder.reader import inspect

    info = inspect(args.file)
    state = {
        "finished": "finished",
        "unfinished": f"UNFINISHED (the writer did not close it: {info.stopped})",
        "damaged": f"DAMAGED ({(info.problem or '').removeprefix('damaged: ')})",
    }[info.state]
    counted = (
        ""
        if info.counted is None or info.counted == info.messages
        else f" (the summary counts {info.counted})"
    )
    lines = [
        f"file      {info.path}",
        f"state     {state}",
        f"messages  {info.messages}{counted}",
        f"start     {_when(info.start_ns)}",
        f"end       {_when(info.end_ns)}",
        f"duration  {info.duration_s:.3f} s",
    ]
    lines += [
        f"metadata  {name}: " + ", ".join(f"{k}={v}" for k, v in md.items()) for name, md in info.metadata
    ]
    width = max((len(c.topic) for c in info.channels), default=5)
    lines.append(f"{'topics':<{width + 2}}  {'messages':>8}  {'rate':>12}  {'span':>10}  schema")
    for c in info.channels:
        rate = "—" if c.rate_hz is None else f"{c.rate_hz:.2f} Hz"
        span = "—" if c.span_s is None else f"{c.span_s:.3f} s"
        lines.append(f"  {c.topic:<{width}}  {c.messages:>8}  {rate:>12}  {span:>10}  {c.schema}")
    sys.stdout.write("\n".join(lines) + "\n")
    if info.state == "damaged":
        for d in info.damage:
            sys.stderr.write(f"gcs log: {info.path}: damaged: {d}\n")
        return ExitCode.FAILED
    return ExitCode.OK


def run_check(args: argparse.Namespace) -> int:
    from gcs.recorder.reader import check

    result = check(args.file)
    if result.ok:
        sys.stdout.write(f"{args.file}: ok ({result.messages} messages valid)\n")
        return ExitCode.OK
    sys.stdout.write(f"{args.file}: {len(result.problems)} problem(s)\n")
    for p in result.problems:
        sys.stdout.write(f"  {p}\n")
    if result.advice:
        sys.stdout.write(f"  {result.advice}\n")
    return ExitCode.FAILED


def run_repair(args: argparse.Namespace) -> int:
    from gcs.recorder.reader import repair

    out = args.out or args.file.with_suffix(".repaired.mcap")
    result = repair(args.file, out)
    notes = [f"reading stopped: {result.stopped}"] if result.stopped else []
    notes += [f"skipped: {d}" for d in result.damage]
    if result.lost:
        notes.append(f"{result.lost} messages the summary counts are lost")
    sys.stdout.write(f"{out}: {result.messages} messages on {result.channels} channels recovered\n")
    for n in notes:
        sys.stdout.write(f"  {n}\n")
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


def run_layout(args: argparse.Namespace) -> int:
    from gcs.recorder.layout import layout_json

    text = layout_json()
    if args.out is None:
        sys.stdout.write(text)
        return ExitCode.OK
    write_atomic(args.out, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    sys.stdout.write(f"{args.out}\n")
    return ExitCode.OK


def run_export(args: argparse.Namespace) -> int:
    from gcs.recorder.reader import export_topic

    result = export_topic(args.file, args.topic, args.csv)
    note = (
        f" (the file is unfinished: rows up to where reading stopped, {result.stopped})"
        if result.stopped
        else ""
    )
    sys.stdout.write(f"{args.csv}: {result.rows} rows{note}\n")
    return ExitCode.OK


def run_merge(args: argparse.Namespace) -> int:
    from gcs.recorder.merge import merge_logs

    r = merge_logs(args.file, args.vehicle, args.out, align=not args.keep_times)
    fn, vn = r.inputs
    lines = [f"{r.out}: {r.messages} messages ({fn} + {vn}) on {r.channels} channels, {r.schemas} schemas, "
             f"{r.metadata} metadata records, in log-time order"]  # fmt: skip
    if r.shared_topics:
        lines.append(f"  topics in both logs, merged as one channel each: {', '.join(r.shared_topics)}")
    if r.offset is None:
        lines.append("  time bases NOT compared: the logs share no MAVLink message; the vehicle log's times "
                     "are kept as recorded and may be offset from the flight log's")  # fmt: skip
    elif r.shift_ns:
        lines.append(f"  {r.offset.describe()}: its times are moved by {r.shift_ns / 1e9:+.3f} s onto the "
                     "flight log's")  # fmt: skip
    else:
        lines.append(f"  {r.offset.describe()}: times kept as recorded (--keep-times)")
    sys.stdout.write("\n".join(lines) + "\n")
    return ExitCode.OK
