"""``gcs log merge``: a flight's log and its bundled vehicle's log as one MCAP file, in log-time order.

The two files are stamped by two clocks. The flight log's ``log_time`` is the flight's clock: in lockstep
the link's (the wall-clock epoch when gcs bound the link, plus the vehicle's time); the vehicle log's is
``gcs sim``'s (the wall-clock epoch when its recorder started, plus the same vehicle time). Both run at the
vehicle's rate, but their epochs differ by the vehicle process's start-up: ~0.7 s measured, never zero.
Merging them as recorded would misalign every vehicle message by that much, so the offset is measured:
every MAVLink message the two logs both hold (the same wire bytes, once in each: what one side sent and the
other received) gives one difference of log times, and the median of those is the offset (its spread says
how constant it is). By default the vehicle log's times (``log_time``, ``publish_time`` and in-message
``timestamp`` stamps) are moved onto the flight log's time base; ``align=False`` keeps them as recorded.
With no message in common the offset cannot be measured: times are kept, and the result says so.
"""

from __future__ import annotations

import base64
import json
import statistics
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.reader import make_reader
from mcap.records import Channel, Message
from mcap.writer import CompressionType, Writer

from gcs import __version__
from gcs.recorder.reader import LogError, Scan, readable_scan, refuse_overwrite, write_file_atomic

MAVLINK_SCHEMA = "gcs.MavlinkMessage"
MIN_PAIRS = 10  # fewer messages in common: no offset is claimed


def vehicle_log_for(flight: str | Path) -> Path:
    """The bundled vehicle's log beside a flight log: ``<stem>-vehicle.mcap``."""
    p = Path(flight)
    return p.with_name(f"{p.stem}-vehicle{p.suffix or '.mcap'}")


@dataclass(frozen=True)
class Offset:
    """How far the vehicle log's clock reads ahead of the flight log's (ns; negative: behind)."""

    offset_ns: int  # the median over ``pairs`` messages both logs hold
    pairs: int
    p01_ns: int  # the spread of the differences: 1st and 99th percentiles
    p99_ns: int

    def describe(self) -> str:
        ahead = "ahead of" if self.offset_ns >= 0 else "behind"
        return (f"the vehicle log's clock reads {abs(self.offset_ns) / 1e9:.3f} s {ahead} the flight log's "
                f"(median over {self.pairs} MAVLink messages in both logs; 1–99 %: "
                f"{self.p01_ns / 1e9:.3f}…{self.p99_ns / 1e9:.3f} s)")  # fmt: skip


@dataclass(frozen=True)
class MergeResult:
    out: Path
    messages: int  # read back from ``out``
    inputs: tuple[int, int]  # messages of the flight and the vehicle log
    channels: int
    schemas: int
    metadata: int
    offset: Offset | None  # None: no message in common, the time bases could not be compared
    shift_ns: int  # added to every vehicle log time (0: kept as recorded)
    shared_topics: tuple[str, ...] = field(default=())


def _schema_names(s: Scan) -> dict[int, str]:
    return {sid: sc.name for sid, sc in s.schemas.items()}


def _wire_times(s: Scan) -> dict[bytes, int]:
    """Log time of every MAVLink frame that occurs once in the log, keyed by its wire bytes."""
    names = _schema_names(s)
    seen: dict[bytes, int] = {}
    twice: set[bytes] = set()
    for msg, ch in s.readable():
        if names.get(ch.schema_id) != MAVLINK_SCHEMA:
            continue
        try:
            raw = base64.b64decode(json.loads(msg.data)["raw_b64"])
        except (ValueError, KeyError, TypeError):
            continue
        if raw in seen:
            twice.add(raw)
        seen[raw] = msg.log_time
    for raw in twice:
        del seen[raw]
    return seen


def estimate_offset(flight: Scan, vehicle: Scan) -> Offset | None:
    """The vehicle log's clock minus the flight log's, from the MAVLink frames both hold (None: fewer
    than ``MIN_PAIRS`` in common)."""
    a, b = _wire_times(flight), _wire_times(vehicle)
    diffs = sorted(b[k] - a[k] for k in a.keys() & b.keys())
    if len(diffs) < MIN_PAIRS:
        return None
    n = len(diffs)
    return Offset(
        int(statistics.median_low(diffs)), n, diffs[int(0.01 * (n - 1))], diffs[int(0.99 * (n - 1))]
    )


def _shift_stamps(value: Any, shift_ns: int) -> Any:
    """Every ``timestamp`` ``{sec, nsec}`` in a decoded message, moved by ``shift_ns``."""
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if (k == "timestamp" and isinstance(v, dict) and set(v) == {"sec", "nsec"}
                    and all(isinstance(x, int) for x in v.values())):  # fmt: skip
                sec, nsec = divmod(v["sec"] * 1_000_000_000 + v["nsec"] + shift_ns, 1_000_000_000)
                out[k] = {"sec": sec, "nsec": nsec}
            else:
                out[k] = _shift_stamps(v, shift_ns)
        return out
    if isinstance(value, list):
        return [_shift_stamps(v, shift_ns) for v in value]
    return value


def _shifted(data: bytes, shift_ns: int) -> bytes:
    if shift_ns == 0 or b'"timestamp"' not in data:
        return data
    try:
        value = json.loads(data)
    except ValueError:
        return data
    return json.dumps(_shift_stamps(value, shift_ns), separators=(",", ":")).encode()


def _schema_key(s: Scan, ch: Channel) -> tuple[str, str, bytes] | None:
    sc = s.schemas.get(ch.schema_id)
    return None if sc is None else (sc.name, sc.encoding, bytes(sc.data))


def _describe(key: tuple[str, str, bytes] | None, encoding: str) -> str:
    return "no schema" if key is None else f"schema {key[0]!r} ({key[1]}, {len(key[2])} bytes, {encoding})"


def _check_topics(logs: list[tuple[str, Scan]]) -> tuple[str, ...]:
    """Topics in both logs must have the same schemas and encodings (then they are one channel)."""
    (name_a, a), (name_b, b) = logs

    def keys(s: Scan) -> dict[str, set[tuple[Any, str]]]:
        out: dict[str, set[tuple[Any, str]]] = {}
        for ch in s.channels.values():
            out.setdefault(ch.topic, set()).add((_schema_key(s, ch), ch.message_encoding))
        return out

    ka, kb = keys(a), keys(b)
    shared = sorted(ka.keys() & kb.keys())
    for topic in shared:
        if ka[topic] != kb[topic]:
            da = ", ".join(sorted(_describe(k, e) for k, e in ka[topic]))
            db = ", ".join(sorted(_describe(k, e) for k, e in kb[topic]))
            raise LogError(f"topic {topic!r} is in both logs with different schemas: {name_a} has {da}, "
                           f"{name_b} has {db}; nothing was written")  # fmt: skip
    return tuple(shared)


def _finished(path: Path, what: str) -> Scan:
    s = readable_scan(path)
    if s.state != "finished":
        raise LogError(f"{path}: the {what} log is {s.problem()}; merge takes finished files: "
                       f"`gcs log repair {path}` first")  # fmt: skip
    return s


def merge_logs(
    flight: str | Path, vehicle: str | Path | None, out: str | Path, *, align: bool = True
) -> MergeResult:
    """Merge ``flight`` and ``vehicle`` (default: :func:`vehicle_log_for`) into ``out``, written
    atomically: every schema, channel (a topic in both with the same schema is one channel), message and
    metadata record of both, in log-time order, and a ``gcs.merge`` metadata record saying what was done.
    ``align``: move the vehicle log onto the flight log's time base (see the module's doc)."""
    fpath = Path(flight)
    vpath = vehicle_log_for(fpath) if vehicle is None else Path(vehicle)
    if not vpath.exists() and vehicle is None:
        raise LogError(f"{vpath}: no such file (the vehicle log beside {fpath}; name it: "
                       "gcs log merge FLIGHT VEHICLE -o OUT)")  # fmt: skip
    refuse_overwrite(vpath, fpath)
    refuse_overwrite(out, fpath, vpath)
    fs, vs = _finished(fpath, "flight"), _finished(vpath, "vehicle")
    shared = _check_topics([(str(fpath), fs), (str(vpath), vs)])
    offset = estimate_offset(fs, vs)
    shift = -offset.offset_ns if (align and offset is not None) else 0
    fn, vn = len(fs.readable()), len(vs.readable())
    meta = {
        "flight": str(fpath), "vehicle": str(vpath), "flight_messages": str(fn), "vehicle_messages": str(vn),
        "vehicle_shift_ns": str(shift), "aligned": str(align and offset is not None).lower(),
        "offset_ns": "" if offset is None else str(offset.offset_ns),
        "offset_pairs": "0" if offset is None else str(offset.pairs),
        "offset_p01_p99_ns": "" if offset is None else f"{offset.p01_ns} {offset.p99_ns}",
        "library": f"gcs {__version__}",
    }  # fmt: skip
    counted = 0
    ids: dict[str, int] = {}

    def write(f: IO[bytes]) -> None:
        nonlocal counted
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(
            profile=fs.header.profile if fs.header else "gcs", library=f"gcs {__version__} log merge"
        )
        schema_ids: dict[tuple[str, str, bytes], int] = {}
        channel_ids: dict[tuple[str, Any, str], int] = {}
        cmap: list[dict[int, int]] = []
        for s in (fs, vs):
            local: dict[int, int] = {}
            for cid, ch in sorted(s.channels.items()):
                key = _schema_key(s, ch)
                sid = 0
                if key is not None:
                    if key not in schema_ids:
                        schema_ids[key] = writer.register_schema(name=key[0], encoding=key[1], data=key[2])
                    sid = schema_ids[key]
                ckey = (ch.topic, key, ch.message_encoding)
                if ckey not in channel_ids:
                    channel_ids[ckey] = writer.register_channel(
                        topic=ch.topic, message_encoding=ch.message_encoding, schema_id=sid,
                        metadata=dict(ch.metadata),
                    )  # fmt: skip
                local[cid] = channel_ids[ckey]
            cmap.append(local)
        for s in (fs, vs):
            for md in s.metadata:
                writer.add_metadata(md.name, dict(md.metadata))
        writer.add_metadata("gcs.merge", meta)
        for k, msg, channel in _in_time_order(fs, vs, shift):
            writer.add_message(cmap[k][msg.channel_id], log_time=msg.log_time + channel,
                               data=_shifted(msg.data, channel), publish_time=msg.publish_time + channel,
                               sequence=msg.sequence)  # fmt: skip
        writer.finish()
        ids["schemas"], ids["channels"] = len(schema_ids), len(channel_ids)
        f.seek(0)
        counted = sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages(log_time_order=False))

    write_file_atomic(out, write)
    if counted != fn + vn:  # never seen; the file is there, but it must not pass for a whole merge
        raise LogError(f"{out}: holds {counted} messages, not the {fn} + {vn} of its inputs")
    metadata = len(fs.metadata) + len(vs.metadata) + 1
    return MergeResult(Path(out), counted, (fn, vn), ids["channels"], ids["schemas"], metadata, offset, shift,
                       shared)  # fmt: skip


def _in_time_order(fs: Scan, vs: Scan, shift: int) -> Iterator[tuple[int, Message, int]]:
    """(input index, message, time shift) of both logs by log time (then flight first, then file order)."""
    items: list[tuple[int, int, int, Message]] = []
    for k, (s, dt) in enumerate(((fs, 0), (vs, shift))):
        items.extend((m.log_time + dt, k, i, m) for i, (m, _) in enumerate(s.readable()))
    items.sort(key=lambda x: (x[0], x[1], x[2]))
    for _, k, _, m in items:
        yield k, m, (0 if k == 0 else shift)


__all__ = ["MergeResult", "Offset", "estimate_offset", "merge_logs", "vehicle_log_for"]
