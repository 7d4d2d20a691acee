"""The flight executor's preflight and streaming rules, against a vehicle scripted behind a real session
(gcs.link.loopback.MockTransport; no sockets, a ManualClock)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs.clock import ManualClock
from gcs.exitcode import ExitCode
from gcs.link import MavlinkSession
from gcs.link.errors import LinkTimeout
from gcs.link.loopback import MockTransport
from gcs.link.session import decode_param
from gcs.mission.model import Fence
from gcs.offboard.flight import Flight, FlightAborted, FlightOptions
from gcs.offboard.setpoints import SetpointGenerator
from gcs.planning import Waypoints, plan_waypoints
from gcs.vehicle import default_vehicle
from tests.mission_peer import MissionPeer

VEHICLE = default_vehicle()


class ScriptedPx4:
    """A vehicle in a few lines behind a real ``MavlinkSession`` (gcs.link.loopback.MockTransport): it keeps
    parameters (``read_only`` ones refuse new values; missing ones are never answered), answers commands
    with ``ack`` (None: silence), and records what gcs sends; each message costs ``send_cost_s`` of the
    flight's clock. Its one heartbeat says PX4; a test makes it ArduPilot by changing the session's
    ``vehicle`` (what that heartbeat would have set), and parameters then travel as ArduPilot's do."""

    def __init__(self, clock: ManualClock, params: dict[str, float], *, send_cost_s: float = 0.0) -> None:
        self.clock = clock
        self.params = params
        self.send_cost_s = send_cost_s
        self.sent: list[tuple[float, Any]] = []  # (time, setpoint or command) of all but TIMESYNC
        self.commands: list[tuple[int, tuple[float, ...]]] = []
        self.ack: int | None = None
        self.read_only: set[str] = set()
        self.param_sets: list[tuple[str, float]] = []
        self.lists = MissionPeer()  # its mission protocol (tests/mission_peer.py)
        self.origin = mavlink.MAVLink_gps_global_origin_message(473977420, 85455940, 488000)
        self.transport = MockTransport(self, clock=clock)
        self.transport.push(mavlink.MAVLink_heartbeat_message(2, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3, 3))
        self.session = MavlinkSession(self.transport, clock=clock, heartbeat_period_s=None)
        self.session.wait_heartbeat(1.0)

    @property
    def vehicle(self) -> Any:
        return self.session.vehicle

    def _value(self, name: str) -> Any:
        """PARAM_VALUE of a parameter as a float (what both autopilots' sessions read back as is)."""
        kind, count = mavlink.MAV_PARAM_TYPE_REAL32, len(self.params)
        return mavlink.MAVLink_param_value_message(name.encode(), self.params[name], kind, count, 0)

    def __call__(self, msg: Any) -> list[Any]:
        kind = msg.get_type()
        if kind == "TIMESYNC":
            return []
        self.sent.append((self.clock.monotonic(), msg))
        self.clock.advance(self.send_cost_s)
        if kind.startswith("MISSION"):
            return self.lists(msg)
        if kind == "COMMAND_LONG":
            self.commands.append((msg.command, (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                                msg.param6, msg.param7)))  # fmt: skip
            if msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE and msg.param1 == 49:
                return [mavlink.MAVLink_command_ack_message(msg.command, 0), self.origin]
            return [] if self.ack is None else [mavlink.MAVLink_command_ack_message(msg.command, self.ack)]
        if kind == "PARAM_REQUEST_READ" and msg.param_id in self.params:
            return [self._value(msg.param_id)]
        if kind == "PARAM_SET" and msg.param_id in self.params:
            bytewise = not self.session.vehicle.is_ardupilot  # type: ignore[union-attr]
            value = decode_param(msg.param_value, msg.param_type, bytewise=bytewise)
            if msg.param_id not in self.read_only:
                self.params[msg.param_id] = float(np.float32(value))
                self.param_sets.append((msg.param_id, self.params[msg.param_id]))
            return [self._value(msg.param_id)]
        return []


def _flight(
    params: dict[str, float], rate_hz: float = 100.0, send_cost_s: float = 0.0, fence: Fence | None = None
) -> tuple[Flight, ScriptedPx4, list[dict[str, Any]]]:
    wp = Waypoints(times=np.array([0.0, 2.0]), pos=np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 2.0]]),
                   yaw=np.zeros(2), stops=np.zeros(2, dtype=bool))  # fmt: skip
    traj = plan_waypoints(wp, method="min_snap", yaw_method="min_jerk", frame="enu")
    clock = ManualClock()
    px4 = ScriptedPx4(clock, params, send_cost_s=send_cost_s)
    events: list[dict[str, Any]] = []

    def record(topic: str, schema: str, msg: dict[str, Any]) -> None:
        if topic == "/events":
            events.append(msg)

    options = FlightOptions(rate_hz=rate_hz, vehicle_fence=fence)
    flight = Flight(px4.session, traj, VEHICLE, options, clock, record=record)
    flight.vclock.observe(0.0, 0.0)
    flight.filter.update(0.0, np.array([0.0, -0.0, -2.0]), np.zeros(3))  # one position estimate, NED
    return flight, px4, events


def test_a_period_too_long_for_the_offboard_loss_timeout_is_refused() -> None:
    flight, _, _ = _flight({"COM_OF_LOSS_T": 0.02, "MPC_THR_HOVER": 0.5}, rate_hz=100.0)
    with pytest.raises(FlightAborted, match="COM_OF_LOSS_T") as err:
        flight._read_params()
    assert err.value.exit_code == ExitCode.PREFLIGHT


def test_the_thrust_model_comes_from_the_hover_thrust_parameter() -> None:
    flight, _, _ = _flight({"COM_OF_LOSS_T": 1.0, "MPC_THR_HOVER": 0.6})
    flight._read_params()
    assert flight.thrust_model.max_thrust_n == pytest.approx(VEHICLE.weight_n / 0.6, rel=1e-7)
    hover = float(np.float32(0.6))  # PARAM_VALUE carries a float32
    assert flight.summary.params == {"COM_OF_LOSS_T": 1.0, "MPC_THR_HOVER": hover}
    # and it reaches the setpoints: hovering at the start commands 0.6 (the trajectory starts at rest)
    sp = flight._generator(flight.traj).setpoint(0.0)
    assert sp.thrust_norm == pytest.approx(hover, rel=1e-9)


def test_missing_parameters_fall_back_with_warnings() -> None:
    flight, _, events = _flight({})
    flight._read_params()
    assert flight.thrust_model.source == "vehicle file"
    texts = [e["message"] for e in events]
    assert any("COM_OF_LOSS_T not readable" in t for t in texts)
    assert any("MPC_THR_HOVER not readable" in t for t in texts)


def test_offboard_refused_by_the_vehicle_aborts_the_preflight() -> None:
    flight, session, _ = _flight({})
    session.ack = mavlink.MAV_RESULT_DENIED
    gen = SetpointGenerator(flight.traj, VEHICLE)
    with pytest.raises(FlightAborted, match="OFFBOARD refused") as err:
        flight._switch_to_offboard(gen)
    assert err.value.exit_code == ExitCode.PREFLIGHT
    assert session.commands[0][1][1:3] == (6, 0)  # PX4 main mode 6, OFFBOARD
    assert session.sent, "setpoints kept streaming while the mode change was asked"


def test_a_late_loop_skips_missed_slots_instead_of_bursting() -> None:
    # Each send costs 2.5 periods: the loop must send at most one setpoint per tick it actually gets.
    rate = 100.0
    flight, session, _ = _flight({}, rate_hz=rate, send_cost_s=2.5 / rate)
    gen = SetpointGenerator(flight.traj, VEHICLE)
    flight._stream(gen, 1.0, require_offboard=False, track=False)
    times = np.array([t for t, _ in session.sent])
    gaps = np.diff(times)
    assert gaps.min() >= 2.5 / rate - 1e-12  # no back-to-back catch-up sends
    assert flight.summary.ticks_skipped >= 0.6 * rate * 1.0  # about two of every three slots skipped
    assert len(times) <= math.ceil(1.0 / (2.5 / rate)) + 1
    assert abs(len(times) + flight.summary.ticks_skipped - rate * 1.0) <= 2  # every slot sent or skipped


def test_a_slightly_late_tick_is_sent_at_once_not_skipped() -> None:
    # Each send costs 1.2 periods: every slot is late but none is wholly missed until the lag builds up.
    rate = 100.0
    flight, session, _ = _flight({}, rate_hz=rate, send_cost_s=1.2 / rate)
    flight._stream(SetpointGenerator(flight.traj, VEHICLE), 0.5, require_offboard=False, track=False)
    sends = len(session.sent)
    assert abs(sends + flight.summary.ticks_skipped - rate * 0.5) <= 2
    assert sends >= 0.5 * rate / 1.2 - 2  # as many as the send cost allows: late slots are not thrown away


def test_the_lead_is_the_least_recent_round_trip() -> None:
    flight, _, _ = _flight({})
    assert flight.lead_s == 0.0  # no TIMESYNC answer yet: no lead
    flight.rtts_s.extend([0.10, 0.06, 0.14, 0.10])
    assert flight.lead_s == pytest.approx(0.06)
    flight.rtts_s.extend([0.2] * flight.rtts_s.maxlen)  # type: ignore[operator]  # the link got slower
    assert flight.lead_s == pytest.approx(0.2)


def test_a_timesync_answer_measures_the_round_trip() -> None:
    flight, session, _ = _flight({})
    session.clock.advance(2.0)
    sent_ns = round((session.clock.monotonic() - 0.05) * 1e9)  # our TIMESYNC left 50 ms ago
    answer = mavlink.MAVLink_timesync_message(123_000_000, sent_ns)
    answer._header = mavlink.MAVLink_header(111, srcSystem=1, srcComponent=1)
    flight._on_message(answer)
    assert list(flight.rtts_s) == [pytest.approx(0.05, abs=1e-9)]


def test_the_link_is_alive_while_any_vehicle_message_arrives() -> None:
    flight, session, _ = _flight({})
    session.clock.advance(10.0)
    session.vehicle.last_heartbeat_s = 5.0  # heartbeats lost for 5 s ...
    flight.last_vehicle_msg_s = 9.9  # ... while telemetry still arrives
    flight._check_link()
    flight.last_vehicle_msg_s = 6.0
    with pytest.raises(FlightAborted, match="heartbeat lost") as err:
        flight._check_link()
    assert err.value.exit_code == 11


def test_an_unanswered_command_ends_the_flight_as_an_abort_with_its_code() -> None:
    flight, session, _ = _flight({})

    def no_heartbeat(timeout_s: float = 10.0) -> None:
        raise LinkTimeout("arm: no COMMAND_ACK after 4 tries of 1 s")

    session.session.wait_heartbeat = no_heartbeat  # type: ignore[method-assign]
    with pytest.raises(FlightAborted, match="no COMMAND_ACK") as err:
        flight.run()
    assert err.value.exit_code == ExitCode.PREFLIGHT


FENCE = Fence(radius_m=6.0, z_m=(0.5, 3.0), margin_m=0.2)  # the trajectory's frame: ENU
PX4_FENCE_PARAMS = {"GF_MAX_HOR_DIST": 0.0, "GF_MAX_VER_DIST": 120.0, "GF_ACTION": 2.0}


def test_the_mission_fence_is_set_before_arming_and_restored_after_disarming() -> None:
    flight, session, _events = _flight(dict(PX4_FENCE_PARAMS), fence=FENCE)
    flight._upload_fence()
    assert session.params["GF_MAX_HOR_DIST"] == 6.0
    assert session.params["GF_MAX_VER_DIST"] == 3.0
    assert session.commands == []  # nothing commanded yet: this is before arming
    report = flight.summary.vehicle_fence
    assert report is not None
    assert report["set"] == {"GF_MAX_HOR_DIST": 6.0, "GF_MAX_VER_DIST": 3.0}
    assert report["before"] == {"GF_MAX_HOR_DIST": 0.0, "GF_MAX_VER_DIST": 120.0}
    assert report["action"] == 2.0
    assert not report["restored"]
    assert any("floor (0.5 m above home)" in n for n in report["notes"])  # PX4 has no floor: said
    flight.last_vehicle_msg_s = session.clock.monotonic()
    flight.restore_vehicle_fence()  # disarmed (no heartbeat says armed), link alive
    assert session.params["GF_MAX_HOR_DIST"] == 0.0
    assert session.params["GF_MAX_VER_DIST"] == 120.0
    assert flight.summary.vehicle_fence is not None
    assert flight.summary.vehicle_fence["restored"]


def test_an_armed_vehicle_keeps_the_mission_fence() -> None:
    flight, session, events = _flight(dict(PX4_FENCE_PARAMS), fence=FENCE)
    flight._upload_fence()
    flight.last_vehicle_msg_s = session.clock.monotonic()
    session.vehicle.base_mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # what its heartbeat says
    assert flight.armed
    flight.restore_vehicle_fence()
    assert session.params["GF_MAX_HOR_DIST"] == 6.0  # still in the air, or --no-land: the fence stays
    assert flight.summary.vehicle_fence is not None
    assert flight.summary.vehicle_fence["notes"][-1] == "left set: the vehicle is still armed"
    assert any("still armed" in e["message"] for e in events)


def test_a_fence_parameter_the_vehicle_will_not_take_stops_the_flight_before_arming() -> None:
    flight, session, _ = _flight(dict(PX4_FENCE_PARAMS), fence=FENCE)
    session.read_only.add("GF_MAX_VER_DIST")
    with pytest.raises(FlightAborted, match="vehicle fence: parameter GF_MAX_VER_DIST: set to 3") as err:
        flight._upload_fence()
    assert err.value.exit_code == ExitCode.PREFLIGHT
    assert session.commands == []
    report = flight.summary.vehicle_fence
    assert report is not None
    assert report["set"] == {"GF_MAX_HOR_DIST": 6.0}
    flight.last_vehicle_msg_s = session.clock.monotonic()
    flight.restore_vehicle_fence()  # ... and is put back
    assert session.params["GF_MAX_HOR_DIST"] == 0.0


def test_a_vehicle_that_answers_no_parameter_requests_is_refused_with_the_reason() -> None:
    flight, session, _ = _flight({"GF_ACTION": 2.0}, fence=FENCE)  # GF_MAX_* never answered
    with pytest.raises(FlightAborted, match=r"answers no parameter requests.*--vehicle-fence off") as err:
        flight._upload_fence()
    assert err.value.exit_code == ExitCode.PREFLIGHT
    assert session.commands == []
    assert session.param_sets == []


def test_an_ardupilot_fence_adds_its_bits_enables_last_and_restores_in_reverse() -> None:
    before = {
        "FENCE_TYPE": 4.0,
        "FENCE_ENABLE": 0.0,
        "FENCE_RADIUS": 300.0,
        "FENCE_ALT_MAX": 100.0,
        "FENCE_ACTION": 1.0,
    }  # fmt: skip (a polygon fence already configured, all off)
    flight, session, _ = _flight(dict(before), fence=FENCE)
    session.vehicle.autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    flight._upload_fence()
    assert session.param_sets == [
        ("FENCE_TYPE", 7.0),
        ("FENCE_RADIUS", 6.0),
        ("FENCE_ALT_MAX", 3.0),
        ("FENCE_ENABLE", 1.0),
    ]  # fmt: skip (polygon kept, circle + ceiling added)
    report = flight.summary.vehicle_fence
    assert report is not None
    assert report["action"] == 1.0
    session.param_sets.clear()
    flight.last_vehicle_msg_s = session.clock.monotonic()
    flight.restore_vehicle_fence()
    assert session.param_sets == [
        ("FENCE_ENABLE", 0.0),
        ("FENCE_ALT_MAX", 100.0),
        ("FENCE_RADIUS", 300.0),
        ("FENCE_TYPE", 4.0),
    ]  # fmt: skip (off first, then its old bounds)
    assert {k: session.params[k] for k in before} == before


def test_a_tighter_fence_the_vehicle_already_has_is_kept_not_loosened() -> None:
    flight, session, _ = _flight({**PX4_FENCE_PARAMS, "GF_MAX_HOR_DIST": 5.0}, fence=FENCE)  # mission: 6 m
    flight._upload_fence()  # the 0 → 1 m trajectory at 2 m stays well inside 5 m
    assert session.param_sets == [("GF_MAX_VER_DIST", 3.0)]  # the radius is not touched
    report = flight.summary.vehicle_fence
    assert report is not None
    assert report["kept"] == {"GF_MAX_HOR_DIST": 5.0}
    assert any("kept the vehicle's tighter GF_MAX_HOR_DIST = 5" in n for n in report["notes"])


def test_a_kept_vehicle_fence_the_trajectory_leaves_refuses_the_flight_before_arming() -> None:
    flight, session, _ = _flight({**PX4_FENCE_PARAMS, "GF_MAX_HOR_DIST": 0.5}, fence=FENCE)
    with pytest.raises(FlightAborted, match=r"vehicle's own fence \(radius 0.5 m.*leaves it by 0.5") as err:
        flight._upload_fence()  # the trajectory ends 1 m from home
    assert err.value.exit_code == ExitCode.PREFLIGHT
    assert session.commands == []
    flight.last_vehicle_msg_s = session.clock.monotonic()
    flight.restore_vehicle_fence()  # what was set (the ceiling) goes back
    assert session.params["GF_MAX_VER_DIST"] == 120.0


def test_an_ardupilot_radius_counts_as_the_vehicles_own_only_when_enabled() -> None:
    params = {"FENCE_TYPE": 2.0, "FENCE_ENABLE": 0.0, "FENCE_RADIUS": 5.0, "FENCE_ALT_MAX": 100.0,
              "FENCE_ACTION": 1.0}  # fmt: skip
    for enabled, radius_after in ((0.0, 6.0), (1.0, 5.0)):
        flight, session, _ = _flight({**params, "FENCE_ENABLE": enabled}, fence=FENCE)
        session.vehicle.autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        flight._upload_fence()
        assert session.params["FENCE_RADIUS"] == radius_after
        assert session.params["FENCE_ENABLE"] == 1.0


def _position_report(t_ms: int, pos: tuple[float, float, float]) -> Any:
    return mavlink.MAVLink_local_position_ned_message(t_ms, *pos, 0.0, 0.0, 0.0)


def test_a_telemetry_backlog_does_not_hold_the_setpoints_back() -> None:
    # 3,000 position reports waiting (a starved gcs behind a fast vehicle), each costing 1 ms to handle:
    # handled all at once they would hold the first setpoint back 3 s; the loop keeps its ticks instead.
    rate = 100.0
    flight, px4, _ = _flight({}, rate_hz=rate)
    clock = px4.clock

    def costly(topic: str, schema: str, msg: dict[str, Any]) -> None:
        if topic == "/telemetry":
            clock.advance(0.001)

    flight.record = costly
    # stamped a millisecond apart: the vehicle's clock, as the reports tell it, runs with ours
    px4.transport.push(*(_position_report(k, (0.0, 0.0, -2.0)) for k in range(3000)))
    flight._stream(SetpointGenerator(flight.traj, VEHICLE), 0.5, require_offboard=False, track=False)
    times = np.array([t for t, m in px4.sent if m.get_type() == "SET_ATTITUDE_TARGET"])
    assert times[0] < 0.01, "the first setpoint is not held back by the backlog"
    assert len(times) >= 0.9 * rate * 0.5, "a setpoint every tick while the backlog is read"
    assert np.diff(times).max() < 2.0 / rate
    handled = flight.filter.updates
    assert 100 < handled < 3000, "the backlog is read between the ticks, a part each time"


def test_a_reported_position_beyond_the_bound_aborts_the_trajectory_from_the_telemetry() -> None:
    # The setpoint loop's own check needs a tick; the reported position is judged as it arrives.
    flight, px4, _ = _flight({})
    flight.judge.begin("trajectory", flight.traj, 0.0)
    px4.transport.push(_position_report(500, (0.0, 0.2, -2.0)))  # 0.2 m off: fine
    flight._drain(0.0)
    px4.transport.push(_position_report(1000, (3.0, 0.0, -2.0)))  # 3 m off
    with pytest.raises(FlightAborted, match="reported position") as err:
        flight._drain(0.0)
    assert err.value.exit_code == ExitCode.TRACKING
    flight.judge.end()
    px4.transport.push(_position_report(1500, (3.0, 0.0, -2.0)))
    flight._drain(0.0)  # outside the trajectory the bound is the loop's business


BOX = Fence(box=((-3.0, 4.0), (-2.0, 5.0), (0.0, 3.0)), margin_m=0.2)  # ENU


def _fence_items(session: ScriptedPx4) -> list[tuple[float, float]]:
    """The vehicle's fence list as (north, east) m about its origin (flat earth: a few metres)."""
    o = session.origin
    lat0, lon0 = o.latitude * 1e-7, o.longitude * 1e-7
    r, c = 6_371_000.0, math.cos(math.radians(lat0))
    return [(math.radians(i.x * 1e-7 - lat0) * r, math.radians(i.y * 1e-7 - lon0) * r * c)
            for i in session.lists.lists[1]]  # fmt: skip


def test_a_box_fence_goes_up_as_a_polygon_before_its_ceiling_and_comes_down_after() -> None:
    flight, session, events = _flight(dict(PX4_FENCE_PARAMS), fence=BOX)
    flight._upload_fence()
    corners = sorted((round(n, 1), round(e, 1)) for n, e in _fence_items(session))
    assert corners == sorted([(-2.0, -3.0), (-2.0, 4.0), (5.0, -3.0), (5.0, 4.0)])  # NED: (y, x) of ENU
    assert {i.param1 for i in session.lists.lists[1]} == {4.0}
    assert session.params["GF_MAX_VER_DIST"] == 3.0
    assert session.params["GF_MAX_HOR_DIST"] == 0.0  # a box is no cylinder
    first_set = next(k for k, (_, m) in enumerate(session.sent) if m.get_type() == "PARAM_SET")
    first_count = next(k for k, (_, m) in enumerate(session.sent) if m.get_type() == "MISSION_COUNT")
    assert first_count < first_set  # the polygon first: ArduPilot's FENCE_TYPE bit must find it there
    report = flight.summary.vehicle_fence
    assert report is not None
    assert report["polygon"]["verified"]
    assert any("4-vertex inclusion polygon" in e["message"] for e in events)
    flight.last_vehicle_msg_s = session.clock.monotonic()
    flight.restore_vehicle_fence()
    assert session.lists.lists[1] == []
    assert session.params["GF_MAX_VER_DIST"] == 120.0
    report = flight.summary.vehicle_fence
    assert report is not None
    assert report["polygon"]["restored"]
    assert report["restored"]


def test_a_vehicle_outside_the_fence_polygon_is_refused_before_anything_goes_up() -> None:
    flight, session, _ = _flight(dict(PX4_FENCE_PARAMS), fence=BOX)
    flight.filter = flight.new_filter()
    flight.filter.update(0.0, np.array([0.0, 6.0, -2.0]), np.zeros(3))  # 6 m east: beyond x max 4
    with pytest.raises(FlightAborted, match=r"outside the mission fence polygon") as err:
        flight._upload_fence()
    assert err.value.exit_code == ExitCode.PREFLIGHT
    assert session.lists.order == []
    assert session.param_sets == []


def test_a_refused_fence_polygon_stops_the_flight_and_sets_no_parameter() -> None:
    flight, session, _ = _flight(dict(PX4_FENCE_PARAMS), fence=BOX)
    session.lists.refuse = mavlink.MAV_MISSION_NO_SPACE
    with pytest.raises(FlightAborted, match=r"vehicle fence polygon: .*MAV_MISSION_NO_SPACE") as err:
        flight._upload_fence()
    assert err.value.exit_code == ExitCode.PREFLIGHT
    assert session.param_sets == []


def test_upload_mission_puts_the_plan_on_the_vehicle_and_its_own_back_after() -> None:
    from gcs.link.missions import MissionItem
    from gcs.offboard import onboard

    flight, session, _ = _flight({})
    theirs = [MissionItem(mavlink.MAV_CMD_NAV_WAYPOINT, 6, 473000000, 85000000, 30.0)]
    session.lists.lists[0] = list(theirs)
    flight.origin_ned = np.array([1.0, -2.0, 0.3])  # the mission origin in the vehicle's frame
    onboard.upload_mission(flight, "waypoints")
    held = session.lists.lists[0]
    assert [i.command for i in held] == [22, 16, 16, 21]  # take-off, the two waypoints, land
    o = session.origin
    north = [math.radians(i.x * 1e-7 - o.latitude * 1e-7) * 6_371_000.0 for i in held]
    assert north == pytest.approx([1.0, 1.0, 1.0, 1.0], abs=0.05)  # the waypoints are 0 and 1 m east
    assert [i.z for i in held] == pytest.approx([2.0, 2.0, 2.0, 0.0])
    mission = flight.summary.vehicle_mission
    assert mission is not None
    assert (mission["items"], mission["before_items"], mission["verified"]) == (4, 1, True)
    assert mission["origin"]["source"] == "GPS_GLOBAL_ORIGIN"
    flight.last_vehicle_msg_s = session.clock.monotonic()
    onboard.restore_lists(flight, fence=False)
    assert session.lists.lists[0] == theirs
    assert flight.summary.vehicle_mission is not None
    assert flight.summary.vehicle_mission["restored"]


def test_a_refused_mission_stops_the_flight_with_the_vehicle_s_own_mission_kept() -> None:
    from gcs.offboard import onboard

    flight, session, _ = _flight({})
    session.lists.refuse = mavlink.MAV_MISSION_UNSUPPORTED
    with pytest.raises(FlightAborted, match=r"mission upload: .*MAV_MISSION_UNSUPPORTED.*--upload-mission"):
        onboard.upload_mission(flight, "waypoints")
    assert session.lists.lists[0] == []
