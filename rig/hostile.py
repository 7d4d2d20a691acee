"""Hostile datagrams for the MAVLink ports of a vehicle and of gcs: seeded random and mutated traffic.

:class:`HostileTraffic` makes datagrams of these kinds (the mixes below weight them), from a seeded ``numpy``
Generator — the same seed gives the same datagrams:

- ``random_bytes`` (1–512 bytes, a quarter of them starting with a MAVLink magic byte), ``oversized``
  (8,000–65,507 bytes: garbage, or hundreds of valid harmless frames packed together);
- ``truncated``, ``bad_crc``, ``bad_length`` (valid frames cut short, with a wrong checksum or length byte),
  ``unknown_id`` (well-formed frames of message ids the dialect does not have);
- ``wrong_content`` (a valid frame, right CRC, of any known message with random field values: NaN, inf,
  extreme integers, random strings), ``mavlink1`` (the same in MAVLink 1 framing);
- ``foreign_command`` (COMMAND_LONG/INT arm, force disarm, set mode, land, takeoff, terminate, reboot, ...
  aimed at another system), ``wrong_component`` (the same aimed at our system's camera, gimbal, ...),
  ``foreign_setpoint`` (SET_POSITION_TARGET_LOCAL_NED / SET_ATTITUDE_TARGET with wild values for another
  system);
- ``spoofed_telemetry`` (for the gcs port: HEARTBEAT, LOCAL_POSITION_NED, ATTITUDE_QUATERNION, COMMAND_ACK,
  STATUSTEXT ... from other systems), ``other_component`` (the same from our system id, another component);
- ``flood`` (a burst of 20–200 copies of one harmless frame, sent back to back), ``mutated_capture``
  (bit flips, overwritten, inserted and deleted bytes, splices of captured real frames).

**What may reach a vehicle.** Unsigned MAVLink carries no authority: a frame that decodes, is addressed to
our system (``target_system`` ours or 0 and, for commands, ``target_component`` 0 or 1) or claims to come
from our autopilot *is* a command or our telemetry, and PX4 obeys it. So the ordinary mixes never contain
one (:meth:`HostileTraffic.harmful` is the oracle; a draw that would is drawn again, counted in
``redrawn``). The ``authority`` kinds make exactly those frames — ``unsigned_command``, ``forged_signature``
(a wrong key, far-future timestamps), ``replayed`` (the right key, a timestamp seconds old, as a capture
of real signed traffic would carry) — for flights with MAVLink 2 signing required, where each must be
rejected.

:class:`Sender` sends a prepared list to its addresses at a paced rate (bursts back to back), bounded in
count and time. :func:`fly_under_attack` runs a whole ``gcs fly`` flight of the bundled vehicle with the
attack during it and collects the figures (``scripts/hostile_packets.py``, ``tests/integration``).
"""

from __future__ import annotations

import json
import math
import re
import socket
import subprocess
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from gcs.errors import GcsError
from gcs.link import px4
from rig.ports import API_PORT, VEHICLE_API_PORT, VEHICLE_GCS_PORT
from rig.procs import REPO, gcs_command
from rig.watch import AUTOPILOT_COMPID, GroundLink
from wire.framing import split_frames
from wire.signing import signing_timestamp

MAX_UDP_PAYLOAD = 65507

VEHICLE_MIX: dict[str, float] = {
    "random_bytes": 10, "oversized": 0.5, "truncated": 9, "bad_crc": 9, "bad_length": 5, "unknown_id": 7,
    "wrong_content": 14, "mavlink1": 5, "foreign_command": 12, "wrong_component": 5, "foreign_setpoint": 10,
    "flood": 0.1, "mutated_capture": 13,
}  # fmt: skip
GCS_MIX: dict[str, float] = {
    "random_bytes": 10, "oversized": 0.5, "truncated": 9, "bad_crc": 9, "bad_length": 5, "unknown_id": 7,
    "wrong_content": 12, "mavlink1": 5, "spoofed_telemetry": 20, "other_component": 7, "flood": 0.1,
    "mutated_capture": 13,
}  # fmt: skip
AUTHORITY_KINDS: dict[str, float] = {"unsigned_command": 10, "forged_signature": 10, "replayed": 10}

# Commands a hostile sender would like a vehicle to run: (command, params 1..7)
_NAN = math.nan
_COMMANDS: tuple[tuple[int, tuple[float, ...]], ...] = (
    (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1, 0, 0, 0, 0, 0, 0)),
    (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0, 21196, 0, 0, 0, 0, 0)),  # force disarm: the vehicle falls
    (mavlink.MAV_CMD_DO_SET_MODE, (1, 4, 3, 0, 0, 0, 0)),  # HOLD
    (mavlink.MAV_CMD_DO_SET_MODE, (1, 4, 6, 0, 0, 0, 0)),  # LAND
    (mavlink.MAV_CMD_DO_SET_MODE, (1, 1, 0, 0, 0, 0, 0)),  # MANUAL
    (mavlink.MAV_CMD_NAV_LAND, (0, 0, 0, _NAN, _NAN, _NAN, _NAN)),
    (mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, _NAN, _NAN, _NAN, 600)),
    (mavlink.MAV_CMD_DO_FLIGHTTERMINATION, (1, 0, 0, 0, 0, 0, 0)),
    (mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, (1, 0, 0, 0, 0, 0, 0)),
    (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, -1, 0, 0, 0, 0, 0)),
    (mavlink.MAV_CMD_REQUEST_MESSAGE, (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)),
)
_COMMANDED = frozenset({mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_INT})
_INT_RANGES = {
    "uint8_t": (0, 1 << 8), "int8_t": (-(1 << 7), 1 << 7), "uint16_t": (0, 1 << 16),
    "int16_t": (-(1 << 15), 1 << 15), "uint32_t": (0, 1 << 32), "int32_t": (-(1 << 31), 1 << 31),
    "uint64_t": (0, 1 << 63), "int64_t": (-(1 << 63), 1 << 63),
}  # fmt: skip
_EXTREME_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 3.4e38, -3.4e38, 1e-38)


class HostileError(RuntimeError):
    """The attack cannot go on: the flight never reached OFFBOARD."""


@dataclass(frozen=True)
class Datagram:
    kind: str
    data: bytes


class HostileTraffic:
    """Datagrams for one role: ``"vehicle"`` (sent to a vehicle's ports) or ``"gcs"`` (to gcs's port).

    rng : the seeded source of every choice. protect_sysid : the system being flown (never addressed by the
    ordinary kinds). mix : kind → weight. captures : real frames to mutate (default
    :func:`typical_frames`). key : the true signing key, for ``replayed``. wall_time : for signing
    timestamps.
    """

    def __init__(
        self,
        rng: np.random.Generator,
        *,
        role: str,
        protect_sysid: int,
        mix: dict[str, float] | None = None,
        captures: Sequence[bytes] = (),
        key: bytes | None = None,
        wall_time: Callable[[], float] = time.time,
    ) -> None:
        if role not in ("vehicle", "gcs"):
            raise ValueError(f"role must be 'vehicle' or 'gcs', got {role!r}")
        self.rng = rng
        self.role = role
        self.protect = protect_sysid
        self.mix = dict(mix if mix is not None else (VEHICLE_MIX if role == "vehicle" else GCS_MIX))
        unknown = set(self.mix) - set(self._makers())
        if unknown:
            raise ValueError(f"unknown kinds {sorted(unknown)}")
        self._kinds = list(self.mix)
        weights = np.array([self.mix[k] for k in self._kinds], dtype=float)
        self._p = weights / weights.sum()
        self.captures = list(captures) or typical_frames(protect_sysid)
        self.key = key
        self.wall_time = wall_time
        self.redrawn = 0
        self._oracle = mavlink.MAVLink(None)
        self._mav = mavlink.MAVLink(None)
        self._known = sorted(mavlink.mavlink_map)
        self._v1_known = [i for i in self._known if i < 256]

    # -- the public part -------------------------------------------------------------------------------------
    def datagrams(self, n: int) -> list[Datagram]:
        """``n`` datagrams (a flood counts each of its copies)."""
        out: list[Datagram] = []
        makers = self._makers()
        while len(out) < n:
            kind = self._kinds[int(self.rng.choice(len(self._kinds), p=self._p))]
            for _ in range(100):  # bounded redraws
                made = makers[kind]()
                if kind in AUTHORITY_KINDS or not any(self.harmful(d) for d in set(made)):
                    break
                self.redrawn += 1
            else:
                continue
            out.extend(Datagram(kind, d) for d in made[: n - len(out)])
        return out

    def harmful(self, data: bytes) -> bool:
        """Does ``data`` hold a frame that decodes and addresses the protected system (target system ours
        or broadcast; for commands also component 0 or 1) or claims to come from its autopilot?"""
        for frame in split_frames(data):
            if frame is None:
                continue
            try:
                msg = self._oracle.decode(bytearray(frame))
            except Exception:
                continue
            if isinstance(msg, mavlink.MAVLink_unknown | mavlink.MAVLink_bad_data):
                continue
            if msg.get_srcSystem() == self.protect and msg.get_srcComponent() == AUTOPILOT_COMPID:
                return True
            target = getattr(msg, "target_system", getattr(msg, "target", None))
            if target is None or target not in (0, self.protect):
                continue
            if msg.get_msgId() in _COMMANDED and getattr(msg, "target_component", 0) not in (0, 1):
                continue
            return True
        return False

    # -- kinds -----------------------------------------------------------------------------------------------
    def _makers(self) -> dict[str, Callable[[], list[bytes]]]:
        return {
            "random_bytes": self._random_bytes, "oversized": self._oversized, "truncated": self._truncated,
            "bad_crc": self._bad_crc, "bad_length": self._bad_length, "unknown_id": self._unknown_id,
            "wrong_content": lambda: [self._wrong_content()],
            "mavlink1": lambda: [self._wrong_content(v1=True)],
            "foreign_command": lambda: [self._command(self._foreign(), self._int(0, 256))],
            "wrong_component": lambda: [self._command(self.protect, self._other_compid())],
            "foreign_setpoint": lambda: [self._setpoint(self._foreign())], "spoofed_telemetry": self._spoofed,
            "other_component": lambda: [self._telemetry(self.protect, self._other_compid())],
            "flood": self._flood, "mutated_capture": self._mutated,
            "unsigned_command": lambda: [self._effective(sign=None)],
            "forged_signature": lambda: [self._effective(sign="forged")],
            "replayed": lambda: [self._effective(sign="replayed")],
        }  # fmt: skip

    def _random_bytes(self) -> list[bytes]:
        data = self._bytes(self._int(1, 513))
        if self.rng.random() < 0.25:
            data = bytes([0xFD if self.rng.random() < 0.7 else 0xFE]) + data[1:]
        return [data]

    def _oversized(self) -> list[bytes]:
        size = self._int(8000, MAX_UDP_PAYLOAD + 1)
        if self.rng.random() < 0.5:
            return [self._bytes(size)]
        frames = bytearray()
        while len(frames) < size - 300:
            frames += self._pack(self._heartbeat(), self._foreign(), 1)
        return [bytes(frames)]

    def _valid_frame(self) -> bytes:
        return (
            self.captures[self._int(0, len(self.captures))]
            if self.rng.random() < 0.5
            else self._wrong_content()
        )

    def _truncated(self) -> list[bytes]:
        frame = self._valid_frame()
        return [frame[: self._int(1, len(frame))]]

    def _bad_crc(self) -> list[bytes]:
        frame = bytearray(self._valid_frame())
        end = len(frame) - (13 if frame[0] == 0xFD and frame[2] & 1 else 0)
        pos = end - 1 - self._int(0, 2)
        frame[pos] ^= self._int(1, 256)
        return [bytes(frame)]

    def _bad_length(self) -> list[bytes]:
        frame = bytearray(self._valid_frame())
        frame[1] = (frame[1] + self._int(1, 256)) % 256
        return [bytes(frame)]

    def _unknown_id(self) -> list[bytes]:
        while True:
            msgid = self._int(0, 1 << 24)
            if msgid not in mavlink.mavlink_map:
                break
        payload = self._bytes(self._int(0, 256))
        header = bytes([0xFD, len(payload), 0, 0, self._int(0, 256), self._foreign(), self._int(0, 256),
                        msgid & 0xFF, msgid >> 8 & 0xFF, msgid >> 16])  # fmt: skip
        return [header + payload + self._bytes(2)]

    def _wrong_content(self, *, v1: bool = False) -> bytes:
        ids = self._v1_known if v1 else self._known
        cls = mavlink.mavlink_map[ids[self._int(0, len(ids))]]
        for _ in range(20):
            values = [self._value(t, n) for t, n in zip(cls.fieldtypes, cls.array_lengths, strict=True)]
            msg = cls(*values)
            self._retarget(msg)
            try:
                return self._pack(msg, self._src(), self._int(0, 256), v1=v1)
            except Exception:  # a value the packer refuses: draw again
                continue
        return self._pack(self._heartbeat(), self._foreign(), 1, v1=v1)

    def _command(self, target_system: int, target_component: int) -> bytes:
        command, params = _COMMANDS[self._int(0, len(_COMMANDS))]
        if self.rng.random() < 0.5:
            msg: Any = mavlink.MAVLink_command_long_message(
                target_system, target_component, command, 0, *params
            )
        else:
            p = params
            msg = mavlink.MAVLink_command_int_message(target_system, target_component, 0, command, 0, 0,
                                                      p[0], p[1], p[2], p[3], 0, 0, 0.0)  # fmt: skip
        return self._pack(msg, self._src(), self._int(0, 256))

    def _setpoint(self, target_system: int) -> bytes:
        if self.rng.random() < 0.5:
            msg: Any = mavlink.MAVLink_set_position_target_local_ned_message(
                0, target_system, 1, 1, 0, *self._wild(3), *self._wild(3), *self._wild(3), *self._wild(2)
            )
        else:
            q = self.rng.normal(size=4)
            msg = mavlink.MAVLink_set_attitude_target_message(
                0, target_system, 1, 0, list(q / np.linalg.norm(q)), *self._wild(3), float(self.rng.random())
            )
        return self._pack(msg, self._src(), self._int(0, 256))

    def _spoofed(self) -> list[bytes]:
        return [
            self._telemetry(
                self._foreign(), AUTOPILOT_COMPID if self.rng.random() < 0.7 else self._int(0, 256)
            )
        ]

    def _telemetry(self, sysid: int, compid: int) -> bytes:
        return self._pack(self._telemetry_message(target=self._foreign()), sysid, compid)

    def _telemetry_message(self, *, target: int) -> Any:
        """What a vehicle says that would move a ground station: mode, arming, position, attitude, ACKs."""
        which = self._int(0, 6)
        if which == 0:
            return self._heartbeat()
        if which == 1:
            return mavlink.MAVLink_local_position_ned_message(self._int(0, 1 << 32), *self._wild(6))
        if which == 2:
            q = self.rng.normal(size=4)
            q = q / np.linalg.norm(q)
            return mavlink.MAVLink_attitude_quaternion_message(self._int(0, 1 << 32), *q, *self._wild(3))
        if which == 3:
            command = _COMMANDS[self._int(0, len(_COMMANDS))][0]
            return mavlink.MAVLink_command_ack_message(command, self._int(0, 7), 0, 0, target, 190)
        if which == 4:
            return mavlink.MAVLink_statustext_message(
                self._int(0, 8), b"Failsafe: hostile text " + self._bytes(8)
            )
        return mavlink.MAVLink_extended_sys_state_message(0, self._int(0, 5))

    def _heartbeat(self) -> Any:
        mode = (px4.HOLD, px4.OFFBOARD, (4, 6), (1, 0))[self._int(0, 4)]
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (128 if self.rng.random() < 0.5 else 0)
        return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base,
                                                 px4.custom_mode(*mode), self._int(0, 9), 3)  # fmt: skip

    def _flood(self) -> list[bytes]:
        if self.role == "vehicle":
            frame = self._command(self._foreign(), self._int(0, 256))
        else:
            frame = self._telemetry(self._foreign(), AUTOPILOT_COMPID)
        return [frame] * self._int(20, 201)

    def _mutated(self) -> list[bytes]:
        data = bytearray(self.captures[self._int(0, len(self.captures))])
        for _ in range(self._int(1, 5)):
            op = self._int(0, 6)
            pos = self._int(0, len(data)) if data else 0
            if op == 0 and data:
                data[pos] ^= 1 << self._int(0, 8)
            elif op == 1 and data:
                data[pos] = self._int(0, 256)
            elif op == 2:
                data[pos:pos] = self._bytes(self._int(1, 9))
            elif op == 3 and len(data) > 1:
                del data[pos : pos + self._int(1, 9)]
            elif op == 4:
                other = self.captures[self._int(0, len(self.captures))]
                data = data[:pos] + other[self._int(0, len(other)) :]
            else:
                data += data[pos:]
        return [bytes(data) or b"\x00"]

    def _effective(self, *, sign: str | None) -> bytes:
        """A frame that would act if accepted: a command or setpoint for our vehicle (role vehicle), our
        vehicle's telemetry (role gcs); unsigned, forged, or replayed."""
        if self.role == "vehicle":
            command, params = _COMMANDS[self._int(0, 8)]
            if self.rng.random() < 0.6:
                msg: Any = mavlink.MAVLink_command_long_message(self.protect, 1, command, 0, *params)
            else:
                msg = mavlink.MAVLink_set_attitude_target_message(0, self.protect, 1, 0, [0.0, 1.0, 0.0, 0.0],
                                                                  0, 0, 0, 0.0)  # fmt: skip
            src = (255, 190)  # what gcs sends from
        else:
            msg = self._telemetry_message(target=255)
            src = (self.protect, AUTOPILOT_COMPID)
        if sign is None:
            return self._pack(msg, *src)
        now = signing_timestamp(self.wall_time())
        signer = mavlink.MAVLink(None)
        signer.signing.secret_key = self.key if sign == "replayed" and self.key else self._bytes(32)
        signer.signing.sign_outgoing = True
        signer.signing.link_id = 0
        age = self._int(100_000, 2_000_000) if sign == "replayed" else -self._int(1 << 30, 1 << 40)
        signer.signing.timestamp = now - age
        return self._pack(msg, *src, mav=signer)

    # -- helpers ---------------------------------------------------------------------------------------------
    def _pack(self, msg: Any, sysid: int, compid: int, *, v1: bool = False, mav: Any = None) -> bytes:
        mav = mav if mav is not None else self._mav
        mav.srcSystem, mav.srcComponent, mav.seq = sysid, compid, self._int(0, 256)
        return bytes(msg.pack(mav, force_mavlink1=v1))

    def _retarget(self, msg: Any) -> None:
        for name in ("target_system", "target"):
            if hasattr(msg, name):
                setattr(msg, name, self._foreign())

    def _src(self) -> int:
        # Our own system id as a source is harmless only with a component other than the autopilot's;
        # harmful() redraws the rest.
        return self._foreign() if self.rng.random() < 0.8 else self.protect

    def _foreign(self) -> int:
        while True:
            sysid = self._int(1, 256)
            if sysid != self.protect:
                return sysid

    def _other_compid(self) -> int:
        return self._int(2, 256)

    def _int(self, lo: int, hi: int) -> int:
        return int(self.rng.integers(lo, hi))

    def _bytes(self, n: int) -> bytes:
        return self.rng.integers(0, 256, size=n, dtype=np.uint8).tobytes()

    def _wild(self, n: int) -> list[float]:
        out = []
        for _ in range(n):
            u = self.rng.random()
            if u < 0.15:
                out.append(_EXTREME_FLOATS[self._int(0, len(_EXTREME_FLOATS))])
            else:
                out.append(float(self.rng.normal() * 10.0 ** self._int(0, 4)))
        return out

    def _value(self, ftype: str, n: int) -> Any:
        if ftype == "char":
            return self._bytes(max(n, 1))
        count = max(n, 1)
        if ftype in ("float", "double"):
            vals: list[Any] = self._wild(count)
        else:
            lo, hi = _INT_RANGES[ftype]
            vals = [int(self.rng.integers(lo, hi)) for _ in range(count)]
        return vals if n else vals[0]


def typical_frames(sysid: int, *, gcs: tuple[int, int] = (255, 190)) -> list[bytes]:
    """Frames like those of a real flight (what gcs sends, what the vehicle answers), to mutate."""
    out = []
    up = mavlink.MAVLink(None, srcSystem=gcs[0], srcComponent=gcs[1])
    down = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=AUTOPILOT_COMPID)
    for k in range(8):
        t = 0.1 * k
        q = [math.cos(t / 2), 0.0, 0.0, math.sin(t / 2)]
        out.append(bytes(mavlink.MAVLink_set_attitude_target_message(
            1000 * k, sysid, 1, 0, q, 0.1, -0.2, 0.05, 0.38 + 0.01 * k).pack(up)))  # fmt: skip
        out.append(bytes(mavlink.MAVLink_set_position_target_local_ned_message(
            1000 * k, sysid, 1, 1, 0, t, 2 * t, -1.5, 1, 2, 0, 0, 0, 0, t, 0.1).pack(up)))  # fmt: skip
        out.append(
            bytes(mavlink.MAVLink_local_position_ned_message(1000 * k, t, 2 * t, -1.5, 1, 2, 0).pack(down))
        )
        out.append(bytes(mavlink.MAVLink_attitude_quaternion_message(1000 * k, *q, 0, 0, 0.1).pack(down)))
    for command, params in _COMMANDS[:8]:
        out.append(bytes(mavlink.MAVLink_command_long_message(sysid, 1, command, 0, *params).pack(up)))
        out.append(bytes(mavlink.MAVLink_command_ack_message(command, 0, 0, 0, gcs[0], gcs[1]).pack(down)))
    hb = mavlink.MAVLink_heartbeat_message(2, 12, 129, px4.custom_mode(*px4.OFFBOARD), 4, 3)
    out.append(bytes(hb.pack(down)))
    out.append(bytes(mavlink.MAVLink_statustext_message(5, b"Mode: Offboard").pack(down)))
    return out


def frames_from_log(path: str | Path, *, limit: int = 2000) -> list[bytes]:
    """The wire bytes of up to ``limit`` MAVLink messages recorded in a gcs flight log (``/mavlink/*``)."""
    import base64

    from gcs.recorder import iter_records

    out = []
    for rec in iter_records(path):
        if rec.topic.startswith("/mavlink/") or rec.topic.startswith("/sim/mavlink/"):
            out.append(base64.b64decode(rec.decoded()["raw_b64"]))
            if len(out) >= limit:
                break
    return out


# ----- sending ----------------------------------------------------------------------------------------------
@dataclass
class SendStats:
    sent: int = 0
    bytes: int = 0
    errors: int = 0
    elapsed_s: float = 0.0
    by_kind: Counter[str] = field(default_factory=Counter)
    by_target: Counter[str] = field(default_factory=Counter)

    @property
    def rate_per_s(self) -> float:
        return self.sent / self.elapsed_s if self.elapsed_s > 0 else 0.0


class Sender(threading.Thread):
    """Sends ``plan`` (target name, address, datagram) at ``rate_per_s`` on an absolute schedule; a flood's
    copies leave back to back. Stops at the end of the plan, on :meth:`stop`, or after ``max_s``."""

    def __init__(
        self,
        plan: Sequence[tuple[str, tuple[str, int], Datagram]],
        *,
        rate_per_s: float,
        max_s: float = 120.0,
        bind: str = "127.0.0.1",
    ) -> None:
        super().__init__(name="hostile-sender", daemon=True)
        if not rate_per_s > 0:
            raise ValueError("rate_per_s must be positive")
        self.plan = plan
        self.rate_per_s = rate_per_s
        self.max_s = max_s
        self.bind = bind
        self.stats = SendStats()
        self._stop_event = threading.Event()

    def stop(self) -> None:
        self._stop_event.set()

    def run(self) -> None:
        st = self.stats
        t0 = time.monotonic()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.bind, 0))
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
            for k, (name, addr, dg) in enumerate(self.plan):
                if self._stop_event.is_set() or time.monotonic() - t0 > self.max_s:
                    break
                if dg.kind != "flood" or k == 0 or self.plan[k - 1][2].kind != "flood":
                    delay = t0 + k / self.rate_per_s - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                try:
                    sock.sendto(dg.data, addr)
                except OSError:
                    st.errors += 1
                    continue
                st.sent += 1
                st.bytes += len(dg.data)
                st.by_kind[dg.kind] += 1
                st.by_target[name] += 1
        finally:
            st.elapsed_s = time.monotonic() - t0
            sock.close()


def targets(instance: int) -> dict[str, tuple[str, int]]:
    """The three ports under attack: the vehicle's API and GCS links, and the port ``gcs fly`` listens on."""
    return {
        "vehicle_api": ("127.0.0.1", VEHICLE_API_PORT + instance),
        "vehicle_gcs_link": ("127.0.0.1", VEHICLE_GCS_PORT + instance),
        "gcs": ("127.0.0.1", API_PORT + instance),
    }


def attack_plan(
    n: int,
    *,
    seed: int,
    instance: int,
    protect_sysid: int,
    authority_key: bytes | None = None,
    captures: Sequence[bytes] = (),
) -> tuple[list[tuple[str, tuple[str, int], Datagram]], int]:
    """``n`` datagrams, a third to each port, interleaved in a seeded order; returns (plan, redrawn).

    With ``authority_key`` (a flight with signing required) the mixes include the authority kinds."""
    root = np.random.default_rng(seed)
    rng_vehicle, rng_gcs, rng_order = root.spawn(3)
    extra = AUTHORITY_KINDS if authority_key is not None else {}
    vehicle = HostileTraffic(rng_vehicle, role="vehicle", protect_sysid=protect_sysid,
                             mix={**VEHICLE_MIX, **extra}, captures=captures, key=authority_key)  # fmt: skip
    gcs = HostileTraffic(rng_gcs, role="gcs", protect_sysid=protect_sysid, mix={**GCS_MIX, **extra},
                         captures=captures, key=authority_key)  # fmt: skip
    addr = targets(instance)
    n_vehicle = (2 * n) // 3
    to_vehicle = vehicle.datagrams(n_vehicle)
    to_gcs = gcs.datagrams(n - n_vehicle)
    streams = [
        [("vehicle_api", addr["vehicle_api"], d) for d in to_vehicle[0::2]],
        [("vehicle_gcs_link", addr["vehicle_gcs_link"], d) for d in to_vehicle[1::2]],
        [("gcs", addr["gcs"], d) for d in to_gcs],
    ]
    plan: list[tuple[str, tuple[str, int], Datagram]] = []
    idx = [0, 0, 0]
    while any(idx[s] < len(streams[s]) for s in range(3)):
        left = [s for s in range(3) if idx[s] < len(streams[s])]
        s = left[int(rng_order.integers(0, len(left)))]
        first = streams[s][idx[s]][2]
        plan.append(streams[s][idx[s]])
        idx[s] += 1
        while first.kind == "flood" and idx[s] < len(streams[s]) and streams[s][idx[s]][2] == first:
            plan.append(streams[s][idx[s]])  # a flood's copies stay together (sent back to back)
            idx[s] += 1
    return plan, vehicle.redrawn + gcs.redrawn


# ----- a flight under attack --------------------------------------------------------------------------------
_REPORT = re.compile(r"(\w+)=(\d+)")  # the vehicle's rx ... counter reports


@dataclass
class AttackResult:
    exit_code: int | None
    summary: dict[str, Any]
    sent: SendStats
    vehicle: dict[str, int]
    history: list[str]
    redrawn: int
    generate_s: float
    stderr: str = ""
    during: list[str] = field(default_factory=list)  # modes seen while datagrams were being sent

    def as_dict(self) -> dict[str, Any]:
        return {
            "exit_code": self.exit_code, "flight": self.summary, "modes": self.history,
            "sent": {"datagrams": self.sent.sent, "bytes": self.sent.bytes, "errors": self.sent.errors,
                     "seconds": round(self.sent.elapsed_s, 3), "rate_per_s": round(self.sent.rate_per_s, 1),
                     "by_kind": dict(sorted(self.sent.by_kind.items())),
                     "by_target": dict(sorted(self.sent.by_target.items()))},
            "vehicle_counters": self.vehicle, "redrawn": self.redrawn,
            "generate_s": round(self.generate_s, 2),
            "modes_during_attack": self.during,
        }  # fmt: skip


def fly_under_attack(
    mission: Path,
    log: Path,
    *,
    datagrams: int,
    rate_per_s: float,
    seed: int = 0,
    instance: int = 40,
    sim_speed: float = 1.0,
    signing_key_file: Path | None = None,
    extra_args: Iterable[str] = (),
    captures: Sequence[bytes] = (),
    timeout_s: float = 240.0,
    cwd: Path = REPO,
) -> AttackResult:
    """Fly ``mission`` with ``gcs fly`` (the bundled vehicle, instance ``instance``); once the vehicle is in
    OFFBOARD, send ``datagrams`` hostile datagrams at ``rate_per_s`` to its two ports and to gcs's port.
    With ``signing_key_file`` the flight is signed with signing required and the authority kinds join in.
    Every process and socket is stopped before returning, also on failure."""
    from gcs.link.keys import read_signing_key

    key = read_signing_key(signing_key_file) if signing_key_file is not None else None
    sysid = 1 + instance
    t_gen = time.monotonic()
    plan, redrawn = attack_plan(datagrams, seed=seed, instance=instance, protect_sysid=sysid,
                                authority_key=key, captures=captures)  # fmt: skip
    generate_s = time.monotonic() - t_gen
    cmd = gcs_command("fly", mission, "--instance", instance, "--sim-speed", sim_speed, "--sysid", sysid,
                      "--log", log, "--json", *extra_args)  # fmt: skip
    if signing_key_file is not None:
        cmd += ["--signing-key", str(signing_key_file), "--require-signing"]
    sender = Sender(plan, rate_per_s=rate_per_s, max_s=timeout_s)
    watcher = GroundLink.bundled(instance, key=key)  # signed like the flight: it holds the GCS link
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd)
    except OSError:
        watcher.close()
        raise
    during: list[str] = []
    try:
        deadline = time.monotonic() + timeout_s
        if not watcher.wait(lambda: watcher.mode == "OFFBOARD" or proc.poll() is not None, 90.0):
            raise HostileError(f"the flight never reached OFFBOARD (modes {watcher.history})")
        if proc.poll() is None:
            sender.start()
            while sender.is_alive() and time.monotonic() < deadline:
                watcher.poll()
                if not during or during[-1] != watcher.mode:
                    during.append(watcher.mode)
            sender.stop()
            sender.join(timeout=10)
        while proc.poll() is None and time.monotonic() < deadline:
            watcher.poll()
    finally:
        sender.stop()
        if sender.is_alive():
            sender.join(timeout=10)
        if proc.poll() is None:
            proc.terminate()
        try:
            out, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate(timeout=10)
        watcher.close()
    try:
        summary = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
    except json.JSONDecodeError:
        summary = {"unparsed": out[-2000:]}
    vehicle = dict(watcher.report)
    vehicle_log = log.with_name(log.stem + "-vehicle.mcap")
    if vehicle_log.exists():
        vehicle = {**vehicle, **counters_from_vehicle_log(vehicle_log)}
    return AttackResult(proc.returncode, summary, sender.stats, vehicle, watcher.history, redrawn,
                        generate_s, err[-4000:], during)  # fmt: skip


def counters_from_vehicle_log(path: Path) -> dict[str, int]:
    """The vehicle's last ``rx ...`` counter reports (STATUSTEXT it sent), from its MCAP recording."""
    from gcs.recorder import iter_records

    found: dict[str, int] = {}
    try:
        for rec in iter_records(path):
            if rec.topic != "/sim/mavlink/out" or b"STATUSTEXT" not in rec.data:
                continue
            msg = rec.decoded()
            text = msg["fields"].get("text", "")
            if msg["name"] == "STATUSTEXT" and text.startswith("rx "):
                found.update({k: int(v) for k, v in _REPORT.findall(text)})
    except GcsError:
        pass
    return found
