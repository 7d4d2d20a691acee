"""Readiness to arm from the vehicle's own messages: SYS_STATUS's pre-arm bit, the EKF and estimator flags."""

from __future__ import annotations

from collections import deque
from types import SimpleNamespace
from typing import Any

from gcs.link.readiness import missing, prearm_ok
from gcs.link.session import MavlinkSession

# MAVLink bit values, written out (common.xml / ardupilotmega.xml)
PREARM_BIT = 1 << 28  # MAV_SYS_STATUS_PREARM_CHECK
GYRO = 1  # MAV_SYS_STATUS_SENSOR_3D_GYRO
EKF_ATTITUDE, EKF_VEL_H, EKF_VEL_V, EKF_POS_H_ABS, EKF_POS_V_ABS = 1, 2, 4, 16, 32
EKF_CONST_POS_MODE, EKF_UNINITIALIZED = 128, 1024
EKF_GOOD = EKF_ATTITUDE | EKF_VEL_H | EKF_VEL_V | EKF_POS_H_ABS | EKF_POS_V_ABS
EST_ATTITUDE, EST_VEL_H, EST_VEL_V, EST_POS_H_ABS, EST_POS_V_ABS = 1, 2, 4, 16, 32
EST_GOOD = EST_ATTITUDE | EST_VEL_H | EST_VEL_V | EST_POS_H_ABS | EST_POS_V_ABS


def _sys_status(present: int = 0, enabled: int = 0, health: int = 0) -> SimpleNamespace:
    return SimpleNamespace(onboard_control_sensors_present=present, onboard_control_sensors_enabled=enabled,
                           onboard_control_sensors_health=health)  # fmt: skip


def _latest(**msgs: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"LOCAL_POSITION_NED": SimpleNamespace(x=0.0, y=0.0, z=0.0)}
    out.update(msgs)
    return out


def test_px4_with_only_the_health_bit_is_ready() -> None:
    latest = _latest(SYS_STATUS=_sys_status(present=GYRO, enabled=GYRO, health=GYRO | PREARM_BIT),
                     ESTIMATOR_STATUS=SimpleNamespace(flags=EST_GOOD))  # fmt: skip
    assert prearm_ok(latest["SYS_STATUS"], px4=True) is True
    assert missing(latest, [], px4=True, ardupilot=False) == []


def test_px4_without_the_health_bit_waits_for_the_prearm_checks_with_the_latest_reason() -> None:
    latest = _latest(SYS_STATUS=_sys_status(present=GYRO, enabled=GYRO, health=GYRO))
    texts = ["Preflight Fail: ekf2 missing data", "Takeoff detected", "PreArm: Hardware safety switch",
             "Preflight Fail: Accel uncalibrated", "[logger] file: log.ulg"]  # fmt: skip
    assert prearm_ok(latest["SYS_STATUS"], px4=True) is False
    out = missing(latest, texts, px4=True, ardupilot=False)
    assert out == ["the pre-arm checks (Preflight Fail: Accel uncalibrated)"]  # the latest reason, not others


def test_the_prearm_checks_are_listed_without_a_reason_when_the_vehicle_gave_none() -> None:
    latest = _latest(SYS_STATUS=_sys_status())
    assert missing(latest, ["Takeoff detected", "armed by the pilot"], px4=True, ardupilot=False) == [
        "the pre-arm checks"
    ]


def test_ardupilot_present_and_enabled_without_health_is_not_ready() -> None:
    bits = PREARM_BIT | GYRO
    latest = _latest(SYS_STATUS=_sys_status(present=bits, enabled=bits, health=GYRO),
                     EKF_STATUS_REPORT=SimpleNamespace(flags=EKF_GOOD))  # fmt: skip
    assert prearm_ok(latest["SYS_STATUS"], px4=False) is False
    out = missing(latest, ["PreArm: Need Position Estimate", "PreArm: Throttle below failsafe"],
                  px4=False, ardupilot=True)  # fmt: skip
    assert out == ["the pre-arm checks (PreArm: Throttle below failsafe)"]
    healthy = _sys_status(present=PREARM_BIT, enabled=PREARM_BIT, health=PREARM_BIT)
    assert missing(_latest(SYS_STATUS=healthy, EKF_STATUS_REPORT=SimpleNamespace(flags=EKF_GOOD)), [],
                   px4=False, ardupilot=True) == []  # fmt: skip


def test_a_non_px4_vehicle_that_does_not_report_the_bit_is_not_held_back() -> None:
    latest = _latest(SYS_STATUS=_sys_status(present=GYRO, enabled=GYRO, health=0))  # no pre-arm bit at all
    assert prearm_ok(latest["SYS_STATUS"], px4=False) is None
    assert missing(latest, ["PreArm: something"], px4=False, ardupilot=True) == []
    assert prearm_ok(None, px4=True) is None  # no SYS_STATUS at all
    assert missing(_latest(), [], px4=True, ardupilot=False) == []


def test_no_position_estimate_is_listed() -> None:
    out = missing({}, [], px4=True, ardupilot=False)
    assert len(out) == 1
    assert "LOCAL_POSITION_NED" in out[0]


def test_an_incomplete_ekf_solution_is_listed_with_its_flags() -> None:
    for lacking in (EKF_ATTITUDE, EKF_VEL_H, EKF_VEL_V, EKF_POS_H_ABS):
        flags = EKF_GOOD & ~lacking
        out = missing(_latest(EKF_STATUS_REPORT=SimpleNamespace(flags=flags)), [], px4=False, ardupilot=True)
        assert out == [f"the EKF's position solution (EKF_STATUS_REPORT flags 0x{flags:x})"], lacking


def test_an_ekf_in_constant_position_mode_or_uninitialised_is_listed() -> None:
    for bad in (EKF_CONST_POS_MODE, EKF_UNINITIALIZED):
        flags = EKF_GOOD | bad  # every solution flag set, and still not usable
        out = missing(_latest(EKF_STATUS_REPORT=SimpleNamespace(flags=flags)), [], px4=False, ardupilot=True)
        assert out == [f"the EKF's position solution (EKF_STATUS_REPORT flags 0x{flags:x})"]
    assert (
        missing(_latest(EKF_STATUS_REPORT=SimpleNamespace(flags=EKF_GOOD | 8)), [], px4=False, ardupilot=True)
        == []
    )  # a relative horizontal position besides: fine


def test_an_incomplete_px4_estimator_solution_is_listed() -> None:
    flags = EST_GOOD & ~EST_POS_H_ABS
    out = missing(_latest(ESTIMATOR_STATUS=SimpleNamespace(flags=flags)), [], px4=True, ardupilot=False)
    assert out == [f"the estimator's position solution (ESTIMATOR_STATUS flags 0x{flags:x})"]
    assert missing(_latest(ESTIMATOR_STATUS=SimpleNamespace(flags=EST_GOOD)), [], px4=True,
                   ardupilot=False) == []  # fmt: skip


def test_each_autopilot_is_judged_by_its_own_estimator_message() -> None:
    bad_ekf = SimpleNamespace(flags=0)
    assert missing(_latest(EKF_STATUS_REPORT=bad_ekf), [], px4=True, ardupilot=False) == []
    assert missing(_latest(ESTIMATOR_STATUS=bad_ekf), [], px4=False, ardupilot=True) == []


def test_everything_missing_is_listed_together() -> None:
    latest = {"SYS_STATUS": _sys_status(present=PREARM_BIT), "EKF_STATUS_REPORT": SimpleNamespace(flags=0)}
    out = missing(latest, ["Arm: Radio failsafe on"], px4=False, ardupilot=True)
    assert len(out) == 3
    assert "LOCAL_POSITION_NED" in out[0]
    assert "EKF_STATUS_REPORT flags 0x0" in out[1]
    assert out[2] == "the pre-arm checks (Arm: Radio failsafe on)"


def _reasons_since(statustext: list[tuple[float, int, str]], since_s: float) -> list[str]:
    """What wait_ready hands to ``missing``: the session's recent STATUSTEXTs (its own method, over a
    session holding only these texts), INFO or worse."""
    holder = SimpleNamespace(statustext=deque(statustext))
    return MavlinkSession.recent_statustext(holder, since_s, 6)  # type: ignore[arg-type]


def test_the_reason_shown_is_the_one_the_vehicle_said_last() -> None:
    crit = 2  # MAV_SEVERITY_CRITICAL, ArduPilot's PreArm severity
    texts = _reasons_since([(0.0, crit, "PreArm: Need Position Estimate"),
                            (0.0, crit, "PreArm: Throttle below failsafe"),  # fixed after this
                            (30.0, crit, "PreArm: Need Position Estimate")], -60.0)  # fmt: skip
    healthless = _sys_status(present=PREARM_BIT, enabled=PREARM_BIT, health=0)
    out = missing(_latest(SYS_STATUS=healthless), texts, px4=False, ardupilot=True)
    assert out == ["the pre-arm checks (PreArm: Need Position Estimate)"]


def test_the_reason_shown_is_the_latest_new_one() -> None:
    # (what does work today: a reason said once, after the others, is the one shown)
    crit = 2
    said = [(0.0, crit, "PreArm: Need Position Estimate"), (5.0, crit, "PreArm: Compass not calibrated")]
    texts = _reasons_since(said, -60.0)
    out = missing(_latest(SYS_STATUS=_sys_status(present=PREARM_BIT)), texts, px4=False, ardupilot=True)
    assert out == ["the pre-arm checks (PreArm: Compass not calibrated)"]
