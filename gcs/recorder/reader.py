"""Reading gcs flight logs back: summaries, checks, repair of unfinished files, export.

A finished file has a footer and a summary (statistics, chunk indexes); a seeking reader uses them. A file
whose writer was killed has neither, so everything here can also stream-read the records in file order
and stop cleanly at the first incomplete one: every complete chunk is readable.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from gcs.errors import GcsError
from gcs.exitcode import ExitCode
from gcs.recorder.writer import known_schemas, schema_text


class LogError(GcsError):
    """A log file cannot be read or does not pass a check."""

    exit_code = ExitCode.FAILED


@dataclass(frozen=True)
class ChannelInfo:
    topic: str
    schema: str
    encoding: str
    messages: int
    rate_hz: float


@dataclass
class LogInfo:
    """What a log file holds. ``finished`` is False for a file whose writer did not close it."""

    path: str
    finished: bool
    messages: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    channels: list[ChannelInfo] = field(default_factory=list)
    truncation: str | None = None  # why stream reading stopped early (an unfinished file)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9


@dataclass(frozen=True)
class Record:
    """One message with its channel and schema names, in file order."""

    topic: str
    schema: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes

    def decoded(self) -> Any:
        return json.loads(self.data)


def _open(path: str | Path) -> Any:
    try:
        return Path(path).open("rb")
    except OSError as exc:
        raise LogError(f"{path}: cannot open: {exc.strerror or exc}") from None


def stream_records(
    path: str | Path,
) -> tuple[list[Schema], list[Channel], list[tuple[Message, Channel]], str | None]:
    """Every complete schema, channel and message record in file order, and why reading stopped early."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[tuple[Message, Channel]] = []
    stopped: str | None = None
    with _open(path) as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is not None:
                        messages.append((record, channel))
        except Exception as exc:  # any truncation or corruption ends the readable part
            stopped = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return list(schemas.values()), list(channels.values()), messages, stopped


def iter_records(path: str | Path) -> Iterator[Record]:
    """Messages of a finished or unfinished file, in file order."""
    schemas, _, messages, _ = stream_records(path)
    names = {s.id: s.name for s in schemas}
    for msg, ch in messages:
        yield Record(
            ch.topic, names.get(ch.schema_id, ""), msg.log_time, msg.publish_time, msg.sequence, msg.data
        )


def inspect(path: str | Path) -> LogInfo:
    """Summary of a log: duration, topics with counts, rates and schemas; whether it was finished."""
    summary = None
    with _open(path) as f:
        try:
            reader = make_reader(f)
            summary = reader.get_summary()
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()} if summary else {}
        except Exception:
            summary = None
            metadata = {}
    if summary is not None and summary.statistics is not None:
        stats = summary.statistics
        duration = max((stats.message_end_time - stats.message_start_time) / 1e9, 1e-9)
        channels = [
            ChannelInfo(
                ch.topic,
                summary.schemas[ch.schema_id].name if ch.schema_id in summary.schemas else "",
                ch.message_encoding,
                int(stats.channel_message_counts.get(cid, 0)),
                stats.channel_message_counts.get(cid, 0) / duration,
            )
            for cid, ch in sorted(summary.channels.items())
        ]
        return LogInfo(
            str(path), True, int(stats.message_count), int(stats.message_start_time),
            int(stats.message_end_time), channels, None, metadata,
        )  # fmt: skip
    schemas, channels_l, messages, stopped = stream_records(path)
    names = {s.id: s.name for s in schemas}
    counts: dict[int, int] = {}
    times = [m.log_time for m, _ in messages]
    for m, _ in messages:
        counts[m.channel_id] = counts.get(m.channel_id, 0) + 1
    start, end = (min(times), max(times)) if times else (None, None)
    duration = max(((end or 0) - (start or 0)) / 1e9, 1e-9)
    channels = [
        ChannelInfo(
            ch.topic,
            names.get(ch.schema_id, ""),
            ch.message_encoding,
            counts.get(ch.id, 0),
            counts.get(ch.id, 0) / duration,
        )
        for ch in sorted(channels_l, key=lambda c: c.id)
    ]
    return LogInfo(str(path), False, len(messages), start, end, channels, stopped or "no summary")


@dataclass
class CheckResult:
    problems: list[str]
    messages: int

    @property
    def ok(self) -> bool:
        return not self.problems


def check(path: str | Path, *, max_problems: int = 20) -> CheckResult:
    """Structure (readable, finished, indexed, known schemas) and every message against its schema."""
    import jsonschema

    problems: list[str] = []
    info = inspect(path)
    if not info.finished:
        problems.append(f"unfinished file (no summary/index; {info.truncation}); `gcs log repair` can fix it")
    else:
        with _open(path) as f:
            summary = make_reader(f).get_summary()
        if summary is None or not summary.chunk_indexes:
            problems.append("no chunk index")
    known = set(known_schemas())
    validators: dict[str, Any] = {}
    schemas, channels, messages, stopped = stream_records(path)
    if stopped and info.finished:
        problems.append(f"records end early: {stopped}")
    for s in schemas:
        if s.name not in known:
            problems.append(f"schema {s.name!r} is not a known gcs/Foxglove schema")
        elif s.encoding != "jsonschema":
            problems.append(f"schema {s.name!r} has encoding {s.encoding!r}, expected jsonschema")
        else:
            shipped = json.loads(schema_text(s.name))
            if json.loads(s.data) != shipped:
                problems.append(f"schema {s.name!r} differs from the one gcs ships")
            cls = jsonschema.validators.validator_for(shipped)
            validators[s.name] = cls(shipped)
    names = {s.id: s.name for s in schemas}
    for ch in channels:
        if ch.message_encoding != "json":
            problems.append(f"channel {ch.topic!r} has encoding {ch.message_encoding!r}, expected json")
    bad = 0
    for msg, ch in messages:
        validator = validators.get(names.get(ch.schema_id, ""))
        try:
            value = json.loads(msg.data)
        except ValueError as exc:
            bad += 1
            if len(problems) < max_problems:
                problems.append(f"{ch.topic} message {msg.sequence}: not JSON ({exc})")
            continue
        if validator is None:
            continue
        error = next(iter(validator.iter_errors(value)), None)
        if error is not None:
            bad += 1
            if len(problems) < max_problems:
                where = "/".join(str(p) for p in error.absolute_path) or "(root)"
                problems.append(f"{ch.topic} message {msg.sequence}: {where}: {error.message}")
    if bad > 0 and len(problems) >= max_problems:
        problems.append(f"... {bad} invalid messages in all")
    return CheckResult(problems, len(messages))


@dataclass(frozen=True)
class RepairResult:
    messages: int
    channels: int
    stopped: str | None


def repair(src: str | Path, dst: str | Path) -> RepairResult:
    """Rewrite every complete record of ``src`` (finished or not) into a complete, indexed ``dst``."""
    schemas, channels, messages, stopped = stream_records(src)
    if not channels:
        raise LogError(f"{src}: nothing to recover (no complete chunk; {stopped or 'empty file'})")
    tmp = Path(str(dst) + ".part")
    try:
        with tmp.open("wb") as f:
            writer = Writer(f, compression=CompressionType.ZSTD)
            writer.start(profile="gcs", library="gcs log repair")
            sid_map: dict[int, int] = {}
            for s in schemas:
                sid_map[s.id] = writer.register_schema(name=s.name, encoding=s.encoding, data=s.data)
            cid_map: dict[int, int] = {}
            for ch in channels:
                cid_map[ch.id] = writer.register_channel(
                    topic=ch.topic,
                    message_encoding=ch.message_encoding,
                    schema_id=sid_map.get(ch.schema_id, 0),
                    metadata=dict(ch.metadata),
                )
            for msg, ch in messages:
                writer.add_message(cid_map[ch.id], log_time=msg.log_time, data=msg.data,
                                   publish_time=msg.publish_time, sequence=msg.sequence)  # fmt: skip
            writer.finish()
        tmp.replace(dst)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise LogError(f"{dst}: cannot write: {exc.strerror or exc}") from None
    return RepairResult(len(messages), len(channels), stopped)


def flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    """Nested JSON as flat columns: ``pose.position.x``, ``q_wxyz.0``..."""
    out: dict[str, Any] = {}
    if isinstance(value, dict):
        for k, v in value.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out.update(flatten(v, f"{prefix}.{i}" if prefix else str(i)))
    else:
        out[prefix or "value"] = value
    return out


def export_csv(path: str | Path, topic: str, out: str | Path) -> int:
    """Write ``topic``'s messages flattened to CSV (first column ``log_time_ns``); returns the row count."""
    rows = [
        {"log_time_ns": r.log_time_ns, **flatten(r.decoded())} for r in iter_records(path) if r.topic == topic
    ]
    if not rows:
        topics = sorted({c.topic for c in inspect(path).channels})
        raise LogError(f"{path}: no messages on topic {topic!r} (topics: {', '.join(topics)})")
    columns: list[str] = []
    for row in rows:
        for k in row:
            if k not in columns:
                columns.append(k)
    tmp = Path(str(out) + ".part")
    try:
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=columns)
            w.writeheader()
            w.writerows(rows)
        tmp.replace(out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise LogError(f"{out}: cannot write: {exc.strerror or exc}") from None
    return len(rows)
