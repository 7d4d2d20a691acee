"""Byte transports under a MAVLink session, chosen from a connection string in one place.

Connection strings as pymavlink users write them: ``udpin:HOST:PORT`` (listen; reply to the vehicle — the
sender of the last datagram the session found its vehicle's messages in, never a stranger's — where a PX4
vehicle's API link sends, default ``udpin:0.0.0.0:14540``), ``udpout:HOST:PORT`` (send to a
fixed address), ``tcp:HOST:PORT``, and a serial device with its baud rate (``/dev/ttyACM0:57600``).
Protocol code never opens sockets itself; tests inject any object with ``send``/``recv``/``close``.
"""

from __future__ import annotations

import select
import socket
from dataclasses import dataclass
from typing import Protocol

from gcs.link.errors import LinkError

MAX_DATAGRAM = 65535
# A TCP read takes at most this much of the stream (about 100 messages): a backlog is handled a piece at a
# time between setpoints rather than as one 64 kB read of 1,500 messages.
TCP_CHUNK = 4096
MAX_UDP_READ = 8000  # bytes read of a datagram, the rest is discarded (PX4 SITL reads 5 × 1600 per datagram)


class Transport(Protocol):
    def send(self, data: bytes) -> None: ...

    def recv(self, timeout_s: float) -> bytes | None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class ConnectionSpec:
    kind: str  # "udpin" | "udpout" | "tcp" | "serial"
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"{self.device}:{self.baud}"
        return f"{self.kind}:{self.host}:{self.port}"


def parse_connection(text: str) -> ConnectionSpec:
    """Parse a connection string; a malformed one is a :class:`LinkError` saying what was expected."""
    expected = "expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or DEVICE:BAUD"
    parts = text.strip().split(":")
    if parts[0] in ("udpin", "udpout", "udp", "tcp"):
        if len(parts) != 3 or not parts[1] or not parts[2].isdigit():
            raise LinkError(f"connection {text!r}: {expected}")
        port = int(parts[2])
        if not 0 < port < 65536:
            raise LinkError(f"connection {text!r}: port must be 1..65535")
        kind = "udpin" if parts[0] == "udp" else parts[0]
        return ConnectionSpec(kind, parts[1], port)
    if text.startswith("/") or text.upper().startswith("COM"):
        if len(parts) == 2 and parts[1].isdigit():
            return ConnectionSpec("serial", device=parts[0], baud=int(parts[1]))
        return ConnectionSpec("serial", device=text, baud=57600)
    raise LinkError(f"connection {text!r}: {expected}")


class UdpTransport:
    """UDP: ``udpin`` binds and answers its vehicle (see :meth:`confirm_peer`); ``udpout`` sends to a fixed
    peer."""

    datagrams = True  # each recv is one datagram: frames never continue into the next one

    def __init__(self, spec: ConnectionSpec) -> None:
        self.spec = spec
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.peer: tuple[str, int] | None = None
        self.sender: tuple[str, int] | None = None  # where the last datagram came from
        try:
            if spec.kind == "udpin":
                # No SO_REUSEADDR: on Linux it lets a second ground station bind the same port, and the
                # vehicle's datagrams are then split between them (seen: a campaign's run and a test's
                # flight on one instance). A port in use is an error here instead.
                self.sock.bind((spec.host, spec.port))
            else:
                self.sock.bind(("0.0.0.0" if spec.host not in ("127.0.0.1", "localhost") else "127.0.0.1", 0))
                self.peer = (spec.host, spec.port)
        except OSError as exc:
            self.sock.close()
            raise LinkError(f"{spec}: cannot open: {exc.strerror or exc}") from None
        self.sock.setblocking(False)

    def send(self, data: bytes) -> None:
        if self.peer is None:
            return  # udpin: nobody has spoken yet, so nobody to answer
        try:
            self.sock.sendto(data, self.peer)
        except OSError as exc:
            raise LinkError(f"{self.spec}: send failed: {exc.strerror or exc}") from None

    def recv(self, timeout_s: float) -> bytes | None:
        ready, _, _ = select.select([self.sock], [], [], max(timeout_s, 0.0))
        if not ready:
            return None
        try:
            data, addr = self.sock.recvfrom(MAX_UDP_READ)
        except (BlockingIOError, ConnectionRefusedError):
            return None
        self.sender = addr
        return data

    def confirm_peer(self) -> None:
        """``udpin``: answer the sender of the last datagram from now on. The session calls this once that
        datagram carried a valid message from the vehicle it flies, so whoever else sends to our port (any
        datagram, another system, a flood) never redirects our commands and setpoints."""
        if self.spec.kind == "udpin" and self.sender is not None:
            self.peer = self.sender

    def close(self) -> None:
        self.sock.close()


class TcpTransport:
    datagrams = False  # a byte stream: frames may span reads

    def __init__(self, spec: ConnectionSpec, timeout_s: float = 5.0) -> None:
        self.spec = spec
        try:
            self.sock = socket.create_connection((spec.host, spec.port), timeout=timeout_s)
        except OSError as exc:
            raise LinkError(f"{spec}: cannot connect: {exc.strerror or exc}") from None
        self.sock.setblocking(False)

    def send(self, data: bytes) -> None:
        try:
            self.sock.sendall(data)
        except OSError as exc:
            raise LinkError(f"{self.spec}: send failed: {exc.strerror or exc}") from None

    def recv(self, timeout_s: float) -> bytes | None:
        ready, _, _ = select.select([self.sock], [], [], max(timeout_s, 0.0))
        if not ready:
            return None
        data = self.sock.recv(TCP_CHUNK)
        if not data:
            raise LinkError(f"{self.spec}: connection closed by the peer")
        return data

    def close(self) -> None:
        self.sock.close()


def open_transport(spec: ConnectionSpec) -> Transport:
    if spec.kind in ("udpin", "udpout"):
        return UdpTransport(spec)
    if spec.kind == "tcp":
        return TcpTransport(spec)
    raise LinkError(f"{spec}: serial links need pyserial and are not supported by this build yet")
