"""A MAVLink 2 session with one vehicle: heartbeats, commands with ACK and retries, modes, parameters.

Built on pymavlink's generated ``ardupilotmega`` dialect (``common`` and ArduPilot's own messages)
directly (one codec object per session, no module-level
dialect switching). Every message sent or received passes through ``tap(direction, msg)`` — the recorder's
hook. Time comes from an injected clock; waits are bounded by deadlines on it.
"""

from __future__ import annotations

import hashlib
import struct
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

# ArduPilot's dialect: common plus its own messages (EKF_STATUS_REPORT, ...); PX4 speaks common.
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.clock import Clock
from gcs.link import ardupilot, mav, px4
from gcs.link.errors import CommandRejected, LinkError, LinkTimeout, ParamNotSet
from gcs.link.transport import Transport
from wire.framing import IFLAG_SIGNED, MAGIC_V2, SIGNATURE_LEN, split_frames
from wire.signing import signing_timestamp

_MAGIC_V2, _IFLAG_SIGNED, _SIGNATURE_LEN = MAGIC_V2, IFLAG_SIGNED, SIGNATURE_LEN

Tap = Callable[[str, Any], None]
EVENT_MSG_ID = 410  # PX4's EVENT (development dialect): its arming-check reasons, as event ids
GCS_HEARTBEAT_PERIOD_S = 1.0  # ArduPilot's GCS failsafe and PX4's data-link loss check watch for these
MAX_DATAGRAMS_PER_POLL = 64  # bounds one poll's work under a flood (the kernel drops what is not read)


@dataclass
class VehicleInfo:
    """What the vehicle's heartbeats say."""

    sysid: int
    compid: int
    autopilot: int
    vehicle_type: int
    base_mode: int = 0
    custom_mode: int = 0
    system_status: int = 0
    last_heartbeat_s: float = 0.0

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def is_px4(self) -> bool:
        return self.autopilot == mav.MAV_AUTOPILOT_PX4

    @property
    def is_ardupilot(self) -> bool:
        return self.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA

    @property
    def mode(self) -> str:
        if self.is_px4:
            return px4.name(self.custom_mode)
        if self.is_ardupilot:
            return ardupilot.name(self.custom_mode)
        return f"custom {self.custom_mode}"


class MavlinkSession:
    """One link to one vehicle (chosen by ``target_sysid``, or the first heartbeat that arrives)."""

    def __init__(
        self,
        transport: Transport,
        *,
        clock: Clock,
        sysid: int = 255,
        compid: int = 190,
        target_sysid: int | None = None,
        tap: Tap | None = None,
        heartbeat_period_s: float | None = GCS_HEARTBEAT_PERIOD_S,
    ) -> None:
        self.transport = transport
        self.clock = clock
        self.codec = _Codec(None, srcSystem=sysid, srcComponent=compid)
        self.codec.robust_parsing = True
        # UDP: each datagram is parsed on its own (a stranger's truncated frame cannot swallow the next one)
        self._datagrams = bool(getattr(transport, "datagrams", False))
        self.target_sysid = target_sysid
        self.vehicle: VehicleInfo | None = None
        self.tap = tap
        # What arrived and what was dropped (see counters()); only ``accepted`` messages reach the caller.
        self.datagrams = 0
        self.received = 0  # valid frames of the dialect, from anyone
        self.accepted = 0
        self.bad_data = 0  # garbage, truncated frames, bad CRC or length
        self.bad_signature = 0  # with signing: unsigned, wrongly signed, replayed
        self.unknown = 0  # valid frames of message ids the dialect does not have
        self.ignored_before_vehicle = 0  # anything but a heartbeat choosing the vehicle, before one is chosen
        self.ignored_other_systems = 0
        self.ignored_other_components = 0  # our vehicle's system id, not its autopilot
        # (our clock's time, severity, text) of the vehicle's STATUSTEXTs and (time, id, args) of its EVENTs
        self.statustext: deque[tuple[float, int, str]] = deque(maxlen=200)
        self.events: deque[tuple[float, int, bytes]] = deque(maxlen=200)  # PX4 EVENT, decoded by hand
        self.heartbeat_period_s = heartbeat_period_s
        self._next_heartbeat_s = -float("inf")
        self.heartbeats_sent = 0
        self._inbox: deque[Any] = deque(maxlen=10000)
        self.latest: dict[str, Any] = {}
        use_sender = getattr(transport, "use_sender", None)  # a lockstep link grants time as our messages
        if use_sender is not None:
            use_sender(self.send)

    # -- signing -----------------------------------------------------------------------------------
    def setup_signing(self, key: bytes, *, link_id: int = 0) -> None:
        """Sign everything sent with the 32-byte ``key``; incoming signed traffic is checked with it."""
        if len(key) != 32:
            raise LinkError("a MAVLink 2 signing key is 32 bytes")
        s = self.codec.signing
        s.secret_key = key
        s.sign_outgoing = True
        s.link_id = link_id
        s.timestamp = signing_timestamp(time.time())

    # -- raw I/O -----------------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        data = msg.pack(self.codec)
        self.transport.send(bytes(data))
        if self.tap is not None:
            self.tap("out", msg)

    def counters(self) -> dict[str, int]:
        """What the session received and what it dropped (the ``ignored_*`` ones never reach the flight)."""
        names = ("datagrams", "received", "accepted", "bad_data", "bad_signature", "unknown",
                 "ignored_before_vehicle", "ignored_other_systems", "ignored_other_components")  # fmt: skip
        return {name: int(getattr(self, name)) for name in names}

    def _decode(self, data: bytes) -> list[Any]:
        """The valid messages of one datagram (or stream chunk); everything else is counted."""
        if not self._datagrams:
            try:
                msgs = self.codec.parse_buffer(data) or []
            except mavlink.MAVError:
                self.bad_data += 1
                return []
        else:
            msgs = []
            for frame in split_frames(data):
                if frame is None or (frame[0] == _MAGIC_V2 and frame[2] & ~_IFLAG_SIGNED):
                    self.bad_data += 1
                    continue
                try:
                    msgs.append(self.codec.decode(bytearray(frame)))
                except mavlink.MAVError as exc:
                    msgs.append(mavlink.MAVLink_bad_data(bytearray(frame), exc.message))
                except Exception:  # nothing a peer sends may raise out of the session
                    self.bad_data += 1
        good = []
        for msg in msgs:
            if isinstance(msg, mavlink.MAVLink_bad_data):
                if "signature" in str(getattr(msg, "reason", "")):
                    self.bad_signature += 1
                else:
                    self.bad_data += 1
            elif isinstance(msg, mavlink.MAVLink_unknown):
                self.unknown += 1
                event = _event_payload(bytes(msg.get_msgbuf()))  # (development.xml, not our dialect)
                if event is not None:
                    self.events.append((self.clock.monotonic(), *_event_fields(event)))
            else:
                good.append(msg)
        return good

    def heartbeat(self) -> None:
        """Our HEARTBEAT (a ground station's) when one is due: every wait of the session polls, so a flight
        sends it once a period from its first poll to its last, whatever it is doing."""
        if self.heartbeat_period_s is None:
            return
        now = self.clock.monotonic()
        if now < self._next_heartbeat_s:
            return
        period = self.heartbeat_period_s  # on a schedule: late polls do not stretch the period
        nxt = self._next_heartbeat_s + period
        self._next_heartbeat_s = nxt if now - nxt < period else now + period
        self.heartbeats_sent += 1
        self.send(mavlink.MAVLink_heartbeat_message(
            mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE, mav.MAVLINK_VERSION
        ))  # fmt: skip

    def recent_statustext(self, since_s: float, max_severity: int = mav.MAV_SEVERITY_NOTICE) -> list[str]:
        """The vehicle's STATUSTEXTs since ``since_s`` (our clock) at ``max_severity`` or worse, in the order
        of their last saying, repeats dropped (ArduPilot repeats its current PreArm reasons every 30 s: the
        last one is the latest reason, not the first one ever said)."""
        last: dict[str, float] = {}
        for t, sev, text in self.statustext:
            if t >= since_s and sev <= max_severity:
                last.pop(text, None)
                last[text] = t
        return list(last)

    def poll(self, timeout_s: float = 0.0) -> list[Any]:
        """Read datagrams (waiting up to ``timeout_s`` for the first) until one holds messages from our
        vehicle, nothing more is waiting, or ``MAX_DATAGRAMS_PER_POLL`` were read; returns those messages.

        So an empty answer means "nothing from the vehicle is waiting", not "a stranger's datagram came
        first": traffic from others cannot hold our vehicle's telemetry back in the socket. Only our
        vehicle's autopilot (its system and component id) is listened to: until a heartbeat has chosen it
        nothing else passes, and afterwards other systems and components are counted and dropped. A UDP
        link answers the sender of the last datagram that carried one of our vehicle's messages."""
        self.heartbeat()
        wait_s = timeout_s
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            data = self.transport.recv(wait_s)
            if not data:
                return []
            wait_s = 0.0
            out = self._handle(data)
            if out:
                return out
        return []

    def _handle(self, data: bytes) -> list[Any]:
        self.datagrams += 1
        out = []
        now = self.clock.monotonic()
        for msg in self._decode(data):
            self.received += 1
            if self.tap is not None:
                self.tap("in", msg)
            src = msg.get_srcSystem()
            first_heartbeat = (
                msg.get_type() == "HEARTBEAT"
                and msg.get_srcComponent() == mav.MAV_COMP_ID_AUTOPILOT1
                and self.vehicle is None
            )
            if first_heartbeat and (self.target_sysid is None or src == self.target_sysid):
                self.vehicle = VehicleInfo(src, msg.get_srcComponent(), msg.autopilot, msg.type)
                self.target_sysid = src
            if self.target_sysid is not None and src != self.target_sysid:
                self.ignored_other_systems += 1
                continue
            if self.vehicle is None:
                self.ignored_before_vehicle += 1
                continue
            if msg.get_srcComponent() != self.vehicle.compid:
                self.ignored_other_components += 1
                continue
            if (
                msg.get_type() == "HEARTBEAT"
                and self.vehicle is not None
                and msg.get_srcComponent() == mav.MAV_COMP_ID_AUTOPILOT1
            ):
                v = self.vehicle
                v.base_mode, v.custom_mode, v.system_status = (
                    msg.base_mode,
                    msg.custom_mode,
                    msg.system_status,
                )
                v.last_heartbeat_s = now
            elif msg.get_type() == "STATUSTEXT":
                self.statustext.append((now, int(msg.severity), str(msg.text)))

            self.latest[msg.get_type()] = msg
            self._inbox.append(msg)
            out.append(msg)
        if out:
            self.accepted += len(out)
            confirm = getattr(self.transport, "confirm_peer", None)
            if confirm is not None:
                confirm()
        return out

    def discard_inbox(self) -> None:
        """Forget what arrived so far: a :meth:`wait_for` after it sees only what comes next (an answer to
        an earlier request is not this one's)."""
        self._inbox.clear()

    def wait_for(self, match: Callable[[Any], bool], timeout_s: float) -> Any | None:
        """The first message from the vehicle since the last :meth:`discard_inbox` (or wait) that ``match``
        accepts, waiting at most ``timeout_s``; None when none came. Messages before it are dropped."""
        return self._wait_for(match, timeout_s)

    def _wait_for(self, match: Callable[[Any], bool], timeout_s: float) -> Any | None:
        deadline = self.clock.monotonic() + timeout_s
        while True:
            while self._inbox:
                msg = self._inbox.popleft()
                if match(msg):
                    return msg
            remaining = deadline - self.clock.monotonic()
            if remaining <= 0:
                return None
            self.poll(min(remaining, 0.05))

    # -- discovery ---------------------------------------------------------------------------------
    def wait_heartbeat(self, timeout_s: float = 10.0) -> VehicleInfo:
        deadline = self.clock.monotonic() + timeout_s
        while self.vehicle is None:
            remaining = deadline - self.clock.monotonic()
            if remaining <= 0:
                which = f"sysid {self.target_sysid}" if self.target_sysid is not None else "any vehicle"
                raise LinkTimeout(f"no heartbeat from {which} within {timeout_s:g} s")
            self.poll(min(remaining, 0.1))
        return self.vehicle

    def _target(self) -> VehicleInfo:
        if self.vehicle is None:
            raise LinkError("no vehicle yet: wait for its heartbeat first")
        return self.vehicle

    # -- commands ----------------------------------------------------------------------------------
    def command(
        self, command: int, *params: float, retries: int = 3, timeout_s: float = 1.0, name: str | None = None
    ) -> int:
        """COMMAND_LONG with up to ``retries`` resends; returns MAV_RESULT_ACCEPTED or raises."""
        v = self._target()
        label = name or mav.command_name(command)
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(retries + 1):
            self.send(mavlink.MAVLink_command_long_message(v.sysid, v.compid, command, attempt, *p[:7]))
            ack = self._wait_for(
                lambda m: (
                    m.get_type() == "COMMAND_ACK"
                    and m.command == command
                    and m.result != mav.MAV_RESULT_IN_PROGRESS
                ),
                timeout_s,
            )
            if ack is None:
                continue
            if ack.result != mav.MAV_RESULT_ACCEPTED:
                raise CommandRejected(label, int(ack.result), mav.result_name(int(ack.result)))
            return int(ack.result)
        raise LinkTimeout(f"{label}: no COMMAND_ACK after {retries + 1} tries of {timeout_s:g} s")

    def send_command(self, command: int, *params: float, confirmation: int = 0) -> None:
        """COMMAND_LONG without waiting (for callers that must keep streaming); see :meth:`ack_for`."""
        v = self._target()
        p = list(params) + [0.0] * (7 - len(params))
        self.send(mavlink.MAVLink_command_long_message(v.sysid, v.compid, command, confirmation, *p[:7]))

    def ack_for(self, command: int) -> int | None:
        """The result of the latest COMMAND_ACK for ``command`` seen by :meth:`poll`, or None."""
        ack = self.latest.get("COMMAND_ACK")
        if ack is not None and ack.command == command and ack.result != mav.MAV_RESULT_IN_PROGRESS:
            return int(ack.result)
        return None

    def _confirm(self, check: Callable[[VehicleInfo], bool], what: str, timeout_s: float) -> None:
        """Wait for a heartbeat showing ``check`` — a mode or arming state is confirmed by it, not the ACK."""
        deadline = self.clock.monotonic() + timeout_s
        v = self._target()
        while not check(v):
            remaining = deadline - self.clock.monotonic()
            if remaining <= 0:
                raise LinkTimeout(
                    f"the vehicle did not show {what} within {timeout_s:g} s (it reports {v.mode})"
                )
            self.poll(min(remaining, 0.05))

    def set_mode_px4(self, main: int, sub: int = 0, *, timeout_s: float = 3.0) -> None:
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        self.command(
            mav.MAV_CMD_DO_SET_MODE,
            base,
            main,
            sub,
            name=f"set mode {px4.name(px4.custom_mode(main, sub))}",
        )
        want = px4.custom_mode(main, sub)
        self._confirm(lambda v: v.custom_mode == want, px4.name(want), timeout_s)

    def set_mode_ardupilot(self, mode: int, *, timeout_s: float = 3.0) -> None:
        """DO_SET_MODE with ArduPilot's mode number in param 2; confirmed by the heartbeat."""
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        self.command(mav.MAV_CMD_DO_SET_MODE, base, mode, name=f"set mode {ardupilot.name(mode)}")
        self._confirm(lambda v: v.custom_mode == mode, ardupilot.name(mode), timeout_s)

    def arm(self, *, force: bool = False, timeout_s: float = 3.0) -> None:
        self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, mav.ARM_DISARM_FORCE if force else 0, name="arm")
        self._confirm(lambda v: v.armed, "armed", timeout_s)

    def disarm(self, *, force: bool = False, timeout_s: float = 3.0) -> None:
        self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, mav.ARM_DISARM_FORCE if force else 0, name="disarm")
        self._confirm(lambda v: not v.armed, "disarmed", timeout_s)

    # -- parameters --------------------------------------------------------------------------------
    def read_param(self, param_id: str, *, retries: int = 3, timeout_s: float = 1.0) -> float:
        """A parameter's value; PX4's INT32 parameters (bytes of the int in the float field) are decoded."""
        v = self._target()
        for _ in range(retries + 1):
            self.send(mavlink.MAVLink_param_request_read_message(v.sysid, v.compid, param_id.encode(), -1))
            msg = self._wait_for(
                lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == param_id, timeout_s
            )
            if msg is not None:
                # ArduPilot sends integers as their float value; PX4 byte-wise (MAVLink's two conventions)
                return decode_param(msg.param_value, msg.param_type, bytewise=not v.is_ardupilot)
        raise LinkTimeout(f"parameter {param_id}: no PARAM_VALUE after {retries + 1} tries")

    def set_param(
        self,
        param_id: str,
        value: float,
        *,
        param_type: int = mav.MAV_PARAM_TYPE_REAL32,
        retries: int = 3,
        timeout_s: float = 1.0,
    ) -> float:
        """PARAM_SET, confirmed by the PARAM_VALUE the vehicle answers with: its value must be ``value``
        (as the vehicle stores it: float32, or the integer). Re-sent on silence or on a stale answer (a
        PARAM_VALUE broadcast before ours arrived); :class:`ParamNotSet` when the vehicle keeps another
        value, :class:`LinkTimeout` when it never answers."""
        v = self._target()
        is_int = param_type in _INT_PARAM_TYPES
        want = float(round(value)) if is_int else float(np.float32(value))
        wire = encode_int_param(round(value)) if is_int and not v.is_ardupilot else float(value)
        reported: float | None = None
        for _ in range(retries + 1):
            self.send(
                mavlink.MAVLink_param_set_message(v.sysid, v.compid, param_id.encode(), wire, param_type)
            )
            msg = self._wait_for(
                lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == param_id, timeout_s
            )
            if msg is None:
                continue
            reported = decode_param(msg.param_value, msg.param_type, bytewise=not v.is_ardupilot)
            if reported == want:
                return reported
        if reported is None:
            raise LinkTimeout(f"parameter {param_id}: no PARAM_VALUE after {retries + 1} PARAM_SETs")
        raise ParamNotSet(param_id, want, reported)


_INT_PARAM_TYPES = (
    mav.MAV_PARAM_TYPE_INT32,
    mav.MAV_PARAM_TYPE_UINT32,
    mav.MAV_PARAM_TYPE_INT16,
    mav.MAV_PARAM_TYPE_UINT16,
    mav.MAV_PARAM_TYPE_INT8,
    mav.MAV_PARAM_TYPE_UINT8,
)


class _Codec(mavlink.MAVLink):
    """pymavlink's codec with the signature checked before a stream's timestamp is recorded.

    pymavlink records a stream's timestamp first, so one forged frame with a far-future timestamp in our
    vehicle's name would make every real frame after it a "replay": anyone could cut gcs off its vehicle.
    Here only authentic frames move the timestamps (the same order as the bundled vehicle's checker)."""

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = self.signing.secret_key
        if key is None or len(msgbuf) < 12 + _SIGNATURE_LEN:
            return False
        if hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6] != bytes(msgbuf[-6:]):
            return False
        tlow, thigh = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
        timestamp = tlow | thigh << 32
        stream = (msgbuf[-13], srcSystem, srcComponent)
        last = self.signing.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            return False  # a replay
        if last is None and timestamp + 6_000_000 < self.signing.timestamp:
            return False  # a new stream more than a minute old
        self.signing.stream_timestamps[stream] = timestamp
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        return True


def _event_payload(frame: bytes) -> bytes | None:
    """The payload of a MAVLink 2 frame of EVENT (id 410), or None (pymavlink hands unknown messages over
    as the whole frame, with id -2)."""
    if len(frame) < 10 or frame[0] != _MAGIC_V2:
        return None
    if int.from_bytes(frame[7:10], "little") != EVENT_MSG_ID:
        return None
    return frame[10 : 10 + frame[1]]


def _event_fields(payload: bytes) -> tuple[int, bytes]:
    """EVENT's id and arguments from its payload (wire order: id u32, time u32, sequence u16, destination
    component and system, log levels u8, arguments u8[40]; MAVLink 2 trims trailing zeros)."""
    padded = payload + bytes(max(0, 53 - len(payload)))
    return struct.unpack_from("<I", padded)[0], padded[13:53]


def decode_param(value: float, param_type: int, *, bytewise: bool = True) -> float:
    """PX4 sends integer parameters byte-wise inside the float field (MAV_PARAM_TYPE_INT32 and smaller);
    ArduPilot casts them to float (``bytewise=False``)."""
    if bytewise and param_type in _INT_PARAM_TYPES:
        fmt = "<I" if param_type == mav.MAV_PARAM_TYPE_UINT32 else "<i"
        return float(struct.unpack(fmt, struct.pack("<f", value))[0])
    return float(value)


def encode_int_param(value: int) -> float:
    """The float whose bytes are ``value`` as int32 (what PX4 puts in PARAM_VALUE / PARAM_SET)."""
    return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
