"""The vehicle side of the MAVLink mission protocol, scripted from the spec for unit tests
(https://mavlink.io/en/services/mission.html), with faults to order. A handler for
``gcs.link.loopback.MockTransport``: gcs's messages in, the vehicle's answers out."""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link.missions import FENCE, MISSION, MissionItem


class MissionPeer:
    """``lists`` per mission type. Faults: ``drop`` names (message type, seq or count) of gcs's messages
    to lose once; ``refuse`` answers MISSION_COUNT with that MAV_MISSION_RESULT; ``silent`` answers
    nothing; ``mangle`` changes what it stores; ``home_first`` keeps item 0 as its own home (ArduPilot);
    ``ask_again`` asks for those seqs twice (as if the first item got lost)."""

    def __init__(self) -> None:
        self.lists: dict[int, list[MissionItem]] = {MISSION: [], FENCE: []}
        self.drop: set[tuple[str, int]] = set()
        self.refuse: int | None = None
        self.silent = False
        self.mangle: Any = None
        self.home_first: MissionItem | None = None
        self.ask_again: set[int] = set()
        self._upload: tuple[int, int, list[MissionItem]] | None = None  # (type, count, received)
        self.acks_from_gcs: list[int] = []
        self.order: list[str] = []  # the mission messages gcs sent, by type

    def __call__(self, msg: Any) -> list[Any]:
        kind = msg.get_type()
        if kind.startswith("MISSION"):
            self.order.append(kind)
        key = (kind, int(getattr(msg, "seq", getattr(msg, "count", -1))))
        if key in self.drop:
            self.drop.discard(key)
            return []
        if self.silent:
            return []
        mtype = int(getattr(msg, "mission_type", 0))
        if kind == "MISSION_COUNT":
            if self.refuse is not None:
                return [mavlink.MAVLink_mission_ack_message(255, 190, self.refuse, mtype)]
            if msg.count == 0:
                self.lists[mtype] = []
                return [mavlink.MAVLink_mission_ack_message(255, 190, 0, mtype)]
            self._upload = (mtype, int(msg.count), [])
            return [mavlink.MAVLink_mission_request_int_message(255, 190, 0, mtype)]
        if kind == "MISSION_ITEM_INT" and self._upload is not None:
            t, count, got = self._upload
            if msg.seq != len(got):
                return [mavlink.MAVLink_mission_request_int_message(255, 190, len(got), t)]
            if msg.seq in self.ask_again:
                self.ask_again.discard(msg.seq)
                return [mavlink.MAVLink_mission_request_int_message(255, 190, msg.seq, t)]
            got.append(MissionItem.from_message(msg))
            if len(got) < count:
                return [mavlink.MAVLink_mission_request_int_message(255, 190, len(got), t)]
            stored = [self.mangle(i) if self.mangle else i for i in got]
            if self.home_first is not None and t == MISSION:
                stored[0] = self.home_first
            self.lists[t] = stored
            self._upload = None
            return [mavlink.MAVLink_mission_ack_message(255, 190, 0, t)]
        if kind == "MISSION_REQUEST_LIST":
            return [mavlink.MAVLink_mission_count_message(255, 190, len(self.lists[mtype]), mtype)]
        if kind == "MISSION_REQUEST_INT":
            items = self.lists[mtype]
            if msg.seq >= len(items):
                return [mavlink.MAVLink_mission_ack_message(255, 190, 13, mtype)]
            return [items[msg.seq].message((255, 190), msg.seq, mtype)]
        if kind == "MISSION_CLEAR_ALL":
            self.lists[mtype] = []
            return [mavlink.MAVLink_mission_ack_message(255, 190, 0, mtype)]
        if kind == "MISSION_ACK":
            self.acks_from_gcs.append(int(msg.type))
            self._upload = None
        return []
