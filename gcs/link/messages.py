"""The messages gcs sends that are not commands: setpoints, TIMESYNC, REQUEST_DATA_STREAM.

Plain numbers in, a pymavlink message out (``session.send`` packs it): the flight (gcs.offboard) builds its
setpoints in the MAVLink frames (world NED, body FRD, quaternion w, x, y, z) and hands them here, so it needs
no dialect of its own.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

# SET_POSITION_TARGET_LOCAL_NED type_mask: use position, velocity, acceleration, yaw and yaw rate (bit 512,
# "force", must stay clear: PX4 rejects it).
POSITION_MASK_ALL: Final[int] = 0
# Position only, yaw (or not): velocity, acceleration and yaw rate ignored — a hold with nothing to
# extrapolate (ArduPilot's GUIDED integrates a velocity/acceleration target until GUID_TIMEOUT).
POSITION_MASK_HOLD: Final[int] = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)  # fmt: skip
POSITION_MASK_NO_YAW: Final[int] = mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
# SET_ATTITUDE_TARGET type_mask: use body rates, thrust and attitude (no bit set).
ATTITUDE_MASK_ALL: Final[int] = 0


def _floats(xs: Iterable[Any]) -> list[float]:
    return [float(x) for x in xs]


def attitude_target(
    q_wxyz: Iterable[float],
    body_rate_frd_radps: Iterable[float],
    thrust_norm: float,
    time_boot_ms: int,
    target_system: int,
    target_component: int,
) -> Any:
    """SET_ATTITUDE_TARGET (82) with attitude (FRD → NED), body-rate feed-forward and normalised thrust."""
    return mavlink.MAVLink_set_attitude_target_message(
        time_boot_ms & 0xFFFFFFFF, target_system, target_component, ATTITUDE_MASK_ALL, _floats(q_wxyz),
        *_floats(body_rate_frd_radps), thrust_norm,
    )  # fmt: skip


def position_target(
    pos_ned_m: Iterable[float],
    vel_ned_mps: Iterable[float],
    acc_ned_mps2: Iterable[float],
    yaw_rad: float,
    yaw_rate_radps: float,
    time_boot_ms: int,
    target_system: int,
    target_component: int,
) -> Any:
    """SET_POSITION_TARGET_LOCAL_NED (84) with position, velocity and acceleration, yaw and yaw rate, all used
    (the vehicle's local frame)."""
    return mavlink.MAVLink_set_position_target_local_ned_message(
        time_boot_ms & 0xFFFFFFFF, target_system, target_component, mavlink.MAV_FRAME_LOCAL_NED,
        POSITION_MASK_ALL, *_floats(pos_ned_m), *_floats(vel_ned_mps), *_floats(acc_ned_mps2), yaw_rad,
        yaw_rate_radps,
    )  # fmt: skip


def position_hold(
    pos_ned_m: Iterable[float],
    yaw_rad: float | None,
    time_boot_ms: int,
    target_system: int,
    target_component: int,
) -> Any:
    """SET_POSITION_TARGET_LOCAL_NED with the position alone (and the yaw, when given): a hold."""
    mask = POSITION_MASK_HOLD | (POSITION_MASK_NO_YAW if yaw_rad is None else 0)
    return mavlink.MAVLink_set_position_target_local_ned_message(
        time_boot_ms & 0xFFFFFFFF, target_system, target_component, mavlink.MAV_FRAME_LOCAL_NED, mask,
        *_floats(pos_ned_m), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0 if yaw_rad is None else yaw_rad, 0.0,
    )  # fmt: skip


def timesync_request(now_ns: int) -> Any:
    """TIMESYNC asking the vehicle for its time: tc1 0, ts1 our time (the answer carries it back)."""
    return mavlink.MAVLink_timesync_message(0, now_ns)


def request_data_stream(target_system: int, target_component: int, stream_id: int, rate_hz: int) -> Any:
    """REQUEST_DATA_STREAM starting ``stream_id`` (a MAV_DATA_STREAM group) at ``rate_hz``."""
    return mavlink.MAVLink_request_data_stream_message(target_system, target_component, stream_id, rate_hz, 1)
