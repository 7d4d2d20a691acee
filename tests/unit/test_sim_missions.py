"""The vehicle's mission protocol state machine (sim.missions) and fence geometry (sim.fence), no sockets.

Messages go through real MAVLink 2 packing and parsing (so sender ids are in the header), time is simulated
seconds passed in by hand.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sim import missions as ms
from sim.fence import FenceAreas, FenceCircle, FencePolygon

M = mavlink2
GROUND = (255, 190)
LAT0, LON0 = 47.397742, 8.545594


class Ground:
    """A ground station talking to one MissionTransfer; keeps every reply and STATUSTEXT."""

    def __init__(self, store: ms.MissionStore | None = None, sysid: int = 255, compid: int = 190) -> None:
        self.changes: list[tuple[int, int]] = []
        self.store = store or ms.MissionStore(on_change=lambda t, items: self.changes.append((t, len(items))))
        self.texts: list[str] = []
        self.transfer = ms.MissionTransfer(self.store, lambda sev, text: self.texts.append(text))
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self._rx = mavlink2.MAVLink(None)
        self.t = 0.0

    def send(self, msg: Any, transfer: ms.MissionTransfer | None = None) -> list[Any]:
        decoded = self._rx.decode(bytearray(msg.pack(self.mav)))
        return (transfer or self.transfer).handle(decoded, self.t)

    def tick(self, dt: float) -> list[Any]:
        self.t += dt
        return self.transfer.tick(self.t)

    def upload(self, items: list[Any], mission_type: int = ms.MISSION) -> Any:
        """A well-behaved upload; returns the final MISSION_ACK."""
        out = self.send(self.mav.mission_count_encode(1, 1, len(items), mission_type))
        for _ in range(len(items) + 1):
            (reply,) = out
            if reply.get_type() == "MISSION_ACK":
                return reply
            assert reply.get_type() == "MISSION_REQUEST_INT"
            assert reply.mission_type == mission_type
            self.t += 0.01
            out = self.send(items[reply.seq])
        (reply,) = out
        return reply

    def download(self, mission_type: int = ms.MISSION, *, legacy: bool = False) -> list[Any]:
        (count,) = self.send(self.mav.mission_request_list_encode(1, 1, mission_type))
        assert count.get_type() == "MISSION_COUNT"
        got = []
        for seq in range(count.count):
            req = self.mav.mission_request_encode if legacy else self.mav.mission_request_int_encode
            (item,) = self.send(req(1, 1, seq, mission_type))
            got.append(item)
        assert self.send(self.mav.mission_ack_encode(1, 1, 0, mission_type)) == []
        assert self.transfer.state is ms.State.IDLE
        return got


def wp(mav: Any, seq: int, lat: float, lon: float, alt: float = 10.0, cmd: int = 16, **kw: Any) -> Any:
    frame = kw.pop("frame", M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    p = kw.pop("params", (0.0, 0.0, 0.0, 0.0))
    mtype = kw.pop("mission_type", ms.MISSION)
    return mav.mission_item_int_encode(1, 1, seq, frame, cmd, 0, 1, *p, round(lat * 1e7), round(lon * 1e7),
                                       alt, mtype)  # fmt: skip


def mission(mav: Any) -> list[Any]:
    return [
        wp(mav, 0, LAT0, LON0, 5.0, M.MAV_CMD_NAV_TAKEOFF),
        wp(mav, 1, LAT0 + 1e-4, LON0, 10.0, params=(2.0, 0.5, 0.0, 90.0)),
        mav.mission_item_int_encode(
            1, 1, 2, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1.0, 3.0, -1.0, 0.0, 0, 0, 0.0, 0
        ),
        wp(mav, 3, LAT0 + 1e-4, LON0 + 1e-4, 10.0, M.MAV_CMD_NAV_LOITER_TIME, params=(5.0, 0, 0, 0)),
        wp(mav, 4, LAT0, LON0, 0.0, M.MAV_CMD_NAV_LAND),
    ]


def square(mav: Any, half_deg: float = 1e-4, cmd: int = 5001, start: int = 0, n: float = 4.0) -> list[Any]:
    corners = [(-1, -1), (-1, 1), (1, 1), (1, -1)]
    return [
        wp(
            mav,
            start + i,
            LAT0 + a * half_deg,
            LON0 + b * half_deg,
            0.0,
            cmd,
            frame=M.MAV_FRAME_GLOBAL_INT,
            params=(n, 0, 0, 0),
            mission_type=ms.FENCE,
        )
        for i, (a, b) in enumerate(corners)
    ]


# ----- upload and download ----------------------------------------------------------------------------------
def test_upload_then_download_returns_every_field() -> None:
    g = Ground()
    items = mission(g.mav)
    ack = g.upload(items)
    assert (ack.type, ack.mission_type, ack.target_system, ack.target_component) == (0, 0, *GROUND)
    assert g.changes == [(ms.MISSION, 5)]
    got = g.download()
    fields = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3", "param4",
              "x", "y", "z", "mission_type")  # fmt: skip
    for sent, back in zip(items, got, strict=True):
        assert back.get_type() == "MISSION_ITEM_INT"
        assert (back.target_system, back.target_component) == GROUND
        assert [getattr(back, f) for f in fields] == [getattr(sent, f) for f in fields]


def test_legacy_items_and_requests_in_float_degrees() -> None:
    g = Ground()
    legacy = g.mav.mission_item_encode(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0, 1, 0, 0, 0, 0,
                                       LAT0, LON0, 12.0)  # fmt: skip
    (req,) = g.send(g.mav.mission_count_encode(1, 1, 1))
    assert req.seq == 0
    (ack,) = g.send(legacy)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    stored = g.store.items(ms.MISSION)[0]
    assert stored.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    lat32 = float(np.float32(LAT0))  # MISSION_ITEM's float degrees: about a metre's resolution
    assert stored.x == round(lat32 * 1e7)
    (item,) = g.download(legacy=True)
    assert item.get_type() == "MISSION_ITEM"
    assert item.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert item.x == pytest.approx(lat32, abs=1e-7)
    assert g.download()[0].x == round(lat32 * 1e7)  # and as MISSION_ITEM_INT on an INT request


def test_three_lists_are_kept_apart_and_clear_all_clears_one_or_every_list() -> None:
    g = Ground()
    assert g.upload(mission(g.mav)).type == 0
    assert g.upload(square(g.mav), ms.FENCE).type == 0
    rally = wp(g.mav, 0, LAT0, LON0, 20.0, M.MAV_CMD_NAV_RALLY_POINT, mission_type=ms.RALLY)
    assert g.upload([rally], ms.RALLY).type == 0
    assert [len(g.store.items(t)) for t in ms.TYPES] == [5, 4, 1]
    (ack,) = g.send(g.mav.mission_clear_all_encode(1, 1, ms.FENCE))
    assert (ack.type, ack.mission_type) == (0, ms.FENCE)
    assert [len(g.store.items(t)) for t in ms.TYPES] == [5, 0, 1]
    (ack,) = g.send(g.mav.mission_clear_all_encode(1, 1, ms.ALL))
    assert (ack.type, ack.mission_type) == (0, ms.ALL)
    assert [len(g.store.items(t)) for t in ms.TYPES] == [0, 0, 0]
    assert g.download() == []


def test_count_zero_clears() -> None:
    g = Ground()
    g.upload(mission(g.mav))
    (ack,) = g.send(g.mav.mission_count_encode(1, 1, 0, ms.MISSION))
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert g.store.items(ms.MISSION) == ()


def test_a_wrong_seq_is_not_stored_and_the_retry_asks_again() -> None:
    g = Ground()
    items = mission(g.mav)
    (req,) = g.send(g.mav.mission_count_encode(1, 1, 5))
    assert req.seq == 0
    assert g.send(items[0])
    assert g.transfer.seq == 1
    assert g.send(items[2]) == []  # seq 2 while 1 was asked: ignored
    assert g.transfer.seq == 1
    assert g.tick(0.3) == []  # not yet
    (again,) = g.tick(0.3)  # RETRY_S after the last request
    assert (again.get_type(), again.seq) == ("MISSION_REQUEST_INT", 1)
    for item in items[1:]:
        out = g.send(item)
    assert out[0].type == M.MAV_MISSION_ACCEPTED
    assert [i.seq for i in g.store.items(ms.MISSION)] == [0, 1, 2, 3, 4]


def test_a_silent_ground_times_out_in_simulated_time_and_the_old_list_stays() -> None:
    g = Ground()
    g.upload(mission(g.mav)[:2])
    old = g.store.items(ms.MISSION)
    g.send(g.mav.mission_count_encode(1, 1, 5))
    t0 = g.t
    retries = 0
    for _ in range(200):  # 10 s in 50 ms steps
        retries += len(g.tick(0.05))
        if g.transfer.state is ms.State.IDLE:
            break
    assert g.transfer.state is ms.State.IDLE
    assert g.t - t0 == pytest.approx(ms.PROTOCOL_TIMEOUT_S, abs=0.06)
    assert 8 <= retries <= 10  # every RETRY_S until the protocol timeout
    assert "Operation timeout" in g.texts
    assert g.store.items(ms.MISSION) == old
    assert g.store.upload_owner is None  # a new upload may start


def test_a_cancelled_or_failed_upload_leaves_the_old_list() -> None:
    for code in (M.MAV_MISSION_OPERATION_CANCELLED, M.MAV_MISSION_ERROR):
        g = Ground()
        g.upload(mission(g.mav))
        old = g.store.items(ms.MISSION)
        items = mission(g.mav)[:3]
        g.send(g.mav.mission_count_encode(1, 1, 3))
        g.send(items[0])
        assert g.send(g.mav.mission_ack_encode(1, 1, code, ms.MISSION)) == []
        assert g.transfer.state is ms.State.IDLE
        assert g.store.items(ms.MISSION) == old
        assert g.changes == [(ms.MISSION, 5)]
        assert g.tick(1.0) == []  # no more requests


def test_a_ground_unsupported_ack_switches_to_legacy_requests() -> None:
    g = Ground()
    g.send(g.mav.mission_count_encode(1, 1, 1))
    (req,) = g.send(g.mav.mission_ack_encode(1, 1, M.MAV_MISSION_UNSUPPORTED, 0))
    assert (req.get_type(), req.seq) == ("MISSION_REQUEST", 0)


def test_a_count_again_restarts_before_the_first_item_and_is_refused_after_it() -> None:
    g = Ground()
    (req,) = g.send(g.mav.mission_count_encode(1, 1, 5))
    (req,) = g.send(g.mav.mission_count_encode(1, 1, 2))  # our request was lost: start again
    assert (req.get_type(), req.seq, g.transfer.count) == ("MISSION_REQUEST_INT", 0, 2)
    items = mission(g.mav)
    g.send(items[0])
    (ack,) = g.send(g.mav.mission_count_encode(1, 1, 4))
    assert ack.type == M.MAV_MISSION_ERROR
    assert "WPM: REJ. CMD: Busy" in g.texts
    (done,) = g.send(items[1])  # the running upload goes on
    assert done.type == M.MAV_MISSION_ACCEPTED
    assert len(g.store.items(ms.MISSION)) == 2


def test_one_upload_at_a_time_across_links_and_partners() -> None:
    g = Ground()
    other_link = ms.MissionTransfer(g.store)
    g.send(g.mav.mission_count_encode(1, 1, 3))
    (ack,) = g.send(g.mav.mission_count_encode(1, 1, 2), other_link)
    assert ack.type == M.MAV_MISSION_ERROR
    stranger = mavlink2.MAVLink(None, srcSystem=254, srcComponent=1)
    msg = g._rx.decode(bytearray(stranger.mission_count_encode(1, 1, 2).pack(stranger)))
    (ack,) = g.transfer.handle(msg, g.t)
    assert (ack.type, ack.target_system) == (M.MAV_MISSION_ERROR, 254)
    item = g._rx.decode(bytearray(wp(stranger, 0, LAT0, LON0).pack(stranger)))
    assert g.transfer.handle(item, g.t) == []  # a stranger's item is not stored
    assert g.transfer.seq == 0


def test_too_many_items_no_space() -> None:
    g = Ground()
    (ack,) = g.send(g.mav.mission_count_encode(1, 1, ms.MAX_COUNT[ms.MISSION] + 1))
    assert ack.type == M.MAV_MISSION_NO_SPACE
    (ack,) = g.send(g.mav.mission_count_encode(1, 1, ms.MAX_COUNT[ms.FENCE] + 1, ms.FENCE))
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_NO_SPACE, ms.FENCE)
    assert g.transfer.state is ms.State.IDLE


@pytest.mark.parametrize(
    ("mission_type", "frame", "cmd", "params", "code"),
    [
        (ms.MISSION, M.MAV_FRAME_GLOBAL_INT, 31000, (0, 0, 0, 0), M.MAV_MISSION_UNSUPPORTED),
        (ms.MISSION, M.MAV_FRAME_LOCAL_NED, 16, (0, 0, 0, 0), M.MAV_MISSION_UNSUPPORTED_FRAME),
        (ms.MISSION, M.MAV_FRAME_MISSION, 16, (0, 0, 0, 0), M.MAV_MISSION_UNSUPPORTED),  # needs a place
        (ms.MISSION, M.MAV_FRAME_GLOBAL_INT, 5001, (4, 0, 0, 0), M.MAV_MISSION_ERROR),  # a fence in a mission
        (ms.FENCE, M.MAV_FRAME_GLOBAL_INT, 16, (0, 0, 0, 0), M.MAV_MISSION_UNSUPPORTED),
        (ms.FENCE, M.MAV_FRAME_GLOBAL_INT, 5001, (2, 0, 0, 0), M.MAV_MISSION_ERROR),  # too few vertices
        (ms.FENCE, M.MAV_FRAME_GLOBAL_INT, 5003, (0, 0, 0, 0), M.MAV_MISSION_INVALID_PARAM1),  # radius 0
        (ms.RALLY, M.MAV_FRAME_GLOBAL_INT, 16, (0, 0, 0, 0), M.MAV_MISSION_UNSUPPORTED),
    ],
)
def test_invalid_items_end_the_upload_with_their_code(
    mission_type: int, frame: int, cmd: int, params: tuple[float, ...], code: int
) -> None:
    g = Ground()
    g.send(g.mav.mission_count_encode(1, 1, 1, mission_type))
    (ack,) = g.send(wp(g.mav, 0, LAT0, LON0, 0.0, cmd, frame=frame, params=params, mission_type=mission_type))
    assert (ack.type, ack.mission_type) == (code, mission_type)
    assert g.transfer.state is ms.State.IDLE
    assert g.store.items(mission_type) == ()
    assert g.changes == []


def test_fence_polygons_must_be_consecutive_vertex_groups() -> None:
    g = Ground()
    good = square(g.mav) + square(g.mav, 5e-5, 5002, start=4)
    assert g.upload(good, ms.FENCE).type == 0
    polygons, circles = ms.fence_shapes(g.store.items(ms.FENCE))
    assert [(p.inclusion, len(p.vertices_deg)) for p in polygons] == [(True, 4), (False, 4)]
    assert circles == []
    # four items that claim a 5-vertex polygon, and an inclusion polygon interrupted by an exclusion one
    bad_count = square(g.mav, n=5.0)
    mixed = square(g.mav)[:2] + square(g.mav, 5e-5, 5002, start=2)[:2]
    for bad in (bad_count, mixed):
        ack = g.upload(bad, ms.FENCE)
        assert ack.type == M.MAV_MISSION_ERROR
        assert len(g.store.items(ms.FENCE)) == 8  # the good fence stays


def test_download_out_of_range_or_unexpected_seq_is_an_invalid_sequence() -> None:
    g = Ground()
    g.upload(mission(g.mav))
    (count,) = g.send(g.mav.mission_request_list_encode(1, 1, 0))
    assert count.count == 5
    (item,) = g.send(g.mav.mission_request_int_encode(1, 1, 0, 0))
    (again,) = g.send(g.mav.mission_request_int_encode(1, 1, 0, 0))  # a repeat is answered
    assert again.seq == item.seq == 0
    (ack,) = g.send(g.mav.mission_request_int_encode(1, 1, 7, 0))
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE
    assert g.transfer.state is ms.State.IDLE
    g.send(g.mav.mission_request_list_encode(1, 1, 0))
    for seq in range(5):
        g.send(g.mav.mission_request_int_encode(1, 1, seq, 0))
    (ack,) = g.send(g.mav.mission_request_int_encode(1, 1, 5, 0))
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE


def test_a_download_is_refused_during_an_upload_and_the_last_item_again_is_acked_again() -> None:
    g = Ground()
    items = mission(g.mav)[:2]
    g.send(g.mav.mission_count_encode(1, 1, 2))
    assert g.send(g.mav.mission_request_list_encode(1, 1, 0)) == []
    assert "Mission download request ignored, already active" in g.texts
    g.send(items[0])
    (ack,) = g.send(items[1])
    assert ack.type == 0
    (ack,) = g.send(items[1])  # our ACK was lost
    assert ack.type == 0
    assert g.changes == [(ms.MISSION, 2)]
    assert g.send(g.mav.mission_count_encode(1, 1, 1))[0].get_type() == "MISSION_REQUEST_INT"
    assert g.send(g.mav.mission_clear_all_encode(1, 1, 0)) == []  # busy uploading
    assert "WPM: IGN CLEAR CMD: Busy" in g.texts


def test_a_silent_download_times_out() -> None:
    g = Ground()
    g.upload(mission(g.mav))
    g.send(g.mav.mission_request_list_encode(1, 1, 0))
    for _ in range(120):
        assert g.tick(0.05) == []  # a download is never re-sent by the vehicle
    assert g.transfer.state is ms.State.IDLE
    assert "Operation timeout" in g.texts


# ----- fence geometry ---------------------------------------------------------------------------------------
def _sq(inclusion: bool, half: float, n0: float = 0.0, e0: float = 0.0) -> FencePolygon:
    return FencePolygon(inclusion, ((n0 - half, e0 - half), (n0 - half, e0 + half), (n0 + half, e0 + half),
                                    (n0 + half, e0 - half)))  # fmt: skip


def test_fence_semantics_are_px4s_inside_any_inclusion_outside_every_exclusion() -> None:
    assert FenceAreas().allows(1e6, 1e6)
    two = FenceAreas.of([_sq(True, 10), _sq(True, 10, 100, 0)], [])
    assert two.allows(0, 0)
    assert two.allows(100, 5)  # inside one of them is enough
    assert not two.allows(50, 0)
    holed = FenceAreas.of([_sq(True, 10), _sq(False, 2)], [FenceCircle(False, (8.0, 8.0), 1.0)])
    assert holed.allows(5, 0)
    assert not holed.allows(0, 0)  # in the exclusion polygon
    assert not holed.allows(8, 7.5)  # in the exclusion circle
    only_exclusion = FenceAreas.of([], [FenceCircle(False, (0.0, 0.0), 5.0)])
    assert only_exclusion.allows(100, 100)
    assert not only_exclusion.allows(1, 1)
    circle = FenceAreas.of([], [FenceCircle(True, (3.0, 4.0), 5.0)])
    assert circle.allows(0, 0)
    assert not circle.allows(-0.1, 0)
    concave = FencePolygon(True, ((0, 0), (0, 10), (10, 10), (10, 8), (2, 8), (2, 0)))
    assert concave.contains(1, 5)
    assert concave.contains(5, 9)
    assert not concave.contains(5, 5)
    with pytest.raises(ValueError, match="at least 3 vertices"):
        FencePolygon(True, ((0, 0), (1, 1)))
