"""Whether a vehicle is ready to arm, from its own messages — never from a fixed wait.

Both autopilots need tens of seconds after boot (the estimator aligning, the GPS fixing: about 40 s for
ArduCopter and PX4 SITL). What gcs waits for:

- a position estimate: LOCAL_POSITION_NED arriving (its rate is the stream monitor's business);
- the pre-arm checks: SYS_STATUS's ``MAV_SYS_STATUS_PREARM_CHECK`` health bit. ArduPilot sets it present and
  enabled and reports health; PX4 v1.15 sets only the health bit, so on PX4 the bit is read whatever the
  present bit says; a vehicle that reports neither (no SYS_STATUS, or the bit never present on a non-PX4)
  is not held back by it;
- ArduPilot's EKF: EKF_STATUS_REPORT with attitude, horizontal/vertical velocity and an absolute horizontal
  position (the "EKF3 IMU0 is using GPS" moment), not in constant-position mode;
- PX4's estimator, when it sends ESTIMATOR_STATUS: the same solution flags.

``missing`` names what is still missing, each with the vehicle's own latest reason where it gave one;
:class:`ReadyCheck` asks it of one vehicle each time the flight looks (an autopilot may add what it needs
done meanwhile: gcs.link.px4).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link import mav

if TYPE_CHECKING:
    from gcs.link.session import MavlinkSession

PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
EKF_NEEDED = (
    mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_VELOCITY_VERT | mavlink.EKF_POS_HORIZ_ABS
    | mavlink.EKF_POS_VERT_ABS
)  # fmt: skip
EKF_BAD = mavlink.EKF_CONST_POS_MODE | mavlink.EKF_UNINITIALIZED
ESTIMATOR_NEEDED = (
    mavlink.ESTIMATOR_ATTITUDE | mavlink.ESTIMATOR_VELOCITY_HORIZ | mavlink.ESTIMATOR_VELOCITY_VERT
    | mavlink.ESTIMATOR_POS_HORIZ_ABS | mavlink.ESTIMATOR_POS_VERT_ABS
)  # fmt: skip
PREARM_PREFIXES = ("PreArm", "Arm:", "Preflight", "Arming denied")  # "Preflight Fail: …" too


def prearm_ok(sys_status: Any, *, px4: bool) -> bool | None:
    """The pre-arm bit's verdict, or None when the vehicle does not report it."""
    if sys_status is None:
        return None
    present = bool(sys_status.onboard_control_sensors_present & PREARM)
    health = bool(sys_status.onboard_control_sensors_health & PREARM)
    if present or px4:
        return health
    return None


def missing(latest: dict[str, Any], statustext: list[str], *, px4: bool, ardupilot: bool) -> list[str]:
    """What the vehicle still lacks before it can arm (empty: ready)."""
    out = []
    if latest.get("LOCAL_POSITION_NED") is None:
        out.append("a position estimate (LOCAL_POSITION_NED)")
    ekf = latest.get("EKF_STATUS_REPORT")
    if ardupilot and ekf is not None and ((ekf.flags & EKF_NEEDED) != EKF_NEEDED or ekf.flags & EKF_BAD):
        out.append(f"the EKF's position solution (EKF_STATUS_REPORT flags 0x{int(ekf.flags):x})")
    est = latest.get("ESTIMATOR_STATUS")
    if px4 and est is not None and (est.flags & ESTIMATOR_NEEDED) != ESTIMATOR_NEEDED:
        out.append(f"the estimator's position solution (ESTIMATOR_STATUS flags 0x{int(est.flags):x})")
    if prearm_ok(latest.get("SYS_STATUS"), px4=px4) is False:
        why = [t for t in statustext if t.startswith(PREARM_PREFIXES)]
        out.append("the pre-arm checks" + (f" ({why[-1]})" if why else ""))
    return out


class ReadyCheck:
    """One vehicle's readiness, looked at by the flight while it waits: :meth:`poll` is what it still lacks,
    the reasons from its STATUSTEXTs since a minute before ``since_s``."""

    def __init__(self, session: MavlinkSession, since_s: float, *, px4: bool, ardupilot: bool) -> None:
        self.s = session
        self.since_s = since_s
        self.px4 = px4
        self.ardupilot = ardupilot

    def poll(self) -> list[str]:
        texts = self.s.recent_statustext(self.since_s - 60.0, mav.MAV_SEVERITY_INFO)
        return missing(self.s.latest, texts, px4=self.px4, ardupilot=self.ardupilot)
