"""A fault-injecting UDP relay between gcs and a vehicle: seeded loss, delay, jitter, duplication, reordering
and corruption, each direction on its own.

Topology (PX4 SITL's API link sends from ``14580 + i`` to ``127.0.0.1:14540 + i``)::

    vehicle 14580+i  ──►  relay listen 14540+i   (down: vehicle → gcs)  ──►  gcs udpin:127.0.0.1:P
    vehicle 14580+i  ◄──  relay listen 14540+i   (up:   gcs → vehicle)  ◄──  gcs (replies to the relay)

The relay binds the address the vehicle sends to (``listen``) and forwards what arrives to gcs (``gcs``, where
``gcs fly --connect udpin:HOST:P`` listens) from a second socket; what gcs sends back to that socket goes to
the vehicle's last source address, from ``listen`` — so the vehicle sees one peer, as without the relay.

:class:`FaultChannel` is the pure part (time passed in, a seeded ``numpy`` Generator): which datagrams are
lost, corrupted, duplicated, held back, and when each leaves. :class:`Relay` puts two channels between real
sockets in one thread. Given the same datagrams in the same order, a seed gives the same decisions.

``gcs relay`` (:mod:`gcs.cli.relay`) runs it from the command line; the test rigs fly through it
(``rig/flights.py``, docs/reliability-link.md).
"""

from __future__ import annotations

import contextlib
import heapq
import math
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from gcs.errors import GcsError
from gcs.exitcode import ExitCode

MAX_DATAGRAM = 65535
DIRECTIONS = ("up", "down")  # up: gcs → vehicle, down: vehicle → gcs


class FaultSpecError(GcsError):
    """A fault description is malformed or out of range."""

    exit_code = ExitCode.USAGE


class RelayError(GcsError):
    """The relay cannot bind or run."""

    exit_code = ExitCode.FAILED


@dataclass(frozen=True)
class Faults:
    """What happens to the datagrams of one direction. Probabilities are per datagram.

    Each datagram that is not lost waits ``delay_s`` plus a uniform draw in ``[0, jitter_s]``. Order is kept
    (a datagram never leaves before one that arrived earlier: jitter alone does not reorder) except for the
    fraction ``reorder`` of datagrams, which leave the queue order and are held ``reorder_s`` longer, so the
    ones behind them overtake. ``reorder=1, reorder_s=0`` is independent jitter (netem's behaviour).
    ``duplicate``: a second copy is sent, with its own delay draw. ``corrupt``: ``corrupt_bytes`` bytes at
    random positions are XORed with a random non-zero byte (both copies of a duplicated datagram carry it).
    """

    loss: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    reorder_s: float = 0.005
    corrupt: float = 0.0
    corrupt_bytes: int = 1

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder", "corrupt"):
            p = getattr(self, name)
            if not (isinstance(p, int | float) and 0.0 <= p <= 1.0):
                raise FaultSpecError(f"{name} must be a probability in [0, 1], got {p!r}")
        for name in ("delay_s", "jitter_s", "reorder_s"):
            t = getattr(self, name)
            if not (isinstance(t, int | float) and math.isfinite(t) and 0.0 <= t <= 60.0):
                raise FaultSpecError(f"{name} must be between 0 and 60 s, got {t!r}")
        if not (isinstance(self.corrupt_bytes, int) and 1 <= self.corrupt_bytes <= 64):
            raise FaultSpecError(f"corrupt_bytes must be 1..64, got {self.corrupt_bytes!r}")

    @property
    def active(self) -> bool:
        return any((self.loss, self.delay_s, self.jitter_s, self.duplicate, self.reorder, self.corrupt))

    def scaled_in_time(self, factor: float) -> Faults:
        """The same faults with every time multiplied by ``factor`` (``1 / K`` for a vehicle at K× real
        time: its 50 ms are 50/K ms of wall time)."""
        if not (factor > 0 and math.isfinite(factor)):
            raise FaultSpecError(f"time factor must be positive, got {factor!r}")
        return replace(
            self,
            delay_s=self.delay_s * factor,
            jitter_s=self.jitter_s * factor,
            reorder_s=self.reorder_s * factor,
        )

    def describe(self) -> str:
        parts = []
        if self.loss:
            parts.append(f"loss {self.loss:.0%}")
        if self.delay_s or self.jitter_s:
            parts.append(f"delay {self.delay_s * 1e3:g}+{self.jitter_s * 1e3:g} ms")
        if self.reorder:
            parts.append(f"reorder {self.reorder:.0%} (+{self.reorder_s * 1e3:g} ms)")
        if self.duplicate:
            parts.append(f"dup {self.duplicate:.0%}")
        if self.corrupt:
            parts.append(f"corrupt {self.corrupt:.0%}")
        return ", ".join(parts) or "none"


# KEY=VALUE names of parse_faults: times in ms on the command line, seconds in the dataclass.
_SPEC_KEYS: dict[str, tuple[str, float]] = {
    "loss": ("loss", 1.0),
    "delay_ms": ("delay_s", 1e-3),
    "jitter_ms": ("jitter_s", 1e-3),
    "dup": ("duplicate", 1.0),
    "duplicate": ("duplicate", 1.0),
    "reorder": ("reorder", 1.0),
    "reorder_ms": ("reorder_s", 1e-3),
    "corrupt": ("corrupt", 1.0),
    "corrupt_bytes": ("corrupt_bytes", 1.0),
}


def parse_faults(text: str, base: Faults | None = None) -> Faults:
    """``"loss=0.05,delay_ms=50,jitter_ms=20,dup=0.01,reorder=0.1,reorder_ms=10,corrupt=0.01"`` over
    ``base`` (fields not named keep their value). Keys: ``loss, delay_ms, jitter_ms, dup, reorder,
    reorder_ms, corrupt, corrupt_bytes``; a ``%`` suffix divides by 100."""
    values: dict[str, Any] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, sep, raw = item.partition("=")
        key = key.strip().lower()
        if not sep or key not in _SPEC_KEYS:
            raise FaultSpecError(
                f"fault {item!r}: expected KEY=VALUE with KEY one of {', '.join(_SPEC_KEYS)}"
            )
        field_name, scale = _SPEC_KEYS[key]
        raw = raw.strip()
        percent = raw.endswith("%")
        try:
            number = float(raw.rstrip("%"))
        except ValueError:
            raise FaultSpecError(f"fault {item!r}: {raw!r} is not a number") from None
        if not math.isfinite(number):
            raise FaultSpecError(f"fault {item!r}: {raw!r} is not finite")
        number = number / 100.0 if percent else number * scale
        if field_name == "corrupt_bytes":
            if number != int(number):
                raise FaultSpecError(f"fault {item!r}: corrupt_bytes is a whole number")
            values[field_name] = int(number)
        else:
            values[field_name] = number
    return replace(base or Faults(), **values)


@dataclass
class ChannelCounters:
    """What one direction did. ``delivered`` counts datagrams sent on (copies included)."""

    received: int = 0
    lost: int = 0
    corrupted: int = 0
    duplicated: int = 0
    reordered: int = 0  # held out of the queue order
    delivered: int = 0
    overflow: int = 0  # dropped because the queue was full (memory stays bounded)
    no_peer: int = 0  # dropped: nobody to send to yet (the vehicle has not spoken)
    send_errors: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class FaultChannel:
    """One direction's faults on a queue of datagrams; the caller passes the time (seconds, any origin).

    Per datagram the generator draws, in this order and always, six uniforms (loss, corrupt, duplicate,
    reorder, the two delay draws); the corrupted bytes come from a child generator spawned from it. Which
    datagrams are lost, corrupted, duplicated or held back, and their delays, therefore depend only on the
    seed and the datagram's index, whatever else is configured.
    """

    def __init__(self, faults: Faults, rng: np.random.Generator, *, max_queue: int = 20000) -> None:
        self.faults = faults
        self.rng = rng
        self._bytes_rng = rng.spawn(1)[0]
        self.max_queue = max_queue
        self.counters = ChannelCounters()
        self._queue: list[tuple[float, int, bytes]] = []  # (leave at, sequence, data): a heap
        self._seq = 0
        self._last_in_order_s = -math.inf

    def __len__(self) -> int:
        return len(self._queue)

    def push(self, data: bytes, now_s: float) -> None:
        f, c = self.faults, self.counters
        c.received += 1
        u_loss, u_corrupt, u_dup, u_reorder, u_delay, u_delay_copy = self.rng.random(6)
        if u_loss < f.loss:
            c.lost += 1
            return
        if u_corrupt < f.corrupt and data:
            data = self._corrupt(data)
            c.corrupted += 1
        self._schedule(data, now_s, u_delay, held=u_reorder < f.reorder)
        if u_dup < f.duplicate:
            c.duplicated += 1
            self._schedule(data, now_s, u_delay_copy, held=False)

    def _corrupt(self, data: bytes) -> bytes:
        k = min(self.faults.corrupt_bytes, len(data))
        buf = bytearray(data)
        positions = self._bytes_rng.choice(len(buf), size=k, replace=False)
        masks = self._bytes_rng.integers(1, 256, size=k)
        for pos, mask in zip(positions, masks, strict=True):
            buf[int(pos)] ^= int(mask)
        return bytes(buf)

    def _schedule(self, data: bytes, now_s: float, u_delay: float, *, held: bool) -> None:
        f = self.faults
        if len(self._queue) >= self.max_queue:
            self.counters.overflow += 1
            return
        leave = now_s + f.delay_s + u_delay * f.jitter_s
        if held:
            leave += f.reorder_s
            self.counters.reordered += 1
        else:
            leave = max(leave, self._last_in_order_s)  # order kept: never before an earlier datagram
            self._last_in_order_s = leave
        heapq.heappush(self._queue, (leave, self._seq, data))
        self._seq += 1

    def next_due_s(self) -> float | None:
        return self._queue[0][0] if self._queue else None

    def pop_due(self, now_s: float, limit: int = 1000) -> list[bytes]:
        """The datagrams whose time has come, in leaving order (at most ``limit``)."""
        out: list[bytes] = []
        while self._queue and self._queue[0][0] <= now_s and len(out) < limit:
            out.append(heapq.heappop(self._queue)[2])
        return out


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` → (host, port); a malformed one is a :class:`FaultSpecError`."""
    host, sep, port = text.strip().rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise FaultSpecError(f"address {text!r}: expected HOST:PORT with PORT 1..65535")
    return host, int(port)


@dataclass
class RelayStats:
    """Both directions' counters and the relay's own."""

    up: ChannelCounters
    down: ChannelCounters
    recv_errors: int = 0

    def as_dict(self) -> dict[str, Any]:
        return {"up": self.up.as_dict(), "down": self.down.as_dict(), "recv_errors": self.recv_errors}


class Relay:
    """The fault-injecting relay (see the module docstring for the topology).

    ``listen``: the address the vehicle sends to (bound here); ``gcs``: where gcs listens (``udpin``);
    ``gcs_side``: the local address facing gcs (default an ephemeral loopback port). ``up`` faults apply
    to gcs → vehicle, ``down`` to vehicle → gcs; each direction has its own generator from ``seed``.
    ``clock``: monotonic seconds (the delays are measured on it). Use as ``with Relay(...) as relay:`` or
    ``start()`` / ``stop()``; ``stats`` can be read at any time (a consistent copy: :meth:`snapshot`).
    """

    def __init__(
        self,
        listen: tuple[str, int],
        gcs: tuple[str, int],
        *,
        up: Faults | None = None,
        down: Faults | None = None,
        seed: int = 0,
        gcs_side: tuple[str, int] = ("127.0.0.1", 0),
        clock: Callable[[], float] = time.monotonic,
        poll_s: float = 0.02,
        max_batch: int = 256,
    ) -> None:
        self.listen = listen
        self.gcs = gcs
        self.gcs_side = gcs_side
        self.seed = seed
        self.clock = clock
        self.poll_s = poll_s
        self.max_batch = max_batch
        self.channels = {
            "up": FaultChannel(up or Faults(), np.random.default_rng([seed, 0])),
            "down": FaultChannel(down or Faults(), np.random.default_rng([seed, 1])),
        }
        self.stats = RelayStats(self.channels["up"].counters, self.channels["down"].counters)
        self.vehicle_addr: tuple[str, int] | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._vsock: socket.socket | None = None
        self._gsock: socket.socket | None = None
        self.error: BaseException | None = None

    # -- lifecycle ---------------------------------------------------------------------------------
    def start(self) -> Relay:
        if self._thread is not None:
            raise RelayError("relay already started")
        self._vsock = self._bind(self.listen, "listen")
        try:
            self._gsock = self._bind(self.gcs_side, "gcs side")
        except RelayError:
            self._close_sockets()
            raise
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="gcs-fault-relay", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the thread (within ``poll_s``) and close the sockets; what is still queued is dropped."""
        self._stop.set()
        try:
            if self._thread is not None:
                self._thread.join(timeout_s)
                if self._thread.is_alive():
                    raise RelayError(f"relay thread did not stop within {timeout_s:g} s")
                self._thread = None
        finally:
            self._close_sockets()

    def __enter__(self) -> Relay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def gcs_side_address(self) -> tuple[str, int]:
        """The bound local address facing gcs (where gcs's replies arrive)."""
        return self._address(self._gsock)

    @property
    def listen_address(self) -> tuple[str, int]:
        """The bound address the vehicle sends to (``listen`` with port 0: the one the system chose)."""
        return self._address(self._vsock)

    @staticmethod
    def _address(sock: socket.socket | None) -> tuple[str, int]:
        if sock is None:
            raise RelayError("relay not started")
        host, port = sock.getsockname()[:2]
        return str(host), int(port)

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return self.stats.as_dict()

    @staticmethod
    def _bind(addr: tuple[str, int], what: str) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(addr)
        except OSError as exc:
            sock.close()
            raise RelayError(
                f"relay {what} {addr[0]}:{addr[1]}: cannot bind: {exc.strerror or exc}"
            ) from None
        sock.setblocking(False)
        return sock

    def _close_sockets(self) -> None:
        for sock in (self._vsock, self._gsock):
            if sock is not None:
                with contextlib.suppress(OSError):
                    sock.close()
        self._vsock = self._gsock = None

    # -- the loop ----------------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._step()
        except BaseException as exc:  # a relay bug must not pass silently: kept for the owner to see
            self.error = exc
            raise

    def _step(self) -> None:
        vsock, gsock = self._vsock, self._gsock
        if vsock is None or gsock is None:  # closed under us by stop()
            return
        now = self.clock()
        dues = [t for t in (ch.next_due_s() for ch in self.channels.values()) if t is not None]
        wait = self.poll_s if not dues else min(self.poll_s, max(0.0, min(dues) - now))
        try:
            ready, _, _ = select.select([vsock, gsock], [], [], wait)
        except (OSError, ValueError):
            return
        with self._lock:
            if vsock in ready:
                self._receive(vsock, "down", from_vehicle=True)
            if gsock in ready:
                self._receive(gsock, "up", from_vehicle=False)
            now = self.clock()
            for data in self.channels["down"].pop_due(now, self.max_batch):
                self._send(gsock, data, self.gcs, self.channels["down"].counters)
            for data in self.channels["up"].pop_due(now, self.max_batch):
                self._send(vsock, data, self.vehicle_addr, self.channels["up"].counters)

    def _receive(self, sock: socket.socket, direction: str, *, from_vehicle: bool) -> None:
        channel = self.channels[direction]
        for _ in range(self.max_batch):
            try:
                data, addr = sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable from an earlier send, reported here on Linux
                self.stats.recv_errors += 1
                return
            if from_vehicle:
                self.vehicle_addr = (str(addr[0]), int(addr[1]))
            channel.push(data, self.clock())

    @staticmethod
    def _send(
        sock: socket.socket, data: bytes, addr: tuple[str, int] | None, counters: ChannelCounters
    ) -> None:
        if addr is None:
            counters.no_peer += 1
            return
        try:
            sock.sendto(data, addr)
        except OSError:
            counters.send_errors += 1
            return
        counters.delivered += 1
