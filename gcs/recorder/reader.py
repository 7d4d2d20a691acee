"""Reading gcs flight logs back: summaries, checks, repair of unfinished or damaged files, export.

Everything here starts from :func:`scan`, which reads a file record by record, each framed by its own
length, and says what it found and where: a file that is not MCAP, empty or cut inside its header is a
:class:`LogError` naming the path and the byte; a finished file (footer and summary) whose records all read
is ``finished``; a file whose writer was killed (no footer) is ``unfinished`` and every complete chunk in it
is readable; a file with a record that is whole but does not read (a chunk failing its CRC, or that does
not decompress) is ``damaged``: that chunk is skipped, the chunks after it are still read.
"""

from __future__ import annotations

import csv
import io
import json
import os
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (
    Channel,
    Chunk,
    DataEnd,
    Header,
    Message,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream
from mcap.writer import CompressionType, Writer

from gcs.atomic import write_atomic
from gcs.errors import GcsError
from gcs.exitcode import ExitCode
from gcs.recorder.writer import known_schemas, schema_text

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LEN = 1 + 8 + 20  # opcode, length, summary_start, summary_offset_start, summary_crc


class LogError(GcsError):
    """A log file cannot be read or does not pass a check (every ``gcs log`` action: exit 1)."""

    exit_code = ExitCode.FAILED


class TruncatedLog(LogError):
    """A file that ends before its first complete record past the header: empty, cut inside the magic or
    the header (what a file being written can look like for a moment: the writer buffers its start)."""


def _name(opcode: int) -> str:
    try:
        return "".join(w.title() for w in Opcode(opcode).name.split("_"))  # "Chunk", "DataEnd"
    except ValueError:
        return f"unknown (opcode 0x{opcode:02x})"


def _why(exc: BaseException) -> str:
    """What went wrong with a record, as a predicate: "fails its CRC (...)", "does not decompress (...)"."""
    if isinstance(exc, CRCValidationError):
        return f"fails its CRC (stored 0x{exc.expected:08x}, computed 0x{exc.actual:08x})"
    text = str(exc)
    if isinstance(exc, _ChunkMismatch):
        return f"does not read: {text}"
    if type(exc).__name__ == "ZstdError":
        return f"does not decompress (zstd: {text.removeprefix('decompression error: ')})"
    return (
        f"does not read ({type(exc).__name__}: {text})" if text else f"does not read ({type(exc).__name__})"
    )


def _open(path: str | Path) -> IO[bytes]:
    try:
        return Path(path).open("rb")
    except OSError as exc:
        raise LogError(f"{path}: cannot open: {exc.strerror or exc}") from None


def probe(path: str | Path) -> int:
    """The size of ``path`` if it can be opened and starts with the MCAP magic, else a located
    :class:`LogError`: no such file, a folder, empty, truncated inside the magic, not MCAP."""
    p = Path(path)
    if p.is_dir():
        raise LogError(f"{p}: is a folder, not an MCAP file")
    if not p.exists():
        raise LogError(f"{p}: no such file")
    with _open(p) as f:
        try:
            head = f.read(len(MAGIC))
            size = os.fstat(f.fileno()).st_size
        except OSError as exc:
            raise LogError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if not head:
        raise TruncatedLog(f"{p}: empty file (0 bytes), not an MCAP file")
    if head != MAGIC:
        if MAGIC.startswith(head):
            raise TruncatedLog(f"{p}: truncated at byte {len(head)} inside the MCAP magic (8 bytes)")
        raise LogError(f"{p}: not an MCAP file (starts with {head!r}; MCAP starts with {MAGIC!r})")
    return size


@dataclass
class Scan:
    """What one pass over a file found. ``damage`` and ``stopped`` say where (byte offsets)."""

    path: str
    size: int
    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)  # every readable message, in file order
    metadata: list[Metadata] = field(default_factory=list)
    statistics: Statistics | None = None
    chunks: int = 0  # chunks read whole
    chunk_indexes: int = 0
    data_end: bool = False  # the data section was read to its DataEnd record
    footer: bool = False  # a footer and the closing magic
    damage: list[str] = field(default_factory=list)  # whole records that do not read, located
    stopped: str | None = None  # why reading ended before the data section's end (a cut file), located

    @property
    def finished(self) -> bool:
        """The writer closed it: the data section, a footer and the closing magic are all there."""
        return self.data_end and self.footer

    @property
    def state(self) -> str:
        return "damaged" if self.damage else "finished" if self.finished else "unfinished"

    def readable(self) -> list[tuple[Message, Channel]]:
        """Messages whose channel is known (from the data section or the summary), in file order."""
        return [(m, self.channels[m.channel_id]) for m in self.messages if m.channel_id in self.channels]

    @property
    def lost(self) -> int | None:
        """Messages the summary counts that cannot be read (None: no summary statistics)."""
        if self.statistics is None:
            return None
        return max(int(self.statistics.message_count) - len(self.readable()), 0)

    def problem(self) -> str | None:
        """One line: what is wrong with the file, or None."""
        if self.damage:
            more = f" (and {len(self.damage) - 1} more problems)" if len(self.damage) > 1 else ""
            return f"damaged: {self.damage[0]}{more}"
        return None if self.stopped is None else f"unfinished: {self.stopped}"


def _records(
    data: bytes, base: int
) -> Iterator[tuple[int, int, int, bytes | None]]:  # (offset, opcode, length, body)
    """Records framed by their length in ``data`` (a file section starting at byte ``base``); a record
    that overruns the section ends it with ``body`` None."""
    pos = 0
    while pos < len(data):
        if len(data) - pos < 9:
            yield base + pos, -1, 9, None
            return
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if length > len(data) - pos - 9:
            yield base + pos, opcode, length, None
            return
        yield base + pos, opcode, length, data[pos + 9 : pos + 9 + length]
        pos += 9 + length


def _read_summary(f: IO[bytes], s: Scan) -> int | None:
    """The footer and the summary section, if the file ends with them; the data section's end offset."""
    if s.size < len(MAGIC) * 2 + _FOOTER_LEN:
        return None
    f.seek(s.size - len(MAGIC))
    if f.read(len(MAGIC)) != MAGIC:
        return None
    footer_at = s.size - len(MAGIC) - _FOOTER_LEN
    f.seek(footer_at)
    raw = f.read(_FOOTER_LEN)
    opcode, length, summary_start, _, summary_crc = struct.unpack("<BQQQI", raw)
    if opcode != Opcode.FOOTER or length != 20:
        s.damage.append(f"the file ends with the MCAP magic but byte {footer_at} is no Footer record")
        return None
    s.footer = True
    if summary_start == 0:
        return footer_at
    if not len(MAGIC) < summary_start <= footer_at:
        s.damage.append(f"the Footer at byte {footer_at} puts the summary at byte {summary_start}, "
                        "outside the file")  # fmt: skip
        return None
    f.seek(summary_start)
    summary = f.read(footer_at - summary_start)
    if summary_crc != 0 and zlib.crc32(raw[:25], zlib.crc32(summary)) != summary_crc:
        s.damage.append(f"the summary section (bytes {summary_start}–{footer_at}) fails its CRC")
        return summary_start
    for pos, opcode, _length, body in _records(summary, summary_start):
        if body is None:
            s.damage.append(f"the summary section: the {_name(opcode)} record at byte {pos} overruns it")
            break
        try:
            r = ReadDataStream(io.BytesIO(body))
            if opcode == Opcode.SCHEMA:
                schema = Schema.read(r)
                s.schemas.setdefault(schema.id, schema)
            elif opcode == Opcode.CHANNEL:
                channel = Channel.read(r)
                s.channels.setdefault(channel.id, channel)
            elif opcode == Opcode.STATISTICS:
                s.statistics = Statistics.read(r)
            elif opcode == Opcode.CHUNK_INDEX:
                s.chunk_indexes += 1
        except Exception as exc:  # a whole record that does not parse
            s.damage.append(f"the summary's {_name(opcode)} record at byte {pos} {_why(exc)}")
    return summary_start


def _take(s: Scan, record: Any) -> None:
    if isinstance(record, Schema):
        s.schemas[record.id] = record
    elif isinstance(record, Channel):
        s.channels[record.id] = record
    elif isinstance(record, Message):
        s.messages.append(record)


class _ChunkMismatch(ValueError):
    pass


def _chunk_records(chunk: Chunk) -> list[Any]:
    """The schema, channel and message records of a chunk, all or nothing: its data must decompress to
    its stated size and CRC, and its stated log-time range must be its messages' (no CRC covers that)."""
    stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    if size != chunk.uncompressed_size:
        raise _ChunkMismatch(f"decompresses to {size} bytes, its header says {chunk.uncompressed_size}")
    records: list[Any] = []
    while stream.count < size:
        opcode = stream.read1()
        length = stream.read8()
        if opcode == Opcode.SCHEMA:
            records.append(Schema.read(stream))
        elif opcode == Opcode.CHANNEL:
            records.append(Channel.read(stream))
        elif opcode == Opcode.MESSAGE:
            records.append(Message.read(stream, length))
        else:
            stream.read(length)
    if stream.count != size:
        raise _ChunkMismatch(f"its records overrun its {size} bytes of data")
    times = [r.log_time for r in records if isinstance(r, Message)]
    if times and (min(times), max(times)) != (chunk.message_start_time, chunk.message_end_time):
        said = f"{chunk.message_start_time}–{chunk.message_end_time}"
        raise _ChunkMismatch(f"its header says log times {said}, its messages span {min(times)}–{max(times)}")
    return records


def _read_data(f: IO[bytes], s: Scan, data_end_at: int | None) -> None:
    """The data section record by record, from the header to the DataEnd record (or where it stops)."""
    limit = data_end_at if data_end_at is not None else s.size
    pos = len(MAGIC)
    crc = zlib.crc32(MAGIC)
    last = "the header"
    chunks_seen = 0
    f.seek(pos)
    while True:
        head = f.read(9) if pos < limit else b""
        if not head:
            if s.footer:
                s.damage.append(f"no DataEnd record before the summary at byte {pos}")
            elif s.header is not None:
                s.stopped = (f"ends at byte {pos} after {last}, without the data end, summary and footer "
                             "a finished file has")  # fmt: skip
            return
        if len(head) < 9:
            if s.header is None:
                raise TruncatedLog(f"{s.path}: truncated at byte {s.size} inside the Header record at byte 8 "
                                   "(in its opcode and length): nothing readable")  # fmt: skip
            s.stopped = f"truncated at byte {s.size} inside the opcode and length of the record at byte {pos}"
            return
        opcode, length = struct.unpack("<BQ", head)
        name = _name(opcode)
        if s.header is None and opcode != Opcode.HEADER:
            raise LogError(f"{s.path}: not an MCAP file: byte 8 is {name}, not the Header record")
        present = limit - pos - 9
        if length > present:
            if s.header is None:
                raise TruncatedLog(f"{s.path}: truncated at byte {s.size} inside the Header record at byte 8 "
                                   f"({length} bytes, {present} present): nothing readable")  # fmt: skip
            if s.footer:
                s.damage.append(f"the {name} record at byte {pos} claims {length} bytes, past the summary "
                                f"at byte {limit}: the data section cannot be framed past it")  # fmt: skip
            else:
                what = f"chunk {chunks_seen + 1}, " if opcode == Opcode.CHUNK else ""
                s.stopped = (f"truncated at byte {s.size} inside the {name} record at byte {pos} "
                             f"({what}{length} bytes, {present} present)")  # fmt: skip
            return
        chunks_seen += opcode == Opcode.CHUNK
        body = f.read(length)
        if opcode == Opcode.DATA_END:
            end = DataEnd.read(ReadDataStream(io.BytesIO(body)))
            if end.data_section_crc not in (0, crc):
                s.damage.append(f"the data section (bytes 0–{pos}) fails its CRC")
            s.data_end = True
            if not s.footer:
                s.stopped = f"truncated at byte {s.size} in the summary (every message is there, no index)"
            return
        crc = zlib.crc32(body, zlib.crc32(head, crc))
        try:
            r = ReadDataStream(io.BytesIO(body))
            if opcode == Opcode.HEADER:
                s.header = Header.read(r)
            elif opcode == Opcode.CHUNK:
                chunk = Chunk.read(r)
                clen = len(chunk.compression.encode())
                (said,) = struct.unpack_from("<Q", body, 32 + clen)
                if not said == len(chunk.data) == length - 40 - clen:
                    raise _ChunkMismatch(f"its data length says {said} bytes, the record holds "
                                         f"{length - 40 - clen}")  # fmt: skip
                for record in _chunk_records(chunk):
                    _take(s, record)
                s.chunks += 1
            elif opcode == Opcode.SCHEMA:
                _take(s, Schema.read(r))
            elif opcode == Opcode.CHANNEL:
                _take(s, Channel.read(r))
            elif opcode == Opcode.MESSAGE:
                _take(s, Message.read(r, length))
            elif opcode == Opcode.METADATA:
                s.metadata.append(Metadata.read(r))
        except Exception as exc:  # a whole record that does not read: skipped, the next one is framed
            if s.header is None:
                raise LogError(f"{s.path}: the Header record at byte 8 {_why(exc)}") from None
            what = f"the {name} record at byte {pos} ({length} bytes)"
            if opcode == Opcode.CHUNK:
                what = f"chunk {chunks_seen} (the Chunk record at byte {pos}, {length} bytes)"
            s.damage.append(f"{what} {_why(exc)}" + ("; its messages are skipped" if opcode == Opcode.CHUNK
                                                     else ""))  # fmt: skip
        last = f"the {name} record at byte {pos}"
        pos += 9 + length


def scan(path: str | Path) -> Scan:
    """Read every record of ``path`` that can be read; a :class:`LogError` if it is no MCAP file at all."""
    s = Scan(str(path), probe(path))
    with _open(path) as f:
        try:
            data_end_at = _read_summary(f, s)
            _read_data(f, s, data_end_at)
        except OSError as exc:
            raise LogError(f"{path}: cannot read: {exc.strerror or exc}") from None
    orphans = sorted({m.channel_id for m in s.messages if m.channel_id not in s.channels})
    if orphans:
        n = sum(1 for m in s.messages if m.channel_id not in s.channels)
        s.damage.append(f"{n} messages on channel ids {orphans} whose Channel record is lost")
    if s.statistics is not None and not s.damage and s.statistics.message_count != len(s.messages):
        s.damage.append(f"the summary counts {s.statistics.message_count} messages, the data section "
                        f"holds {len(s.messages)}")  # fmt: skip
    return s


def readable_scan(path: str | Path) -> Scan:
    """:func:`scan`, and a :class:`LogError` when not one message or channel can be read from it."""
    s = scan(path)
    if not s.channels and not s.messages and not s.finished:
        why = s.problem() or "no complete record"
        raise LogError(f"{path}: {why.removeprefix('unfinished: ')}: no complete chunk, nothing can be "
                       "recovered")  # fmt: skip
    if not s.readable() and s.damage:
        raise LogError(f"{path}: {s.problem()}: no message can be read, nothing can be recovered")
    return s


@dataclass(frozen=True)
class ChannelInfo:
    topic: str
    schema: str
    encoding: str
    messages: int
    first_ns: int | None = None  # the topic's own first and last log times
    last_ns: int | None = None

    @property
    def span_s(self) -> float | None:
        if self.first_ns is None or self.last_ns is None or self.messages < 2:
            return None
        return (self.last_ns - self.first_ns) / 1e9

    @property
    def rate_hz(self) -> float | None:
        """Messages per second over the topic's own span (n - 1 intervals); None for fewer than two
        messages or all at one instant."""
        span = self.span_s
        return (self.messages - 1) / span if span else None


@dataclass
class LogInfo:
    """What a log file holds. ``state``: ``finished``, ``unfinished`` (its writer did not close it) or
    ``damaged`` (a record does not read: ``problem`` says which, where)."""

    path: str
    finished: bool
    messages: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    channels: list[ChannelInfo] = field(default_factory=list)
    stopped: str | None = None  # where reading of an unfinished file ended
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    state: str = "finished"
    problem: str | None = None
    damage: list[str] = field(default_factory=list)
    counted: int | None = None  # the summary's message count
    chunks: int = 0

    @property
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9


def _info(s: Scan) -> LogInfo:
    names = {sid: sc.name for sid, sc in s.schemas.items()}
    counts: dict[int, int] = {}
    first: dict[int, int] = {}
    last: dict[int, int] = {}
    for m in s.messages:
        cid = m.channel_id
        counts[cid] = counts.get(cid, 0) + 1
        first[cid] = min(first.get(cid, m.log_time), m.log_time)
        last[cid] = max(last.get(cid, m.log_time), m.log_time)
    channels = [
        ChannelInfo(
            ch.topic,
            names.get(ch.schema_id, ""),
            ch.message_encoding,
            counts.get(cid, 0),
            first.get(cid),
            last.get(cid),
        )
        for cid, ch in sorted(s.channels.items())
    ]
    readable = [m for m in s.messages if m.channel_id in s.channels]
    times = [m.log_time for m in readable]
    return LogInfo(
        s.path, s.finished, len(readable), min(times, default=None), max(times, default=None), channels,
        s.stopped, [(m.name, dict(m.metadata)) for m in s.metadata], s.state, s.problem(), list(s.damage),
        None if s.statistics is None else int(s.statistics.message_count), s.chunks,
    )  # fmt: skip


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


def inspect(path: str | Path) -> LogInfo:
    """Summary of a log: state, duration, topics with counts, rates over their own spans, schemas."""
    return _info(readable_scan(path))


def iter_records(path: str | Path) -> Iterator[Record]:
    """Readable messages of a finished, unfinished or damaged file, in file order. A file still being
    written gives what it holds so far (nothing while it is empty or no chunk has closed); a file that is
    missing or not MCAP is a :class:`LogError`."""
    try:
        s = scan(path)
    except TruncatedLog:
        return
    names = {sid: sc.name for sid, sc in s.schemas.items()}
    for msg, ch in s.readable():
        yield Record(
            ch.topic, names.get(ch.schema_id, ""), msg.log_time, msg.publish_time, msg.sequence, msg.data
        )


def indexed_messages(path: str | Path) -> int:
    """How many messages a reader that goes by the summary and index (the ``mcap`` package's seeking
    reader, in log-time order, CRCs checked) gets before it stops: 0 for a file without a summary."""
    n = 0
    with _open(path) as f:
        try:
            for _ in make_reader(f, validate_crcs=True).iter_messages():
                n += 1
        except Exception:  # it stops at what it cannot read: what it got so far is the answer
            pass
    return n


# -- writing files -------------------------------------------------------------------------------


def write_file_atomic(path: str | Path, write: Callable[[IO[bytes]], object]) -> None:
    """``write(f)`` into a temporary file beside ``path`` (opened ``w+b``), synced, then renamed into
    place: the file appears whole or not at all; on any error nothing is left behind (OSError: LogError)."""

    def into(tmp: Path) -> None:
        with tmp.open("w+b") as f:
            write(f)

    write_atomic(path, into, LogError)


def _same_file(a: str | Path, b: str | Path) -> bool:
    try:
        return Path(a).resolve() == Path(b).resolve() or os.path.samefile(a, b)
    except OSError:
        return False


def refuse_overwrite(out: str | Path, *inputs: str | Path) -> None:
    for src in inputs:
        if _same_file(out, src):
            raise LogError(f"{out}: is the input {src}; write the output to another file")


# -- check and repair ----------------------------------------------------------------------------


@dataclass(frozen=True)
class RepairResult:
    messages: int  # messages in the repaired file (read back from it)
    channels: int
    stopped: str | None  # where reading of the source stopped (an unfinished file)
    damage: tuple[str, ...] = ()  # records of the source that could not be read
    lost: int | None = None  # messages the source's summary counts that are not recovered
    readable_before: int = 0  # messages a reader going by the source's index gets


def _write_repaired(s: Scan, f: IO[bytes]) -> None:
    writer = Writer(f, compression=CompressionType.ZSTD)
    writer.start(profile=s.header.profile if s.header else "gcs", library="gcs log repair")
    sid_map: dict[int, int] = {}
    for sid, sc in sorted(s.schemas.items()):
        sid_map[sid] = writer.register_schema(name=sc.name, encoding=sc.encoding, data=sc.data)
    cid_map: dict[int, int] = {}
    for cid, ch in sorted(s.channels.items()):
        cid_map[cid] = writer.register_channel(topic=ch.topic, message_encoding=ch.message_encoding,
                                               schema_id=sid_map.get(ch.schema_id, 0),
                                               metadata=dict(ch.metadata))  # fmt: skip
    for md in s.metadata:
        writer.add_metadata(md.name, dict(md.metadata))
    for msg, ch in s.readable():
        writer.add_message(cid_map[ch.id], log_time=msg.log_time, data=msg.data,
                           publish_time=msg.publish_time, sequence=msg.sequence)  # fmt: skip
    writer.finish()


def _count_back(f: IO[bytes]) -> int:
    f.seek(0)
    return sum(1 for _ in make_reader(f, validate_crcs=True).iter_messages(log_time_order=False))


def repair(src: str | Path, dst: str | Path | None) -> RepairResult:
    """Rewrite every readable record of ``src`` (finished, unfinished or damaged) into a complete, indexed
    ``dst``; with ``dst`` None a dry run: the same file is written to memory and read back, nothing on disk.
    A :class:`LogError` when nothing can be recovered."""
    s = readable_scan(src)
    if dst is not None:
        refuse_overwrite(dst, src)
    counted = 0

    def write_and_count(f: IO[bytes]) -> None:  # what a reader gets back from the new file
        nonlocal counted
        _write_repaired(s, f)
        counted = _count_back(f)

    if dst is None:
        write_and_count(io.BytesIO())
    else:
        write_file_atomic(dst, write_and_count)
    return RepairResult(counted, len(s.channels), s.stopped, tuple(s.damage), s.lost, indexed_messages(src))


@dataclass
class CheckResult:
    problems: list[str]
    messages: int
    advice: str | None = None  # what `gcs log repair` would do, decided by a dry run

    @property
    def ok(self) -> bool:
        return not self.problems


def _repair_advice(path: str | Path, s: Scan) -> str:
    """Whether `gcs log repair` recovers more than a reader going by the index gets now: a dry run."""
    try:
        dry = repair(path, None)
    except LogError as exc:
        return f"nothing can be recovered ({exc})"
    if s.finished and not s.damage and s.chunks > 0 and s.chunk_indexes == 0:
        return f"`gcs log repair` writes the same {dry.messages} messages with a chunk index"
    if dry.messages > dry.readable_before or (not s.finished and dry.messages > 0):
        lost = f"; {dry.lost} counted by the summary are lost" if dry.lost else ""
        return (f"`gcs log repair` recovers {dry.messages} messages on {dry.channels} channels into a "
                f"finished, indexed file (an indexed reader gets {dry.readable_before} from this one)"
                f"{lost}")  # fmt: skip
    return (f"nothing more can be recovered: `gcs log repair` would write the same {dry.messages} "
            "messages an indexed reader gets from this file")  # fmt: skip


def check(path: str | Path, *, max_problems: int = 20) -> CheckResult:
    """Structure (readable, finished, indexed, known schemas) and every message against its schema; when
    the structure is not right, whether `gcs log repair` can recover anything (tried, in memory)."""
    import jsonschema

    s = readable_scan(path)
    problems: list[str] = list(s.damage)
    if s.stopped is not None:
        problems.append(f"unfinished (the writer did not close it): {s.stopped}")
    if s.finished and s.chunks > 0 and s.chunk_indexes == 0:
        problems.append("no chunk index")
    if s.lost:
        problems.append(f"{s.lost} of the {s.statistics.message_count if s.statistics else '?'} messages the "
                        "summary counts cannot be read")  # fmt: skip
    advice = _repair_advice(path, s) if problems else None
    known = set(known_schemas())
    validators: dict[str, Any] = {}
    for sc in s.schemas.values():
        if sc.name not in known:
            problems.append(f"schema {sc.name!r} is not a known gcs/Foxglove schema")
        elif sc.encoding != "jsonschema":
            problems.append(f"schema {sc.name!r} has encoding {sc.encoding!r}, expected jsonschema")
        else:
            shipped = json.loads(schema_text(sc.name))
            try:
                same = json.loads(sc.data) == shipped
            except ValueError:
                same = False
            if not same:
                problems.append(f"schema {sc.name!r} differs from the one gcs ships")
            cls = jsonschema.validators.validator_for(shipped)
            validators[sc.name] = cls(shipped)
    names = {sid: sc.name for sid, sc in s.schemas.items()}
    for ch in s.channels.values():
        if ch.message_encoding != "json":
            problems.append(f"channel {ch.topic!r} has encoding {ch.message_encoding!r}, expected json")
    bad = 0
    readable = s.readable()
    for msg, ch in readable:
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
    return CheckResult(problems, len(readable), advice)


# -- export --------------------------------------------------------------------------------------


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


@dataclass(frozen=True)
class ExportResult:
    rows: int
    stopped: str | None  # the source is unfinished: rows up to where reading stopped


def export_topic(path: str | Path, topic: str, out: str | Path) -> ExportResult:
    """Write ``topic``'s messages flattened to CSV (first column ``log_time_ns``). An unfinished file gives
    its complete part; a damaged one is refused (:class:`LogError`: `gcs log repair` it first)."""
    s = readable_scan(path)
    if s.damage:
        raise LogError(f"{path}: {s.problem()}; see `gcs log check {path}` for what can be recovered")
    refuse_overwrite(out, path)
    rows = [
        {"log_time_ns": msg.log_time, **flatten(json.loads(msg.data))}
        for msg, ch in s.readable()
        if ch.topic == topic
    ]
    if not rows:
        topics = sorted({c.topic for c in s.channels.values()})
        raise LogError(f"{path}: no messages on topic {topic!r} (topics: {', '.join(topics)})")
    columns: list[str] = []
    for row in rows:
        for k in row:
            if k not in columns:
                columns.append(k)

    def write(f: IO[bytes]) -> None:
        text = io.TextIOWrapper(f, encoding="utf-8", newline="")
        w = csv.DictWriter(text, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)
        text.flush()
        text.detach()

    write_file_atomic(out, write)
    return ExportResult(len(rows), s.stopped)


def export_csv(path: str | Path, topic: str, out: str | Path) -> int:
    """:func:`export_topic`'s row count."""
    return export_topic(path, topic, out).rows
