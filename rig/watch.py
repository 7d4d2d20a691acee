"""A second ground station's view of a vehicle: mode, arming, position, STATUSTEXT, parameters.

:class:`GroundLink` listens where a ground station would, beside the one under test (``gcs fly`` on the API
link): on the bundled vehicle's GCS link (:meth:`GroundLink.bundled`, UDP ``14550 + i``), or on a SITL's
observer link (:meth:`GroundLink.udp`, :meth:`GroundLink.tcp`). It follows one vehicle — only frames from
its system id and the autopilot's component count — and names modes the way its heartbeat's autopilot
does (ArduPilot's or PX4's). Every wait is bounded in wall time. :func:`heartbeat_on` asks a connection
string, as gcs would connect, which autopilot answers there.
"""

from __future__ import annotations

import contextlib
import functools
import math
import re
import socket
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any, Self

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link import ardupilot, px4
from rig.ports import GCS_LINK_PORT, VEHICLE_GCS_PORT
from wire.signing import signing_timestamp

AUTOPILOT_COMPID = 1
_REPORT = re.compile(r"(\w+)=(\d+)")


class GroundLink:
    """A plain ground station on one socket, following vehicle ``sysid``.

    ``sock`` : bound UDP (the vehicle's address is learnt from what it sends, unless ``peer`` is given) or
    connected TCP. ``source`` : our (system, component) ids. ``heartbeat_s`` : send a GCS HEARTBEAT this
    often (None: never — a heartbeat makes us count as a ground station, which keeps a GCS-loss failsafe
    from firing), signed with ``key`` if given. ``position_interval_us`` : ask for LOCAL_POSITION_NED at
    this interval on this link (again each second: a SITL's streams are per link).

    Seen: ``mode``, ``armed``, ``ever_armed``, ``history`` (each mode once per change), ``texts`` (every
    STATUSTEXT), ``params`` and ``param_history`` (name, value, armed when it was reported), ``pos_ned``,
    ``alt_m`` (0 until a position arrives), ``hor_m`` and ``max_hor_m`` (horizontal distance from the local
    origin), ``landed_state``, ``report`` (the bundled vehicle's ``rx ...`` receive counters).
    """

    def __init__(
        self,
        sock: socket.socket,
        *,
        sysid: int,
        peer: tuple[str, int] | None = None,
        source: tuple[int, int] = (250, 190),
        heartbeat_s: float | None = None,
        key: bytes | None = None,
        position_interval_us: float | None = None,
    ) -> None:
        self.sock = sock
        self.stream = sock.type == socket.SOCK_STREAM
        self.sysid = sysid
        self.peer = peer
        self.heartbeat_s = heartbeat_s
        self.position_interval_us = position_interval_us
        self.mav = mavlink.MAVLink(None, srcSystem=source[0], srcComponent=source[1])
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 1
            self.mav.signing.timestamp = signing_timestamp(time.time())
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.mode = ""
        self.armed = False
        self.ever_armed = False
        self.history: list[str] = []
        self.texts: list[str] = []
        self.params: dict[str, float] = {}
        self.param_history: list[tuple[str, float, bool]] = []
        self.pos_ned = np.full(3, math.nan)
        self.alt_m = 0.0
        self.hor_m = 0.0
        self.max_hor_m = 0.0
        self.landed_state = 0
        self.lat_lon_deg: tuple[float, float] | None = None  # its last GLOBAL_POSITION_INT
        self.report: dict[str, int] = {}
        self._text_hor_m: list[tuple[str, float]] = []
        self._next_heartbeat = -math.inf
        self._asked = -math.inf
        self._mission: list[Any] = []  # mission protocol answers addressed to us (download)

    # -- where to listen -------------------------------------------------------------------------------------
    @classmethod
    def bundled(cls, instance: int, *, key: bytes | None = None, heartbeat_s: float | None = 0.5) -> Self:
        """On the bundled vehicle's GCS link: binds 127.0.0.1:14550+i, the vehicle at 18570+i, system id
        1+i. Heartbeats at 2 Hz, as QGroundControl: the vehicle's GCS link answers the first address a valid
        frame came from, so they keep a stranger's frame from taking its telemetry away from us."""
        sock = _bind_udp(GCS_LINK_PORT + instance)
        return cls(sock, sysid=1 + instance, peer=("127.0.0.1", VEHICLE_GCS_PORT + instance), key=key,
                   heartbeat_s=heartbeat_s)  # fmt: skip

    @classmethod
    def udp(cls, port: int, *, sysid: int, **kw: Any) -> Self:
        """Binds 127.0.0.1:``port``; the vehicle is whoever sends from ``sysid`` there."""
        return cls(_bind_udp(port), sysid=sysid, **kw)

    @classmethod
    def tcp(cls, port: int, *, sysid: int, connect_timeout_s: float = 30.0, **kw: Any) -> Self:
        """Connects to 127.0.0.1:``port`` (a SITL's serial port on TCP), retrying a refused connection for up
        to ``connect_timeout_s``: right after boot the SITL may not listen yet."""
        deadline = time.monotonic() + connect_timeout_s
        while True:
            try:
                sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
                break
            except ConnectionRefusedError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        return cls(sock, sysid=sysid, **kw)

    # -- sending ---------------------------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        """To the vehicle: on TCP the connection, on UDP its address once known (dropped before)."""
        data = msg.pack(self.mav)
        with contextlib.suppress(OSError):  # a vehicle gone (or not yet there) is what tests look at
            if self.stream:
                self.sock.sendall(data)
            elif self.peer is not None:
                self.sock.sendto(data, self.peer)

    def command(self, cmd: int, *params: float) -> None:
        """COMMAND_LONG to the vehicle's autopilot (params 1..7, missing ones 0)."""
        p = [*params, *([0.0] * (7 - len(params)))]
        self.send(mavlink.MAVLink_command_long_message(self.sysid, AUTOPILOT_COMPID, cmd, 0, *p))

    def set_param(self, name: str, value: float, timeout_s: float = 10.0) -> bool:
        """PARAM_SET (REAL32), sent again every half second until PARAM_VALUE reports the new value (not
        sent while a UDP vehicle's address is unknown)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.send(mavlink.MAVLink_param_set_message(self.sysid, AUTOPILOT_COMPID, name.encode(), value,
                                                        mavlink.MAV_PARAM_TYPE_REAL32))  # fmt: skip
            if self.wait(lambda: self.params.get(name) == value, 0.5):
                return True
        return False

    # -- receiving -------------------------------------------------------------------------------------------
    def poll(self, timeout_s: float = 0.05) -> None:
        """Heartbeat if one is due, then one datagram (or TCP read), at most ``timeout_s`` of waiting."""
        now = time.monotonic()
        if self.heartbeat_s is not None and now >= self._next_heartbeat:
            self._next_heartbeat = now + self.heartbeat_s
            self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                                        0, 0, 0, 3))  # fmt: skip
        self.sock.settimeout(timeout_s)
        try:
            data, addr = self.sock.recvfrom(65535)
        except OSError:  # the timeout, or a socket the vehicle's end has left
            return
        ours = False
        for msg in self.parser.parse_buffer(data) or []:
            if msg.get_srcSystem() != self.sysid or msg.get_srcComponent() != AUTOPILOT_COMPID:
                continue
            ours = True
            self._update(msg)
        if ours and not self.stream:
            self.peer = addr
        # (Re)ask each second: a SITL's message intervals hold for the link they were asked on only.
        if self.position_interval_us is not None and time.monotonic() - self._asked > 1.0:
            self._asked = time.monotonic()
            self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                         self.position_interval_us)  # fmt: skip

    def _update(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            names = ardupilot.name if msg.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA else px4.name
            self.mode = names(msg.custom_mode)
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.ever_armed = self.ever_armed or self.armed
            if not self.history or self.history[-1] != self.mode:
                self.history.append(self.mode)
        elif kind == "LOCAL_POSITION_NED":
            self.pos_ned = np.array([msg.x, msg.y, msg.z])
            self.alt_m = -float(msg.z)
            self.hor_m = math.hypot(msg.x, msg.y)
            self.max_hor_m = max(self.max_hor_m, self.hor_m)
        elif kind == "GLOBAL_POSITION_INT":
            self.lat_lon_deg = (msg.lat * 1e-7, msg.lon * 1e-7)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = int(msg.landed_state)
        elif kind == "STATUSTEXT":
            text = str(msg.text)
            self.texts.append(text)
            self._text_hor_m.append((text, self.hor_m))
            if text.startswith("rx "):
                self.report.update({k: int(v) for k, v in _REPORT.findall(text)})
        elif kind == "PARAM_VALUE":
            self.params[msg.param_id] = msg.param_value
            self.param_history.append((msg.param_id, msg.param_value, self.armed))
        elif (
            kind
            in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ACK", "MISSION_REQUEST_INT", "MISSION_REQUEST")
            and msg.target_system == self.mav.srcSystem
        ):
            self._mission.append(msg)

    def download(self, mission_type: int, timeout_s: float = 20.0) -> list[Any]:
        """The vehicle's mission (0), fence (1) or rally (2) list as its MISSION_ITEM_INT messages, read the
        way a ground station reads it (the test's own reader, not gcs's): MISSION_REQUEST_LIST, then each
        item, each asked again every second until it comes, then MISSION_ACK. Raises TimeoutError."""
        deadline = time.monotonic() + timeout_s
        self._mission.clear()

        def answer(kind: str, seq: int | None = None) -> Any:
            for msg in self._mission:
                if msg.get_type() == kind and getattr(msg, "mission_type", 0) == mission_type and (
                        seq is None or msg.seq == seq):  # fmt: skip
                    return msg
            return None

        count = None
        while count is None:
            self.send(
                mavlink.MAVLink_mission_request_list_message(self.sysid, AUTOPILOT_COMPID, mission_type)
            )
            count = self._await(lambda: answer("MISSION_COUNT"), deadline)
        items = []
        for seq in range(int(count.count)):
            item = None
            while item is None:
                self.send(mavlink.MAVLink_mission_request_int_message(self.sysid, AUTOPILOT_COMPID, seq,
                                                                      mission_type))  # fmt: skip
                item = self._await(functools.partial(answer, "MISSION_ITEM_INT", seq), deadline)
            items.append(item)
        self.send(mavlink.MAVLink_mission_ack_message(self.sysid, AUTOPILOT_COMPID, 0, mission_type))
        return items

    def upload(self, mission_type: int, items: list[Any], timeout_s: float = 20.0) -> int:
        """Put ``items`` (MISSION_ITEM_INT messages; their seq and target are set here) on the vehicle as its
        ``mission_type`` list, as a ground station does; returns the vehicle's MISSION_ACK result."""
        deadline = time.monotonic() + timeout_s
        self._mission.clear()
        count = mavlink.MAVLink_mission_count_message(self.sysid, AUTOPILOT_COMPID, len(items), mission_type)
        self.send(count)
        answered = 0
        while time.monotonic() < deadline:
            self.poll(0.05)
            for msg in self._mission[answered:]:
                answered += 1
                if msg.get_type() == "MISSION_ACK":
                    return int(msg.type)
                item = items[msg.seq]
                item.seq, item.target_system, item.target_component = msg.seq, self.sysid, AUTOPILOT_COMPID
                item.mission_type = mission_type
                self.send(item)
        raise TimeoutError(f"mission type {mission_type}: no MISSION_ACK within {timeout_s:g} s")

    def _await(self, found: Callable[[], Any], deadline: float) -> Any:
        """Poll for up to a second (and never past ``deadline``) until ``found()`` gives a message."""
        until = min(deadline, time.monotonic() + 1.0)
        while time.monotonic() < until:
            msg = found()
            if msg is not None:
                return msg
            self.poll(0.05)
        if time.monotonic() >= deadline:
            raise TimeoutError("no answer to the mission download before its deadline")
        return None

    def wait(self, cond: Callable[[], object], timeout_s: float) -> bool:
        """Poll until ``cond()`` is true (True) or ``timeout_s`` of wall time has passed (False)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.poll()
            if cond():
                return True
        return False

    def text_hor_m(self, part: str) -> float | None:
        """How far from the local origin (horizontally) the vehicle was when the first STATUSTEXT containing
        ``part`` arrived; None if none did."""
        return next((hor for text, hor in self._text_hor_m if part in text), None)

    @property
    def on_ground_disarmed(self) -> bool:
        return not self.armed and self.alt_m < 0.2 and self.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _bind_udp(port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("127.0.0.1", port))
    except OSError:
        sock.close()
        raise
    return sock


def heartbeat_on(connection: str, sysid: int, timeout_s: float = 10.0) -> int:
    """The autopilot field of a HEARTBEAT from ``sysid`` (component 1) heard on ``connection``, a pymavlink
    connection string as gcs would connect with; fails (AssertionError) after ``timeout_s`` per wait."""
    link = mavutil.mavlink_connection(connection, source_system=255, source_component=190, retries=0)
    try:
        msg = link.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout_s)
        while msg is not None and (msg.get_srcSystem(), msg.get_srcComponent()) != (sysid, 1):
            msg = link.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout_s)
        assert msg is not None, f"no HEARTBEAT from sysid {sysid} on {connection} within {timeout_s} s"
        return int(msg.autopilot)
    finally:
        link.close()
