"""The live view: what the recorder writes, served over the Foxglove WebSocket protocol as it is written.

``gcs fly --live [PORT]`` and ``gcs sim --live [PORT]`` (docs/recorder.md, "Live view"): the Foxglove app
(Open connection → Foxglove WebSocket → ``ws://127.0.0.1:8765``) shows the flight as it is flown, with the
topics, schemas (JSON Schema, ``jsonschema``) and message encoding (``json``) of the MCAP file, so the same
layout serves a flight live and after it.

The server is foxglove-sdk's (:func:`foxglove.start_server`) on a :class:`foxglove.Context` of its own, never
the SDK's global one. :meth:`LiveServer.publish` is called by the recorder's writer thread with the bytes it
has just written to the file (never by the setpoint loop): a channel per (topic, schema) is made on first
use, and ``Channel.log`` hands the bytes to the SDK, whose own threads send them; a slow client loses its
oldest messages (the SDK's backlog) and never holds the writer back. A topic written once so far (the plan,
the home, a transform) is sent again when a client subscribes to it later; a stream is not (its next message
comes soon). A failure while publishing stops the live view, never the recording (:attr:`LiveServer.failed`).

:class:`LiveFeed` is the recorder's queue and writer thread without a file, for a live view with nothing
recorded (``gcs sim --live`` without ``--record``).
"""

from __future__ import annotations

import json
import queue
import socket
import threading
import time
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import foxglove
from foxglove.websocket import ChannelView, Client, ServerListener

from gcs.clock import Clock
from gcs.errors import GcsError
from gcs.exitcode import ExitCode
from gcs.recorder.writer import schema_text

DEFAULT_PORT = 8765  # Foxglove's own default for a WebSocket connection
LOOPBACK = "127.0.0.1"
STOP_WAIT_S = 2.0  # at most this long for the port to be free again after stop()

__all__ = ["DEFAULT_PORT", "LOOPBACK", "LiveError", "LiveFeed", "LiveServer"]


class LiveError(GcsError):
    """The live view cannot be served (the port is in use, the address is not this machine's): nothing was
    started."""

    exit_code = ExitCode.FAILED


@dataclass
class _Served:
    """One channel and what a late subscriber is sent: the topic's only message so far, if it has one."""

    channel: foxglove.Channel
    count: int = 0
    only: tuple[bytes, int] | None = field(default=None)


class _Resend(ServerListener):
    """Sends a topic written once so far to a client that subscribes to it after it was written."""

    def __init__(self, server: LiveServer) -> None:
        self.server = server

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.server._resend(channel.id)


def _reason(exc: BaseException) -> str:
    """The SDK's ``FoxgloveError: Failed to bind port: Address already in use (os error 98)`` as
    ``address already in use``."""
    text = str(exc)
    for prefix in ("FoxgloveError: ", "Failed to bind port: "):
        text = text.removeprefix(prefix)
    text = text.split(" (os error")[0]
    return text[:1].lower() + text[1:]


def url_host(host: str) -> str:
    """``host`` as it is written in a URL: an IPv6 address in brackets."""
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


class LiveServer:
    """A Foxglove WebSocket server on ``host:port`` (port 0: any free one, :attr:`port` says which), started
    when created; :meth:`stop` (or the ``with`` block's end) stops it. ``host`` is bound as given: the
    default, loopback, is reachable from this machine only.

    Raises :class:`LiveError` (a one-line reason) when it cannot listen there.
    """

    def __init__(self, port: int = DEFAULT_PORT, *, host: str = LOOPBACK, name: str = "gcs") -> None:
        if not 0 <= port <= 65535:
            raise LiveError(f"cannot serve the live view on port {port}: a port is 0 to 65535")
        self.host = host
        self._ctx = foxglove.Context()
        self._lock = threading.Lock()  # _served and _by_id: the writer thread's and the SDK's subscribers'
        self._served: dict[tuple[str, str], _Served] = {}
        self._by_id: dict[int, _Served] = {}
        self.published = 0  # messages handed to the SDK
        self.failed: BaseException | None = None
        try:
            self._server = foxglove.start_server(name=name, host=host, port=port, context=self._ctx,
                                                 server_listener=_Resend(self))  # fmt: skip
        except (RuntimeError, OverflowError) as exc:
            where = f"{url_host(host)}:{port}"
            hint = " (another live view? give it another port: --live PORT)" if "in use" in str(exc) else ""
            raise LiveError(f"cannot serve the live view on {where}: {_reason(exc)}{hint}") from None
        self.port: int = self._server.port
        self._stopped = False

    @property
    def url(self) -> str:
        """What a Foxglove WebSocket connection is opened to: ``ws://127.0.0.1:8765``."""
        return f"ws://{url_host(self.host)}:{self.port}"

    def app_url(self) -> str | None:
        """The Foxglove app's link that opens this connection (None once stopped)."""
        return self._server.app_url()

    # -- the recorder's writer thread --------------------------------------------------------------
    def publish(self, topic: str, schema: str, schema_data: bytes, data: bytes, log_time_ns: int) -> None:
        """Serve ``data`` (one JSON message, as written to the file) on ``topic``; never raises."""
        if self.failed is not None or self._stopped:
            return
        try:
            served = self._served.get((topic, schema))
            if served is None:
                served = self._open(topic, schema, schema_data)
            with self._lock:
                served.count += 1
                served.only = (data, log_time_ns) if served.count == 1 else None
            served.channel.log(data, log_time=log_time_ns)  # outside the lock: the SDK has locks of its own
            self.published += 1
        except Exception as exc:  # the live view stops; the recording goes on
            self.failed = exc

    def _open(self, topic: str, schema: str, schema_data: bytes) -> _Served:
        sch = foxglove.Schema(name=schema, encoding="jsonschema", data=schema_data)
        channel = foxglove.Channel(topic, schema=sch, message_encoding="json", context=self._ctx)
        served = _Served(channel)
        with self._lock:
            self._served[(topic, schema)] = served
            self._by_id[channel.id()] = served
        return served

    # -- the SDK's thread, when a client subscribes -----------------------------------------------
    def _resend(self, channel_id: int) -> None:
        with self._lock:
            served = self._by_id.get(channel_id)
            only = served.only if served is not None else None
        if served is None or only is None or self._stopped or self.failed is not None:
            return
        try:
            served.channel.log(only[0], log_time=only[1])
        except Exception as exc:  # as in publish: the live view stops, nothing is raised into the SDK
            self.failed = exc

    # -- lifecycle -------------------------------------------------------------------------------
    def stop(self) -> None:
        """Close every channel and stop the server (its clients are disconnected). Idempotent."""
        if self._stopped:
            return
        self._stopped = True
        with self._lock:
            served = list(self._served.values())
        for s in served:
            s.channel.close()
        self._server.stop()
        self._wait_port_free()

    def _wait_port_free(self, within_s: float = STOP_WAIT_S) -> None:
        """The SDK's server closes its listening socket on its own thread after ``stop``: wait (bounded)
        until the port can be bound again, so that whoever comes next (the next flight's live view) finds
        it free. Measured: refused still right after ``stop`` on a busy machine."""
        deadline = time.monotonic() + within_s
        while time.monotonic() < deadline:
            with socket.socket(socket.AF_INET6 if ":" in self.host else socket.AF_INET) as probe:
                probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds
                try:
                    probe.bind((self.host, self.port))
                    return
                except OSError:
                    pass
            time.sleep(0.01)

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()


_STOP = object()


def _json(message: dict[str, Any]) -> bytes:
    return json.dumps(message, separators=(",", ":")).encode()


class LiveFeed:
    """The recorder's ``write``/``close`` for a live view with nothing recorded: ``write`` only queues; a
    thread encodes JSON and publishes on ``live`` (left running). ``clock`` gives the time of a write that
    names none."""

    def __init__(self, live: LiveServer, *, clock: Clock) -> None:
        self.live = live
        self.clock = clock
        self._schemas: dict[str, bytes] = {}
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="gcs-live-feed", daemon=True)
        self._thread.start()

    def write(
        self, topic: str, schema: str, message: dict[str, Any] | bytes, log_time_ns: int | None = None
    ) -> None:
        """Queue ``message`` (a JSON-able dict, or JSON bytes) on ``topic`` with schema ``schema``."""
        if not self._closed:
            t = self.clock.now_ns() if log_time_ns is None else log_time_ns
            self._queue.put((topic, schema, message, t))

    def close(self) -> None:
        """Publish everything queued, then stop the thread. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(_STOP)
        self._thread.join()

    def __enter__(self) -> LiveFeed:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def _run(self) -> None:
        while (item := self._queue.get()) is not _STOP:
            if self.live.failed is not None:
                continue  # the live view has stopped: drain, so that the queue does not grow
            topic, schema, message, log_time = item
            try:
                data = message if isinstance(message, bytes) else _json(message)
                sch = self._schemas.get(schema)
                if sch is None:
                    sch = self._schemas[schema] = schema_text(schema)
            except Exception as exc:  # an unknown schema, a message that is not JSON
                self.live.failed = exc
                continue
            self.live.publish(topic, schema, sch, data, log_time)
