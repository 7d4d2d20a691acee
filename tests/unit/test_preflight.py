"""The preflight steps (gcs.offboard.preflight) against a scripted vehicle: no sockets, a ManualClock.

The scripted session delivers the vehicle's messages the way MavlinkSession.poll does: one decoded message
per call (packed by a codec with the vehicle's system id and parsed back, so the source system, float32
fields and STATUSTEXT strings are what the wire gives), ``latest`` and ``statustext`` kept as the real
session keeps them, and the vehicle's HEARTBEAT updating ``session.vehicle``. ``poll(timeout)`` is a blocking
read: the clock moves to the next arrival if it comes within ``timeout``, else by the whole ``timeout``. The
vehicle's messages are periodic feeds scheduled on that clock. Expected values (intervals, modes, stream
groups, the ground height, the hover median) are written out or computed here, not taken from the code.
"""

from __future__ import annotations

import itertools
import math
import re
import statistics
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm

from gcs.clock import ManualClock
from gcs.exitcode import ExitCode
from gcs.link import px4
from gcs.link.errors import CommandRejected, LinkTimeout
from gcs.link.session import MavlinkSession, VehicleInfo
from gcs.link.streams import StreamMonitor, flight_streams
from gcs.offboard import preflight
from gcs.offboard.flight import Flight, FlightAborted, FlightOptions
from gcs.offboard.thrust import ThrustModel
from gcs.planning import Waypoints, plan_waypoints
from gcs.recorder.messages import LOG_LEVELS
from gcs.vehicle import default_vehicle

VEHICLE = default_vehicle()
PX4 = apm.MAV_AUTOPILOT_PX4
ARDUPILOT = apm.MAV_AUTOPILOT_ARDUPILOTMEGA
ARMED = 128  # MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM_MODE_ENABLED = 1  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
PX4_OFFBOARD = 6 << 16
PX4_HOLD = (4 << 16) | (3 << 24)  # AUTO.LOITER: main 4, sub 3
AP_GUIDED = 4
CMD_SET_MESSAGE_INTERVAL = 511
CMD_DO_SET_MODE = 176
PREARM = 1 << 28  # MAV_SYS_STATUS_PREARM_CHECK
SEV_CRITICAL, SEV_INFO = 2, 6
MSG_ID = {"LOCAL_POSITION_NED": 32, "ATTITUDE_QUATERNION": 31, "ATTITUDE": 30, "GLOBAL_POSITION_INT": 33,
          "SYS_STATUS": 1, "GPS_RAW_INT": 24, "EXTENDED_SYS_STATE": 245, "HOME_POSITION": 242,
          "ESTIMATOR_STATUS": 230, "EKF_STATUS_REPORT": 193, "ATTITUDE_TARGET": 83}  # fmt: skip
BOOT_S = 40.0  # the vehicle booted this long before the test's clock starts


# -- the scripted vehicle and session ------------------------------------------------------------------
@dataclass
class Feed:
    """A message the vehicle sends every ``period_s`` from ``start_s`` (``count`` of them, or forever);
    ``make(t)`` builds it, or returns None when the vehicle does not send it then."""

    period_s: float
    make: Callable[[float], Any]
    start_s: float = 0.0
    count: int | None = None
    k: int = 0

    @property
    def next_s(self) -> float:
        if self.count is not None and self.k >= self.count:
            return math.inf
        return self.start_s + self.k * self.period_s


@dataclass
class ScriptedSession:
    """What the preflight steps need of a MavlinkSession; the vehicle is the ``feeds`` plus the hooks."""

    clock: ManualClock
    autopilot: int
    mode: int = 0  # the vehicle's own custom_mode, reported by its heartbeats
    base_mode: int = CUSTOM_MODE_ENABLED
    feeds: list[Feed] = field(default_factory=list)
    refuse: dict[int, int | None] = field(default_factory=dict)  # msg id → MAV_RESULT, None: no answer
    on_command: Callable[[int, tuple[float, ...]], None] | None = None  # the vehicle reacting
    on_send: Callable[[Any], None] | None = None

    recent_statustext = MavlinkSession.recent_statustext  # the session's own filter, over ``statustext``

    def __post_init__(self) -> None:
        self.vehicle = VehicleInfo(sysid=1, compid=1, autopilot=self.autopilot, vehicle_type=2)
        self.vehicle.base_mode, self.vehicle.custom_mode = self.base_mode, self.mode
        self.latest: dict[str, Any] = {}
        self.statustext: deque[tuple[float, int, str]] = deque(maxlen=200)
        self.commands: list[tuple[float, int, tuple[float, ...]]] = []  # command(): waits for the ACK
        self.sent_commands: list[tuple[float, int, tuple[float, ...]]] = []  # send_command(): does not
        self.sent: list[tuple[float, Any]] = []
        self.delivered: list[Any] = []
        self._out = apm.MAVLink(None, srcSystem=1, srcComponent=1)
        self._in = apm.MAVLink(None)

    def every(self, hz: float, make: Callable[[float], Any], start_s: float = 0.0, count: int | None = None):
        self.feeds.append(Feed(1.0 / hz, make, start_s, count))

    # -- link --------------------------------------------------------------------------------------
    def poll(self, timeout_s: float = 0.0) -> list[Any]:
        now = self.clock.monotonic()
        while True:
            feed = min(self.feeds, key=lambda f: f.next_s, default=None)
            if feed is None or feed.next_s > now + timeout_s:
                self.clock.advance(timeout_s - (self.clock.monotonic() - now))  # a quiet socket: all of it
                return []
            t = feed.next_s
            feed.k += 1
            msg = feed.make(t)
            if msg is None:
                continue
            if t > self.clock.monotonic():
                self.clock.advance(t - self.clock.monotonic())
            return [self._arrive(msg)]

    def _arrive(self, msg: Any) -> Any:
        (msg,) = self._in.parse_buffer(bytes(msg.pack(self._out)))
        now = self.clock.monotonic()
        kind = msg.get_type()
        if kind == "HEARTBEAT":  # as MavlinkSession._handle
            v = self.vehicle
            v.base_mode, v.custom_mode, v.system_status = msg.base_mode, msg.custom_mode, msg.system_status
            v.last_heartbeat_s = now
        elif kind == "STATUSTEXT":
            self.statustext.append((now, int(msg.severity), str(msg.text)))
        self.latest[kind] = msg
        self.delivered.append(msg)
        return msg

    def send(self, msg: Any) -> None:
        self.sent.append((self.clock.monotonic(), msg))
        if self.on_send is not None:
            self.on_send(msg)

    def command(self, command: int, *params: float, retries: int = 3, timeout_s: float = 1.0,
                name: str | None = None) -> int:  # fmt: skip
        self.commands.append((self.clock.monotonic(), command, params))
        if command == CMD_SET_MESSAGE_INTERVAL and int(params[0]) in self.refuse:
            result = self.refuse[int(params[0])]
            if result is None:
                raise LinkTimeout(f"{name}: no COMMAND_ACK")
            raise CommandRejected(name or str(command), result, "MAV_RESULT_UNSUPPORTED")
        if self.on_command is not None:
            self.on_command(command, params)
        return apm.MAV_RESULT_ACCEPTED

    def send_command(self, command: int, *params: float, confirmation: int = 0) -> None:
        self.sent_commands.append((self.clock.monotonic(), command, params))
        if self.on_command is not None and not (
            command == CMD_SET_MESSAGE_INTERVAL and int(params[0]) in self.refuse
        ):
            self.on_command(command, params)

    # -- what the vehicle says ---------------------------------------------------------------------
    def heartbeat(self, t: float) -> Any:
        return apm.MAVLink_heartbeat_message(2, self.autopilot, self.base_mode, self.mode, 3, 3)

    def interval_commands_for(self, msg_id: int) -> list[tuple[float, tuple[float, ...]]]:
        return [(t, p) for t, c, p in self.sent_commands if c == CMD_SET_MESSAGE_INTERVAL and p[0] == msg_id]


def position(
    pos: Callable[[float], tuple[float, float, float]], vel=(0.0, 0.0, 0.0)
) -> Callable[[float], Any]:
    def make(t: float) -> Any:
        return apm.MAVLink_local_position_ned_message(round((t + BOOT_S) * 1000), *pos(t), *vel)

    return make


def at_rest(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Callable[[float], Any]:
    return position(lambda t: (x, y, z))


def sys_status(present: int, enabled: int, health: Callable[[], int] | int) -> Callable[[float], Any]:
    def make(t: float) -> Any:
        h = health() if callable(health) else health
        return apm.MAVLink_sys_status_message(present, enabled, h, 0, 12000, 100, 90, 0, 0, 0, 0, 0, 0)

    return make


def statustext(severity: int, text: str) -> Callable[[float], Any]:
    return lambda t: apm.MAVLink_statustext_message(severity, text.encode())


def attitude_target(thrust: Callable[[int], float]) -> Callable[[float], Any]:
    n = [0]

    def make(t: float) -> Any:
        n[0] += 1
        return apm.MAVLink_attitude_target_message(round((t + BOOT_S) * 1000), 7, [1.0, 0.0, 0.0, 0.0],
                                                   0.0, 0.0, 0.0, thrust(n[0] - 1))  # fmt: skip

    return make


class Harness:
    """A Flight on a ScriptedSession, its streams as Flight._run makes them; events and status lines kept."""

    def __init__(self, session: ScriptedSession, **options: Any) -> None:
        self.clock = session.clock
        self.session = session
        self.events: list[tuple[int, str]] = []
        self.status: list[str] = []
        wp = Waypoints(times=np.array([0.0, 2.0]), pos=np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]),
                       yaw=np.zeros(2), stops=np.zeros(2, dtype=bool))  # fmt: skip
        traj = plan_waypoints(wp, method="min_snap", yaw_method="min_jerk", frame="enu")
        self.options = FlightOptions(**options)
        self.flight = Flight(session, traj, VEHICLE, self.options, self.clock,  # type: ignore[arg-type]
                             record=self._record, status=self.status.append)  # fmt: skip
        self.flight.streams = StreamMonitor(
            flight_streams(attitude_target=self.options.mode == "attitude",
                           ardupilot=session.autopilot == ARDUPILOT), self.clock.monotonic)  # fmt: skip

    def _record(self, topic: str, schema: str, msg: dict[str, Any]) -> None:
        if topic == "/events":
            self.events.append((msg["level"], msg["message"]))

    def said(self, level: str) -> list[str]:
        return [text for lvl, text in self.events if lvl == LOG_LEVELS[level]]


def session(autopilot: int, mode: int = 0, **kw: Any) -> ScriptedSession:
    s = ScriptedSession(ManualClock(), autopilot, mode=mode, **kw)
    s.every(1.0, s.heartbeat)
    return s


AP_PREARM_OK = sys_status(PREARM, PREARM, PREARM)  # present, enabled, healthy
AP_PREARM_FAILING = sys_status(PREARM, PREARM, 0)  # present, enabled, not healthy


# -- 1. a needed stream that stays short ---------------------------------------------------------------
def test_wait_ready_refuses_a_position_stream_stuck_at_4_hz_after_asking_again() -> None:
    # A MAVProxy in between with its default streams: the ACK comes, the rate stays 4 Hz.
    s = session(ARDUPILOT, AP_GUIDED)
    s.every(4.0, at_rest())
    s.every(2.0, AP_PREARM_OK)
    h = Harness(s)
    preflight.request_streams(h.flight)
    with pytest.raises(FlightAborted) as err:
        preflight.wait_ready(h.flight)
    assert err.value.exit_code == ExitCode.PREFLIGHT == 13
    text = str(err.value)
    m = re.search(r"LOCAL_POSITION_NED arrives at ([0-9.]+) Hz", text)
    assert m is not None, text
    assert float(m.group(1)) == pytest.approx(4.0, abs=0.5)
    assert "needs 20 Hz" in text
    assert "50 Hz" in text  # what was asked for
    # asked 4 times in all: once by request_streams (a command waiting for its ACK), then 3 times again
    first = [p for _, c, p in s.commands if c == CMD_SET_MESSAGE_INTERVAL and p[0] == 32]
    assert [p[1] for p in first] == [20000.0]
    again = s.interval_commands_for(32)
    assert len(again) == 3
    assert all(p[1] == 20000.0 for _, p in again)
    times = [t for t, _ in again]
    assert all(b - a >= 1.0 for a, b in itertools.pairwise(times))  # at most once a second
    assert 3.0 <= s.clock.monotonic() < 6.0  # given up after the asks, long before ready_timeout_s
    assert sum("LOCAL_POSITION_NED at" in w and "asked again" in w for w in h.said("warning")) == 3
    assert h.said("error") == [text]
    # nothing else was short: only the needed stream is asked for again
    assert {int(p[0]) for _, _, p in s.sent_commands} == {32}


# -- 2. a ready vehicle --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("autopilot", "mode", "status"),
    [
        (ARDUPILOT, AP_GUIDED, AP_PREARM_OK),
        (PX4, PX4_HOLD, sys_status(0, 0, PREARM)),  # PX4 v1.15: only the health bit
    ],
    ids=["ardupilot", "px4"],
)
def test_wait_ready_returns_once_the_vehicle_is_ready(autopilot: int, mode: int, status: Any) -> None:
    s = session(autopilot, mode)
    s.every(50.0, at_rest(0.1, 0.2, -0.05))
    s.every(2.0, status)
    h = Harness(s)
    preflight.request_streams(h.flight)
    preflight.wait_ready(h.flight)
    assert 1.0 <= s.clock.monotonic() < 1.5  # a rate needs a second of arrivals; then at once
    rates = h.flight.summary.streams_hz
    assert rates["LOCAL_POSITION_NED"] == pytest.approx(50.0, abs=1.0)
    assert rates["SYS_STATUS"] == pytest.approx(2.0, abs=0.5)
    assert rates["ATTITUDE"] == 0.0  # not sent: informative only, and not waited for
    assert s.sent_commands == []  # nothing asked again, no mode change
    assert any(e.startswith("vehicle ready after") for e in h.said("info"))


# -- 3. not ready: what is missing -------------------------------------------------------------------
def test_wait_ready_times_out_naming_the_failing_pre_arm_check_and_the_vehicles_reason() -> None:
    s = session(ARDUPILOT, AP_GUIDED)
    s.every(50.0, at_rest())
    s.every(2.0, AP_PREARM_FAILING)
    s.every(1 / 30, statustext(SEV_CRITICAL, "PreArm: Need Position Estimate"), start_s=0.5)  # every 30 s
    s.every(1.0, statustext(SEV_INFO, "EKF3 IMU0 is using GPS"), start_s=1.2, count=1)  # chatter, later
    h = Harness(s, ready_timeout_s=3.0)
    preflight.request_streams(h.flight)
    with pytest.raises(FlightAborted) as err:
        preflight.wait_ready(h.flight)
    assert err.value.exit_code == ExitCode.PREFLIGHT
    text = str(err.value)
    assert "within 3 s" in text
    assert "pre-arm" in text
    assert "PreArm: Need Position Estimate" in text
    assert "EKF3" not in text
    assert "LOCAL_POSITION_NED" not in text  # the position stream is fine: not blamed
    assert 3.0 < s.clock.monotonic() < 3.2
    assert any("pre-arm" in line and "Need Position Estimate" in line for line in h.status)


# -- 4. PX4 left in OFFBOARD ----------------------------------------------------------------------
def _px4_left_in_offboard(accepts_hold: bool) -> tuple[ScriptedSession, Harness]:
    s = session(PX4, PX4_OFFBOARD)
    s.every(50.0, at_rest())
    s.every(2.0, sys_status(0, 0, lambda: PREARM if s.mode == PX4_HOLD else 0))  # "can arm in this mode"

    def on_command(command: int, params: tuple[float, ...]) -> None:
        if accepts_hold and command == CMD_DO_SET_MODE and params[0] == CUSTOM_MODE_ENABLED:
            s.mode = px4.custom_mode(int(params[1]), int(params[2]))  # seen at the next heartbeat

    s.on_command = on_command
    return s, Harness(s, ready_timeout_s=7.0)


def test_px4_in_offboard_is_asked_for_hold_every_2_s_while_waiting() -> None:
    s, h = _px4_left_in_offboard(accepts_hold=False)
    with pytest.raises(FlightAborted, match="pre-arm"):
        preflight.wait_ready(h.flight)
    holds = [(t, p) for t, c, p in s.sent_commands if c == CMD_DO_SET_MODE]
    assert len(holds) == 4  # at 0, 2, 4, 6 s of a 7 s wait
    for _, p in holds:
        assert tuple(p[:3]) == (CUSTOM_MODE_ENABLED, 4, 3)
        assert tuple(p[1:3]) == px4.HOLD
    times = [t for t, _ in holds]
    assert times[0] < 0.1
    gaps = np.diff(times)
    assert np.all(gaps >= 2.0)
    assert np.all(gaps < 2.1)
    assert s.vehicle.mode == "OFFBOARD"


def test_px4_in_offboard_that_accepts_hold_is_ready_after_one_request() -> None:
    s, h = _px4_left_in_offboard(accepts_hold=True)
    preflight.wait_ready(h.flight)
    holds = [p for _, c, p in s.sent_commands if c == CMD_DO_SET_MODE]
    assert len(holds) == 1
    assert s.vehicle.custom_mode == PX4_HOLD
    assert s.clock.monotonic() < 2.0  # HOLD shown by the 1 s heartbeat, the pre-arm bit by SYS_STATUS


# -- 5. request_streams ----------------------------------------------------------------------------
PX4_INTERVALS_US = {32: 20000.0, 31: 20000.0, 30: 100000.0, 33: 200000.0, 1: 500000.0, 24: 500000.0,
                    245: 500000.0, 242: 2e6, 230: 500000.0, 83: 50000.0}  # fmt: skip


def test_request_streams_asks_every_flight_stream_at_its_interval() -> None:
    s = session(PX4, PX4_HOLD)
    h = Harness(s, mode="attitude")
    preflight.request_streams(h.flight)
    asked = {int(p[0]): p for _, c, p in s.commands if c == CMD_SET_MESSAGE_INTERVAL}
    assert len(s.commands) == len(asked) == len(PX4_INTERVALS_US)  # each once
    assert {k: p[1] for k, p in asked.items()} == PX4_INTERVALS_US
    for st in h.flight.streams.streams:  # and the rule itself: µs = 1e6 / Hz
        assert asked[st.msg_id][1] == pytest.approx(1e6 / st.request_hz, rel=1e-12)
        assert asked[st.msg_id][2:] == (0.0,) * 5
    assert s.sent == []  # PX4: no REQUEST_DATA_STREAM
    assert h.flight.streams.refused == {}


def test_request_streams_falls_back_to_data_streams_for_what_ardupilot_refuses() -> None:
    refused = {"LOCAL_POSITION_NED": 3, "SYS_STATUS": 3, "HOME_POSITION": 3, "EKF_STATUS_REPORT": None}
    s = session(ARDUPILOT, AP_GUIDED, refuse={MSG_ID[k]: v for k, v in refused.items()})
    h = Harness(s, mode="position")
    preflight.request_streams(h.flight)
    mon = h.flight.streams
    assert mon.refused == {
        "LOCAL_POSITION_NED": 3,
        "SYS_STATUS": 3,
        "HOME_POSITION": 3,
        "EKF_STATUS_REPORT": -1,
    }
    assert len(s.commands) == 9  # the 8 common streams and EKF_STATUS_REPORT, each asked
    msgs = [m for _, m in s.sent]
    assert all(m.get_type() == "REQUEST_DATA_STREAM" for m in msgs)
    got = sorted((m.req_stream_id, m.req_message_rate, m.start_stop, m.target_system, m.target_component)
                 for m in msgs)  # fmt: skip
    # EXTENDED_STATUS (2) at SYS_STATUS's 2 Hz, POSITION (6) at LOCAL_POSITION_NED's 50 Hz, EXTRA3 (12) at
    # EKF_STATUS_REPORT's 2 Hz; HOME_POSITION is in no group; EXTRA1 (10): nothing in it refused
    assert got == [(2, 2, 1, 1, 1), (6, 50, 1, 1, 1), (12, 2, 1, 1, 1)]
    assert any("refused or unanswered" in e and "HOME_POSITION" in e for e in h.said("info"))
    for m in msgs:
        m.pack(apm.MAVLink(None))  # valid on the wire


# -- 6. set_origin ---------------------------------------------------------------------------------
def test_set_origin_is_the_mean_ground_height_and_restarts_the_filter() -> None:
    rng = np.random.default_rng(3)
    zs = [1.22] * 5 + list(1.3 + 0.01 * rng.standard_normal(25))  # settling, then PX4's z on the ground
    x0, y0 = 0.42, -0.17
    n = [0]

    def z_of(t: float) -> tuple[float, float, float]:
        z = zs[n[0]] if n[0] < len(zs) else 1.3
        n[0] += 1
        return x0, y0, z

    s = session(PX4, PX4_HOLD)
    s.every(50.0, position(z_of))
    h = Harness(s)
    f = h.flight
    while len(f.raw_positions) < 30:
        f._drain(0.05)
    assert len(f.raw_positions) == 30
    reported_z = [float(m.z) for m in s.delivered if m.get_type() == "LOCAL_POSITION_NED"]
    assert len(reported_z) == 30
    ground = statistics.fmean(reported_z[-25:])  # the last half second at 50 Hz
    assert abs(ground - statistics.fmean(reported_z)) > 1e-3  # (the window matters to this check)
    old = f.filter
    preflight.set_origin(f)
    np.testing.assert_allclose(f.origin_ned, [0.0, 0.0, ground], rtol=0, atol=1e-12)
    assert f.summary.origin_ned_m == pytest.approx([0.0, 0.0, ground], abs=1e-12)
    assert f.filter is not old
    assert 4 <= f.filter.updates <= 5  # started again: only what came after the origin was set
    est, _ = f.estimate_now()
    assert est[2] == pytest.approx(1.3 - ground, abs=0.02)  # the filter is in the new frame
    assert est[0] == pytest.approx(x0, abs=0.02)
    f._drain(0.05)
    last = s.latest["LOCAL_POSITION_NED"]
    np.testing.assert_allclose(f.last_pos_ned, [last.x, last.y, last.z - ground], rtol=0, atol=1e-12)
    assert abs(f.last_pos_ned[2]) < 0.05
    assert any("+1.30 m" in e for e in h.said("info"))


def test_set_origin_without_any_position_aborts() -> None:
    h = Harness(session(PX4, PX4_HOLD))
    with pytest.raises(FlightAborted, match="no position reported") as err:
        preflight.set_origin(h.flight)
    assert err.value.exit_code == ExitCode.PREFLIGHT


# -- 7. calibrate_hover ----------------------------------------------------------------------------
def _hovering(vel_n_mps: float) -> tuple[ScriptedSession, Harness]:
    s = session(PX4, PX4_HOLD, base_mode=CUSTOM_MODE_ENABLED | ARMED)
    s.every(50.0, position(lambda t: (vel_n_mps * t, 0.0, -2.0), vel=(vel_n_mps, 0.0, 0.0)))
    h = Harness(s, mode="attitude", calibrate_hover_s=1.0)
    while s.clock.monotonic() < 1.0:  # a second of telemetry: the filter and the vehicle clock are up
        h.flight._drain(0.05)
    return s, h


def test_calibrate_hover_is_the_median_thrust_while_still() -> None:
    s, h = _hovering(0.0)
    rng = np.random.default_rng(11)
    thrusts = list(0.49 + 0.003 * rng.standard_normal(20))
    thrusts[7] = 0.62  # one gust: the median ignores it, a mean would not
    t0 = s.clock.monotonic()
    s.every(20.0, attitude_target(lambda i: thrusts[i]), start_s=t0 + 0.011, count=20)  # 20 Hz, as asked
    before = h.flight.thrust_model
    preflight.calibrate_hover(h.flight)
    sent = [float(m.thrust) for m in s.delivered if m.get_type() == "ATTITUDE_TARGET"]
    assert len(sent) == 20
    hover = statistics.median(sent)
    assert abs(hover - statistics.fmean(sent)) > 1e-3
    assert h.flight.thrust_model.hover_norm == pytest.approx(hover, abs=1e-12)
    assert h.flight.thrust_model.max_thrust_n == pytest.approx(VEHICLE.weight_n / hover, rel=1e-12)
    assert h.flight.thrust_model != before
    assert h.flight.summary.hover_thrust == pytest.approx(hover, abs=1e-12)
    assert "measured in the hover" in h.flight.thrust_model.source
    assert s.clock.monotonic() - t0 < 1.2  # done once 20 samples came, not at the 4 s bound


def test_calibrate_hover_counts_nothing_while_the_vehicle_moves() -> None:
    s, h = _hovering(1.0)
    t0 = s.clock.monotonic()
    s.every(20.0, attitude_target(lambda i: 0.49), start_s=t0 + 0.011)
    before = h.flight.thrust_model
    assert before == ThrustModel.from_vehicle(VEHICLE)
    preflight.calibrate_hover(h.flight)
    assert sum(m.get_type() == "ATTITUDE_TARGET" for m in s.delivered) >= 70  # they came all along
    assert h.flight.thrust_model == before
    assert h.flight.summary.hover_thrust is None
    assert any("hover thrust not measured" in w for w in h.said("warning"))
    assert 4.0 <= s.clock.monotonic() - t0 < 4.2  # bounded: 4 × calibrate_hover_s


def test_calibrate_hover_off_measures_nothing() -> None:
    s, h = _hovering(0.0)
    h = Harness(s, mode="attitude", calibrate_hover_s=0.0)
    t0 = s.clock.monotonic()
    preflight.calibrate_hover(h.flight)
    assert s.clock.monotonic() == t0
    assert h.flight.summary.hover_thrust is None


# -- a bug: a refused interval request is asked for again with the same refused command -------------
def test_wait_ready_asks_again_with_the_data_stream_fallback_when_the_interval_was_refused() -> None:
    # An ArduPilot that answers SET_MESSAGE_INTERVAL with UNSUPPORTED and streams its POSITION group once
    # REQUEST_DATA_STREAM asks for it; the first such request is lost on the link.
    everything = {mid: 3 for mid in MSG_ID.values()}
    s = session(ARDUPILOT, AP_GUIDED, refuse=everything)
    streaming = [False]
    lost = [0]

    def on_send(msg: Any) -> None:
        if msg.get_type() == "REQUEST_DATA_STREAM" and msg.req_stream_id == apm.MAV_DATA_STREAM_POSITION:
            if lost[0] == 0:
                lost[0] += 1  # lost
            else:
                streaming[0] = msg.start_stop == 1

    s.on_send = on_send
    rest = at_rest()
    s.every(50.0, lambda t: rest(t) if streaming[0] else None)
    s.every(2.0, AP_PREARM_OK)
    h = Harness(s, mode="position", ready_timeout_s=20.0)
    preflight.request_streams(h.flight)
    assert h.flight.streams.refused["LOCAL_POSITION_NED"] == 3
    assert lost[0] == 1
    assert not streaming[0]
    preflight.wait_ready(h.flight)  # today: FlightAborted after 3 more refused SET_MESSAGE_INTERVALs
    assert streaming[0]


def test_a_position_that_has_not_come_yet_is_waited_for_not_refused() -> None:
    # ArduPilot sends no LOCAL_POSITION_NED before its EKF has an origin, whatever is asked: for the first
    # 10 s after boot nothing comes; that is the vehicle not ready, not a stream too slow.
    s = session(ARDUPILOT, AP_GUIDED)
    s.every(50.0, at_rest(), start_s=10.0)
    s.every(2.0, AP_PREARM_OK)
    h = Harness(s)
    preflight.request_streams(h.flight)
    preflight.wait_ready(h.flight)
    assert s.clock.monotonic() >= 10.0
    assert h.flight.summary.streams_hz["LOCAL_POSITION_NED"] == pytest.approx(50.0, abs=3.0)
    assert len(s.interval_commands_for(32)) >= 8  # still asked for, once a second, while it did not come
