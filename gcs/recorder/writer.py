"""The MCAP flight recorder: JSON messages with JSON-Schema schemas in zstd chunks, flushed on a timer.

``Recorder.write`` only puts a tuple on a queue (the setpoint loop never waits for encoding or disk); a
writer thread encodes JSON, registers schemas and channels on first use and writes. Every
``flush_interval_s`` (1 s) it closes the open chunk and flushes the file, so a writer killed with SIGKILL
loses at most about that much; ``close`` (also on Ctrl-C and SIGTERM through the CLI) drains the queue and
finishes the file with its summary and index. A failure in the writer thread (disk full, ...) is raised by
the next ``write`` or ``close`` as :class:`RecorderError`.

With a ``live`` sink (:class:`LiveSink`: :class:`gcs.recorder.live.LiveServer`, the live view), the writer
thread also hands it every message it has written — topic, schema name and text, the encoded JSON, the log
time — so the setpoint loop pays nothing more for it. A sink that fails is dropped (``live_error``); the
recording goes on.
"""

from __future__ import annotations

import json
import os
import queue
import threading
import time
from importlib import resources
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Protocol

from mcap.writer import CompressionType, Writer

from gcs import __version__
from gcs.clock import Clock
from gcs.errors import GcsError
from gcs.exitcode import ExitCode

PROFILE = "gcs"
_STOP = object()


class RecorderError(GcsError):
    """The flight log cannot be written (path, permissions, disk)."""

    exit_code = ExitCode.FAILED


PROBE_BYTES = 64 * 1024  # written (and removed) in the log's folder before a flight


def check_log_path(path: str | Path, *, need_bytes: int = 0) -> None:
    """Refuse a flight log path before anything flies (:class:`RecorderError`), leaving nothing behind.

    Refused: a folder, something that is not a regular file (``/dev/full``, a pipe), a missing folder or
    one that is a file (``notes.txt/flight.mcap``), a folder where a file cannot be created and written
    (permissions, a read-only or special file system: ``PROBE_BYTES`` are written, synced and removed, so
    this holds for root too), and a file system with less than ``need_bytes`` free for unprivileged users.
    """
    p = Path(path)
    if p.is_dir():
        raise RecorderError(f"{p}: is a folder; give the flight log a file name, e.g. {p / 'flight.mcap'}")
    if p.exists() and not p.is_file():
        raise RecorderError(f"{p}: is not a regular file (a device or a pipe); the flight log must be a file")
    folder = p.parent
    if not folder.exists():
        raise RecorderError(f"{p}: folder {folder} does not exist")
    if not folder.is_dir():
        raise RecorderError(f"{p}: {folder} is not a folder")
    probe = folder / f".{p.name}.{os.getpid()}.probe"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            left = memoryview(b"\0" * PROBE_BYTES)
            while left:  # a short write (a file size limit reached) is followed by the failing one
                left = left[os.write(fd, left) :]
            os.fsync(fd)
        finally:
            os.close(fd)
            probe.unlink(missing_ok=True)
    except OSError as exc:
        raise RecorderError(f"{p}: cannot write in {folder}: {exc.strerror or exc}") from None
    if need_bytes > 0:
        st = os.statvfs(folder)
        free = st.f_bavail * st.f_frsize
        if free < need_bytes:
            raise RecorderError(f"{p}: the file system of {folder} has {free / 1e6:.1f} MB free; this "
                                f"flight's logs need about {need_bytes / 1e6:.1f} MB")  # fmt: skip


def schema_text(name: str) -> bytes:
    """The JSON Schema shipped for message type ``name`` (``foxglove.PoseInFrame``, ``gcs.Setpoint``, ...)."""
    path = resources.files("gcs.recorder") / "schemas" / f"{name}.json"
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise KeyError(f"no schema named {name!r}") from None


def known_schemas() -> list[str]:
    """Names of every schema the recorder ships."""
    folder = resources.files("gcs.recorder") / "schemas"
    return sorted(p.name[: -len(".json")] for p in folder.iterdir() if p.name.endswith(".json"))


class LiveSink(Protocol):
    """Where the recorder's writer thread tees every message it has written (the live view)."""

    def publish(self, topic: str, schema: str, schema_data: bytes, data: bytes, log_time_ns: int) -> None:
        """``data``: the message's JSON as written to the file; ``schema_data``: its schema's JSON Schema."""


class Recorder:
    """One MCAP file being written. Use as a context manager, or call :meth:`close`.

    path : the file (created or truncated). clock : gives ``log_time`` (Unix-epoch ns) when a write names
    none. flush_interval_s : the crash-loss window. chunk_size : bytes per chunk before it closes by size.
    live : a :class:`LiveSink` that also gets every message written, from the writer thread (left running).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        clock: Clock,
        flush_interval_s: float = 1.0,
        chunk_size: int = 1 << 20,
        metadata: dict[str, str] | None = None,
        live: LiveSink | None = None,
    ) -> None:
        self.path = Path(path)
        self.clock = clock
        self.flush_interval_s = flush_interval_s
        try:
            self._file: IO[bytes] = self.path.open("wb")
        except OSError as exc:
            raise RecorderError(f"{self.path}: cannot write the flight log: {exc.strerror or exc}") from None
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library=f"gcs {__version__}")
        if metadata:
            self._writer.add_metadata("gcs", {str(k): str(v) for k, v in metadata.items()})
        self._schemas: dict[str, int] = {}
        self._schema_data: dict[str, bytes] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._error: BaseException | None = None
        self._closed = False
        self.written = 0  # messages handed to the mcap writer
        self.flushes = 0
        self.flushed_messages = 0  # messages in closed, flushed chunks: what survives a SIGKILL
        self.live = live
        self.live_error: BaseException | None = None  # why the live sink was dropped
        self._thread = threading.Thread(target=self._run, name="gcs-recorder", daemon=True)
        self._thread.start()

    # -- the hot path ----------------------------------------------------------------------------
    def write(
        self, topic: str, schema: str, message: dict[str, Any] | bytes, log_time_ns: int | None = None
    ) -> None:
        """Queue ``message`` (a JSON-able dict, or JSON bytes) on ``topic`` with schema ``schema``."""
        if self._error is not None:
            raise RecorderError(f"{self.path}: the flight log failed: {self._error}")
        if self._closed:
            raise RecorderError(f"{self.path}: the recorder is closed")
        self._queue.put((topic, schema, message, self.clock.now_ns() if log_time_ns is None else log_time_ns))

    # -- lifecycle -------------------------------------------------------------------------------
    def close(self) -> None:
        """Write everything queued, then finish the file (summary, index). Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(_STOP)
        self._thread.join()
        try:
            if self._error is None:
                self._writer.finish()
        except OSError as exc:  # the disk filled up with the summary and index
            self._error = exc
        finally:
            try:
                self._file.close()  # flushes what is buffered: may fail the same way
            except OSError as exc:
                self._error = self._error or exc
        if self._error is not None:
            raise RecorderError(f"{self.path}: the flight log failed: {self._error}")

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- the writer thread -----------------------------------------------------------------------
    def _channel(self, topic: str, schema: str) -> int:
        key = f"{topic}\0{schema}"
        cid = self._channels.get(key)
        if cid is None:
            sid = self._schemas.get(schema)
            if sid is None:
                data = schema_text(schema)
                sid = self._writer.register_schema(name=schema, encoding="jsonschema", data=data)
                self._schemas[schema] = sid
                self._schema_data[schema] = data
            cid = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            self._channels[key] = cid
            self._sequence[cid] = 0
        return cid

    def _tee(self, topic: str, schema: str, data: bytes, log_time: int) -> None:
        """The message just written, to the live sink; a sink that fails is dropped, the file goes on."""
        assert self.live is not None
        try:
            self.live.publish(topic, schema, self._schema_data[schema], data, log_time)
        except Exception as exc:
            self.live_error, self.live = exc, None

    def _run(self) -> None:
        next_flush = time.monotonic() + self.flush_interval_s
        dirty = False
        while True:
            timeout = max(next_flush - time.monotonic(), 0.0)
            try:
                item = self._queue.get(timeout=timeout if dirty else None)
            except queue.Empty:
                item = None
            try:
                if item is _STOP:
                    return
                if item is not None:
                    topic, schema, message, log_time = item
                    data = (
                        message
                        if isinstance(message, bytes)
                        else json.dumps(message, separators=(",", ":")).encode()
                    )
                    cid = self._channel(topic, schema)
                    seq = self._sequence[cid]
                    self._sequence[cid] = seq + 1
                    self._writer.add_message(
                        cid, log_time=log_time, data=data, publish_time=log_time, sequence=seq
                    )
                    self.written += 1
                    dirty = True
                    if self.live is not None:
                        self._tee(topic, schema, data, log_time)
                if dirty and time.monotonic() >= next_flush:
                    self._writer.flush()
                    self._file.flush()
                    self.flushes += 1
                    self.flushed_messages = self.written
                    dirty = False
                    next_flush = time.monotonic() + self.flush_interval_s
            except BaseException as exc:  # reported to the caller by write/close
                self._error = exc
                return
