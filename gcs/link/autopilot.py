"""One protocol for the autopilots gcs flies, one module for each: PX4 (gcs.link.px4) and ArduCopter
(gcs.link.ardupilot), chosen from the vehicle's heartbeat by :func:`autopilot_for`.

The flight (gcs.offboard) composes these steps and knows no MAVLink number: which mode follows setpoints,
how the vehicle is armed, taken off, held and landed, the telemetry it is asked for, what readiness means on
it, the parameters set for the flight and the fence's. Blocking procedures (a mode set before arming, the
take-off command) wait for their ACK and heartbeat in the session; those the flight must keep streaming
through (PX4's OFFBOARD switch, HOLD and LAND while in OFFBOARD) are :class:`~gcs.link.procedures.Step`\\ s
it polls every tick, and so is arming (polled between the flight's telemetry reads while it retries).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

from gcs.clock import Clock
from gcs.link import ardupilot, px4
from gcs.link.errors import LinkError, UnsupportedAutopilot
from gcs.link.flight_params import Change, FlightParams
from gcs.link.procedures import AttitudeLag, OffboardLoss, Step
from gcs.link.streams import Stream, StreamMonitor
from gcs.link.vehicle_fence import VehicleFence
from gcs.mission.model import Fence

if TYPE_CHECKING:
    from gcs.link.session import MavlinkSession

ReadParam = Callable[[str], float | None]  # a parameter's value, None when the vehicle does not answer


class ReadyCheck(Protocol):
    def poll(self) -> list[str]:
        """What the vehicle still lacks before it can arm (empty: ready); sends what the autopilot needs
        meanwhile (PX4: HOLD)."""
        ...


class Autopilot(Protocol):
    """What a flight needs of an autopilot. Mode names are the session's (``VehicleInfo.mode``)."""

    name: str  # "PX4", "ArduPilot": the flight summary's autopilot
    offboard_mode: str  # the mode in which it follows gcs's setpoints: OFFBOARD, GUIDED
    hold_mode: str  # the mode it holds in by itself: after its take-off, and a --no-land hold
    holds_on_target: bool  # it holds on a position-only target gcs sends (ArduPilot: LOITER follows sticks)
    climbs_to_given_height: bool  # take_off's height is the one it climbs to (PX4: its own MIS_TAKEOFF_ALT)
    hover_thrust_param: str  # its hover thrust (0..1), the thrust model's first guess

    # -- telemetry and readiness -------------------------------------------------------------------
    def flight_streams(self, *, attitude_target: bool) -> tuple[Stream, ...]:
        """The messages a flight asks this autopilot for (gcs.link.streams)."""
        ...

    def request_streams(self, monitor: StreamMonitor) -> None:
        """Ask for every stream of ``monitor`` (blocking briefly for each answer; refusals noted in it)."""
        ...

    def ask_again(self, monitor: StreamMonitor, due: list[Stream]) -> None:
        """Ask again for the short streams ``due``, without waiting (the flight may be streaming)."""
        ...

    def readiness(self, since_s: float) -> ReadyCheck:
        """The readiness check the flight polls while it waits, from ``since_s`` (the flight clock) on."""
        ...

    # -- parameters --------------------------------------------------------------------------------
    def offboard_loss(self, read: ReadParam) -> OffboardLoss | None:
        """How long setpoints may stop before its offboard-loss failsafe (bounds the period), or None."""
        ...

    def attitude_lag(self, read: ReadParam) -> AttitudeLag | None:
        """How late its tilt follows an attitude setpoint, or None when it does not lag."""
        ...

    def flight_param_changes(
        self, read: Callable[[str], float], out: FlightParams, *, attitude: bool, failsafe: bool
    ) -> list[Change]:
        """The parameters the flight sets (gcs.link.flight_params); what was read goes into ``out``."""
        ...

    def fence(self, fence: Fence, frame: str) -> VehicleFence:
        """The parameters that put (part of) the mission's ``fence`` on it (gcs.link.vehicle_fence)."""
        ...

    # -- commanding --------------------------------------------------------------------------------
    def prepare_arm(self) -> None:
        """The mode it arms in, confirmed (PX4 HOLD, ArduPilot GUIDED)."""
        ...

    def arm(self) -> Step:
        """Arming, retried while temporarily rejected; raises ArmRefused with the vehicle's reasons."""
        ...

    def take_off(self, height_m: float) -> None:
        """The take-off command, acknowledged (to ``height_m`` above where it stands, if
        ``climbs_to_given_height``)."""
        ...

    def engage(self) -> Step | None:
        """Into ``offboard_mode`` while the setpoints stream; None when it follows them at once."""
        ...

    def hold(self) -> None:
        """Stop where it is (blocking): its hold mode (then a position-only target, if
        ``holds_on_target``)."""
        ...

    def hold_streaming(self) -> Step | None:
        """Into ``hold_mode`` while the final setpoint keeps streaming; None when the target is the hold."""
        ...

    def land(self) -> None:
        """The land command or mode (blocking); it disarms on touchdown."""
        ...

    def land_streaming(self) -> Step | None:
        """The land command while the final setpoint keeps streaming in ``offboard_mode``; None when it
        lands by :meth:`land` whatever the mode."""
        ...

    def restore_mode(self, custom_mode: int) -> None:
        """Back to the mode its heartbeat showed before the flight (``custom_mode``), when not in it."""
        ...


def autopilot_for(session: MavlinkSession, clock: Clock) -> Autopilot:
    """The procedures for the autopilot ``session``'s vehicle heartbeat names."""
    v = session.vehicle
    if v is None:
        raise LinkError("no vehicle yet: wait for its heartbeat first")
    if v.is_px4:
        return px4.Px4(session, clock)
    if v.is_ardupilot:
        return ardupilot.ArduPilot(session, clock)
    raise UnsupportedAutopilot(v.autopilot)
