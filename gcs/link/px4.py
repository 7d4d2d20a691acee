"""PX4: its flight-mode encoding and the procedures gcs flies it with (gcs.link.autopilot's ``Autopilot``).

Modes: HEARTBEAT ``custom_mode`` holds the main mode in bits 16–23 and the sub mode in 24–31. gcs flies PX4 in
OFFBOARD, which it enters only while setpoints already stream and leaves the moment they stop
(``COM_OF_LOSS_T``): the switch and the land command are sent while the flight streams (:class:`CommandStep`,
polled each tick). Before arming it is put in HOLD (after an offboard flight PX4 returns to OFFBOARD, where
it cannot arm without a stream — its pre-arm bit is "can arm in this mode"), also while gcs waits for
readiness. It takes off with NAV_TAKEOFF to its own ``MIS_TAKEOFF_ALT`` and holds in HOLD (AUTO.LOITER); it
lands with NAV_LAND (AUTO.LAND), which disarms on touchdown. It streams its telemetry by default (the rates
are asked anyway) and reports its estimator in ESTIMATOR_STATUS; its loss failsafe for the flight is
``COM_OBL_RC_ACT`` (gcs.link.flight_params), its fence ``GF_MAX_HOR_DIST`` / ``GF_MAX_VER_DIST``
(gcs.link.vehicle_fence).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from gcs.clock import Clock
from gcs.link import flight_params, mav, readiness, streams, vehicle_fence
from gcs.link.procedures import Arming, AttitudeLag, CommandStep, OffboardLoss
from gcs.mission.model import Fence

if TYPE_CHECKING:
    from gcs.link.session import MavlinkSession

MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED"}
AUTO_SUB = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND"}

OFFBOARD = (6, 0)
HOLD = (4, 3)
TAKEOFF = (4, 2)
LAND = (4, 6)


def custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


def decode(custom: int) -> tuple[int, int]:
    return (custom >> 16) & 0xFF, (custom >> 24) & 0xFF


def name(custom: int) -> str:
    """``OFFBOARD``, ``HOLD`` (AUTO.LOITER, as PX4 shows it), ``AUTO.TAKEOFF``, ..., ``UNKNOWN(main.sub)``."""
    main, sub = decode(custom)
    if main == 4:
        if sub == 3:
            return "HOLD"
        return f"AUTO.{AUTO_SUB.get(sub, sub)}"
    return MAIN.get(main, f"UNKNOWN({main}.{sub})")


# Offboard attitude setpoints: PX4 v1.15's multicopter attitude controller takes the quaternion and thrust
# and, of the body rates, only the yaw rate as feed-forward; roll and pitch follow a proportional law with
# these gains (1/s), so the tilt lags the setpoint by about 1/gain.
ATTITUDE_GAIN_PARAMS = ("MC_ROLL_P", "MC_PITCH_P")


def attitude_lag_s(gains_per_s: list[float]) -> float:
    """The tilt's first-order lag behind an attitude setpoint, from the roll and pitch P gains."""
    good = [g for g in gains_per_s if g > 0]
    return 1.0 / (sum(good) / len(good)) if good else 0.0


COM_OF_LOSS_T = flight_params.COM_OF_LOSS_T
DEFAULT_OF_LOSS_S = 1.0  # PX4's default COM_OF_LOSS_T
MPC_THR_HOVER = "MPC_THR_HOVER"
HOLD_RETRY_S = 2.0  # while waiting for readiness, HOLD is asked for this often
_CUSTOM = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_NO_POSITION = (math.nan,) * 3  # NAV_TAKEOFF / NAV_LAND params 5-7: latitude, longitude, altitude


class Px4ReadyCheck(readiness.ReadyCheck):
    """PX4's readiness; meanwhile a PX4 left in OFFBOARD by the last flight is asked for HOLD every
    ``HOLD_RETRY_S`` (in OFFBOARD without a stream it cannot arm; HOLD is accepted once it has a position
    estimate)."""

    def __init__(self, session: MavlinkSession, clock: Clock, since_s: float) -> None:
        super().__init__(session, since_s, px4=True, ardupilot=False)
        self.clock = clock
        self._next_hold_s = since_s

    def poll(self) -> list[str]:
        v = self.s.vehicle
        now = self.clock.monotonic()
        if v is not None and not v.armed and v.mode != "HOLD" and now >= self._next_hold_s:
            self._next_hold_s = now + HOLD_RETRY_S
            self.s.send_command(mav.MAV_CMD_DO_SET_MODE, _CUSTOM, *HOLD)
        return super().poll()


class Px4:
    """PX4's procedures for a flight, on ``session`` (gcs.link.autopilot.Autopilot)."""

    name = "PX4"
    offboard_mode = "OFFBOARD"
    hold_mode = "HOLD"
    holds_on_target = False  # HOLD holds by itself
    climbs_to_given_height = False  # NAV_TAKEOFF climbs to MIS_TAKEOFF_ALT
    hover_thrust_param = MPC_THR_HOVER

    def __init__(self, session: MavlinkSession, clock: Clock) -> None:
        self.s = session
        self.clock = clock

    # -- telemetry and readiness -------------------------------------------------------------------
    def flight_streams(self, *, attitude_target: bool) -> tuple[streams.Stream, ...]:
        return streams.flight_streams(attitude_target=attitude_target, ardupilot=False)

    def request_streams(self, monitor: streams.StreamMonitor) -> None:
        streams.request_streams(self.s, monitor, data_streams=False)

    def ask_again(self, monitor: streams.StreamMonitor, due: list[streams.Stream]) -> None:
        streams.ask_again(self.s, monitor, due, data_streams=False)

    def readiness(self, since_s: float) -> Px4ReadyCheck:
        return Px4ReadyCheck(self.s, self.clock, since_s)

    # -- parameters --------------------------------------------------------------------------------
    def offboard_loss(self, read: Callable[[str], float | None]) -> OffboardLoss:
        """``COM_OF_LOSS_T``: setpoints that stop this long put PX4 in its offboard-loss failsafe."""
        value = read(COM_OF_LOSS_T)
        return OffboardLoss(COM_OF_LOSS_T, DEFAULT_OF_LOSS_S if value is None else value, value is not None)

    def attitude_lag(self, read: Callable[[str], float | None]) -> AttitudeLag:
        gains = [read(name) for name in ATTITUDE_GAIN_PARAMS]
        return AttitudeLag(attitude_lag_s([g for g in gains if g is not None]), ATTITUDE_GAIN_PARAMS)

    def flight_param_changes(
        self, read: Callable[[str], float], out: flight_params.FlightParams, *, attitude: bool, failsafe: bool
    ) -> list[flight_params.Change]:
        return flight_params.px4_changes(read, out, failsafe=failsafe)

    def fence(self, fence: Fence, frame: str) -> vehicle_fence.VehicleFence:
        return vehicle_fence.px4_fence(fence, frame)

    # -- commanding --------------------------------------------------------------------------------
    def prepare_arm(self) -> None:
        """HOLD, confirmed (after a disarm PX4 may sit in OFFBOARD, where arming is refused)."""
        v = self.s.vehicle
        if v is None or v.mode != "HOLD":
            self.s.set_mode_px4(*HOLD)

    def arm(self) -> Arming:
        return Arming(self.s, self.clock)

    def take_off(self, height_m: float) -> None:
        """NAV_TAKEOFF to ``MIS_TAKEOFF_ALT`` above home, whatever ``height_m`` (param 7 would be AMSL)."""
        self.s.command(mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 4), *_NO_POSITION, name="takeoff")

    def engage(self) -> CommandStep:
        """DO_SET_MODE OFFBOARD while the setpoints stream, confirmed by the heartbeat."""
        return self._mode_step(OFFBOARD)

    def hold(self) -> None:
        self.s.set_mode_px4(*HOLD)

    def hold_streaming(self) -> CommandStep:
        return self._mode_step(HOLD)

    def land(self) -> None:
        self.s.command(mav.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, *_NO_POSITION, name="land")

    def land_streaming(self) -> CommandStep:
        """NAV_LAND while the final setpoint streams (in OFFBOARD a gap in them is a failsafe)."""
        return CommandStep(self.s, self.clock, mav.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, *_NO_POSITION),
                           "LAND", lambda v: v.mode == name(custom_mode(*LAND)))  # fmt: skip

    def restore_mode(self, custom: int) -> None:
        """The mode of before the flight (HOLD for OFFBOARD, which is never restored)."""
        main, sub = decode(custom)
        if (main, sub) == OFFBOARD:
            main, sub = HOLD
        v = self.s.vehicle
        if v is None or v.custom_mode != custom_mode(main, sub):
            self.s.set_mode_px4(main, sub)

    def _mode_step(self, mode: tuple[int, int]) -> CommandStep:
        want = name(custom_mode(*mode))
        return CommandStep(self.s, self.clock, mav.MAV_CMD_DO_SET_MODE, (_CUSTOM, *mode), want,
                           lambda v: v.mode == want)  # fmt: skip
