"""In-process transports for tests and the library: a connected pair, and a vehicle scripted by a function.

``LoopbackTransport.pair()`` gives two ends; what one sends the other receives, datagram by datagram (a
``MavlinkSession`` on one end, anything speaking bytes on the other). ``MockTransport(handler)`` is the
httpx pattern for MAVLink: each message gcs sends is decoded and handed to ``handler``, whose answers (any
messages of pymavlink's dialect) come back as if from the vehicle; ``push`` queues unasked messages
(telemetry). A test then scripts a vehicle in a few lines instead of re-implementing the session::

    def vehicle(msg):
        if msg.get_type() == "COMMAND_LONG":
            return [mavlink.MAVLink_command_ack_message(msg.command, 0)]
        return []

    clock = ManualClock()
    transport = MockTransport(vehicle, clock=clock)
    transport.push(heartbeat)
    session = MavlinkSession(transport, clock=clock)

Waiting: ``recv(timeout_s)`` waits in real time on the pair (another thread may be sending); the mock never
sleeps: its answers are ready as soon as gcs has sent, and an empty receive moves its ``clock`` (a
``ManualClock``) by the timeout, as if that time had passed in silence.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.clock import ManualClock

Handler = Callable[[Any], Iterable[Any] | None]


class LoopbackTransport:
    """One end of an in-process datagram link (see :meth:`pair`)."""

    datagrams = True

    def __init__(self) -> None:
        self._inbox: deque[bytes] = deque()
        self._ready = threading.Condition()
        self.peer: LoopbackTransport | None = None
        self.closed = False
        self.sent = 0

    @classmethod
    def pair(cls) -> tuple[LoopbackTransport, LoopbackTransport]:
        a, b = cls(), cls()
        a.peer, b.peer = b, a
        return a, b

    def send(self, data: bytes) -> None:
        peer = self.peer
        if self.closed or peer is None or peer.closed:
            return  # like UDP: nobody listening, nothing delivered
        self.sent += 1
        with peer._ready:
            peer._inbox.append(bytes(data))
            peer._ready.notify()

    def recv(self, timeout_s: float) -> bytes | None:
        with self._ready:
            if not self._inbox and timeout_s > 0:
                self._ready.wait_for(lambda: bool(self._inbox) or self.closed, timeout=timeout_s)
            return self._inbox.popleft() if self._inbox else None

    def close(self) -> None:
        with self._ready:
            self.closed = True
            self._ready.notify_all()


class MockTransport:
    """A vehicle scripted by ``handler(msg) -> messages``: gcs's messages in, the handler's answers out.

    The answers are packed by a codec of system ``sysid``, component ``compid`` (the vehicle's), with a
    sequence number, as a real vehicle would send them. ``sent`` lists every message gcs sent, decoded."""

    datagrams = True

    def __init__(
        self,
        handler: Handler | None = None,
        *,
        sysid: int = 1,
        compid: int = 1,
        clock: ManualClock | None = None,
    ) -> None:
        self.handler = handler
        self.clock = clock
        self.vehicle = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._decoder = mavlink.MAVLink(None)
        self._decoder.robust_parsing = True
        self._out: deque[bytes] = deque()
        self.sent: list[Any] = []
        self.closed = False

    def push(self, *msgs: Any) -> None:
        """Queue messages from the vehicle that nobody asked for (heartbeats, telemetry)."""
        for msg in msgs:
            self._out.append(bytes(msg.pack(self.vehicle)))

    def send(self, data: bytes) -> None:
        for msg in self._decoder.parse_buffer(bytes(data)) or []:
            if msg.get_type() == "BAD_DATA":
                continue
            self.sent.append(msg)
            if self.handler is not None:
                self.push(*(self.handler(msg) or ()))

    def recv(self, timeout_s: float) -> bytes | None:
        if self._out:
            return self._out.popleft()
        if self.clock is not None and timeout_s > 0:
            self.clock.advance(timeout_s)  # the wait passes in silence
        return None

    def close(self) -> None:
        self.closed = True
