"""ArduCopter: its flight modes and the procedures gcs flies it with (gcs.link.autopilot's ``Autopilot``).

Modes: HEARTBEAT ``custom_mode`` is the mode number itself (ArduCopter's mode.h). gcs flies ArduPilot in
GUIDED: SET_POSITION_TARGET_LOCAL_NED (position, velocity and acceleration feed-forward, yaw, yaw rate) or,
with ``GUID_OPTIONS`` bit 3 set for the flight, SET_ATTITUDE_TARGET with a normalised thrust
(gcs.link.flight_params). GUIDED follows targets at once, so it is entered before arming. It takes off with
MAV_CMD_NAV_TAKEOFF (the altitude in param 7: ArduPilot has no takeoff-altitude parameter), holds in GUIDED
on a position-only target (LOITER follows the pilot's sticks) and lands in LAND, which disarms on
touchdown. It streams nothing but HEARTBEAT until asked (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM for what
it refuses) and reports its EKF in EKF_STATUS_REPORT; its loss failsafes for the flight are
``FS_GCS_ENABLE`` and ``GUID_TIMEOUT``, its fence ``FENCE_*`` (gcs.link.vehicle_fence).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from gcs.clock import Clock
from gcs.link import flight_params, mav, readiness, streams, vehicle_fence
from gcs.link.procedures import Arming
from gcs.mission.model import Fence

if TYPE_CHECKING:
    from gcs.link.session import MavlinkSession

COPTER_MODES = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 7: "CIRCLE",
    9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE", 16: "POSHOLD", 17: "BRAKE", 18: "THROW",
    19: "AVOID_ADSB", 20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG",
    25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL", 28: "TURTLE",
}  # fmt: skip

GUIDED = 4
LOITER = 5
LAND = 9


def name(custom_mode: int) -> str:
    return COPTER_MODES.get(custom_mode, f"UNKNOWN({custom_mode})")


class ArduPilot:
    """ArduCopter's procedures for a flight, on ``session`` (gcs.link.autopilot.Autopilot)."""

    name = "ArduPilot"
    offboard_mode = "GUIDED"
    hold_mode = "GUIDED"
    holds_on_target = True  # in GUIDED, on a position-only target
    climbs_to_given_height = True  # NAV_TAKEOFF's param 7
    hover_thrust_param = flight_params.MOT_THST_HOVER

    def __init__(self, session: MavlinkSession, clock: Clock) -> None:
        self.s = session
        self.clock = clock

    # -- telemetry and readiness -------------------------------------------------------------------
    def flight_streams(self, *, attitude_target: bool) -> tuple[streams.Stream, ...]:
        return streams.flight_streams(attitude_target=attitude_target, ardupilot=True)

    def request_streams(self, monitor: streams.StreamMonitor) -> None:
        streams.request_streams(self.s, monitor, data_streams=True)

    def ask_again(self, monitor: streams.StreamMonitor, due: list[streams.Stream]) -> None:
        streams.ask_again(self.s, monitor, due, data_streams=True)

    def readiness(self, since_s: float) -> readiness.ReadyCheck:
        return readiness.ReadyCheck(self.s, since_s, px4=False, ardupilot=True)

    # -- parameters --------------------------------------------------------------------------------
    def offboard_loss(self, read: Callable[[str], float | None]) -> None:
        """None: GUIDED has no offboard-loss timeout that bounds the period (``GUID_TIMEOUT`` only stops its
        extrapolation of the last target; gcs.link.flight_params)."""
        return None

    def attitude_lag(self, read: Callable[[str], float | None]) -> None:
        """None: ArduCopter takes the attitude target's rates as feed-forward; its tilt does not lag."""
        return None

    def flight_param_changes(
        self, read: Callable[[str], float], out: flight_params.FlightParams, *, attitude: bool, failsafe: bool
    ) -> list[flight_params.Change]:
        return flight_params.ardupilot_changes(read, out, attitude=attitude, failsafe=failsafe)

    def fence(self, fence: Fence, frame: str) -> vehicle_fence.VehicleFence:
        return vehicle_fence.ardupilot_fence(fence, frame)

    # -- commanding --------------------------------------------------------------------------------
    def prepare_arm(self) -> None:
        """GUIDED, confirmed: it arms there and follows targets at once."""
        self.s.set_mode_ardupilot(GUIDED)

    def arm(self) -> Arming:
        return Arming(self.s, self.clock)

    def take_off(self, height_m: float) -> None:
        """NAV_TAKEOFF to ``height_m`` above where it stands (param 7)."""
        self.s.command(
            mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, height_m, name="takeoff"
        )

    def engage(self) -> None:
        """None: GUIDED, entered before arming, follows targets at once."""
        return None

    def hold(self) -> None:
        """GUIDED (unless in it); the flight then sends the position-only target."""
        v = self.s.vehicle
        if v is None or v.custom_mode != GUIDED:
            self.s.set_mode_ardupilot(GUIDED)

    def hold_streaming(self) -> None:
        """None: the hold is the position-only target already sent."""
        return None

    def land(self) -> None:
        """LAND, confirmed (it disarms on touchdown)."""
        self.s.set_mode_ardupilot(LAND)

    def land_streaming(self) -> None:
        """None: it lands by a mode change, nothing to keep streaming through."""
        return None

    def restore_mode(self, custom: int) -> None:
        v = self.s.vehicle
        if v is None or v.custom_mode != custom:
            self.s.set_mode_ardupilot(custom)
