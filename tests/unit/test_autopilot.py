"""The autopilots' procedures (gcs.link.autopilot, gcs.link.px4, gcs.link.ardupilot, gcs.link.procedures)
against a recording session on a ManualClock: which autopilot a heartbeat picks, what each procedure sends
(commands and their parameters written out as MAVLink numbers here, not taken from the code), and the
steps the flight polls — a command re-sent until answered and confirmed by the heartbeat, arming asked
again while temporarily rejected."""

from __future__ import annotations

import itertools
import math
from collections import deque
from typing import Any

import pytest

from gcs.clock import ManualClock
from gcs.exitcode import ExitCode
from gcs.link.ardupilot import ArduPilot
from gcs.link.autopilot import Autopilot, autopilot_for
from gcs.link.errors import ArmRefused, CommandRejected, LinkError, UnsupportedAutopilot
from gcs.link.procedures import Arming, CommandStep
from gcs.link.px4 import Px4
from gcs.link.session import MavlinkSession, VehicleInfo

PX4_ID, ARDUPILOT_ID, GENERIC_ID = 12, 3, 0  # MAV_AUTOPILOT
NAV_TAKEOFF, NAV_LAND, DO_SET_MODE = 22, 21, 176  # MAV_CMD
ACCEPTED, TEMPORARILY_REJECTED, DENIED, FAILED = 0, 1, 2, 4  # MAV_RESULT
CUSTOM_MODE_ENABLED, ARMED = 1, 128  # MAV_MODE_FLAG
PX4_OFFBOARD, PX4_HOLD, PX4_LAND = 6 << 16, (4 << 16) | (3 << 24), (4 << 16) | (6 << 24)
AP_GUIDED, AP_LOITER, AP_LAND = 4, 5, 9


class RecordingSession:
    """The session calls the procedures make, recorded with the clock's time; answers as scripted."""

    recent_statustext = MavlinkSession.recent_statustext

    def __init__(self, clock: ManualClock, autopilot: int | None, custom_mode: int = 0) -> None:
        self.clock = clock
        self.vehicle = None if autopilot is None else VehicleInfo(1, 1, autopilot, 2, custom_mode=custom_mode)
        self.latest: dict[str, Any] = {}
        self.calls: list[tuple[float, str, tuple[Any, ...]]] = []
        self.ack: int | None = None  # what ack_for answers once the command was sent
        self.arm_results: list[int] = []  # refusals, one per arm, before it is accepted
        self.statustext: deque[tuple[float, int, str]] = deque()
        self.events: deque[tuple[float, int, bytes]] = deque()

    def _log(self, what: str, *args: Any) -> None:
        self.calls.append((self.clock.monotonic(), what, args))

    def kinds(self) -> list[str]:
        return [what for _, what, _ in self.calls]

    def command(self, command: int, *params: float, name: str | None = None, **kw: Any) -> int:
        self._log("command", command, *params)
        return ACCEPTED

    def send_command(self, command: int, *params: float) -> None:
        self._log("send_command", command, *params)

    def ack_for(self, command: int) -> int | None:
        sent = any(what == "send_command" and args[0] == command for _, what, args in self.calls)
        return self.ack if sent else None

    def set_mode_px4(self, main: int, sub: int = 0) -> None:
        self._log("set_mode_px4", main, sub)

    def set_mode_ardupilot(self, mode: int) -> None:
        self._log("set_mode_ardupilot", mode)

    def arm(self) -> None:
        self._log("arm")
        if self.arm_results:
            result = self.arm_results.pop(0)
            why = "TEMPORARILY_REJECTED" if result == TEMPORARILY_REJECTED else "FAILED"
            raise CommandRejected("arm", result, f"MAV_RESULT_{why}")
        assert self.vehicle is not None
        self.vehicle.base_mode |= ARMED


def _autopilot(autopilot: int, custom_mode: int = 0) -> tuple[Autopilot, RecordingSession, ManualClock]:
    clock = ManualClock()
    s = RecordingSession(clock, autopilot, custom_mode)
    return autopilot_for(s, clock), s, clock  # type: ignore[arg-type]


def _until(step: Any, clock: ManualClock, *, dt_s: float = 0.05, limit_s: float = 60.0) -> None:
    """Poll as the flight does between its telemetry reads: at the step's due time, or every ``dt_s``."""
    end = clock.monotonic() + limit_s
    while not step.poll():
        assert clock.monotonic() < end, "the step never finished"
        wait_s = step.due_s - clock.monotonic()
        clock.advance(min(wait_s, dt_s) if wait_s > 0 else dt_s)


# -- the heartbeat picks the autopilot ----------------------------------------------------------------
def test_the_heartbeat_picks_px4_or_ardupilot() -> None:
    px4, _, _ = _autopilot(PX4_ID)
    assert isinstance(px4, Px4)
    assert (px4.name, px4.offboard_mode, px4.hold_mode) == ("PX4", "OFFBOARD", "HOLD")
    assert not px4.holds_on_target
    assert not px4.climbs_to_given_height
    ap, _, _ = _autopilot(ARDUPILOT_ID)
    assert isinstance(ap, ArduPilot)
    assert (ap.name, ap.offboard_mode, ap.hold_mode) == ("ArduPilot", "GUIDED", "GUIDED")
    assert ap.holds_on_target
    assert ap.climbs_to_given_height


def test_another_autopilot_is_refused_with_its_number_and_no_vehicle_is_a_link_error() -> None:
    clock = ManualClock()
    with pytest.raises(UnsupportedAutopilot) as err:
        autopilot_for(RecordingSession(clock, GENERIC_ID), clock)  # type: ignore[arg-type]
    assert str(err.value) == ("this flight needs a PX4 (OFFBOARD) or ArduPilot (GUIDED) vehicle; the "
                              "heartbeat says autopilot 0")  # fmt: skip
    assert err.value.exit_code == ExitCode.PREFLIGHT
    with pytest.raises(LinkError, match="no vehicle yet"):
        autopilot_for(RecordingSession(clock, None), clock)  # type: ignore[arg-type]


# -- a command streamed through -----------------------------------------------------------------------
def _offboard_step(s: RecordingSession, clock: ManualClock) -> CommandStep:
    return CommandStep(s, clock, DO_SET_MODE, (CUSTOM_MODE_ENABLED, 6, 0), "OFFBOARD",  # type: ignore[arg-type]
                       lambda v: v.custom_mode == PX4_OFFBOARD)  # fmt: skip


def test_a_streamed_command_is_sent_at_once_and_again_every_half_second_until_answered() -> None:
    clock = ManualClock()
    s = RecordingSession(clock, PX4_ID, PX4_HOLD)
    step = _offboard_step(s, clock)
    for _ in range(30):  # 1.5 s of 50 ms ticks, unanswered
        assert not step.poll()
        clock.advance(0.05)
    sent = [t for t, what, _ in s.calls if what == "send_command"]
    assert sent[0] == 0.0
    assert all(0.5 < b - a <= 0.55 + 1e-9 for a, b in itertools.pairwise(sent))
    assert len(sent) == 3
    s.ack = ACCEPTED  # answered: no more re-sends, done once the heartbeat shows the mode
    for _ in range(20):
        assert not step.poll()
        clock.advance(0.05)
    assert len([c for c in s.calls if c[1] == "send_command"]) == 3
    assert s.vehicle is not None
    s.vehicle.custom_mode = PX4_OFFBOARD
    assert step.poll()


def test_a_refused_streamed_command_raises_with_its_name_and_result() -> None:
    clock = ManualClock()
    s = RecordingSession(clock, PX4_ID, PX4_HOLD)
    s.ack = DENIED
    step = _offboard_step(s, clock)
    assert not step.poll()  # sent
    with pytest.raises(CommandRejected) as err:
        step.poll()
    assert (err.value.command, err.value.result) == ("OFFBOARD", 2)
    assert err.value.result_name == "MAV_RESULT_DENIED"


def test_an_answer_to_an_earlier_command_is_not_this_ones() -> None:
    clock = ManualClock()
    s = RecordingSession(clock, PX4_ID, PX4_HOLD)
    s.latest["COMMAND_ACK"] = object()  # the ACK of the HOLD asked for before arming
    step = _offboard_step(s, clock)
    step.poll()
    assert "COMMAND_ACK" not in s.latest


# -- arming -------------------------------------------------------------------------------------------
def test_arming_is_asked_again_each_second_while_temporarily_rejected() -> None:
    clock = ManualClock()
    s = RecordingSession(clock, PX4_ID)
    s.arm_results = [TEMPORARILY_REJECTED] * 3
    _until(Arming(s, clock), clock)  # type: ignore[arg-type]
    tries = [t for t, what, _ in s.calls if what == "arm"]
    assert len(tries) == 4
    assert [b - a for a, b in itertools.pairwise(tries)] == pytest.approx([1.0] * 3, abs=1e-9)
    assert s.vehicle is not None
    assert s.vehicle.armed


def test_a_lasting_temporary_refusal_gives_up_after_15_s_with_the_vehicles_reasons() -> None:
    clock = ManualClock()
    clock.advance(100.0)
    s = RecordingSession(clock, PX4_ID)
    s.arm_results = [TEMPORARILY_REJECTED] * 100
    s.statustext.extend([(98.0, 2, "Preflight Fail: too early"),  # before the arm's second: not its reason
                         (99.5, 2, "Preflight Fail: Yaw estimate error"), (99.6, 6, "chatter")])  # fmt: skip
    s.events.extend([(99.2, 0x1234ABCD, b""), (99.9, 0x1234ABCD, b""), (50.0, 0x99, b"")])
    with pytest.raises(ArmRefused) as err:
        _until(Arming(s, clock), clock)  # type: ignore[arg-type]
    tries = [t for t, what, _ in s.calls if what == "arm"]
    assert len(tries) == 16  # at 0, 1, ..., 15 s: the last at the end of the window
    assert tries[-1] - 100.0 == pytest.approx(15.0, abs=1e-6)
    assert clock.monotonic() - 100.0 == pytest.approx(15.5, abs=1e-6)  # then half a second for the reasons
    assert str(err.value) == (
        "arm rejected by the vehicle: MAV_RESULT_TEMPORARILY_REJECTED (1); the vehicle says: Preflight Fail: "
        "Yaw estimate error; its EVENTs: 0x1234abcd"
    )
    assert err.value.result == TEMPORARILY_REJECTED
    assert isinstance(err.value, CommandRejected)


def test_another_refusal_is_not_asked_again() -> None:
    clock = ManualClock()
    s = RecordingSession(clock, ARDUPILOT_ID)
    s.arm_results = [FAILED, FAILED]
    with pytest.raises(ArmRefused, match=r"^arm rejected by the vehicle: MAV_RESULT_FAILED \(4\)$"):
        _until(Arming(s, clock), clock)  # type: ignore[arg-type]
    assert s.kinds().count("arm") == 1


# -- PX4 ----------------------------------------------------------------------------------------------
def _nan_or(x: float) -> Any:
    return "nan" if isinstance(x, float) and math.isnan(x) else x


def _commands(s: RecordingSession) -> list[tuple[str, tuple[Any, ...]]]:
    return [(what, tuple(_nan_or(a) for a in args)) for _, what, args in s.calls]


def test_px4_takes_off_to_its_own_height_and_lands_by_command() -> None:
    px4, s, _ = _autopilot(PX4_ID, PX4_HOLD)
    px4.take_off(2.5)  # param 7 would be AMSL: PX4 climbs to MIS_TAKEOFF_ALT
    px4.land()
    takeoff, land = _commands(s)
    assert takeoff == ("command", (NAV_TAKEOFF, *["nan"] * 7))
    assert land == ("command", (NAV_LAND, 0, 0, 0, *["nan"] * 4))


def test_px4_arms_in_hold_asked_only_when_not_in_it() -> None:
    px4, s, _ = _autopilot(PX4_ID, PX4_OFFBOARD)
    px4.prepare_arm()
    assert _commands(s) == [("set_mode_px4", (4, 3))]
    px4, s, _ = _autopilot(PX4_ID, PX4_HOLD)
    px4.prepare_arm()
    assert s.calls == []


def test_px4_switches_holds_and_lands_while_streaming() -> None:
    px4, s, _ = _autopilot(PX4_ID, PX4_HOLD)
    assert s.vehicle is not None
    for step, params, mode in (
        (px4.engage(), (CUSTOM_MODE_ENABLED, 6, 0), PX4_OFFBOARD),
        (px4.hold_streaming(), (CUSTOM_MODE_ENABLED, 4, 3), PX4_HOLD),
        (px4.land_streaming(), (0, 0, 0, *["nan"] * 4), PX4_LAND),
    ):
        assert step is not None
        s.calls.clear()
        s.vehicle.custom_mode = 0
        assert not step.poll()
        (what, args), = _commands(s)  # fmt: skip
        assert what == "send_command"
        assert args[1:] == params
        s.vehicle.custom_mode = mode  # the heartbeat shows it
        assert step.poll()


def test_px4_restores_the_mode_of_before_but_never_offboard() -> None:
    px4, s, _ = _autopilot(PX4_ID, PX4_LAND)
    px4.restore_mode(PX4_OFFBOARD)  # the last flight left it in OFFBOARD: HOLD instead
    assert _commands(s) == [("set_mode_px4", (4, 3))]
    px4, s, _ = _autopilot(PX4_ID, PX4_HOLD)
    px4.restore_mode(PX4_HOLD)
    assert s.calls == []


def test_px4_readiness_asks_for_hold_every_2_s_while_out_of_it_and_disarmed() -> None:
    px4, s, clock = _autopilot(PX4_ID, PX4_OFFBOARD)
    check = px4.readiness(clock.monotonic())
    for _ in range(100):  # 5 s
        check.poll()
        clock.advance(0.05)
    holds = [(t, args) for t, what, args in s.calls if what == "send_command"]
    assert [args for _, args in holds] == [(DO_SET_MODE, CUSTOM_MODE_ENABLED, 4, 3)] * 3
    assert [t for t, _ in holds] == pytest.approx([0.0, 2.0, 4.0], abs=0.06)
    assert s.vehicle is not None
    s.vehicle.base_mode |= ARMED  # armed (or in HOLD): nothing asked
    clock.advance(5.0)
    check.poll()
    assert len(s.calls) == 3


def test_px4_reads_its_offboard_loss_timeout_and_attitude_lag() -> None:
    px4, _, _ = _autopilot(PX4_ID)
    params = {"COM_OF_LOSS_T": 0.5, "MC_ROLL_P": 6.0, "MC_PITCH_P": 4.0}
    loss = px4.offboard_loss(params.get)
    assert loss is not None
    assert (loss.param, loss.timeout_s, loss.read) == ("COM_OF_LOSS_T", 0.5, True)
    none = px4.offboard_loss(lambda name: None)
    assert none is not None
    assert (none.timeout_s, none.read) == (1.0, False)  # PX4's default
    lag = px4.attitude_lag(params.get)
    assert lag is not None
    assert lag.lag_s == pytest.approx(1 / 5.0)  # the gains' mean
    assert lag.params == ("MC_ROLL_P", "MC_PITCH_P")


# -- ArduPilot ----------------------------------------------------------------------------------------
def test_ardupilot_takes_off_to_the_height_it_is_given_and_lands_in_land() -> None:
    ap, s, _ = _autopilot(ARDUPILOT_ID, AP_GUIDED)
    ap.prepare_arm()
    ap.take_off(2.5)
    ap.land()
    assert _commands(s) == [
        ("set_mode_ardupilot", (AP_GUIDED,)),
        ("command", (NAV_TAKEOFF, 0, 0, 0, "nan", "nan", "nan", 2.5)),
        ("set_mode_ardupilot", (AP_LAND,)),
    ]


def test_ardupilot_follows_at_once_and_holds_in_guided() -> None:
    ap, s, _ = _autopilot(ARDUPILOT_ID, AP_LOITER)
    assert ap.engage() is None
    assert ap.hold_streaming() is None
    assert ap.land_streaming() is None
    assert ap.offboard_loss(lambda name: 1.0) is None
    assert ap.attitude_lag(lambda name: 1.0) is None
    ap.hold()
    assert _commands(s) == [("set_mode_ardupilot", (AP_GUIDED,))]
    assert s.vehicle is not None
    s.vehicle.custom_mode = AP_GUIDED
    ap.hold()  # already there: nothing more
    ap.restore_mode(AP_GUIDED)
    assert len(s.calls) == 1
    ap.restore_mode(AP_LOITER)
    assert _commands(s)[-1] == ("set_mode_ardupilot", (AP_LOITER,))
