"""Lockstep with a simulated vehicle: one object that is both the link's transport and gcs's clock.

The vehicle (``gcs sim --lockstep``) advances its simulated time only to the ``time_boot_ms`` of the latest
SYSTEM_TIME the ground station sent (a *grant*), answers with a SYSTEM_TIME of the time it reached after
everything it sent for that time, and handles what the ground station sent only when the next grant
arrives. Here the clock is that reached time: waiting (``sleep_until``, or a receive with a timeout) grants
the vehicle the time and waits for its answer. Nothing on either side then depends on how fast the
processes run: the same seed gives the same flight at ``--sim-speed max``, at 1× and on a busy machine.

Why this is deterministic: between an answer and the next grant the vehicle sends nothing, so whether a
datagram "has arrived yet" never changes what gcs sees; gcs consumes datagrams in the order the vehicle
sent them, and its clock moves only by whole steps: a grant is answered before gcs reads any of it. ``speed``
paces the grants by the wall clock (1.0: real time; ``math.inf``: as fast as both sides can go).

Grants go out through the session (``use_sender``), so they are signed and recorded like any message.
Real time enters only to give up: ``stall_s`` of wall time without a datagram while waiting is a
:class:`~gcs.link.errors.LinkTimeout` (the vehicle died or stopped answering).
"""

from __future__ import annotations

import math
import struct
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link.errors import LinkTimeout
from gcs.link.transport import UdpTransport

SYSTEM_TIME_ID = mavlink.MAVLINK_MSG_ID_SYSTEM_TIME
QUANTUM_MS = 10  # the longest grant while gcs waits for a message: it reacts within this much vehicle time
RESEND_S = 5.0  # wall seconds of silence before a grant is sent again (lost on a full socket buffer)
STALL_S = 20.0  # wall seconds of silence while waiting: the vehicle is gone
START_S = 30.0  # wall seconds for the vehicle's first datagram (a process starting: imports, sockets)
MAX_DRAIN = 1000  # datagrams read at once after the first (a flood cannot keep one read going)


def system_time_ms(data: bytes) -> int | None:
    """``time_boot_ms`` of a datagram that is one MAVLink 2 SYSTEM_TIME frame, else None (by its header;
    MAVLink 2 drops a payload's trailing zero bytes, so the payload is padded back)."""
    if len(data) < 12 or data[0] != 0xFD or int.from_bytes(data[7:10], "little") != SYSTEM_TIME_ID:
        return None
    payload = data[10 : 10 + data[1]] + bytes(12)
    return int(struct.unpack_from("<I", payload, 8)[0])


class LockstepLink:
    """A UDP transport to a lockstep vehicle and the clock its flight runs on (``monotonic`` is the
    vehicle's time in seconds; ``now_ns`` that time from the wall-clock epoch of creation)."""

    datagrams = True

    def __init__(
        self,
        inner: UdpTransport,
        *,
        speed: float = math.inf,
        quantum_ms: int = QUANTUM_MS,
        stall_s: float = STALL_S,
        start_s: float = START_S,
        wall: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        start_ns: int | None = None,
    ) -> None:
        if not speed > 0:
            raise ValueError("speed must be > 0 (math.inf: as fast as possible)")
        self.inner = inner
        self.speed = speed
        self.quantum_ms = quantum_ms
        self.stall_s = stall_s
        self.start_s = start_s
        self._wall = wall
        self._sleep = sleep
        self._epoch0_ns = time.time_ns() if start_ns is None else start_ns
        self._t_ms = 0  # the clock
        self._granted_ms = 0  # the latest grant sent
        self._reached_ms = 0  # the latest answer read from the socket
        self._buf: deque[tuple[bytes, Any]] = deque()  # (datagram, sender) of whole steps, not yet read
        self._returned_from: Any = None  # the sender of the datagram recv returned last
        self._send_msg: Callable[[Any], None] | None = None
        self._pace0: tuple[float, int] | None = None  # (wall, vehicle ms) of the first grant
        self.grants = 0
        self.resends = 0
        self.stalled: str | None = None  # why the vehicle was given up, once it was

    # -- wiring ------------------------------------------------------------------------------------
    def use_sender(self, send: Callable[[Any], None]) -> None:
        """The session's ``send``: grants are packed, signed and recorded as its own messages."""
        self._send_msg = send

    # -- Clock -------------------------------------------------------------------------------------
    def monotonic(self) -> float:
        return self._t_ms / 1000.0

    def now_ns(self) -> int:
        return self._epoch0_ns + self._t_ms * 1_000_000

    def sleep_until(self, deadline: float) -> None:
        """Grant the vehicle ``deadline`` and wait until it has reached it (its datagrams meanwhile are
        kept, in order, for :meth:`recv`)."""
        target = _ceil_ms(deadline)
        if target <= self._t_ms:
            return
        if not self._can_send():
            self._first_word()  # not a word from the vehicle yet: nobody to grant to
            return
        self._step(target)

    # -- Transport ---------------------------------------------------------------------------------
    def send(self, data: bytes) -> None:
        self.inner.send(data)

    def recv(self, timeout_s: float) -> bytes | None:
        """The next datagram, in the vehicle's order; when none is left, time is granted (at most
        ``quantum_ms`` at once) until one arrives or ``timeout_s`` of vehicle time has passed."""
        deadline = self._t_ms + max(_ceil_ms(timeout_s), 0)
        while True:
            if self._buf:
                data, self._returned_from = self._buf.popleft()
                return data
            if self._t_ms >= deadline:
                return None
            if not self._can_send():
                self._first_word()
                continue
            self._step(min(deadline, self._t_ms + self.quantum_ms))

    def _step(self, target_ms: int) -> None:
        """Grant ``target_ms`` and wait for the answer: a step is whole before anyone sees any of it (what
        has arrived of a step that is still running would depend on the machine's speed). The grant is
        sent again after ``RESEND_S`` without the answer; after ``stall_s`` the vehicle is gone, whoever
        else keeps sending."""
        if self.stalled is not None:
            raise LinkTimeout(self.stalled)  # gone once, gone: no second wait of stall_s for each command
        self._pace(target_ms)
        self._granted_ms = target_ms
        self.grants += 1
        self._send_grant()
        start = self._wall()
        resend_at = start + RESEND_S
        while self._reached_ms < target_ms:
            now = self._wall()
            if now - start >= self.stall_s:
                self.stalled = f"lockstep: the vehicle did not reach {target_ms} ms within {self.stall_s:g} s"
                raise LinkTimeout(self.stalled)
            if now >= resend_at:
                self.resends += 1
                self._send_grant()
                resend_at = now + RESEND_S
            self._read(min(resend_at, start + self.stall_s) - now)
        self._t_ms = max(target_ms, self._t_ms)

    def confirm_peer(self) -> None:
        """Answer the sender of the datagram the session just read (not of the last one buffered: that
        may be a stranger's)."""
        if self.inner.spec.kind == "udpin" and self._returned_from is not None:
            self.inner.peer = self._returned_from

    def close(self) -> None:
        self.inner.close()

    # -- the protocol ------------------------------------------------------------------------------
    def _can_send(self) -> bool:
        return self._send_msg is not None and self.inner.peer is not None

    def _send_grant(self) -> None:
        assert self._send_msg is not None
        unix_us = self._epoch0_ns // 1000 + self._granted_ms * 1000
        self._send_msg(mavlink.MAVLink_system_time_message(unix_us, self._granted_ms))

    def _pace(self, target_ms: int) -> None:
        """At a finite speed, a grant leaves no earlier than its vehicle time at that speed."""
        if math.isinf(self.speed):
            return
        if self._pace0 is None:
            self._pace0 = (self._wall(), self._t_ms)
        wall0, ms0 = self._pace0
        delay = wall0 + (target_ms - ms0) / 1000.0 / self.speed - self._wall()
        if delay > 0:
            self._sleep(delay)

    def _read(self, timeout_s: float) -> None:
        """Keep what arrives within ``timeout_s`` (wall): the first datagram, then all that is waiting."""
        data = self.inner.recv(max(timeout_s, 0.0))
        if data is None:
            return
        self._keep(data)
        for _ in range(MAX_DRAIN):
            more = self.inner.recv(0.0)
            if more is None:
                return
            self._keep(more)

    def _first_word(self) -> None:
        """Wait for the vehicle's first datagram (before it, nobody to grant to)."""
        start = self._wall()
        while not self._buf:
            if self._wall() - start >= self.start_s:
                raise LinkTimeout(f"lockstep: not a word from the vehicle within {self.start_s:g} s")
            self._read(min(RESEND_S, self.start_s))

    def _keep(self, data: bytes) -> None:
        reached = system_time_ms(data)
        if reached is not None and self.inner.peer is not None and self.inner.sender == self.inner.peer:
            if reached <= self._reached_ms:
                return  # the answer again, to a grant sent again: the session has seen it once
            self._reached_ms = reached  # only the vehicle's answers count
        self._buf.append((data, self.inner.sender))


def _ceil_ms(t_s: float) -> int:
    """Seconds to whole milliseconds, up (a deadline is met at or after it), immune to 0.1 + 0.2."""
    return math.ceil(round(t_s * 1000.0, 6))
