"""gcs.link.lockstep.LockstepLink against a scripted vehicle (no sockets): grants, steps, the clock."""

from __future__ import annotations

from collections import deque
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link import MavlinkSession
from gcs.link.errors import LinkTimeout
from gcs.link.lockstep import RESEND_S, LockstepLink, system_time_ms

VEHICLE = ("127.0.0.1", 14580)
STRANGER = ("127.0.0.1", 9999)


class Spec:
    kind = "udpin"


class ScriptedVehicle:
    """Stands in for the UDP transport under the link: answers each grant with telemetry then SYSTEM_TIME
    (``answer=False``: never answers). ``wall`` is a fake wall clock each empty receive moves on."""

    def __init__(self, *, answer: bool = True, telemetry_per_step: int = 2) -> None:
        self.spec = Spec()
        self.peer: tuple[str, int] | None = None
        self.sender: tuple[str, int] | None = None
        self.answer = answer
        self.telemetry_per_step = telemetry_per_step
        self.codec = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.gcs_codec = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.inbox: deque[tuple[bytes, tuple[str, int]]] = deque()
        self.grants: list[int] = []
        self.sent: list[bytes] = []
        self.t_ms = 0
        self.wall_s = 0.0

    def frame(self, msg: Any) -> bytes:
        return bytes(msg.pack(self.codec))

    def say(self, msg: Any, sender: tuple[str, int] = VEHICLE) -> None:
        self.inbox.append((self.frame(msg), sender))

    def send(self, data: bytes) -> None:
        self.sent.append(data)
        grant = system_time_ms(data)
        if grant is None:
            return
        self.grants.append(grant)
        if not self.answer:
            return
        if grant > self.t_ms:
            for k in range(self.telemetry_per_step):
                ms = self.t_ms + (k + 1) * (grant - self.t_ms) // self.telemetry_per_step
                self.say(mavlink.MAVLink_attitude_message(ms, 0, 0, 0, 0, 0, 0))
            self.t_ms = grant
        self.say(mavlink.MAVLink_system_time_message(0, self.t_ms))

    def recv(self, timeout_s: float) -> bytes | None:
        if not self.inbox:
            self.wall_s += timeout_s
            return None
        data, self.sender = self.inbox.popleft()
        return data

    def confirm_peer(self) -> None:
        raise AssertionError("the link chooses the peer itself")

    def close(self) -> None:
        pass


def _link(v: ScriptedVehicle, **kw: Any) -> tuple[LockstepLink, MavlinkSession]:
    link = LockstepLink(v, wall=lambda: v.wall_s, sleep=lambda s: None, **kw)  # type: ignore[arg-type]
    session = MavlinkSession(link, clock=link, heartbeat_period_s=None)
    v.say(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))  # the vehicle speaks first, at t = 0
    session.wait_heartbeat(1.0)
    return link, session


def _names(msgs: list[Any]) -> list[str]:
    return [m.get_type() for m in msgs]


def test_nothing_is_granted_before_the_vehicle_speaks_and_its_sender_becomes_the_peer() -> None:
    v = ScriptedVehicle()
    link, _session = _link(v)
    assert v.grants == []
    assert v.peer == VEHICLE
    assert link.monotonic() == 0.0


def test_a_poll_without_a_timeout_never_moves_time() -> None:
    v = ScriptedVehicle()
    link, session = _link(v)
    for _ in range(5):
        assert session.poll(0.0) == []
    assert v.grants == []
    assert link.monotonic() == 0.0


def test_sleep_until_grants_that_time_once_and_keeps_the_step_for_the_session() -> None:
    v = ScriptedVehicle(telemetry_per_step=3)
    link, session = _link(v)
    link.sleep_until(0.1)
    assert v.grants == [100]
    assert link.monotonic() == pytest.approx(0.1)
    got: list[Any] = []
    while msgs := session.poll(0.0):
        got += msgs
    assert _names(got) == ["ATTITUDE"] * 3 + ["SYSTEM_TIME"]
    assert [m.time_boot_ms for m in got] == [33, 66, 100, 100]
    assert v.grants == [100]  # reading what was kept granted nothing more
    link.sleep_until(0.05)  # the past: nothing to do
    assert v.grants == [100]


def test_a_wait_grants_in_quanta_and_the_clock_moves_only_by_whole_steps() -> None:
    v = ScriptedVehicle(telemetry_per_step=0)  # only the answers: nothing for the session to stop at
    link, session = _link(v, quantum_ms=10)
    first = session.poll(0.035)
    assert _names(first) == ["SYSTEM_TIME"]  # the first step's answer, seen once that step is whole
    assert link.monotonic() == pytest.approx(0.010)
    deadline = 0.035
    while link.monotonic() < deadline:
        session.poll(deadline - link.monotonic())
    assert v.grants == [10, 20, 30, 35]
    assert link.monotonic() == pytest.approx(0.035)


def test_the_deadline_is_whole_milliseconds_rounded_up() -> None:
    v = ScriptedVehicle()
    link, _ = _link(v)
    link.sleep_until(0.1 + 0.2)  # 0.30000000000000004 is 300 ms, not 301
    link.sleep_until(0.3005)
    assert v.grants == [300, 301]


def test_a_stranger_cannot_move_the_clock_and_the_peer_is_the_sender_of_what_was_read() -> None:
    v = ScriptedVehicle(answer=False)
    link, _session = _link(v, stall_s=3 * RESEND_S)
    # a stranger's SYSTEM_TIME "answer" arrives, then the vehicle's real one
    v.say(mavlink.MAVLink_system_time_message(0, 500), STRANGER)
    v.say(mavlink.MAVLink_system_time_message(0, 20), VEHICLE)
    link.sleep_until(0.02)
    assert link.monotonic() == pytest.approx(0.02)
    assert v.peer == VEHICLE
    with pytest.raises(LinkTimeout):  # the stranger's 500 ms did not count
        link.sleep_until(0.1)


def test_a_silent_vehicle_is_asked_again_then_given_up() -> None:
    v = ScriptedVehicle(answer=False)
    link, _ = _link(v, stall_s=4 * RESEND_S)
    with pytest.raises(LinkTimeout, match="did not reach 20 ms"):
        link.sleep_until(0.02)
    assert v.grants == [20] * 4  # the grant and three resends, RESEND_S apart
    assert link.resends == 3
    wall = v.wall_s
    with pytest.raises(LinkTimeout, match="did not reach 20 ms"):
        link.sleep_until(0.03)  # given up once: the next wait fails at once, without another grant
    assert v.wall_s == wall
    assert v.grants == [20] * 4


def test_an_answer_repeated_for_a_repeated_grant_reaches_the_session_once() -> None:
    v = ScriptedVehicle(telemetry_per_step=1)
    link, session = _link(v)
    link.sleep_until(0.01)
    v.say(mavlink.MAVLink_system_time_message(0, 10))  # the same answer again
    link.sleep_until(0.02)
    got: list[Any] = []
    while msgs := session.poll(0.0):
        got += msgs
    assert [(m.get_type(), m.time_boot_ms) for m in got] == [
        ("ATTITUDE", 10), ("SYSTEM_TIME", 10), ("ATTITUDE", 20), ("SYSTEM_TIME", 20)
    ]  # fmt: skip


def test_grants_go_out_as_the_sessions_own_messages() -> None:
    v = ScriptedVehicle()
    out: list[Any] = []
    link = LockstepLink(v, wall=lambda: v.wall_s, sleep=lambda s: None)  # type: ignore[arg-type]
    session = MavlinkSession(link, clock=link, heartbeat_period_s=None, tap=lambda d, m: out.append((d, m)))
    v.say(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
    session.wait_heartbeat(1.0)
    link.sleep_until(0.004)
    sent = [m for d, m in out if d == "out"]
    assert [(m.get_type(), m.time_boot_ms) for m in sent] == [("SYSTEM_TIME", 4)]
    assert sent[0].get_srcSystem() == 255


def test_a_finite_speed_paces_grants_by_the_wall_clock() -> None:
    v = ScriptedVehicle()
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        v.wall_s += s

    link = LockstepLink(v, speed=2.0, wall=lambda: v.wall_s, sleep=sleep)  # type: ignore[arg-type]
    session = MavlinkSession(link, clock=link, heartbeat_period_s=None)
    v.say(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
    session.wait_heartbeat(1.0)
    for k in range(1, 6):
        link.sleep_until(0.1 * k)
    assert v.wall_s == pytest.approx(0.25)  # 0.5 s of vehicle time at 2x
    assert sum(slept) == pytest.approx(0.25)
