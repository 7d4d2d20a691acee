"""The MAVLink mission protocol, ground side: upload, download and clear a vehicle's mission, fence or rally
list (https://mavlink.io/en/services/mission.html).

- **Upload**: MISSION_COUNT, then the vehicle asks for each item (MISSION_REQUEST_INT, or the legacy
  MISSION_REQUEST: both are answered with MISSION_ITEM_INT) and ends with MISSION_ACK. Silence is answered
  by sending again what the vehicle last needed (the count before the first request, the last item after);
  a request for an earlier item is answered again (the vehicle missed it). After ``retries`` silent
  timeouts in a row, or a refusal, the transfer is cancelled on the vehicle (MISSION_ACK
  OPERATION_CANCELLED) so it does not wait on it, and :class:`MissionTransferFailed` says how far it got.
  PX4 keeps its old list until an upload completes; ArduPilot writes items as they arrive, so a failed
  upload must be followed by putting the old list back (:class:`gcs.link.vehicle_mission.MissionUpload`).
- **Download**: MISSION_REQUEST_LIST, MISSION_COUNT, MISSION_REQUEST_INT for each item, MISSION_ACK.
- **Clear**: MISSION_CLEAR_ALL, MISSION_ACK.

Every wait is bounded (``timeout_s`` × ``retries`` per step) on the session's clock. ArduPilot's mission
list starts with its home position (seq 0: written by the vehicle, ignored on upload); the caller knows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link.errors import LinkError, LinkTimeout
from gcs.link.session import MavlinkSession

MISSION: int = mavlink.MAV_MISSION_TYPE_MISSION
FENCE: int = mavlink.MAV_MISSION_TYPE_FENCE
RALLY: int = mavlink.MAV_MISSION_TYPE_RALLY
TYPE_NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}
ACCEPTED: int = mavlink.MAV_MISSION_ACCEPTED
CANCELLED: int = mavlink.MAV_MISSION_OPERATION_CANCELLED
TIMEOUT_S = 1.0  # per answer; MAVLink's recommendation is 1.5 s for the item protocol on radio links
RETRIES = 5  # silent timeouts in a row before a transfer gives up
MAX_ITEMS = 65535  # the protocol's uint16 count

_RESULT_NAMES = {k: v.name for k, v in mavlink.enums["MAV_MISSION_RESULT"].items()}


def result_name(result: int) -> str:
    return _RESULT_NAMES.get(result, f"result {result}")


class MissionTransferFailed(LinkError):
    """A mission transfer ended without the vehicle's acceptance: refused (``result``, the vehicle's
    MAV_MISSION_RESULT) or timed out (``result`` None); ``done`` items had been transferred."""

    def __init__(self, what: str, reason: str, *, result: int | None, done: int, total: int | None) -> None:
        self.result = result
        self.done = done
        self.total = total
        of = f" of {total}" if total is not None else ""
        super().__init__(f"{what}: {reason} ({done}{of} items transferred)")


class MissionTimeout(MissionTransferFailed, LinkTimeout):
    """No answer within the retries (the vehicle is gone, or does not speak the mission protocol)."""


@dataclass(frozen=True)
class MissionItem:
    """One item of a mission, fence or rally list, as MISSION_ITEM_INT carries it: ``x``, ``y`` are
    latitude and longitude in 1e-7 degrees in global frames; ``z`` metres in the frame's altitude."""

    command: int
    frame: int
    x: int = 0
    y: int = 0
    z: float = 0.0
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    autocontinue: int = 1

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    def message(self, target: tuple[int, int], seq: int, mission_type: int) -> Any:
        return mavlink.MAVLink_mission_item_int_message(
            target[0], target[1], seq, self.frame, self.command, 0, self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z, mission_type,
        )  # fmt: skip

    @classmethod
    def from_message(cls, msg: Any) -> MissionItem:
        """From MISSION_ITEM_INT, or the legacy MISSION_ITEM (float degrees in global frames)."""
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM" and _global(int(msg.frame)):
            x, y = round(x * 1e7), round(y * 1e7)
        params = (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4))
        return cls(
            int(msg.command), int(msg.frame), int(x), int(y), float(msg.z), *params, int(msg.autocontinue)
        )

    def differences(self, other: MissionItem, *, z_tol_m: float = 0.011) -> list[str]:
        """What of ``other`` (the vehicle's copy) is not where or what this item is: the command, the frame
        (an _INT frame and its float twin are one: ArduPilot answers with the float one), the position
        exactly and ``z`` to a centimetre (ArduPilot keeps altitudes in cm)."""
        out = [f"command {self.command} ≠ {other.command}"] if self.command != other.command else []
        if _FRAME_TWIN.get(self.frame, self.frame) != _FRAME_TWIN.get(other.frame, other.frame):
            out.append(f"frame {self.frame} ≠ {other.frame}")
        out += [f"{k} {getattr(self, k)} ≠ {getattr(other, k)}" for k in ("x", "y")
                if getattr(self, k) != getattr(other, k)]  # fmt: skip
        if abs(self.z - other.z) > z_tol_m:
            out.append(f"z {self.z:g} ≠ {other.z:g}")
        return out

    def param_differences(self, other: MissionItem, *, tol: float = 1e-4) -> list[str]:
        """The params ``other`` does not keep as this item has them (to float32 rounding; NaN equals NaN):
        what an autopilot drops (ArduPilot keeps no heading for NAV_WAYPOINT) rather than a wrong list."""
        out = []
        for name in ("param1", "param2", "param3", "param4"):
            a, b = float(getattr(self, name)), float(getattr(other, name))
            if not (math.isnan(a) and math.isnan(b)) and not abs(a - b) <= tol * max(1.0, abs(a)):
                out.append(f"{name} {a:g} → {b:g}")
        return out


_GLOBAL_FRAMES = frozenset({
    mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})  # fmt: skip
_FRAME_TWIN = {  # an _INT frame's float twin: the same frame
    mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
_UPLOAD_ANSWERS = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")


def _global(frame: int) -> bool:
    return frame in _GLOBAL_FRAMES


class MissionClient:
    """The mission protocol with the session's vehicle, one transfer at a time, blocking (gcs transfers
    before arming and after disarming, never while it streams setpoints)."""

    def __init__(self, session: MavlinkSession, *, timeout_s: float = TIMEOUT_S, retries: int = RETRIES):
        self.s = session
        self.timeout_s = timeout_s
        self.retries = retries
        self.sent = 0  # messages of the protocol sent and resent (for the summary and tests)
        self.resent = 0

    def _target(self) -> tuple[int, int]:
        v = self.s.vehicle
        if v is None:
            raise LinkError("no vehicle yet: wait for its heartbeat first")
        return v.sysid, v.compid

    def _send(self, msg: Any, *, again: bool = False) -> None:
        self.s.send(msg)
        self.sent += 1
        self.resent += int(again)

    def _mine(self, msg: Any, mission_type: int, *types: str) -> bool:
        if msg.get_type() not in types:
            return False
        if getattr(msg, "mission_type", MISSION) != mission_type:
            return False
        ours = (self.s.codec.srcSystem, self.s.codec.srcComponent)
        target = (getattr(msg, "target_system", 0), getattr(msg, "target_component", 0))
        return target[0] in (0, ours[0]) and target[1] in (0, ours[1])

    # -- upload --------------------------------------------------------------------------------------
    def upload(self, items: Sequence[MissionItem], mission_type: int = MISSION) -> None:
        """Put ``items`` on the vehicle as its ``mission_type`` list (none: clear it). Raises
        :class:`MissionTransferFailed` (the vehicle's refusal) or :class:`MissionTimeout`."""
        if len(items) > MAX_ITEMS:
            raise LinkError(f"{len(items)} items: the mission protocol carries at most {MAX_ITEMS}")
        what = f"{TYPE_NAMES.get(mission_type, str(mission_type))} upload"
        target = self._target()
        count = mavlink.MAVLink_mission_count_message(target[0], target[1], len(items), mission_type)
        self.s.discard_inbox()
        self._send(count)
        last: Any = count  # what the vehicle last needed from us: sent again on silence
        sent_up_to = -1  # the highest seq sent
        silent = 0
        while True:
            msg = self.s.wait_for(lambda m: self._mine(m, mission_type, *_UPLOAD_ANSWERS), self.timeout_s)
            if msg is None:
                silent += 1
                if silent > self.retries:
                    self._cancel(target, mission_type)
                    raise MissionTimeout(what, self._silence(), result=None, done=sent_up_to + 1,
                                         total=len(items))  # fmt: skip
                self._send(last, again=True)
                continue
            silent = 0
            if msg.get_type() == "MISSION_ACK":
                result = int(msg.type)
                if result == ACCEPTED and sent_up_to == len(items) - 1:
                    return
                if result == ACCEPTED:  # accepted before every item was asked for: not what we sent
                    done = sent_up_to + 1
                    raise MissionTransferFailed(what, f"accepted after {done} items", result=result,
                                                done=done, total=len(items))  # fmt: skip
                raise MissionTransferFailed(what, f"refused: {result_name(result)}", result=result,
                                            done=max(sent_up_to, 0), total=len(items))  # fmt: skip
            seq = int(msg.seq)
            if not 0 <= seq < len(items):
                self._cancel(target, mission_type)
                raise MissionTransferFailed(what, f"the vehicle asked for item {seq} of {len(items)}",
                                            result=None, done=sent_up_to + 1, total=len(items))  # fmt: skip
            last = items[seq].message(target, seq, mission_type)
            self._send(last, again=seq <= sent_up_to)
            sent_up_to = max(sent_up_to, seq)

    def _cancel(self, target: tuple[int, int], mission_type: int) -> None:
        """Tell the vehicle this transfer is over (it would otherwise wait on it until its own timeout)."""
        self._send(mavlink.MAVLink_mission_ack_message(target[0], target[1], CANCELLED, mission_type))

    # -- download ------------------------------------------------------------------------------------
    def download(self, mission_type: int = MISSION) -> list[MissionItem]:
        """The vehicle's ``mission_type`` list, item by item."""
        what = f"{TYPE_NAMES.get(mission_type, str(mission_type))} download"
        target = self._target()
        self.s.discard_inbox()
        request = mavlink.MAVLink_mission_request_list_message(target[0], target[1], mission_type)
        msg = self._ask(request, lambda m: self._mine(m, mission_type, "MISSION_COUNT", "MISSION_ACK"),
                        what, done=0, total=None)  # fmt: skip
        if msg.get_type() == "MISSION_ACK":
            raise MissionTransferFailed(what, f"refused: {result_name(int(msg.type))}", result=int(msg.type),
                                        done=0, total=None)  # fmt: skip
        total = int(msg.count)
        items: list[MissionItem] = []
        for seq in range(total):
            req = mavlink.MAVLink_mission_request_int_message(target[0], target[1], seq, mission_type)
            answer = self._ask(
                req,
                lambda m, seq=seq: (self._mine(m, mission_type, "MISSION_ITEM_INT", "MISSION_ITEM")
                                    and int(m.seq) == seq) or self._mine(m, mission_type, "MISSION_ACK"),
                what, done=seq, total=total,
            )  # fmt: skip
            if answer.get_type() == "MISSION_ACK":
                raise MissionTransferFailed(what, f"refused at item {seq}: {result_name(int(answer.type))}",
                                            result=int(answer.type), done=seq, total=total)  # fmt: skip
            items.append(MissionItem.from_message(answer))
        self._send(mavlink.MAVLink_mission_ack_message(target[0], target[1], ACCEPTED, mission_type))
        return items

    def _ask(self, request: Any, match: Any, what: str, *, done: int, total: int | None) -> Any:
        for attempt in range(self.retries + 1):
            self._send(request, again=attempt > 0)
            msg = self.s.wait_for(match, self.timeout_s)
            if msg is not None:
                return msg
        raise MissionTimeout(what, self._silence(), result=None, done=done, total=total)

    def _silence(self) -> str:
        return f"no answer in {self.retries + 1} tries of {self.timeout_s:g} s"

    # -- clear ---------------------------------------------------------------------------------------
    def clear(self, mission_type: int = MISSION) -> None:
        """Remove the vehicle's ``mission_type`` list (MISSION_CLEAR_ALL)."""
        what = f"{TYPE_NAMES.get(mission_type, str(mission_type))} clear"
        target = self._target()
        self.s.discard_inbox()
        request = mavlink.MAVLink_mission_clear_all_message(target[0], target[1], mission_type)
        ack = self._ask(request, lambda m: self._mine(m, mission_type, "MISSION_ACK"), what, done=0, total=0)
        if int(ack.type) != ACCEPTED:
            raise MissionTransferFailed(what, f"refused: {result_name(int(ack.type))}", result=int(ack.type),
                                        done=0, total=0)  # fmt: skip


def same_lists(
    wanted: Sequence[MissionItem], held: Sequence[MissionItem], *, skip_first: bool = False
) -> list[str]:
    """Where the vehicle's list ``held`` differs from ``wanted`` in count, command, frame or position
    (empty: the same), item by item; with ``skip_first`` item 0 is not compared (ArduPilot's home)."""
    return _compare(wanted, held, skip_first, MissionItem.differences)


def dropped_params(
    wanted: Sequence[MissionItem], held: Sequence[MissionItem], *, skip_first: bool = False
) -> list[str]:
    """The params the vehicle did not keep, item by item (lists of one length)."""
    if len(wanted) != len(held):
        return []
    return _compare(wanted, held, skip_first, MissionItem.param_differences)


def _compare(
    wanted: Sequence[MissionItem], held: Sequence[MissionItem], skip_first: bool,
    differ: Callable[[MissionItem, MissionItem], list[str]],
) -> list[str]:  # fmt: skip
    if len(wanted) != len(held):
        return [f"{len(held)} items on the vehicle, {len(wanted)} uploaded"]
    out = []
    for seq, (a, b) in enumerate(zip(wanted, held, strict=True)):
        if skip_first and seq == 0:
            continue
        diff = differ(a, b)
        if diff:
            out.append(f"item {seq}: {', '.join(diff)}")
    return out


def to_e7(deg: float | np.floating[Any]) -> int:
    """Degrees as MAVLink's int32 1e-7 degrees."""
    return round(float(deg) * 1e7)
