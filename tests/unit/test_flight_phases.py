"""What the flight commands in each phase (transfer, trajectory, the final hold, the landing), against a
scripted session (no sockets), PX4 and ArduPilot; the hold and landing messages; the arm refusal; the GCS
heartbeat and PX4's EVENT decoding of the session.

The plan is checked independently of the code under test: a rest-to-rest min-snap segment between two
waypoints is the septic p0 + (p1 − p0)(35s⁴ − 84s⁵ + 70s⁶ − 20s⁷) (its yaw, min-jerk, the quintic
10s³ − 15s⁴ + 6s⁵), and ENU → NED is written out by hand (north = y, east = x, down = −z; yaw_ned = π/2 −
yaw_enu). "On the plan" means within 1 mm of a dense sampling of the planned path.
"""

from __future__ import annotations

import itertools
import math
import struct
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as mavlink
from scipy.spatial import cKDTree

from gcs.clock import ManualClock
from gcs.exitcode import ExitCode
from gcs.link import px4
from gcs.link.errors import CommandRejected, LinkTimeout
from gcs.link.session import MavlinkSession, VehicleInfo, _event_fields
from gcs.offboard import preflight
from gcs.offboard.estimator import TelemetryFilter
from gcs.offboard.flight import (
    Flight,
    FlightAborted,
    FlightOptions,
    _Final,
)
from gcs.offboard.setpoints import Setpoint, position_hold_message, position_target_message
from gcs.planning import Waypoints, plan_waypoints
from gcs.planning.trajectory import Trajectory
from gcs.vehicle import default_vehicle

VEHICLE = default_vehicle()
PX4 = mavlink.MAV_AUTOPILOT_PX4
ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
ARMED = 128  # MAV_MODE_FLAG_SAFETY_ARMED
PX4_OFFBOARD, PX4_HOLD, PX4_LAND = (6 << 16), (4 << 16) | (3 << 24), (4 << 16) | (6 << 24)
AP_GUIDED, AP_LOITER, AP_LAND = 4, 5, 9
# SET_POSITION_TARGET_LOCAL_NED type_mask bits (common.xml POSITION_TARGET_TYPEMASK), written out
VX, VY, VZ, AX, AY, AZ, FORCE, YAW, YAW_RATE = 8, 16, 32, 64, 128, 256, 512, 1024, 2048
SET_POSITION_TARGET = "SET_POSITION_TARGET_LOCAL_NED"
SET_ATTITUDE_TARGET = "SET_ATTITUDE_TARGET"

START_ENU = np.array([0.0, 0.0, 2.0])
END_ENU = np.array([2.0, 1.0, 3.0])
YAW_END_ENU = 0.6
DURATION_S = 4.0
RATE_HZ = 50.0
HOLD_S = 1.0
ORIGIN = np.array([0.7, -0.4, 0.25])  # the mission origin in the vehicle's local frame (NED, m)
TOUCHDOWN_NE = np.array([0.3, 0.4])  # where a landing vehicle touches down, from its last target
ON_PLAN_M = 1e-3
SAME_M = 1e-9


def _plan() -> Trajectory:
    wp = Waypoints(times=np.array([0.0, DURATION_S]), pos=np.vstack([START_ENU, END_ENU]),
                   yaw=np.array([0.0, YAW_END_ENU]), stops=np.zeros(2, dtype=bool))  # fmt: skip
    return plan_waypoints(wp, method="min_snap", yaw_method="min_jerk", frame="enu")


def _ned(p_enu: np.ndarray) -> np.ndarray:
    p = np.asarray(p_enu, dtype=float)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)


FINAL_NED = _ned(END_ENU)
START_NED = _ned(START_ENU)
FINAL_YAW_NED = math.pi / 2 - YAW_END_ENU


def _septic_path_ned(p0_enu: np.ndarray, p1_enu: np.ndarray, n: int = 40001) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    sigma = 35 * s**4 - 84 * s**5 + 70 * s**6 - 20 * s**7
    return _ned(p0_enu + np.outer(sigma, p1_enu - p0_enu))


def _dense_path_ned(traj: Trajectory, n: int = 40001) -> np.ndarray:
    """The planned path sampled densely (every 0.1 ms of a 4 s plan: < 0.2 mm apart), NED."""
    return _ned(traj.position(np.linspace(traj.start_time, traj.end_time, n)))


def off_plan(points_ned: np.ndarray, path_ned: np.ndarray, tol_m: float = ON_PLAN_M) -> list[int]:
    """Indices of the commanded positions farther than ``tol_m`` from every sample of the path."""
    if len(points_ned) == 0:
        return []
    d, _ = cKDTree(path_ned).query(np.asarray(points_ned))
    return [int(i) for i in np.flatnonzero(d > tol_m)]


def not_the_final_frame(points_ned: np.ndarray, final_ned: np.ndarray = FINAL_NED) -> list[int]:
    """Indices of the commanded positions that are not the final frame."""
    if len(points_ned) == 0:
        return []
    d = np.linalg.norm(np.asarray(points_ned) - final_ned, axis=1)
    return [int(i) for i in np.flatnonzero(d > SAME_M)]


def _yaw_quaternion_ned(yaw_ned: float) -> np.ndarray:
    return np.array([math.cos(yaw_ned / 2), 0.0, 0.0, math.sin(yaw_ned / 2)])


class ScriptedSession:
    """What Flight needs of a MavlinkSession, with a ManualClock and a vehicle that follows its targets.

    Everything sent, every mode change and every command is logged in order with the phase being streamed
    (``label()``). When ``reported`` is set, each poll that finds the clock moved on reports one
    LOCAL_POSITION_NED (vehicle frame): the last position commanded (plus ``report_offset``). After LAND
    the next report is the touchdown (``TOUCHDOWN_NE`` from the last target, on the ground) and disarms.
    """

    recent_statustext = MavlinkSession.recent_statustext  # the session's own filter, over ``statustext``

    def __init__(self, clock: ManualClock, autopilot: int, params: dict[str, float] | None = None) -> None:
        self.clock = clock
        self.vehicle = VehicleInfo(sysid=1, compid=1, autopilot=autopilot, vehicle_type=2)
        self.params = dict(params or {})
        self.latest: dict[str, Any] = {}
        self.label: Callable[[], str] = lambda: "outside"
        self.log: list[tuple[str, float, str, Any]] = []  # (phase, time, "send" | "mode" | "command", what)
        self.statustext: deque[tuple[float, int, str]] = deque(maxlen=200)
        self.events: deque[tuple[float, int, bytes]] = deque(maxlen=200)
        self.pending_text: list[tuple[float, int, str]] = []  # (arrives at, severity, text)
        self.arm_result: int | None = None  # a MAV_RESULT: the arm command is refused with it
        self.arm_results: list[int] = []  # or these, one per attempt, before it is accepted
        self.acked: set[int] = set()
        self.reported: np.ndarray | None = None
        self.reported_vel = np.zeros(3)
        self.report_offset = np.zeros(3)
        self._offset_reported = np.zeros(3)
        self.ground_z = 0.0
        self._touchdown = False
        self._last_report_s = -math.inf

    # -- link --------------------------------------------------------------------------------------
    def wait_heartbeat(self, timeout_s: float = 10.0) -> VehicleInfo:
        return self.vehicle

    def poll(self, timeout_s: float = 0.0) -> list[Any]:
        self.clock.advance(timeout_s)  # a blocking read of a quiet socket waits its whole timeout
        now = self.clock.monotonic()
        self.vehicle.last_heartbeat_s = now
        while self.pending_text and self.pending_text[0][0] <= now:
            _, severity, text = self.pending_text.pop(0)
            self.statustext.append((now, severity, text))
        if self.reported is None or now <= self._last_report_s:
            return []
        if self._touchdown or not np.array_equal(self.report_offset, self._offset_reported):
            # A landing drift or a hover offset builds up over time, not between two reports (a jump there
            # would be an estimator reset to the flight): the next report comes 0.3 s later.
            self.clock.advance(0.3)
            now = self.clock.monotonic()
            self._offset_reported = self.report_offset.copy()
        self._last_report_s = now
        if self._touchdown:
            self.reported = np.array([*(self.reported[:2] + TOUCHDOWN_NE), self.ground_z])
            self.reported_vel = np.zeros(3)
            self.vehicle.base_mode &= ~ARMED
            self._touchdown = False
        p = self.reported + self.report_offset
        msg = mavlink.MAVLink_local_position_ned_message(round(now * 1000), *map(float, p),
                                                         *map(float, self.reported_vel))  # fmt: skip
        msg._header = mavlink.MAVLink_header(32, srcSystem=1, srcComponent=1)
        self.latest["LOCAL_POSITION_NED"] = msg
        return [msg]

    def follow(self, pos_ned: np.ndarray, vel_ned: np.ndarray) -> None:
        if self.reported is not None and not self._touchdown:
            self.reported = np.asarray(pos_ned, dtype=float).copy()
            self.reported_vel = np.asarray(vel_ned, dtype=float).copy()

    def send(self, msg: Any) -> None:
        if msg.get_type() == "TIMESYNC":
            return
        self.log.append((self.label(), self.clock.monotonic(), "send", msg))
        if msg.get_type() == SET_POSITION_TARGET:
            self.follow(np.array([msg.x, msg.y, msg.z]), np.array([msg.vx, msg.vy, msg.vz]))

    def sent(self, kind: str) -> list[tuple[str, Any]]:
        return [(label, what) for label, _, k, what in self.log if k == "send" and what.get_type() == kind]

    # -- commands and modes ------------------------------------------------------------------------
    def command(self, command: int, *params: float, retries: int = 3, timeout_s: float = 1.0,
                name: str | None = None) -> int:  # fmt: skip
        self.log.append((self.label(), self.clock.monotonic(), "command", (command, params)))
        return mavlink.MAV_RESULT_ACCEPTED

    def send_command(self, command: int, *params: float, confirmation: int = 0) -> None:
        self.log.append((self.label(), self.clock.monotonic(), "command", (command, params)))
        self.acked.add(command)
        if command == mavlink.MAV_CMD_DO_SET_MODE and self.vehicle.is_px4:
            self.vehicle.custom_mode = px4.custom_mode(int(params[1]), int(params[2]))
        elif command == mavlink.MAV_CMD_NAV_LAND:
            self.vehicle.custom_mode = PX4_LAND
            self._touchdown = True

    def ack_for(self, command: int) -> int | None:
        return mavlink.MAV_RESULT_ACCEPTED if command in self.acked else None

    def set_mode_px4(self, main: int, sub: int = 0, *, timeout_s: float = 3.0) -> None:
        self.vehicle.custom_mode = px4.custom_mode(main, sub)
        self.log.append((self.label(), self.clock.monotonic(), "mode", self.vehicle.mode))

    def set_mode_ardupilot(self, mode: int, *, timeout_s: float = 3.0) -> None:
        self.vehicle.custom_mode = mode
        self.log.append((self.label(), self.clock.monotonic(), "mode", self.vehicle.mode))
        if mode == AP_LAND:
            self._touchdown = True

    def arm(self, *, force: bool = False, timeout_s: float = 3.0) -> None:
        if self.arm_result is not None:
            raise CommandRejected("arm", self.arm_result, "MAV_RESULT_FAILED")
        if self.arm_results:
            self.log.append((self.label(), self.clock.monotonic(), "arm", "refused"))
            raise CommandRejected("arm", self.arm_results.pop(0), "MAV_RESULT_TEMPORARILY_REJECTED")
        self.vehicle.base_mode |= ARMED
        self.log.append((self.label(), self.clock.monotonic(), "mode", "armed"))

    # -- parameters --------------------------------------------------------------------------------
    def read_param(self, name: str, *, retries: int = 3, timeout_s: float = 1.0) -> float:
        if name not in self.params:
            raise LinkTimeout(f"parameter {name}: no PARAM_VALUE")
        return self.params[name]

    def set_param(self, name: str, value: float, **kwargs: Any) -> float:
        if name not in self.params:
            raise LinkTimeout(f"parameter {name}: no PARAM_VALUE")
        self.params[name] = float(np.float32(value))
        return self.params[name]


class Harness:
    """A Flight on a ScriptedSession; every /setpoint record captured with the phase ``_stream`` was given
    (``"stream"`` for a stream without one, ``"outside"`` for what is sent outside any stream)."""

    def __init__(
        self,
        autopilot: int,
        mode: str,
        *,
        telemetry: bool = False,
        here_offset_enu: np.ndarray | None = None,
        params: dict[str, float] | None = None,
        land: bool = True,
    ) -> None:
        self.traj = _plan()
        self.clock = ManualClock()
        self.session = ScriptedSession(self.clock, autopilot, params)
        self.label = "outside"
        self.session.label = lambda: self.label
        self.records: list[tuple[str, dict[str, Any]]] = []
        self.events: list[str] = []
        options = FlightOptions(mode=mode, rate_hz=RATE_HZ, hold_final_s=HOLD_S, prestream_s=0.5,
                                calibrate_hover_s=0.0, land=land, hold_confirm_s=1.0)  # fmt: skip
        self.flight = Flight(self.session, self.traj, VEHICLE, options, self.clock,  # type: ignore[arg-type]
                             record=self._record)  # fmt: skip
        f = self.flight
        f.vclock.observe(0.0, 0.0)
        f.origin_ned = ORIGIN.copy()
        self.here_enu = START_ENU + (np.zeros(3) if here_offset_enu is None else here_offset_enu)
        f.filter.update(0.0, _ned(self.here_enu), np.zeros(3))  # where it hovers, mission origin
        self.session.ground_z = float(ORIGIN[2])
        if telemetry:
            self.session.reported = _ned(self.here_enu) + ORIGIN
        stream = f._stream

        def spy(gen: Any, duration_s: float, *, phase: str | None = None, **kw: Any) -> None:
            before, self.label = self.label, phase or "stream"
            try:
                stream(gen, duration_s, phase=phase, **kw)
            finally:
                self.label = before

        f._stream = spy  # type: ignore[method-assign]

    def _record(self, topic: str, schema: str, msg: dict[str, Any]) -> None:
        if topic == "/setpoint":
            self.records.append((self.label, msg))
            if self.flight.o.mode == "attitude":  # no position in SET_ATTITUDE_TARGET: follow the record
                self.session.follow(np.array(msg["pos_ned_m"]) + ORIGIN, np.array(msg["vel_ned_mps"]))
        elif topic == "/events":
            self.events.append(msg["message"])

    def positions(self, label: str) -> np.ndarray:
        return np.array([r["pos_ned_m"] for lab, r in self.records if lab == label]).reshape(-1, 3)

    def labels(self) -> list[str]:
        """The phases of the records in order, each run of one phase once."""
        out: list[str] = []
        for lab, _ in self.records:
            if not out or out[-1] != lab:
                out.append(lab)
        return out

    def fly_trajectory_and_hold(self, *, hold_replays: bool = False) -> None:
        """The trajectory, then the final hold, as Flight._run streams them; ``hold_replays``: the hold of
        the old code (the trajectory's own generator again, from t = 0)."""
        f = self.flight
        self.session.vehicle.custom_mode = AP_GUIDED if f.ardupilot else PX4_OFFBOARD
        self.session.vehicle.base_mode |= ARMED
        main = f._generator(self.traj)
        f._stream(main, self.traj.duration, require_offboard=True, track=True, phase="trajectory")
        f._finish_stats()
        hold = main if hold_replays else _Final(main)
        f._stream(hold, f.o.hold_final_s, require_offboard=True, track=False, phase="hold")
        f._finish_stats()


COMBINATIONS = [(PX4, "attitude"), (PX4, "position"), (ARDUPILOT, "position"), (ARDUPILOT, "attitude")]
IDS = ["px4-attitude", "px4-position", "ardupilot-position", "ardupilot-attitude"]


# -- the trajectory and the final hold ----------------------------------------------------------------
@pytest.mark.parametrize(("autopilot", "mode"), COMBINATIONS, ids=IDS)
def test_every_commanded_position_is_planned_and_the_hold_is_the_final_frame(
    autopilot: int, mode: str
) -> None:
    h = Harness(autopilot, mode)
    h.fly_trajectory_and_hold()
    path = _dense_path_ned(h.traj)
    traj_pos, hold_pos = h.positions("trajectory"), h.positions("hold")
    assert h.labels() == ["trajectory", "hold"]
    assert abs(len(traj_pos) - DURATION_S * RATE_HZ) <= 2
    assert abs(len(hold_pos) - HOLD_S * RATE_HZ) <= 2
    assert off_plan(traj_pos, path) == []
    assert off_plan(hold_pos, path) == []
    assert not_the_final_frame(hold_pos) == []
    # the trajectory is flown whole: from its start to its end, never back in time
    assert np.linalg.norm(traj_pos[0] - START_NED) < ON_PLAN_M
    assert np.linalg.norm(traj_pos[-1] - FINAL_NED) < ON_PLAN_M
    t_traj = [r["t_traj_s"] for lab, r in h.records if lab == "trajectory"]
    assert all(b >= a for a, b in itertools.pairwise(t_traj))
    # one message per record, of the mode's kind
    kind = SET_ATTITUDE_TARGET if mode == "attitude" else SET_POSITION_TARGET
    sent = h.session.sent(kind)
    assert [lab for lab, _ in sent] == [lab for lab, _ in h.records]
    if mode == "position":  # the messages carry the position in the vehicle's frame: the plan + origin
        msg_pos = np.array([[m.x, m.y, m.z] for _, m in sent]) - ORIGIN
        assert off_plan(msg_pos, path) == []
        hold_msgs = [m for lab, m in sent if lab == "hold"]
        assert not_the_final_frame(np.array([[m.x, m.y, m.z] for m in hold_msgs]) - ORIGIN) == []
        for m in hold_msgs:  # at rest there, facing the final yaw, every field used
            assert max(abs(m.vx), abs(m.vy), abs(m.vz), abs(m.afx), abs(m.afy), abs(m.afz)) < 1e-9
            assert m.yaw == pytest.approx(FINAL_YAW_NED, abs=1e-9)
            assert m.type_mask & FORCE == 0
    else:  # a hover at the final yaw: level, yaw-only attitude; the vehicle file's hover thrust
        for _, m in (x for x in sent if x[0] == "hold"):
            assert abs(float(np.dot(m.q, _yaw_quaternion_ned(FINAL_YAW_NED)))) == pytest.approx(1.0, abs=1e-9)
            assert m.thrust == pytest.approx(VEHICLE.weight_n / VEHICLE.max_thrust_n, rel=1e-9)
            assert max(abs(m.body_roll_rate), abs(m.body_pitch_rate), abs(m.body_yaw_rate)) < 1e-9


@pytest.mark.parametrize(("autopilot", "mode"), COMBINATIONS[:3], ids=IDS[:3])
def test_the_checker_flags_a_hold_that_replays_the_trajectory_from_its_start(
    autopilot: int, mode: str
) -> None:
    # The old behaviour, built on purpose: the hold streamed the trajectory's generator again from t = 0.
    h = Harness(autopilot, mode)
    h.fly_trajectory_and_hold(hold_replays=True)
    hold_pos = h.positions("hold")
    assert off_plan(hold_pos, _dense_path_ned(h.traj)) == []  # planned positions still: only the hold check
    flagged = not_the_final_frame(hold_pos)  # ... can tell, and it does, nearly every tick
    assert len(flagged) >= 0.9 * len(hold_pos)
    assert np.linalg.norm(hold_pos[0] - START_NED) < ON_PLAN_M  # back at the start: 2.4 m from the end


def test_the_judge_measures_the_hold_against_the_final_frame() -> None:
    # A vehicle that reports exactly what it was told: every phase's error is at most the 1 ms of the stamps.
    h = Harness(PX4, "attitude", telemetry=True)
    h.fly_trajectory_and_hold()
    phases = h.flight.summary.phases
    assert set(phases) == {"trajectory", "hold"}
    assert phases["trajectory"]["samples"] >= DURATION_S * RATE_HZ - 2
    assert phases["trajectory"]["max_error_m"] < 3e-3
    assert phases["hold"]["samples"] >= HOLD_S * RATE_HZ - 2
    assert phases["hold"]["max_error_m"] < 1e-6
    assert h.flight.summary.max_error_m < 3e-3
    assert 0.0 <= h.flight.summary.rms_error_filtered_m < 0.05  # the filter's estimate, on the trajectory


# -- the whole flight: Flight._run with the preflight steps scripted ----------------------------------
PX4_PARAMS = {"COM_OF_LOSS_T": 1.0, "MPC_THR_HOVER": 0.5, "COM_OBL_RC_ACT": 0.0, "NAV_DLL_ACT": 0.0}
AP_PARAMS = {"FS_GCS_ENABLE": 0.0, "FS_GCS_TIMEOUT": 5.0, "FS_OPTIONS": 16.0, "GUID_TIMEOUT": 3.0,
             "GUID_OPTIONS": 0.0, "MAV_GCS_SYSID": 255.0}  # fmt: skip
HERE_OFFSET_ENU = np.array([0.4, -0.3, 0.0])  # hovering 0.5 m from the start: a 2 s transfer


def _run(h: Harness, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(preflight, "request_streams", lambda flight: None)
    monkeypatch.setattr(preflight, "wait_ready", lambda flight: None)
    monkeypatch.setattr(preflight, "set_origin", lambda flight: None)  # ORIGIN, set by the harness

    def take_off() -> None:  # ArduPilot: GUIDED, armed, in the air where the harness put it
        h.session.set_mode_ardupilot(AP_GUIDED)
        h.session.arm()

    monkeypatch.setattr(h.flight, "_take_off_ardupilot", take_off)
    summary = h.flight.run()
    assert summary.result == "completed"


def _check_phases(h: Harness) -> None:
    here, path = _ned(h.here_enu), _dense_path_ned(h.traj)
    transfer_path = _septic_path_ned(h.here_enu, START_ENU)
    assert off_plan(h.positions("transfer"), transfer_path) == []
    assert np.linalg.norm(h.positions("transfer")[0] - here) < ON_PLAN_M
    assert np.linalg.norm(h.positions("transfer")[-1] - START_NED) < ON_PLAN_M
    assert off_plan(h.positions("trajectory"), path) == []
    assert np.linalg.norm(h.positions("trajectory")[-1] - FINAL_NED) < ON_PLAN_M
    assert not_the_final_frame(h.positions("hold")) == []
    assert abs(len(h.positions("hold")) - HOLD_S * RATE_HZ) <= 2
    s = h.flight.summary
    assert set(s.phases) == {"transfer", "trajectory", "hold"}
    assert all(row["samples"] > 0 for row in s.phases.values())
    assert s.phases["hold"]["max_error_m"] < 1e-6
    assert s.max_error_m < 3e-3
    assert s.landing_error_m == pytest.approx(0.5, abs=1e-9)  # horizontal only: it touched down 2.75 m lower
    assert s.setpoints == len(h.records)


def test_a_px4_flight_streams_transfer_trajectory_hold_and_lands_on_the_final_setpoint(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    h = Harness(PX4, "attitude", telemetry=True, here_offset_enu=HERE_OFFSET_ENU, params=PX4_PARAMS)
    _run(h, monkeypatch)
    assert h.labels() == ["stream", "transfer", "trajectory", "hold", "stream"]
    first = next(i for i, (lab, _) in enumerate(h.records) if lab == "transfer")
    last = max(i for i, (lab, _) in enumerate(h.records) if lab == "hold")
    before = np.array([r["pos_ned_m"] for _, r in h.records[:first]])  # pre-stream and OFFBOARD switch
    assert np.max(np.linalg.norm(before - _ned(h.here_enu), axis=1)) < SAME_M  # where it hovers
    landing = np.array([r["pos_ned_m"] for _, r in h.records[last + 1 :]])
    assert len(landing) >= 1, "the final setpoint kept streaming while LAND was asked"
    assert not_the_final_frame(landing) == []
    _check_phases(h)
    commands = [what[0] for lab, _, k, what in h.session.log if k == "command"]
    assert commands.index(mavlink.MAV_CMD_DO_SET_MODE) < commands.index(mavlink.MAV_CMD_NAV_LAND)
    land_label = next(lab for lab, _, k, what in h.session.log if k == "command" and what[0] == 21)
    assert land_label == "stream"  # sent from inside a stream, not after it stopped
    # the loss failsafe was set for the flight and goes back once it has disarmed
    assert h.session.params["COM_OBL_RC_ACT"] == 4.0
    h.flight.restore()
    assert h.session.params["COM_OBL_RC_ACT"] == 0.0
    assert h.flight.summary.flight_params is not None
    assert h.flight.summary.flight_params["restored"]


def test_an_ardupilot_flight_holds_on_a_position_only_target_at_the_final_frame_before_land(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    h = Harness(ARDUPILOT, "position", telemetry=True, here_offset_enu=HERE_OFFSET_ENU, params=AP_PARAMS)
    _run(h, monkeypatch)
    assert h.labels() == ["transfer", "trajectory", "hold"]  # GUIDED needs no pre-stream
    _check_phases(h)
    log = h.session.log
    i_land = next(i for i, (_, _, k, what) in enumerate(log) if k == "mode" and what == "LAND")
    last_stream = max(i for i, (lab, _, k, _w) in enumerate(log) if k == "send" and lab == "hold")
    between = [what for lab, _, k, what in log[last_stream + 1 : i_land] if k == "send"]
    holds = [m for m in between if m.get_type() == SET_POSITION_TARGET]
    assert len(holds) >= 1
    for m in holds:
        np.testing.assert_allclose([m.x, m.y, m.z], FINAL_NED + ORIGIN, atol=SAME_M)
        assert m.type_mask == VX | VY | VZ | AX | AY | AZ | YAW_RATE  # position and yaw only
        assert m.yaw == pytest.approx(FINAL_YAW_NED, abs=1e-9)
        assert m.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
    assert h.session.params["FS_GCS_ENABLE"] == 5.0
    assert h.session.params["GUID_TIMEOUT"] == 0.5
    h.flight.restore()
    assert h.session.params["FS_GCS_ENABLE"] == 0.0
    assert h.session.params["GUID_TIMEOUT"] == 3.0


# -- land_or_hold, hold, the confirmed hold -------------------------------------------------------
def test_ardupilot_land_or_hold_sends_the_final_frame_position_only_then_land() -> None:
    h = Harness(ARDUPILOT, "attitude", telemetry=True)
    h.fly_trajectory_and_hold()
    h.session.log.clear()
    h.flight.land_or_hold(h.flight._generator(h.traj))
    kinds = [(k, what if k == "mode" else what.get_type()) for _, _, k, what in h.session.log
             if k == "mode" or what.get_type() == SET_POSITION_TARGET]  # fmt: skip
    assert kinds[-1] == ("mode", "LAND")
    assert all(k == ("send", SET_POSITION_TARGET) for k in kinds[:-1])
    assert len(kinds) >= 2
    for _, _, k, m in h.session.log:
        if k == "send" and m.get_type() == SET_POSITION_TARGET:
            np.testing.assert_allclose([m.x, m.y, m.z], FINAL_NED + ORIGIN, atol=SAME_M)
    assert h.flight.summary.landing_error_m == pytest.approx(0.5, abs=1e-9)


def test_ardupilot_no_land_confirms_the_hold_and_reports_its_3d_error() -> None:
    h = Harness(ARDUPILOT, "position", telemetry=True, land=False)
    h.fly_trajectory_and_hold()
    h.session.report_offset = np.array([0.1, 0.0, -0.2])  # it hovers 0.22 m off the target
    h.flight.land_or_hold(h.flight._generator(h.traj))
    assert h.flight.summary.hold_error_m == pytest.approx(math.hypot(0.1, 0.2), abs=1e-9)
    assert h.session.vehicle.mode == "GUIDED"
    assert math.isnan(h.flight.summary.landing_error_m)


def test_a_hold_that_drifts_beyond_half_a_metre_is_not_a_success() -> None:
    h = Harness(ARDUPILOT, "position", telemetry=True, land=False)
    h.fly_trajectory_and_hold()
    h.session.report_offset = np.array([0.0, 0.6, 0.0])
    with pytest.raises(FlightAborted, match=r"did not hold: 0\.60 m") as err:
        h.flight.land_or_hold(h.flight._generator(h.traj))
    assert err.value.exit_code == ExitCode.LEFT_OFFBOARD


def test_px4_no_land_switches_to_hold_while_the_final_setpoint_streams() -> None:
    h = Harness(PX4, "attitude", telemetry=True, land=False)
    h.fly_trajectory_and_hold()
    n = len(h.records)
    h.flight.land_or_hold(h.flight._generator(h.traj))
    assert h.session.vehicle.mode == "HOLD"
    during = np.array([r["pos_ned_m"] for _, r in h.records[n:]])
    assert len(during) >= 1
    assert not_the_final_frame(during) == []
    assert h.flight.summary.hold_error_m < 1e-6


def test_ardupilot_hold_where_it_is_goes_to_guided_first_and_ignores_the_yaw() -> None:
    h = Harness(ARDUPILOT, "position")
    h.session.vehicle.custom_mode = AP_LOITER
    here = np.array([1.0, -2.0, -3.0])  # at rest there (mission origin): the estimate stays there
    h.flight.filter = TelemetryFilter()
    h.flight.filter.update(0.0, here, np.zeros(3))
    h.flight.hold()
    log = [(k, what) for _, _, k, what in h.session.log]
    assert log[0] == ("mode", "GUIDED")
    msgs = [w for k, w in log[1:] if k == "send"]
    assert msgs
    for m in msgs:
        np.testing.assert_allclose([m.x, m.y, m.z], here + ORIGIN, atol=1e-12)
        assert m.type_mask == VX | VY | VZ | AX | AY | AZ | YAW | YAW_RATE


def test_px4_hold_is_its_hold_mode() -> None:
    h = Harness(PX4, "attitude")
    h.flight.hold()
    assert [(k, w) for _, _, k, w in h.session.log] == [("mode", "HOLD")]


# -- restore ------------------------------------------------------------------------------------------
def test_restore_leaves_the_parameters_set_while_armed_or_when_the_link_is_lost() -> None:
    for armed, link_alive, expect in (
        (True, True, "still armed"),
        (False, False, "link to the vehicle is lost"),
    ):
        h = Harness(PX4, "attitude", params=dict(PX4_PARAMS))
        preflight.set_flight_params(h.flight)
        assert h.session.params["COM_OBL_RC_ACT"] == 4.0
        h.session.vehicle.base_mode = ARMED if armed else 0
        h.clock.advance(10.0)
        h.flight.last_vehicle_msg_s = h.clock.monotonic() if link_alive else 0.0
        h.flight.restore()
        assert h.session.params["COM_OBL_RC_ACT"] == 4.0
        assert expect in h.flight.flight_params.notes[-1]
        assert any(expect in e for e in h.events)
        assert h.flight.summary.flight_params is not None
        assert not h.flight.summary.flight_params["restored"]


def test_the_filtered_error_figures_are_the_rms_and_max_of_the_tracking_errors() -> None:
    h = Harness(PX4, "attitude")
    h.flight.errors = [0.3, 0.4, 0.0, 0.12]
    h.flight._finish_stats()
    s = h.flight.summary
    assert s.rms_error_filtered_m == pytest.approx(math.sqrt((0.09 + 0.16 + 0.0144) / 4), rel=1e-12)
    assert s.max_error_filtered_m == pytest.approx(0.4)
    assert math.isnan(s.rms_error_m)  # nothing reported in a phase: the judge has nothing to say
    d = s.as_dict()
    assert {"landing_error_m", "hold_error_m", "phases", "rms_error_filtered_m"} <= set(d)


# -- setpoint messages --------------------------------------------------------------------------------
def _setpoint() -> Setpoint:
    return Setpoint(t_traj_s=1.0, pos_ned_m=np.array([1.0, 2.0, -3.0]), vel_ned_mps=np.array([0.1, 0.2, 0.3]),
                    acc_ned_mps2=np.array([-0.1, 0.0, 0.5]), yaw_rad=0.25, yaw_rate_radps=-0.05,
                    q_wxyz=np.array([1.0, 0.0, 0.0, 0.0]), body_rate_radps=np.zeros(3), thrust_norm=0.5,
                    thrust_n=10.0)  # fmt: skip


def test_position_hold_message_uses_the_position_and_ignores_velocity_acceleration_and_yaw_rate() -> None:
    m = position_hold_message(np.array([1.0, -2.0, -3.5]), 0.7, 1234, 1, 1)
    assert m.type_mask == 2552  # 8+16+32 (velocity) + 64+128+256 (acceleration) + 2048 (yaw rate)
    assert m.type_mask & (1 | 2 | 4 | YAW | FORCE) == 0  # position and yaw used; no force bit
    assert [m.x, m.y, m.z] == [1.0, -2.0, -3.5]
    assert m.yaw == 0.7
    assert [m.vx, m.vy, m.vz, m.afx, m.afy, m.afz, m.yaw_rate] == [0.0] * 7
    assert m.coordinate_frame == 1  # MAV_FRAME_LOCAL_NED
    assert (m.time_boot_ms, m.target_system, m.target_component) == (1234, 1, 1)
    no_yaw = position_hold_message(np.array([1.0, -2.0, -3.5]), None, 0, 1, 1)
    assert no_yaw.type_mask == 2552 + 1024
    m.pack(apm.MAVLink(None))  # valid on the wire


def test_hold_at_offsets_the_position_by_the_origin() -> None:
    h = Harness(ARDUPILOT, "position")
    h.flight._hold_at(np.array([1.0, 2.0, -3.0]), 0.5)
    msgs = [m for _, m in h.session.sent(SET_POSITION_TARGET)]
    assert len(msgs) == 3  # a few, against loss
    for m in msgs:
        assert [m.x, m.y, m.z] == pytest.approx(list(np.array([1.0, 2.0, -3.0]) + ORIGIN), abs=1e-12)
        assert m.yaw == 0.5


def test_position_target_message_adds_the_origin_to_the_position_only() -> None:
    sp = _setpoint()
    m = position_target_message(sp, 10, 1, 1, origin_ned_m=np.array([0.5, -0.5, 2.0]))
    assert [m.x, m.y, m.z] == [1.5, 1.5, -1.0]
    assert [m.vx, m.vy, m.vz] == pytest.approx([0.1, 0.2, 0.3])
    assert [m.afx, m.afy, m.afz] == pytest.approx([-0.1, 0.0, 0.5])
    assert (m.yaw, m.yaw_rate) == (0.25, -0.05)
    assert m.type_mask == 0  # everything used, the force bit clear
    assert sp.pos_ned_m.tolist() == [1.0, 2.0, -3.0]  # the setpoint itself untouched
    plain = position_target_message(sp, 10, 1, 1)
    assert [plain.x, plain.y, plain.z] == [1.0, 2.0, -3.0]


# -- arming -------------------------------------------------------------------------------------------
def test_an_arm_refusal_carries_the_vehicles_recent_reasons() -> None:
    h = Harness(ARDUPILOT, "position")
    s = h.session
    h.clock.advance(100.0)
    crit, info = mavlink.MAV_SEVERITY_CRITICAL, mavlink.MAV_SEVERITY_INFO
    s.statustext.extend([
        (95.0, crit, "PreArm: an old reason"),  # more than a second before the arm: not this refusal's
        (99.5, crit, "PreArm: Gyros inconsistent"),
        (99.6, info, "EKF3 IMU0 is using GPS"),  # chatter, not a reason
    ])  # fmt: skip
    s.pending_text = [
        (100.2, crit, "Arming denied: throttle too high"),  # after the ACK
        (100.3, crit, "PreArm: Gyros inconsistent"),  # a repeat
    ]
    s.arm_result = 4
    with pytest.raises(FlightAborted) as err:
        h.flight._arm()
    assert err.value.exit_code == ExitCode.PREFLIGHT
    assert str(err.value) == ("arm rejected by the vehicle: MAV_RESULT_FAILED (4); the vehicle says: "
                              "Arming denied: throttle too high | PreArm: Gyros inconsistent")  # fmt: skip


def test_a_temporarily_rejected_arm_is_asked_again_each_second() -> None:
    h = Harness(PX4, "attitude")
    h.session.arm_results = [mavlink.MAV_RESULT_TEMPORARILY_REJECTED] * 3  # PX4: "Yaw estimate error" a while
    t0 = h.clock.monotonic()
    h.flight._arm()
    assert h.flight.armed
    refused = [t for _, t, kind, _ in h.session.log if kind == "arm"]
    assert len(refused) == 3
    assert np.diff(refused) == pytest.approx([1.0, 1.0], abs=0.1)
    assert h.clock.monotonic() - t0 == pytest.approx(3.0, abs=0.2)


def test_a_temporary_refusal_that_lasts_ends_the_flight_with_its_reason() -> None:
    h = Harness(PX4, "attitude")
    h.session.arm_results = [mavlink.MAV_RESULT_TEMPORARILY_REJECTED] * 100
    t0 = h.clock.monotonic()
    with pytest.raises(FlightAborted) as err:
        h.flight._arm()
    assert "TEMPORARILY_REJECTED" in str(err.value)
    assert 15.0 <= h.clock.monotonic() - t0 <= 17.5  # ARM_RETRY_S, then the reasons


def test_an_arm_refusal_without_reasons_says_only_the_result() -> None:
    h = Harness(PX4, "attitude")
    h.session.arm_result = 4
    with pytest.raises(FlightAborted) as err:
        h.flight._arm()
    assert str(err.value) == "arm rejected by the vehicle: MAV_RESULT_FAILED (4)"


def test_an_arm_refusal_keeps_the_last_five_reasons() -> None:
    h = Harness(PX4, "attitude")
    h.clock.advance(10.0)
    h.session.statustext.extend((9.5, 2, f"Preflight Fail: reason {i}") for i in range(8))
    h.session.arm_result = 4
    with pytest.raises(FlightAborted) as err:
        h.flight._arm()
    assert str(err.value).endswith("says: " + " | ".join(f"Preflight Fail: reason {i}" for i in range(3, 8)))


# -- the session: recent STATUSTEXT, the GCS heartbeat, PX4's EVENT -------------------------------------
class FakeTransport:
    """Bytes out collected with the clock's time; datagrams in from ``inbox``."""

    def __init__(self, clock: ManualClock, *, datagrams: bool = True) -> None:
        self.clock = clock
        self.datagrams = datagrams
        self.out: list[tuple[float, bytes]] = []
        self.inbox: deque[bytes] = deque()

    def send(self, data: bytes) -> None:
        self.out.append((self.clock.monotonic(), bytes(data)))

    def recv(self, timeout_s: float) -> bytes | None:
        return self.inbox.popleft() if self.inbox else None

    def close(self) -> None:
        pass


def _decoded(out: list[tuple[float, bytes]]) -> list[tuple[float, Any]]:
    codec = apm.MAVLink(None)
    return [(t, m) for t, data in out for m in (codec.parse_buffer(data) or [])]


def _vehicle_frames(*msgs: Any) -> bytes:
    codec = apm.MAVLink(None, srcSystem=1, srcComponent=1)
    return b"".join(bytes(m.pack(codec)) for m in msgs)


def test_poll_sends_one_gcs_heartbeat_per_second() -> None:
    clock = ManualClock()
    transport = FakeTransport(clock)
    session = MavlinkSession(transport, clock=clock)
    for _ in range(81):  # polls every 1/8 s for 10 s
        session.poll(0.0)
        clock.advance(0.125)
    beats = _decoded(transport.out)
    assert [t for t, _ in beats] == [float(k) for k in range(11)]  # at 0, 1, ..., 10 s: one a second
    for _, m in beats:
        assert m.get_type() == "HEARTBEAT"
        assert m.type == 6  # MAV_TYPE_GCS
        assert m.autopilot == 8  # MAV_AUTOPILOT_INVALID: a ground station flies nothing itself
        assert m.get_srcSystem() == 255
    assert session.heartbeats_sent == 11


def test_each_second_of_clock_advance_is_one_heartbeat_however_often_polled() -> None:
    clock = ManualClock()
    transport = FakeTransport(clock)
    session = MavlinkSession(transport, clock=clock)
    session.poll(0.0)
    for _ in range(5):
        clock.advance(1.0)
        session.poll(0.0)
        session.poll(0.0)  # a second poll at the same instant sends nothing more
    assert len(_decoded(transport.out)) == 6


def test_no_heartbeat_without_a_period() -> None:
    clock = ManualClock()
    transport = FakeTransport(clock)
    session = MavlinkSession(transport, clock=clock, heartbeat_period_s=None)
    for _ in range(30):
        session.poll(0.0)
        clock.advance(0.5)
    assert transport.out == []
    assert session.heartbeats_sent == 0


def test_recent_statustext_is_the_vehicles_warnings_since_a_time_in_order_of_last_saying() -> None:
    clock = ManualClock()
    transport = FakeTransport(clock)
    session = MavlinkSession(transport, clock=clock, heartbeat_period_s=None)
    hb = apm.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)  # a quadrotor, PX4
    transport.inbox.append(_vehicle_frames(hb))
    session.poll(0.0)
    for t, sev, text in ((1.0, 2, "old"), (5.0, 2, "PreArm: A"), (6.0, 6, "info only"), (7.0, 4, "PreArm: B"),
                         (8.0, 2, "PreArm: A")):  # fmt: skip
        clock.advance(t - clock.monotonic())
        transport.inbox.append(_vehicle_frames(apm.MAVLink_statustext_message(sev, text.encode())))
        session.poll(0.0)
    assert [text for _, _, text in session.statustext][-1] == "PreArm: A"
    assert session.recent_statustext(4.0) == ["PreArm: B", "PreArm: A"]  # NOTICE or worse; A said again last
    assert session.recent_statustext(4.0, mavlink.MAV_SEVERITY_INFO) == [
        "info only",
        "PreArm: B",
        "PreArm: A",
    ]
    assert session.recent_statustext(0.0) == ["old", "PreArm: B", "PreArm: A"]
    assert session.recent_statustext(7.5) == ["PreArm: A"]


def _event_payload(event_id: int, args: bytes) -> bytes:
    # wire order: id u32, event_time_boot_ms u32, sequence u16, destination_component u8,
    # destination_system u8, log_levels u8, arguments u8[40]
    return struct.pack("<IIHBBB40s", event_id, 123_456, 17, 190, 255, 0x44, args)


def test_event_fields_decode_a_hand_built_payload() -> None:
    args = bytes([7, 0, 0, 0, 3]) + bytes(35)
    payload = _event_payload(0x8A3F1122, args)
    assert len(payload) == 53
    assert _event_fields(payload) == (0x8A3F1122, args)
    trimmed = payload.rstrip(b"\x00")  # MAVLink 2 drops trailing zeros on the wire
    assert len(trimmed) < 53
    assert _event_fields(trimmed) == (0x8A3F1122, args)
    assert _event_fields(struct.pack("<I", 5) + bytes(9)) == (5, bytes(40))  # just the header fields


def _event_frame(event_id: int, args: bytes) -> bytes:
    """A MAVLink 2 frame of message 410 (not in gcs's dialect), from system 1: header, trimmed payload and
    a checksum (unknown messages cannot be checked: their CRC_EXTRA is not known)."""
    payload = _event_payload(event_id, args).rstrip(b"\x00")
    header = bytes([0xFD, len(payload), 0, 0, 9, 1, 1]) + struct.pack("<I", 410)[:3]
    return header + payload + b"\x00\x00"


@pytest.mark.parametrize("datagrams", [True, False], ids=["udp", "stream"])
def test_an_event_from_the_vehicle_is_recorded_with_its_id_and_arguments(datagrams: bool) -> None:
    clock = ManualClock()
    transport = FakeTransport(clock, datagrams=datagrams)
    session = MavlinkSession(transport, clock=clock, heartbeat_period_s=None)
    clock.advance(3.0)
    args = bytes([1, 2, 3]) + bytes(37)
    transport.inbox.append(_event_frame(0x01020304, args))
    session.poll(0.0)
    assert session.unknown == 1  # it did arrive, as a message of an unknown id
    assert list(session.events) == [(3.0, 0x01020304, args)]


def test_an_event_frame_is_counted_as_unknown_and_not_passed_on() -> None:
    clock = ManualClock()
    transport = FakeTransport(clock)
    session = MavlinkSession(transport, clock=clock, heartbeat_period_s=None)
    transport.inbox.append(_event_frame(0x01020304, bytes(40)))
    assert session.poll(0.0) == []
    assert session.unknown == 1
    assert session.bad_data == 0
