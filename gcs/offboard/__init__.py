"""Offboard flight: setpoints from the trajectory and flatness, and (to come) the flight executor."""

from gcs.offboard.setpoints import (
    OuterLoopGains,
    Setpoint,
    SetpointGenerator,
    attitude_target_message,
    position_target_message,
)

__all__ = [
    "OuterLoopGains",
    "Setpoint",
    "SetpointGenerator",
    "attitude_target_message",
    "position_target_message",
]
