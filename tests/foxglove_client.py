"""A Foxglove WebSocket protocol client for the tests: what the Foxglove app does with ``gcs --live``.

From the protocol's specification (foxglove/ws-protocol, docs/spec.md, v1): the server's first message is
``serverInfo`` (JSON text); ``advertise`` lists channels (``id``, ``topic``, ``encoding``, ``schemaName``,
``schema``, ``schemaEncoding``), sent on connection and whenever channels appear; the client sends
``subscribe`` with its own subscription ids; each message then comes as a binary frame: opcode 0x01, the
subscription id (u32 little-endian), the log time (u64 little-endian, ns), the payload. The subprotocol is
``foxglove.sdk.v1``, the one foxglove-sdk's server speaks (it answers HTTP 400 to ``foxglove.websocket.v1``).

Every call is bounded in time; nothing here retries without a deadline.
"""

from __future__ import annotations

import contextlib
import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

from jsonschema.validators import validator_for
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01
_HEADER = struct.Struct("<BIQ")  # opcode, subscription id, log time


@dataclass
class Channel:
    """One advertised channel, and a validator for its JSON Schema."""

    id: int
    topic: str
    encoding: str
    schema_name: str
    schema_encoding: str | None
    schema: str
    validator: Any = field(repr=False, default=None)

    def validate(self, value: Any) -> None:
        """Raise jsonschema's ValidationError unless ``value`` is valid for this channel's schema."""
        if self.validator is None:
            schema = json.loads(self.schema)
            self.validator = validator_for(schema)(schema)
        self.validator.validate(value)


@dataclass(frozen=True)
class Message:
    channel: Channel
    log_time_ns: int
    payload: bytes


class FoxgloveClient:
    """Connected to ``url`` (``ws://127.0.0.1:PORT``) within ``timeout_s``; :attr:`server_info` is the
    server's first message. Use as a context manager."""

    def __init__(self, url: str, *, timeout_s: float = 10.0) -> None:
        self._stack = contextlib.ExitStack()  # websockets 17.1+: connect() is to be entered
        self.ws: ClientConnection = self._stack.enter_context(
            connect(url, subprotocols=[SUBPROTOCOL], open_timeout=timeout_s, close_timeout=2, max_size=None)
        )
        self.subprotocol = self.ws.subprotocol
        self.server_info: dict[str, Any] = {}
        self.channels: dict[int, Channel] = {}  # every channel advertised (and not unadvertised)
        self.advertised_topics: set[str] = set()  # every topic ever advertised
        self.statuses: list[dict[str, Any]] = []
        self._subscriptions: dict[int, Channel] = {}
        self._subscribed: set[int] = set()  # channel ids
        try:
            first = self.ws.recv(timeout=timeout_s)
            self._text(first)
        except BaseException:
            self._stack.close()
            raise
        if self.server_info.get("op") != "serverInfo":
            self._stack.close()
            raise AssertionError(f"the server's first message is not serverInfo: {first!r:.200}")

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._stack.close()

    def subscribe(self, channels: list[Channel]) -> None:
        """Subscribe to each channel not subscribed yet."""
        subs = []
        for ch in channels:
            if ch.id in self._subscribed:
                continue
            sub_id = len(self._subscriptions) + 1
            self._subscriptions[sub_id] = ch
            self._subscribed.add(ch.id)
            subs.append({"id": sub_id, "channelId": ch.id})
        if subs:
            self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def unsubscribed(self) -> list[Channel]:
        """The advertised channels not subscribed to yet."""
        return [ch for ch in self.channels.values() if ch.id not in self._subscribed]

    def receive(self, timeout_s: float) -> Message | None:
        """The next message data frame, handling the JSON frames before it; None when nothing came within
        ``timeout_s``. Raises ``ConnectionClosed`` once the server has gone."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return None
            if isinstance(frame, str):
                self._text(frame)
                continue
            opcode, sub_id, log_time = _HEADER.unpack_from(frame)
            if opcode != MESSAGE_DATA:
                continue  # time, service responses, ...: not asked for
            return Message(self._subscriptions[sub_id], log_time, bytes(frame[_HEADER.size :]))
        return None

    def receive_all(self, *, until_s: float, count: int | None = None) -> list[Message]:
        """Every message until the server closes the connection, ``count`` messages came or ``until_s`` of
        wall time passed, subscribing to each channel as it is advertised."""
        out: list[Message] = []
        deadline = time.monotonic() + until_s
        while (left := deadline - time.monotonic()) > 0 and (count is None or len(out) < count):
            self.subscribe(self.unsubscribed())
            try:
                msg = self.receive(min(0.5, left))
            except ConnectionClosed:
                break
            if msg is not None:
                out.append(msg)
        return out

    def _text(self, frame: str) -> None:
        op = json.loads(frame)
        if op.get("op") == "serverInfo":
            self.server_info = op
        elif op.get("op") == "advertise":
            for c in op["channels"]:
                ch = Channel(c["id"], c["topic"], c["encoding"], c["schemaName"], c.get("schemaEncoding"),
                             c["schema"])  # fmt: skip
                self.channels[ch.id] = ch
                self.advertised_topics.add(ch.topic)
        elif op.get("op") == "unadvertise":
            for cid in op["channelIds"]:
                self.channels.pop(cid, None)
        elif op.get("op") == "status":
            self.statuses.append(op)


def connect_when_up(url: str, *, within_s: float) -> FoxgloveClient:
    """Connect to a server that is starting (another process): retried every 0.1 s, for ``within_s``."""
    deadline = time.monotonic() + within_s
    while True:
        try:
            return FoxgloveClient(url, timeout_s=max(min(5.0, deadline - time.monotonic()), 0.5))
        except (OSError, TimeoutError):
            if time.monotonic() >= deadline:
                raise
            time.sleep(0.1)
