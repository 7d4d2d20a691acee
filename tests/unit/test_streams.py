"""Telemetry streams: what a flight asks for, the rates measured over a sliding window, the re-requests."""

from __future__ import annotations

import pytest

from gcs.link import streams as st
from gcs.link.streams import StreamMonitor, flight_streams

# MAVLink message ids (common.xml / ardupilotmega.xml), written out so a wrong constant would show
LOCAL_POSITION_NED_ID = 32
ATTITUDE_QUATERNION_ID = 31
SYS_STATUS_ID = 1
HOME_POSITION_ID = 242
# MAV_DATA_STREAM groups
DS_EXTENDED_STATUS, DS_POSITION, DS_EXTRA1 = 2, 6, 10


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _monitor(**kwargs: bool) -> tuple[StreamMonitor, FakeClock]:
    clock = FakeClock()
    return StreamMonitor(flight_streams(**kwargs), clock), clock


def _arrive(mon: StreamMonitor, clock: FakeClock, name: str, hz: float, n: int, start_s: float) -> None:
    for i in range(n):
        clock.t = start_s + i / hz
        mon.observe(name)


def test_fifty_arrivals_at_fifty_hz_measure_fifty_hz() -> None:
    mon, clock = _monitor()
    _arrive(mon, clock, "LOCAL_POSITION_NED", 50.0, 50, 10.0)
    assert mon.rate_hz("LOCAL_POSITION_NED") == pytest.approx(50.0, rel=1e-9)
    clock.t += 0.02  # one period on, the next one not arrived yet: the wait counts as time
    assert mon.rate_hz("LOCAL_POSITION_NED") == pytest.approx(49 / 1.0, rel=1e-9)
    assert mon.rates()["LOCAL_POSITION_NED"] == 49.0
    assert mon.rate_hz("ATTITUDE") == 0.0  # nothing arrived


def test_a_single_arrival_is_no_rate() -> None:
    mon, clock = _monitor()
    clock.t = 3.0
    mon.observe("SYS_STATUS")
    assert mon.rate_hz("SYS_STATUS") == 0.0
    assert mon.rate_hz("NOT_A_STREAM") == 0.0
    mon.observe("NOT_A_STREAM")  # a message nobody asked for is ignored, not an error
    assert "NOT_A_STREAM" not in mon.rates()


def test_arrivals_older_than_the_window_do_not_count() -> None:
    mon, clock = _monitor()
    _arrive(mon, clock, "LOCAL_POSITION_NED", 100.0, 100, 0.0)  # 100 Hz over [0, 0.99]
    clock.t = 2.5  # the window (2 s) holds the arrivals at 0.50 … 0.99: 50 of them over 2 s
    assert st.RATE_WINDOW_S == 2.0
    assert mon.rate_hz("LOCAL_POSITION_NED") == pytest.approx(49 / 2.0, rel=1e-9)
    clock.t = 3.5  # a stream that stopped measures 0, not its old rate
    assert mon.rate_hz("LOCAL_POSITION_NED") == 0.0


def test_a_stream_that_slowed_down_measures_its_new_rate() -> None:
    mon, clock = _monitor()
    _arrive(mon, clock, "LOCAL_POSITION_NED", 50.0, 250, 0.0)  # 5 s at 50 Hz, last at 4.98
    _arrive(mon, clock, "LOCAL_POSITION_NED", 4.0, 13, 5.0)  # then MAVProxy's 4 Hz for 3 s, last at 8.0
    assert mon.rate_hz("LOCAL_POSITION_NED") == pytest.approx(4.0, rel=1e-9)  # 9 arrivals in [6, 8]


def test_short_lists_the_position_below_twenty_hz_and_nothing_informative() -> None:
    mon, clock = _monitor()
    assert [s.name for s in mon.short()] == ["LOCAL_POSITION_NED"]  # nothing arrived yet
    _arrive(mon, clock, "LOCAL_POSITION_NED", 10.0, 20, 0.0)
    _arrive(mon, clock, "SYS_STATUS", 1.0, 2, 0.0)  # below its 2 Hz request, but informative
    clock.t = 1.9
    assert [s.name for s in mon.short()] == ["LOCAL_POSITION_NED"]
    mon2, clock2 = _monitor()
    _arrive(mon2, clock2, "LOCAL_POSITION_NED", 20.0, 41, 0.0)  # exactly 20 Hz is enough
    assert mon2.short() == []
    mon3, clock3 = _monitor()
    _arrive(mon3, clock3, "LOCAL_POSITION_NED", 19.0, 39, 0.0)
    assert [s.name for s in mon3.short()] == ["LOCAL_POSITION_NED"]


def test_only_the_position_is_needed_and_the_autopilot_decides_the_estimator_message() -> None:
    px4 = {s.name: s for s in flight_streams()}
    ap = {s.name: s for s in flight_streams(ardupilot=True, attitude_target=True)}
    assert [n for n, s in px4.items() if s.min_hz > 0] == ["LOCAL_POSITION_NED"]
    assert px4["LOCAL_POSITION_NED"].min_hz == 20.0
    assert px4["LOCAL_POSITION_NED"].request_hz == 50.0
    assert "ESTIMATOR_STATUS" in px4
    assert "EKF_STATUS_REPORT" not in px4
    assert "EKF_STATUS_REPORT" in ap
    assert "ESTIMATOR_STATUS" not in ap
    assert "ATTITUDE_TARGET" in ap
    assert "ATTITUDE_TARGET" not in px4
    assert px4["LOCAL_POSITION_NED"].msg_id == LOCAL_POSITION_NED_ID
    assert px4["HOME_POSITION"].msg_id == HOME_POSITION_ID


def test_interval_commands_carry_the_message_id_and_the_interval_in_microseconds() -> None:
    mon, _ = _monitor()
    cmds = dict(mon.interval_commands())
    assert len(cmds) == len(mon.streams)
    assert cmds["LOCAL_POSITION_NED"] == (float(LOCAL_POSITION_NED_ID), 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert cmds["ATTITUDE_QUATERNION"][:2] == (float(ATTITUDE_QUATERNION_ID), 20_000.0)
    assert cmds["SYS_STATUS"][:2] == (float(SYS_STATUS_ID), 500_000.0)  # 2 Hz
    assert cmds["HOME_POSITION"][:2] == (float(HOME_POSITION_ID), 2_000_000.0)  # 0.5 Hz
    assert cmds["ATTITUDE"][:2] == (30.0, 100_000.0)  # 10 Hz
    assert all(len(p) == 7 for p in cmds.values())
    assert mon.requests == len(mon.streams)
    mon.interval_commands([mon.streams[0]])
    assert mon.requests == len(mon.streams) + 1


def test_a_short_stream_is_asked_again_at_most_once_a_second() -> None:
    mon, clock = _monitor()
    assert st.REQUEST_AGAIN_S == 1.0
    clock.t = 5.0
    assert [s.name for s in mon.due_again()] == ["LOCAL_POSITION_NED"]  # never asked: due
    mon.interval_commands(mon.due_again())
    assert mon.due_again() == []
    clock.t = 5.999
    assert mon.due_again() == []
    clock.t = 6.0
    assert [s.name for s in mon.due_again()] == ["LOCAL_POSITION_NED"]
    mon.interval_commands()  # asking for everything counts too
    clock.t = 6.5
    assert mon.due_again() == []


def test_a_stream_at_its_rate_is_never_due_again() -> None:
    mon, clock = _monitor()
    _arrive(mon, clock, "LOCAL_POSITION_NED", 50.0, 100, 0.0)
    assert mon.due_again() == []


def test_data_stream_requests_only_for_refused_streams_with_a_group() -> None:
    mon, _ = _monitor()
    assert mon.data_stream_requests() == []  # nothing refused
    mon.refused["HOME_POSITION"] = 4  # no REQUEST_DATA_STREAM group carries it
    assert mon.data_stream_requests() == []
    mon.refused["SYS_STATUS"] = 3
    mon.refused["GLOBAL_POSITION_INT"] = -1  # unanswered counts as refused
    assert mon.data_stream_requests() == [(DS_EXTENDED_STATUS, 2), (DS_POSITION, 5)]
    mon.refused["LOCAL_POSITION_NED"] = 4  # the same group, faster: the group's rate is the fastest
    mon.refused["ATTITUDE"] = 4
    assert mon.data_stream_requests() == [(DS_EXTENDED_STATUS, 2), (DS_POSITION, 50), (DS_EXTRA1, 10)]


def test_a_slow_group_is_asked_for_at_least_one_hz() -> None:
    slow = (st.Stream("X", 1, 0.3, 0.0, DS_EXTRA1),)
    mon = StreamMonitor(slow, FakeClock())
    mon.refused["X"] = 4
    assert mon.data_stream_requests() == [(DS_EXTRA1, 1)]  # 0 Hz would stop the group


DS_EXTRA3 = 12  # MAV_DATA_STREAM_EXTRA3


def test_the_ekf_report_falls_back_to_the_group_ardupilot_sends_it_in() -> None:
    mon, _ = _monitor(ardupilot=True)
    mon.refused["EKF_STATUS_REPORT"] = 3
    assert mon.data_stream_requests() == [(DS_EXTRA3, 2)]
