"""A PX4-SITL-like MAVLink 2 endpoint over UDP: ports, telemetry, commands, parameters, signing.

The endpoint owns two UDP links like PX4 SITL: the API link sends from ``14580 + i`` to
``127.0.0.1:14540 + i`` (MAVSDK, ``gcs fly``), the GCS link from ``18570 + i`` to ``127.0.0.1:14550 + i``
(QGroundControl, MAVProxy); instance ``i`` is system id ``1 + i``. Each link answers its peer: the first
address a valid frame came from, as PX4 does; another address takes over only once the peer has been
silent for ``PEER_TIMEOUT_S`` (PX4 never changes it; this lets a restarted client back in). Time is
always passed in (simulated seconds); only the signing timestamp needs real time, through the injected
``wall_time``. Nothing a peer sends may raise: malformed datagrams are dropped and counted in
:class:`Counters`, and any rejection is reported on the links (``rx ...`` STATUSTEXTs, at most 1 Hz).
"""

from __future__ import annotations

import contextlib
import math
import select
import socket
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from sim import autopilot as ap
from sim import mavlink as mh
from sim import missions as ms
from sim.fence import FenceCircle, FencePolygon
from sim.interfaces import AttitudeTarget, Estimate, PositionTarget, TruthState
from wire import ports

API_REMOTE_PORT = ports.API_GROUND_PORT
API_LOCAL_PORT = ports.API_VEHICLE_PORT
GCS_REMOTE_PORT = ports.GCS_GROUND_PORT
GCS_LOCAL_PORT = ports.GCS_VEHICLE_PORT
COMPID = mavlink2.MAV_COMP_ID_AUTOPILOT1
MAX_DATAGRAM_READ = 1600 * 5  # PX4 SITL's receive buffer: the rest of a longer datagram is discarded
PEER_TIMEOUT_S = 3.0  # simulated seconds a link's peer must be silent before another address replaces it
REPORT_INTERVAL_S = 1.0  # at most one pair of "rx ..." counter STATUSTEXTs per simulated second

# Unsigned messages PX4 still accepts when signing is required.
UNSIGNED_ALLOWED = frozenset(
    {
        mavlink2.MAVLINK_MSG_ID_RADIO_STATUS,
        mavlink2.MAVLINK_MSG_ID_ADSB_VEHICLE,
        mavlink2.MAVLINK_MSG_ID_COLLISION,
    }
)

CAPABILITIES = (
    mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
)

M = mavlink2
# Default stream rates (Hz) on every link, as PX4's onboard/normal profiles roughly send them.
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.0,  # on request
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: 0.0,  # on request, and once when the position is valid (as PX4)
}
EARTH_RADIUS_M = 6_378_137.0


@dataclass(frozen=True)
class EndpointConfig:
    """Where the endpoint listens and whom it talks to; home for GLOBAL_POSITION_INT / HOME_POSITION."""

    instance: int = 0
    bind: str = "127.0.0.1"
    remote_host: str = "127.0.0.1"
    signing_key: bytes | None = None
    require_signing: bool = False
    home_lat_deg: float = 47.397742  # PX4 SITL's default home (Zurich)
    home_lon_deg: float = 8.545594
    home_alt_m: float = 488.0
    links: tuple[str, ...] = ("api", "gcs")
    lockstep: bool = False  # simulated time advances only as a ground station grants it (SYSTEM_TIME)

    @property
    def sysid(self) -> int:
        return 1 + self.instance

    def ports(self, link: str) -> tuple[int, int]:
        """(local port, default remote port) of a link."""
        i = self.instance
        if link == "api":
            return API_LOCAL_PORT + i, API_REMOTE_PORT + i
        if link == "gcs":
            return GCS_LOCAL_PORT + i, GCS_REMOTE_PORT + i
        raise ValueError(f"unknown link {link!r} (api | gcs)")


@dataclass
class Counters:
    """What the endpoint saw and did (read by tests and the status line)."""

    rx_datagrams: int = 0
    rx_messages: int = 0  # decoded and accepted for handling
    rx_malformed: int = 0  # garbage, truncated, bad CRC, bad length
    rx_unknown: int = 0  # valid frame of a message id not in the dialect
    rx_other_target: int = 0  # addressed to another system or component
    rx_unsigned_rejected: int = 0
    rx_bad_signature: int = 0
    rx_replay: int = 0
    rx_errors: int = 0  # handler failures (a bug, never a crash)
    tx_messages: int = 0
    tx_errors: int = 0
    lockstep_grants: int = 0  # SYSTEM_TIME grants of the lockstep partner that moved time forward
    lockstep_foreign: int = 0  # grants from anyone but the partner (ignored)
    commands: int = 0
    setpoints_accepted: int = 0
    setpoints_rejected: int = 0
    by_type: dict[str, int] = field(default_factory=dict)

    @property
    def rx_signing_rejected(self) -> int:
        return self.rx_unsigned_rejected + self.rx_bad_signature + self.rx_replay


MavlinkHook = Callable[[str, str, bytes], None]  # (direction "rx" | "tx", link name, raw frame)


class _Link:
    def __init__(self, name: str, cfg: EndpointConfig, signing_ts: Callable[[], int]) -> None:
        self.name = name
        local, remote = cfg.ports(name)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((cfg.bind, local))
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.remote: tuple[str, int] = (cfg.remote_host, remote)
        self.remote_heard_s: float | None = None  # when the peer last sent a valid frame (None: never)
        self.mav = mh.new_mav(cfg.sysid, COMPID)
        if cfg.signing_key is not None:
            self.mav.signing.secret_key = cfg.signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = {"api": 0, "gcs": 1}.get(name, 2)
            self.mav.signing.timestamp = signing_ts()
        self.intervals_s: dict[int, float] = {
            mid: (1.0 / hz if hz > 0 else 0.0) for mid, hz in DEFAULT_RATES_HZ.items()
        }
        self.next_due: dict[int, float] = {}
        self.next_any_s = -math.inf  # the earliest next_due (-inf: recompute at the next tick)
        self.missions: ms.MissionTransfer | None = None  # set by the endpoint (shares its store)
        self.mission_addr: tuple[str, int] | None = None  # where the mission partner sends from
        self.origin_sent = False


class Endpoint:
    """The vehicle's MAVLink side. Call :meth:`poll` to receive and :meth:`tick` to send telemetry."""

    def __init__(
        self,
        autopilot: ap.Autopilot,
        config: EndpointConfig | None = None,
        *,
        wall_time: Callable[[], float] = time.time,
        on_mavlink: MavlinkHook | None = None,
        attitude_setpoint: Callable[[], tuple[Sequence[float], float] | None] | None = None,
    ) -> None:
        self.autopilot = autopilot
        # The vehicle controller's own attitude and normalised thrust setpoint while the autopilot flies
        # (HOLD, take-off, landing): streamed as ATTITUDE_TARGET as PX4 does, so a ground station can see
        # the thrust that holds the vehicle today (not the MPC_THR_HOVER parameter).
        self._attitude_setpoint = attitude_setpoint
        self.config = config or EndpointConfig()
        self.counters = Counters()
        self.on_mavlink = on_mavlink
        self._wall_time = wall_time
        self._rx_mav = mh.new_mav(self.config.sysid, COMPID)
        key = self.config.signing_key
        if key is not None and len(key) != 32:
            raise ValueError("signing key must be 32 bytes")
        self._checker = mh.SignatureChecker(key) if key is not None else None
        autopilot.home_alt_m = self.config.home_alt_m
        self.links: dict[str, _Link] = {}
        self.missions = ms.MissionStore(on_change=self._missions_changed)
        try:
            for name in self.config.links:
                self.links[name] = _Link(name, self.config, self._signing_ts)
                self.links[name].missions = ms.MissionTransfer(self.missions, autopilot.event)
        except OSError:
            self.close()
            raise
        self.t_s = 0.0
        self.truth: TruthState | None = None
        self.estimate: Estimate | None = None
        self._closed = False
        self._reported: tuple[int, ...] = (0,) * 6
        self._next_report_s = 0.0
        # Lockstep: the partner (link name, system id, address) is whoever sent the first grant; what
        # arrives between grants waits in ``_deferred`` and is handled when the next grant arrives.
        self.grant_ms = 0
        self._partner: tuple[str, int] | None = None
        self._partner_addr: tuple[str, int] | None = None
        self._deferred: list[tuple[str, bytes, tuple[str, int]]] = []
        self._granted = False
        self.lockstep = self.config.lockstep  # until released (:meth:`release_lockstep`)

    # ----- lifecycle ----------------------------------------------------------------------------------------
    def close(self) -> None:
        for link in self.links.values():
            with contextlib.suppress(OSError):
                link.sock.close()
        self._closed = True

    def __enter__(self) -> Endpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _signing_ts(self) -> int:
        return mh.signing_timestamp(self._wall_time())

    @property
    def time_boot_ms(self) -> int:
        return int(self.t_s * 1000) & 0xFFFFFFFF

    # ----- receiving ----------------------------------------------------------------------------------------
    def poll(self, timeout_s: float = 0.0, *, max_datagrams: int = 1000) -> int:
        """Receive and handle what is waiting (waiting at most ``timeout_s`` real seconds for the first
        datagram); returns the number of datagrams read."""
        socks = [link.sock for link in self.links.values()]
        if not socks or self._closed:
            return 0
        try:
            ready, _, _ = select.select(socks, [], [], max(0.0, timeout_s))
        except (OSError, ValueError):
            return 0
        n = 0
        for link in self.links.values():
            if link.sock not in ready:
                continue
            while n < max_datagrams:
                try:
                    data, addr = link.sock.recvfrom(MAX_DATAGRAM_READ)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # e.g. ICMP port unreachable surfacing on Linux
                    break
                n += 1
                if not self.lockstep:
                    self.handle_datagram(link.name, data, addr)
                elif not _is_system_time(data):
                    self._deferred.append((link.name, data, addr))
                elif self._lockstep_grant(link.name, data, addr):
                    return n  # a grant: step before reading on
        return n

    # ----- lockstep ---------------------------------------------------------------------------------------
    def _lockstep_grant(self, link_name: str, data: bytes, addr: tuple[str, int]) -> bool:
        """A datagram holding SYSTEM_TIME: everything deferred is handled first, in arrival order, then
        the grant; True when time may advance (a new grant) or the partner asks again for the time."""
        before = self.grant_ms
        pending, self._deferred = self._deferred, []
        for name, d, a in pending:
            self.handle_datagram(name, d, a)
        self._granted = False
        self.handle_datagram(link_name, data, addr)
        if self._granted and self.grant_ms <= before:
            self.lockstep_ack()  # asked again (a lost answer): say where the vehicle is
        return self._granted

    def _grant(self, link: _Link, msg: Any, addr: tuple[str, int]) -> None:
        who = (link.name, msg.get_srcSystem())
        if self._partner is None:
            self._partner = who
        if who != self._partner:
            self.counters.lockstep_foreign += 1
            return
        self._partner_addr = addr
        self._granted = True
        if int(msg.time_boot_ms) > self.grant_ms:
            self.grant_ms = int(msg.time_boot_ms)
            self.counters.lockstep_grants += 1

    def release_lockstep(self) -> None:
        """From now on the vehicle runs on its clock: what waited for a grant is handled now, in order,
        and what arrives later at once."""
        self.lockstep = False
        pending, self._deferred = self._deferred, []
        for name, d, a in pending:
            self.handle_datagram(name, d, a)

    @property
    def lockstep_partner(self) -> bool:
        return self._partner_addr is not None

    def lockstep_ack(self) -> None:
        """SYSTEM_TIME to the partner: the time the vehicle has reached, after everything it sent for it."""
        if self._partner is None or self._partner_addr is None:
            return
        link = self.links[self._partner[0]]
        reached_ms = round(self.t_s * 1000)
        msg = link.mav.system_time_encode(int(self._wall_time() * 1e6), reached_ms & 0xFFFFFFFF)
        self._send(link, msg, self._partner_addr)

    def handle_datagram(self, link_name: str, data: bytes, addr: tuple[str, int]) -> None:
        """Handle one datagram as if it arrived on ``link_name`` from ``addr``."""
        link = self.links[link_name]
        c = self.counters
        c.rx_datagrams += 1
        any_good = False
        for frame in mh.split_frames(data):
            if frame is None:
                c.rx_malformed += 1
                continue
            msg = self._decode(frame)
            if msg is None:
                continue
            any_good = True
            if self.on_mavlink is not None:
                self.on_mavlink("rx", link_name, frame)
            try:
                self._dispatch(link, msg, addr)
            except Exception:  # a peer must never crash the vehicle
                c.rx_errors += 1
        if any_good:
            heard = link.remote_heard_s
            if addr == link.remote or heard is None or self.t_s - heard >= PEER_TIMEOUT_S:
                link.remote = addr  # a stranger's valid frame never takes an active peer's telemetry
                link.remote_heard_s = self.t_s

    def _decode(self, frame: bytes) -> Any:
        c = self.counters
        try:
            msg = self._rx_mav.decode(bytearray(frame))
        except Exception:
            c.rx_malformed += 1
            return None
        if isinstance(msg, mavlink2.MAVLink_unknown):
            c.rx_unknown += 1
            return None
        if isinstance(msg, mavlink2.MAVLink_bad_data):
            c.rx_malformed += 1
            return None
        if self._checker is not None:
            signed = frame[0] == mh.MAGIC_V2 and bool(frame[2] & mh.IFLAG_SIGNED)
            if signed or self.config.require_signing:
                reason = self._checker.check(frame, self._signing_ts())
                if reason == "unsigned":
                    if msg.get_msgId() not in UNSIGNED_ALLOWED:
                        c.rx_unsigned_rejected += 1
                        return None
                elif reason == "replay":
                    c.rx_replay += 1
                    return None
                elif reason is not None:
                    c.rx_bad_signature += 1
                    return None
        c.rx_messages += 1
        name = msg.get_type()
        c.by_type[name] = c.by_type.get(name, 0) + 1
        return msg

    def _for_us(self, msg: Any, *, component: bool = True) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        ok = ts in (0, self.config.sysid) and (not component or tc in (0, COMPID))
        if not ok:
            self.counters.rx_other_target += 1
        return ok

    def _dispatch(self, link: _Link, msg: Any, addr: tuple[str, int]) -> None:
        mid = msg.get_msgId()
        if mid in (M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT):
            if self._for_us(msg):
                self._command(link, msg, addr)
        elif mid == M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
            if self._for_us(msg, component=False):
                est = self.estimate
                pos = est.pos_ned_m if est is not None else np.zeros(3)
                yaw = ap.yaw_of(est.q_wxyz) if est is not None else 0.0
                self._setpoint(mh.position_target(msg, pos, yaw))
        elif mid == M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET:
            if self._for_us(msg, component=False):
                self._setpoint(mh.attitude_target(msg))
        elif mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            if self._for_us(msg):
                for i in range(len(self.autopilot.params)):
                    self._send_param(link, i, addr)
        elif mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_READ:
            if self._for_us(msg):
                self._param_read(link, msg, addr)
        elif mid == M.MAVLINK_MSG_ID_PARAM_SET:
            if self._for_us(msg):
                self._param_set(link, msg, addr)
        elif mid in ms.MISSION_MESSAGE_IDS and link.missions is not None:
            if self._for_us(msg, component=msg.target_component != ms.MISSIONPLANNER_COMPID):
                for reply in link.missions.handle(msg, self.t_s):
                    self._send(link, reply, addr)
                if link.missions.partner == (msg.get_srcSystem(), msg.get_srcComponent()):
                    link.mission_addr = addr  # retries go to the partner, never to a stranger
                self.send_events()
        elif mid == M.MAVLINK_MSG_ID_PING:
            if msg.target_system == 0 and msg.target_component == 0:
                reply = link.mav.ping_encode(
                    msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
                )
                self._send(link, reply, addr)
        elif mid == M.MAVLINK_MSG_ID_SYSTEM_TIME and self.lockstep:
            self._grant(link, msg, addr)
        elif mid == M.MAVLINK_MSG_ID_TIMESYNC and msg.tc1 == 0:
            self._send(link, link.mav.timesync_encode(round(self.t_s * 1e9), msg.ts1), addr)

    def _setpoint(self, target: PositionTarget | AttitudeTarget | str) -> None:
        if isinstance(target, str):
            self.counters.setpoints_rejected += 1
            return
        self.counters.setpoints_accepted += 1
        self.autopilot.offboard_setpoint(target, self.t_s)

    # ----- commands -----------------------------------------------------------------------------------------
    def _command(self, link: _Link, msg: Any, addr: tuple[str, int]) -> None:
        self.counters.commands += 1
        cmd = int(msg.command)
        if msg.get_msgId() == M.MAVLINK_MSG_ID_COMMAND_INT:
            params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        else:
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        try:
            result, after = self._command_result(link, cmd, params, addr)
        except Exception:  # a bug must still be answered: every command gets its ACK
            self.counters.rx_errors += 1
            result, after = ap.FAILED, None
        ack = link.mav.command_ack_encode(cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        self._send(link, ack, addr)
        if after is not None:
            after()
        self.send_events()

    def _command_result(
        self, link: _Link, cmd: int, params: tuple[float, ...], addr: tuple[str, int]
    ) -> tuple[int, Callable[[], None] | None]:
        after: Callable[[], None] | None = None
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            result, after = self._request_message(link, params, addr)
        elif cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result, after = ap.ACCEPTED, lambda: self._send(link, self._autopilot_version(link), addr)
        elif cmd == M.MAV_CMD_GET_HOME_POSITION:
            result, after = ap.ACCEPTED, lambda: self._send(link, self._home_position(link), addr)
        elif cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(link, params)
        else:
            result = self.autopilot.command(cmd, params, self.t_s)
        return result, after

    def _request_message(
        self, link: _Link, params: tuple[float, ...], addr: tuple[str, int]
    ) -> tuple[int, Callable[[], None] | None]:
        if not math.isfinite(params[0]):
            return ap.DENIED, None
        mid = round(params[0])
        if mid == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return ap.ACCEPTED, lambda: self._send(link, self._autopilot_version(link), addr)
        if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            return ap.ACCEPTED, lambda: self._send(link, self._home_position(link), addr)
        if mid == M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            return ap.ACCEPTED, lambda: self._send(link, self._gps_global_origin(link), addr)
        if mid in DEFAULT_RATES_HZ:
            return ap.ACCEPTED, lambda: self._send_stream(link, mid, addr)
        return ap.UNSUPPORTED, None

    def _set_interval(self, link: _Link, params: tuple[float, ...]) -> int:
        if not (math.isfinite(params[0]) and math.isfinite(params[1])):
            return ap.DENIED
        mid, us = round(params[0]), params[1]
        if mid not in DEFAULT_RATES_HZ:
            return ap.UNSUPPORTED
        if us < 0:
            link.intervals_s[mid] = 0.0
        elif us == 0:
            hz = DEFAULT_RATES_HZ[mid]
            link.intervals_s[mid] = 1.0 / hz if hz > 0 else 0.0
        else:
            link.intervals_s[mid] = max(us * 1e-6, 0.001)
        link.next_due.pop(mid, None)
        link.next_any_s = -math.inf
        return ap.ACCEPTED

    # ----- parameters ---------------------------------------------------------------------------------------
    def _send_param(self, link: _Link, index: int, addr: tuple[str, int] | None = None) -> None:
        names = list(self.autopilot.params)
        name = names[index]
        p = self.autopilot.params[name]
        value, ptype = mh.encode_param_value(p.value, p.kind)
        msg = link.mav.param_value_encode(name.encode(), value, ptype, len(names), index)
        self._send(link, msg, addr)

    def _param_read(self, link: _Link, msg: Any, addr: tuple[str, int]) -> None:
        names = list(self.autopilot.params)
        name = mh.param_id_str(msg.param_id)
        if msg.param_index >= 0:
            if msg.param_index < len(names):
                self._send_param(link, msg.param_index, addr)
        elif name in self.autopilot.params:
            self._send_param(link, names.index(name), addr)

    def _param_set(self, link: _Link, msg: Any, addr: tuple[str, int]) -> None:
        name = mh.param_id_str(msg.param_id)
        p = self.autopilot.params.get(name)
        if p is None:
            self.autopilot.event(ap.WARNING, f"Param {name} unknown")
            self.send_events()
            return
        value = mh.decode_param_value(msg.param_value, msg.param_type)
        if math.isfinite(value):
            p.value = float(round(value)) if p.kind == ap.INT32 else float(np.float32(value))
        # PX4 answers a PARAM_SET with the (new) value on every link
        index = list(self.autopilot.params).index(name)
        for other in self.links.values():
            self._send_param(other, index, addr if other is link else None)

    # ----- sending ------------------------------------------------------------------------------------------
    def _send(self, link: _Link, msg: Any, addr: tuple[str, int] | None = None) -> None:
        if self._closed:
            return
        if link.mav.signing.sign_outgoing:
            link.mav.signing.timestamp = max(link.mav.signing.timestamp, self._signing_ts())
        try:
            data = msg.pack(link.mav)
            link.mav.seq = (link.mav.seq + 1) % 256
            link.sock.sendto(data, addr or link.remote)
        except (OSError, struct.error):
            self.counters.tx_errors += 1
            return
        self.counters.tx_messages += 1
        if self.on_mavlink is not None:
            self.on_mavlink("tx", link.name, data)

    def _report_rejections(self) -> None:
        """Two STATUSTEXTs with the receive counters when anything was rejected since the last report, so a
        peer (and the vehicle's recording) sees rejected traffic: ``rx dg= ok= bad= unk=`` and
        ``rx tgt= sig= sp= err=`` (datagrams, accepted, malformed, unknown id, other target, signing
        rejected, setpoints rejected, handler errors)."""
        c = self.counters
        now = (c.rx_malformed, c.rx_unknown, c.rx_other_target, c.rx_signing_rejected,
               c.setpoints_rejected, c.rx_errors)  # fmt: skip
        if now == self._reported or self.t_s < self._next_report_s:
            return
        self._reported = now
        self._next_report_s = self.t_s + REPORT_INTERVAL_S
        self.autopilot.event(
            ap.WARNING, f"rx dg={c.rx_datagrams} ok={c.rx_messages} bad={c.rx_malformed} unk={c.rx_unknown}"
        )
        self.autopilot.event(ap.WARNING, f"rx tgt={c.rx_other_target} sig={c.rx_signing_rejected} "
                             f"sp={c.setpoints_rejected} err={c.rx_errors}")  # fmt: skip

    def send_events(self) -> None:
        """STATUSTEXT for every queued autopilot event, on every link."""
        for severity, text in self.autopilot.events():
            for link in self.links.values():
                self._send(link, link.mav.statustext_encode(severity, text.encode()[:50]))

    def tick(self, t_s: float, truth: TruthState | None = None, estimate: Estimate | None = None) -> None:
        """Advance to simulated time ``t_s``: send every stream that is due and the queued events."""
        self.t_s = t_s
        if truth is not None:
            self.truth = truth
        if estimate is not None:
            self.estimate = estimate
        self._report_rejections()
        self.send_events()
        for link in self.links.values():
            self._tick_missions(link)
            if t_s < link.next_any_s:
                continue  # nothing due on this link (most physics steps)
            for mid, interval in link.intervals_s.items():
                if interval <= 0:
                    continue
                due = link.next_due.get(mid)
                if due is None or t_s >= due:
                    self._send_stream(link, mid)
                    nxt = (due if due is not None else t_s) + interval
                    link.next_due[mid] = nxt if nxt > t_s else t_s + interval
            link.next_any_s = min(link.next_due.values(), default=math.inf)

    def _send_stream(self, link: _Link, mid: int, addr: tuple[str, int] | None = None) -> None:
        try:
            msg = self._stream_message(link, mid)
        except (ValueError, OverflowError, TypeError, struct.error):  # e.g. a non-finite estimate
            self.counters.tx_errors += 1
            return
        if msg is not None:
            self._send(link, msg, addr)

    def heartbeat(self, link: _Link) -> Any:
        a = self.autopilot
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if a.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if a.failsafe:
            status = M.MAV_STATE_CRITICAL
        elif a.armed:
            status = M.MAV_STATE_ACTIVE
        else:
            status = M.MAV_STATE_STANDBY
        return link.mav.heartbeat_encode(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, a.custom_mode, status
        )

    def _stream_message(self, link: _Link, mid: int) -> Any:
        mav = link.mav
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            return self.heartbeat(link)
        a = self.autopilot
        if mid == M.MAVLINK_MSG_ID_SYS_STATUS:
            sensors = (
                M.MAV_SYS_STATUS_SENSOR_3D_GYRO
                | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | M.MAV_SYS_STATUS_SENSOR_3D_MAG
                | M.MAV_SYS_STATUS_SENSOR_GPS
                | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                | M.MAV_SYS_STATUS_SENSOR_BATTERY
                | M.MAV_SYS_STATUS_PREARM_CHECK
            )
            health = sensors & ~M.MAV_SYS_STATUS_PREARM_CHECK
            est = self.estimate
            if est is None or not a.geofence_breached(est.pos_ned_m):
                health |= M.MAV_SYS_STATUS_GEOFENCE  # MAVProxy reads a missing health bit as a breach
            if not a.arming_problems():
                health |= M.MAV_SYS_STATUS_PREARM_CHECK
            if self.estimate is None or not self.estimate.pos_valid:
                health &= ~M.MAV_SYS_STATUS_SENSOR_GPS
            return mav.sys_status_encode(sensors, sensors, health, 0, 16200, -1, 100, 0, 0, 0, 0, 0, 0)
        if mid == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, a.landed_state)
        if mid == M.MAVLINK_MSG_ID_BATTERY_STATUS:
            cells = [4050] * 4 + [65535] * 6
            return mav.battery_status_encode(
                0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 2500, cells, -1, -1, -1, 100
            )
        if mid == M.MAVLINK_MSG_ID_HOME_POSITION:
            return self._home_position(link)
        if mid == M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            return self._gps_global_origin(link)
        if mid == M.MAVLINK_MSG_ID_ATTITUDE_TARGET:
            return self._attitude_target(link)
        if mid == M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
            return self._position_target(link)
        est = self.estimate
        if est is None:
            return None
        tb = self.time_boot_ms
        q = [float(c) for c in est.q_wxyz]
        w = [float(c) for c in est.omega_frd_radps]
        if mid == M.MAVLINK_MSG_ID_ATTITUDE:
            roll, pitch, yaw = _euler(est.q_wxyz)
            return mav.attitude_encode(tb, roll, pitch, yaw, *w)
        if mid == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            return mav.attitude_quaternion_encode(tb, *q, *w)
        p = [float(c) for c in est.pos_ned_m]
        v = [float(c) for c in est.vel_ned_mps]
        if mid == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return mav.local_position_ned_encode(tb, *p, *v)
        if mid == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon = self._geodetic(p[0], p[1])
            alt = self.config.home_alt_m - p[2]
            hdg = round(math.degrees(ap.yaw_of(est.q_wxyz)) % 360.0 * 100) % 36000
            return mav.global_position_int_encode(
                tb,
                round(lat * 1e7),
                round(lon * 1e7),
                round(alt * 1000),
                round(-p[2] * 1000),
                _i16(v[0] * 100),
                _i16(v[1] * 100),
                _i16(v[2] * 100),
                hdg,
            )
        return None

    def _geodetic(self, north_m: float, east_m: float) -> tuple[float, float]:
        lat0 = self.config.home_lat_deg
        lat = lat0 + math.degrees(north_m / EARTH_RADIUS_M)
        lon = self.config.home_lon_deg + math.degrees(
            east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0)))
        )
        return lat, lon

    def _local_ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(north_m, east_m) of a position: the inverse of :meth:`_geodetic` (GLOBAL_POSITION_INT's)."""
        lat0, lon0 = self.config.home_lat_deg, self.config.home_lon_deg
        north = math.radians(lat_deg - lat0) * EARTH_RADIUS_M
        east = math.radians(lon_deg - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
        return north, east

    # ----- missions (sim.missions) and the uploaded fence ---------------------------------------------------
    def _tick_missions(self, link: _Link) -> None:
        """Mission retries and timeouts; GPS_GLOBAL_ORIGIN once the position is valid (PX4 sends it when
        the local origin is set)."""
        if link.missions is not None:
            for msg in link.missions.tick(self.t_s):
                self._send(link, msg, link.mission_addr)
        if not link.origin_sent and self.estimate is not None and self.estimate.pos_valid:
            link.origin_sent = True
            self._send(link, self._gps_global_origin(link))

    def _missions_changed(self, mission_type: int, items: tuple[ms.MissionItem, ...]) -> None:
        """A FENCE list was uploaded or cleared: the autopilot enforces it, in local NED."""
        if mission_type != ms.FENCE:
            return
        polygons, circles = ms.fence_shapes(items)
        self.autopilot.set_fence(
            [FencePolygon(p.inclusion, tuple(self._local_ne(*v) for v in p.vertices_deg)) for p in polygons],
            [FenceCircle(c.inclusion, self._local_ne(*c.center_deg), c.radius_m) for c in circles],
        )

    def _gps_global_origin(self, link: _Link) -> Any:
        c = self.config
        lat, lon, alt = round(c.home_lat_deg * 1e7), round(c.home_lon_deg * 1e7), round(c.home_alt_m * 1000)
        return link.mav.gps_global_origin_encode(lat, lon, alt, round(self.t_s * 1e6))

    def _home_position(self, link: _Link) -> Any:
        c = self.config
        return link.mav.home_position_encode(
            round(c.home_lat_deg * 1e7),
            round(c.home_lon_deg * 1e7),
            round(c.home_alt_m * 1000),
            0.0,
            0.0,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            round(self.t_s * 1e6),
        )

    def _autopilot_version(self, link: _Link) -> Any:
        version = 1 << 24 | 15 << 16 | 0 << 8 | 255  # v1.15.0, FIRMWARE_VERSION_TYPE_OFFICIAL
        uid = 0x5153494D00000000 + self.config.sysid  # "SIM" + sysid
        return link.mav.autopilot_version_encode(
            CAPABILITIES, version, version, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid
        )

    def _attitude_target(self, link: _Link) -> Any:
        t = self.autopilot.last_target
        if not isinstance(t, AttitudeTarget):
            own = self._attitude_setpoint() if self._attitude_setpoint is not None else None
            if own is None or not self.autopilot.armed:
                return None
            q_own, thrust_own = own
            return link.mav.attitude_target_encode(self.time_boot_ms, mh.ATT_IGNORE_ROLL_RATE
                                                   | mh.ATT_IGNORE_PITCH_RATE | mh.ATT_IGNORE_YAW_RATE,
                                                   [float(c) for c in q_own], 0.0, 0.0, 0.0,
                                                   float(thrust_own))  # fmt: skip
        mask = 0
        q = [1.0, 0.0, 0.0, 0.0]
        if t.q_wxyz is None:
            mask |= mh.ATT_IGNORE_ATTITUDE
        else:
            q = [float(c) for c in t.q_wxyz]
        rates = [0.0, 0.0, 0.0]
        if t.body_rate_frd_radps is None:
            mask |= mh.ATT_IGNORE_ROLL_RATE | mh.ATT_IGNORE_PITCH_RATE | mh.ATT_IGNORE_YAW_RATE
        else:
            rates = [float(c) for c in t.body_rate_frd_radps]
        thrust = 0.0
        if t.thrust_norm is None:
            mask |= mh.ATT_IGNORE_THRUST
        else:
            thrust = float(t.thrust_norm)
        return link.mav.attitude_target_encode(self.time_boot_ms, mask, q, *rates, thrust)

    def _position_target(self, link: _Link) -> Any:
        t = self.autopilot.last_target
        if not isinstance(t, PositionTarget):
            return None
        mask = 0
        vals: list[float] = []
        groups = [
            (t.pos_ned_m, (mh.POS_IGNORE_X, mh.POS_IGNORE_Y, mh.POS_IGNORE_Z)),
            (t.vel_ned_mps, (mh.POS_IGNORE_VX, mh.POS_IGNORE_VY, mh.POS_IGNORE_VZ)),
            (t.acc_ned_mps2, (mh.POS_IGNORE_AX, mh.POS_IGNORE_AY, mh.POS_IGNORE_AZ)),
        ]
        for vec, bits in groups:
            for k in range(3):
                x = math.nan if vec is None else float(vec[k])
                if math.isnan(x):
                    mask |= bits[k]
                    x = 0.0
                vals.append(x)
        yaw, yaw_rate = 0.0, 0.0
        if t.yaw_rad is None:
            mask |= mh.POS_IGNORE_YAW
        else:
            yaw = t.yaw_rad
        if t.yaw_rate_radps is None:
            mask |= mh.POS_IGNORE_YAW_RATE
        else:
            yaw_rate = t.yaw_rate_radps
        return link.mav.position_target_local_ned_encode(
            self.time_boot_ms, mh.FRAME_LOCAL_NED, mask, *vals, yaw, yaw_rate
        )


def _is_system_time(data: bytes) -> bool:
    """Whether a datagram's first frame is a MAVLink 2 SYSTEM_TIME (a lockstep grant), by its header."""
    return len(data) >= 10 and data[0] == mh.MAGIC_V2 and data[7:10] == b"\x02\x00\x00"


def _i16(x: float) -> int:
    return max(-32768, min(32767, round(x)))


def _euler(q_wxyz: Any) -> tuple[float, float, float]:
    """(roll, pitch, yaw) rad, ZYX, of a body FRD → NED quaternion."""
    w, x, y, z = (float(c) for c in q_wxyz)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw
