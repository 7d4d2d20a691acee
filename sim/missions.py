"""The vehicle side of the MAVLink mission protocol (MISSION, FENCE and RALLY lists), as PX4 does it.

Pure: no sockets, no clocks. A :class:`MissionStore` holds the three lists; a :class:`MissionTransfer` (one
per link, like PX4's ``MavlinkMissionManager`` per MAVLink instance) takes decoded messages and the simulated
time and returns the messages to send back (pymavlink ``common`` message objects, packed by the endpoint).

What is mirrored from PX4 (``src/modules/mavlink/mavlink_mission.cpp``, ``mavlink_mission.h``):

* Upload: MISSION_COUNT → MISSION_REQUEST_INT (or MISSION_REQUEST after a legacy item) for seq 0, 1, …;
  an item of another seq is ignored (the retry re-asks); a request is repeated ``RETRY_S`` after the last
  one sent; ``PROTOCOL_TIMEOUT_S`` without anything from the partner aborts with a STATUSTEXT "Operation
  timeout" (PX4 sends no ACK then). An invalid item ends the upload with its error ACK. Items go to a
  buffer and replace the stored list only after the last one (PX4 writes to the inactive dataman slot), so a
  failed, cancelled or timed-out upload leaves the old list untouched. Count 0 clears. One upload at a time
  across all links (PX4's ``_transfer_in_progress``): another gets MAV_MISSION_ERROR.
* A MISSION_COUNT during an upload from the same partner restarts it only while no item has arrived yet
  (PX4: "our MISSION_REQUEST was lost, try again"); later it is refused with MAV_MISSION_ERROR and the
  running upload goes on. A MISSION_ITEM for the last seq after the final ACK is ACKed again.
* Download: MISSION_REQUEST_LIST → MISSION_COUNT; requests must be for the next seq or the previous one
  again; the partner's MISSION_ACK ends it. A new REQUEST_LIST from the same partner restarts it.
* MISSION_CLEAR_ALL (255: every list) is ACKed when idle, refused with a STATUSTEXT when busy.
* A ground MISSION_ACK MAV_MISSION_UNSUPPORTED during an upload switches between REQUEST_INT and REQUEST.

Where this differs: any other error ACK from the partner aborts an upload (PX4 aborts only on
OPERATION_CANCELLED and lets the rest time out: the stored list is untouched either way); a download request
outside the list is answered MAV_MISSION_INVALID_SEQUENCE (PX4: MAV_MISSION_ERROR); items are stored and
returned verbatim (PX4 re-encodes some params); a FENCE list whose polygon vertices are not consecutive
groups of ``param1`` items is refused at the last item with MAV_MISSION_ERROR (PX4 checks only ``param1 >=
3`` per item); MISSION_CURRENT and MISSION_SET_CURRENT are not implemented (the vehicle flies no AUTO
mission).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from enum import Enum
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

M = mavlink2

MISSION, FENCE, RALLY = 0, 1, 2
ALL = M.MAV_MISSION_TYPE_ALL  # 255
TYPES = (MISSION, FENCE, RALLY)
MAX_COUNT = {MISSION: 1000, FENCE: 256, RALLY: 32}  # our choice (PX4's depend on its dataman build)

RETRY_S = 0.5  # PX4 MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT (500 ms in the header read)
PROTOCOL_TIMEOUT_S = 5.0  # PX4 MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT

MISSIONPLANNER_COMPID = M.MAV_COMP_ID_MISSIONPLANNER  # PX4 also answers mission messages addressed to 190

_ABS = (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL)
_REL = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT)
GLOBAL_FRAMES = {  # frame → (int frame, legacy frame); PX4 keeps only "relative altitude or not"
    M.MAV_FRAME_GLOBAL: _ABS,
    M.MAV_FRAME_GLOBAL_INT: _ABS,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT: _REL,
    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: _REL,
}
LEGACY_FRAME = {int_frame: legacy for int_frame, legacy in GLOBAL_FRAMES.values()}

FENCE_POLYGON_CMDS = (
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,  # 5001
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,  # 5002
)
FENCE_CIRCLE_CMDS = (M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)  # 5003, 5004
FENCE_INCLUSION_CMDS = (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION)
FENCE_CMDS = (*FENCE_POLYGON_CMDS, *FENCE_CIRCLE_CMDS)
# Commands with a position (global frames), as PX4's parse_mavlink_mission_item accepts them.
GLOBAL_CMDS = frozenset(
    {
        M.MAV_CMD_NAV_WAYPOINT,
        M.MAV_CMD_NAV_LOITER_UNLIM,
        M.MAV_CMD_NAV_LOITER_TIME,
        M.MAV_CMD_NAV_LAND,
        M.MAV_CMD_NAV_TAKEOFF,
        M.MAV_CMD_NAV_LOITER_TO_ALT,
        M.MAV_CMD_DO_SET_ROI_LOCATION,
        M.MAV_CMD_NAV_VTOL_TAKEOFF,
        M.MAV_CMD_NAV_VTOL_LAND,
        M.MAV_CMD_NAV_FENCE_RETURN_POINT,
        *FENCE_CMDS,
        M.MAV_CMD_NAV_RALLY_POINT,
    }
)
# Commands without a position (MAV_FRAME_MISSION), likewise (the camera and gimbal ones in part).
MISSION_FRAME_CMDS = frozenset(
    {
        M.MAV_CMD_DO_JUMP,
        M.MAV_CMD_DO_CHANGE_SPEED,
        M.MAV_CMD_DO_SET_HOME,
        M.MAV_CMD_DO_LAND_START,
        M.MAV_CMD_DO_TRIGGER_CONTROL,
        M.MAV_CMD_DO_DIGICAM_CONTROL,
        M.MAV_CMD_DO_MOUNT_CONFIGURE,
        M.MAV_CMD_DO_MOUNT_CONTROL,
        M.MAV_CMD_IMAGE_START_CAPTURE,
        M.MAV_CMD_IMAGE_STOP_CAPTURE,
        M.MAV_CMD_VIDEO_START_CAPTURE,
        M.MAV_CMD_VIDEO_STOP_CAPTURE,
        M.MAV_CMD_DO_SET_CAM_TRIGG_DIST,
        M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL,
        M.MAV_CMD_SET_CAMERA_MODE,
        M.MAV_CMD_DO_VTOL_TRANSITION,
        M.MAV_CMD_NAV_DELAY,
        M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
        M.MAV_CMD_DO_SET_ROI_NONE,
        M.MAV_CMD_CONDITION_DELAY,
        M.MAV_CMD_CONDITION_DISTANCE,
        M.MAV_CMD_DO_WINCH,
        M.MAV_CMD_DO_GRIPPER,
    }
)
NOT_IN_A_MISSION = frozenset({*FENCE_CMDS, M.MAV_CMD_NAV_RALLY_POINT})  # PX4 refuses them in MISSION lists

MISSION_MESSAGE_IDS = frozenset(
    {
        M.MAVLINK_MSG_ID_MISSION_COUNT,
        M.MAVLINK_MSG_ID_MISSION_ITEM,
        M.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        M.MAVLINK_MSG_ID_MISSION_REQUEST,
        M.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
        M.MAVLINK_MSG_ID_MISSION_ACK,
        M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL,
    }
)

Text = Callable[[int, str], None]  # (MAV_SEVERITY, text): a STATUSTEXT


@dataclass(frozen=True)
class MissionItem:
    """One stored item, in MISSION_ITEM_INT terms: a global frame is its ``*_INT`` frame and ``x``/``y`` are
    degE7; in MAV_FRAME_MISSION ``x``/``y`` are params 5 and 6 as sent."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: float
    y: float
    z: float
    mission_type: int

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7


def item_of(msg: Any) -> MissionItem:
    """The item a MISSION_ITEM_INT or (legacy, float degrees) MISSION_ITEM carries."""
    legacy = msg.get_msgId() == M.MAVLINK_MSG_ID_MISSION_ITEM
    frame, x, y = int(msg.frame), float(msg.x), float(msg.y)
    if frame in GLOBAL_FRAMES:
        if legacy:
            x, y = round(x * 1e7), round(y * 1e7)
        frame = GLOBAL_FRAMES[frame][0]
    return MissionItem(int(msg.seq), frame, int(msg.command), int(msg.current), int(msg.autocontinue),
                       float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4),
                       x, y, float(msg.z), int(getattr(msg, "mission_type", 0)))  # fmt: skip


def item_message(item: MissionItem, sysid: int, compid: int, *, int_mode: bool) -> Any:
    """The MISSION_ITEM_INT (``int_mode``) or MISSION_ITEM that sends ``item`` to (sysid, compid)."""
    p = (item.param1, item.param2, item.param3, item.param4)
    head = (sysid, compid, item.seq)
    tail = (item.command, item.current, item.autocontinue, *p)
    if int_mode:
        x, y = round(item.x), round(item.y)
        return M.MAVLink_mission_item_int_message(*head, item.frame, *tail, x, y, item.z, item.mission_type)
    frame, fx, fy = item.frame, item.x, item.y
    if frame in LEGACY_FRAME:
        frame, fx, fy = LEGACY_FRAME[frame], fx * 1e-7, fy * 1e-7
    return M.MAVLink_mission_item_message(*head, frame, *tail, fx, fy, item.z, item.mission_type)


def check_item(item: MissionItem, mission_type: int) -> int:
    """MAV_MISSION_ACCEPTED, or the MAV_MISSION_RESULT that refuses ``item`` in a list of ``mission_type``."""
    if item.frame in LEGACY_FRAME:
        if item.command not in GLOBAL_CMDS:
            return M.MAV_MISSION_UNSUPPORTED
    elif item.frame == M.MAV_FRAME_MISSION:
        if item.command not in MISSION_FRAME_CMDS:
            return M.MAV_MISSION_UNSUPPORTED
    else:
        return M.MAV_MISSION_UNSUPPORTED_FRAME
    if mission_type == MISSION and item.command in NOT_IN_A_MISSION:
        return M.MAV_MISSION_ERROR
    if mission_type == FENCE:
        if item.command not in FENCE_CMDS or item.frame == M.MAV_FRAME_MISSION:
            return M.MAV_MISSION_UNSUPPORTED
        if item.command in FENCE_POLYGON_CMDS and not round(item.param1) >= 3:  # PX4: "too few vertices"
            return M.MAV_MISSION_ERROR
        if item.command in FENCE_CIRCLE_CMDS and not (math.isfinite(item.param1) and item.param1 > 0):
            return M.MAV_MISSION_INVALID_PARAM1
    if mission_type == RALLY and item.command != M.MAV_CMD_NAV_RALLY_POINT:
        return M.MAV_MISSION_UNSUPPORTED
    return M.MAV_MISSION_ACCEPTED


@dataclass(frozen=True)
class PolygonDeg:
    inclusion: bool
    vertices_deg: tuple[tuple[float, float], ...]  # (lat, lon)


@dataclass(frozen=True)
class CircleDeg:
    inclusion: bool
    center_deg: tuple[float, float]  # (lat, lon)
    radius_m: float


def fence_shapes(items: Sequence[MissionItem]) -> tuple[list[PolygonDeg], list[CircleDeg]]:
    """The polygons and circles of a FENCE list; ValueError when a polygon's vertices are not ``param1``
    consecutive items of one command with the same ``param1`` (the vertex count)."""
    polygons: list[PolygonDeg] = []
    circles: list[CircleDeg] = []
    i = 0
    while i < len(items):
        it = items[i]
        inclusion = it.command in FENCE_INCLUSION_CMDS
        if it.command in FENCE_CIRCLE_CMDS:
            circles.append(CircleDeg(inclusion, (it.lat_deg, it.lon_deg), it.param1))
            i += 1
            continue
        if it.command not in FENCE_POLYGON_CMDS:
            raise ValueError(f"item {i}: command {it.command} is no fence")
        n = round(it.param1)
        group = items[i : i + n]
        if n < 3 or len(group) < n or any(g.command != it.command or round(g.param1) != n for g in group):
            raise ValueError(f"item {i}: polygon of {n} vertices not in {n} consecutive items")
        polygons.append(PolygonDeg(inclusion, tuple((g.lat_deg, g.lon_deg) for g in group)))
        i += n
    return polygons, circles


class MissionStore:
    """The three lists; ``on_change(mission_type, items)`` after every replacement (upload or clear)."""

    def __init__(self, on_change: Callable[[int, tuple[MissionItem, ...]], None] | None = None) -> None:
        self._lists: dict[int, tuple[MissionItem, ...]] = {t: () for t in TYPES}
        self._on_change = on_change
        self.upload_owner: object | None = None  # the transfer uploading now (one at a time, as PX4)

    def items(self, mission_type: int) -> tuple[MissionItem, ...]:
        return self._lists.get(mission_type, ())

    def replace(self, mission_type: int, items: Sequence[MissionItem]) -> None:
        """Install a whole new list (atomically: the old one stays until this call)."""
        new = tuple(replace(it, seq=i, mission_type=mission_type) for i, it in enumerate(items))
        self._lists[mission_type] = new
        if self._on_change is not None:
            self._on_change(mission_type, new)

    def clear(self, mission_type: int) -> None:
        for t in TYPES if mission_type == ALL else (mission_type,):
            self.replace(t, ())


class State(Enum):
    IDLE = 0
    SENDLIST = 1  # a download: the vehicle sends
    GETLIST = 2  # an upload: the vehicle receives


class MissionTransfer:
    """One link's transfer state machine. :meth:`handle` a decoded mission message (already checked to be
    addressed to this vehicle) at simulated time ``t_s``; :meth:`tick` for retries and timeouts. Both return
    the messages to send to the partner; STATUSTEXTs go to ``text``."""

    def __init__(self, store: MissionStore, text: Text | None = None) -> None:
        self.store = store
        self._text = text
        self.state = State.IDLE
        self.mission_type = MISSION
        self.partner: tuple[int, int] | None = None  # (sysid, compid) of the latest transfer
        self.seq = 0  # the next item to receive (upload) or the next request expected (download)
        self.count = 0
        self.int_mode = True
        self._buffer: list[MissionItem] = []
        self._sending: tuple[MissionItem, ...] = ()
        self._last_sent_s = 0.0
        self._last_recv_s = 0.0

    # ----- helpers -----------------------------------------------------------------------------------------
    def _say(self, severity: int, text: str) -> None:
        if self._text is not None:
            self._text(severity, text)

    def _ack(self, to: tuple[int, int], result: int, mission_type: int | None = None) -> Any:
        mtype = self.mission_type if mission_type is None else mission_type
        return M.MAVLink_mission_ack_message(to[0], to[1], result, mtype)

    def _request(self, t_s: float) -> Any:
        assert self.partner is not None
        self._last_sent_s = t_s
        cls = M.MAVLink_mission_request_int_message if self.int_mode else M.MAVLink_mission_request_message
        return cls(self.partner[0], self.partner[1], self.seq, self.mission_type)

    def _idle(self) -> None:
        if self.state is State.GETLIST and self.store.upload_owner is self:
            self.store.upload_owner = None
        self.state = State.IDLE
        self.seq = 0
        self._buffer = []
        self._sending = ()

    # ----- entry points ------------------------------------------------------------------------------------
    def tick(self, t_s: float) -> list[Any]:
        """Re-ask the item being uploaded ``RETRY_S`` after the last request; give up on a silent partner."""
        if self.state is State.GETLIST and t_s - self._last_sent_s > RETRY_S:
            return [self._request(t_s)]
        if self.state is not State.IDLE and t_s - self._last_recv_s > PROTOCOL_TIMEOUT_S:
            self._say(M.MAV_SEVERITY_CRITICAL, "Operation timeout")
            self._idle()
        return []

    def handle(self, msg: Any, t_s: float) -> list[Any]:
        mid = msg.get_msgId()
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if mid == M.MAVLINK_MSG_ID_MISSION_COUNT:
            return self._count(sender, int(msg.count), int(getattr(msg, "mission_type", 0)), t_s)
        if mid in (M.MAVLINK_MSG_ID_MISSION_ITEM, M.MAVLINK_MSG_ID_MISSION_ITEM_INT):
            self.int_mode = mid == M.MAVLINK_MSG_ID_MISSION_ITEM_INT
            return self._item(sender, item_of(msg), t_s)
        if mid == M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST:
            return self._request_list(sender, int(getattr(msg, "mission_type", 0)), t_s)
        if mid in (M.MAVLINK_MSG_ID_MISSION_REQUEST, M.MAVLINK_MSG_ID_MISSION_REQUEST_INT):
            self.int_mode = mid == M.MAVLINK_MSG_ID_MISSION_REQUEST_INT
            return self._item_request(sender, int(msg.seq), int(getattr(msg, "mission_type", 0)), t_s)
        if mid == M.MAVLINK_MSG_ID_MISSION_ACK:
            return self._ground_ack(sender, int(msg.type), int(getattr(msg, "mission_type", 0)), t_s)
        if mid == M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL:
            return self._clear(sender, int(getattr(msg, "mission_type", 0)), t_s)
        return []

    # ----- upload ------------------------------------------------------------------------------------------
    def _count(self, sender: tuple[int, int], count: int, mtype: int, t_s: float) -> list[Any]:
        if self.state is State.GETLIST:
            self._last_recv_s = t_s
            if sender != self.partner:
                return [self._ack(sender, M.MAV_MISSION_ERROR, mtype)]
            if self.seq != 0:  # PX4: busy, already receiving; the running upload goes on
                self._say(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
                return [self._ack(sender, M.MAV_MISSION_ERROR)]
            self._idle()  # nothing received yet: our request was lost, start again (with this count)
        elif self.state is State.SENDLIST:
            self._say(M.MAV_SEVERITY_CRITICAL, "WPM: IGN MISSION_COUNT: Busy")
            return [self._ack(sender, M.MAV_MISSION_ERROR, mtype)]
        self._last_recv_s = t_s
        if self.store.upload_owner is not None and self.store.upload_owner is not self:
            return [self._ack(sender, M.MAV_MISSION_ERROR, mtype)]  # an upload on another link
        self.partner = sender
        self.mission_type = mtype
        if mtype not in TYPES:
            return [self._ack(sender, M.MAV_MISSION_INVALID)]
        if count > MAX_COUNT[mtype]:
            return [self._ack(sender, M.MAV_MISSION_NO_SPACE)]
        if count <= 0:
            self.seq = 0
            self.store.clear(mtype)
            return [self._ack(sender, M.MAV_MISSION_ACCEPTED)]
        self.store.upload_owner = self
        self.state = State.GETLIST
        self.seq = 0
        self.count = count
        self._buffer = []
        return [self._request(t_s)]

    def _item(self, sender: tuple[int, int], item: MissionItem, t_s: float) -> list[Any]:
        if sender != self.partner:
            self._say(M.MAV_SEVERITY_CRITICAL, "REJ. MIS ITEM: partner id mismatch")
            return []
        if item.mission_type != self.mission_type:
            return [self._ack(sender, M.MAV_MISSION_ERROR)]
        if self.state is State.IDLE:
            if self.seq == item.seq + 1:  # the last item again: our ACK was lost
                return [self._ack(sender, M.MAV_MISSION_ACCEPTED)]
            self._say(M.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: No transfer")
            return [self._ack(sender, M.MAV_MISSION_ERROR)]
        if self.state is State.SENDLIST:
            self._say(M.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: Busy")
            return [self._ack(sender, M.MAV_MISSION_ERROR)]
        self._last_recv_s = t_s
        if item.seq != self.seq:
            return []  # not the one asked for: ignored, the retry asks again
        result = check_item(item, self.mission_type)
        if result != M.MAV_MISSION_ACCEPTED:
            self._say(M.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: Invalid item")
            self._idle()
            return [self._ack(sender, result)]
        self._buffer.append(item)
        self.seq += 1
        if self.seq < self.count:
            return [self._request(t_s)]
        items, mtype = self._buffer, self.mission_type
        self._idle()
        if mtype == FENCE:
            try:
                fence_shapes(items)
            except ValueError as exc:
                self._say(M.MAV_SEVERITY_CRITICAL, f"Fence: {exc}")
                return [self._ack(sender, M.MAV_MISSION_ERROR)]
        self.store.replace(mtype, items)
        self.seq = len(items)  # a repeated last item is ACKed again
        return [self._ack(sender, M.MAV_MISSION_ACCEPTED)]

    # ----- download ----------------------------------------------------------------------------------------
    def _request_list(self, sender: tuple[int, int], mtype: int, t_s: float) -> list[Any]:
        if self.state is State.SENDLIST and self.seq == self.count:
            self._idle()  # everything was sent; the final ACK was lost
        restart = self.state is State.SENDLIST and mtype == self.mission_type and sender == self.partner
        if self.state is not State.IDLE and not restart:
            self._say(M.MAV_SEVERITY_INFO, "Mission download request ignored, already active")
            return []
        self._last_recv_s = t_s
        self.state = State.SENDLIST
        self.mission_type = mtype
        self.partner = sender
        self._sending = self.store.items(mtype)
        self.seq = 0
        self.count = len(self._sending)
        self._last_sent_s = t_s
        return [M.MAVLink_mission_count_message(sender[0], sender[1], self.count, mtype)]

    def _item_request(self, sender: tuple[int, int], seq: int, mtype: int, t_s: float) -> list[Any]:
        if sender != self.partner:
            self._say(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: partner id mismatch")
            return []
        if self.state is State.IDLE:
            return []  # PX4 ignores these silently (some OSDs send them)
        if self.state is State.GETLIST:
            self._say(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
            return []
        if mtype != self.mission_type:
            return []
        self._last_recv_s = t_s
        if seq == self.seq and seq < self.count:
            self.seq += 1
        elif seq != self.seq - 1 or seq >= self.count:
            self._idle()
            self._say(M.MAV_SEVERITY_CRITICAL, "WPM: REJ. CMD: Req. WP was unexpected")
            return [self._ack(sender, M.MAV_MISSION_INVALID_SEQUENCE)]
        self._last_sent_s = t_s
        return [item_message(self._sending[seq], sender[0], sender[1], int_mode=self.int_mode)]

    # ----- acks and clearing -------------------------------------------------------------------------------
    def _ground_ack(self, sender: tuple[int, int], result: int, mtype: int, t_s: float) -> list[Any]:
        if sender != self.partner or mtype != self.mission_type:
            return []
        self._last_recv_s = t_s
        if self.state is State.SENDLIST:
            self._idle()
        elif self.state is State.GETLIST:
            if result == M.MAV_MISSION_UNSUPPORTED:  # the ground wants the other request kind
                self.int_mode = not self.int_mode
                return [self._request(t_s)]
            if result != M.MAV_MISSION_ACCEPTED:
                self._idle()  # cancelled or failed: the stored list stays as it was
        return []

    def _clear(self, sender: tuple[int, int], mtype: int, t_s: float) -> list[Any]:
        if self.state is not State.IDLE:
            self._say(M.MAV_SEVERITY_CRITICAL, "WPM: IGN CLEAR CMD: Busy")
            return []
        self._last_recv_s = t_s
        if mtype not in (*TYPES, ALL):
            return [self._ack(sender, M.MAV_MISSION_ERROR, mtype)]
        self.store.clear(mtype)
        return [self._ack(sender, M.MAV_MISSION_ACCEPTED, mtype)]
