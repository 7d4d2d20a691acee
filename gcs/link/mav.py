"""The MAVLink numbers gcs uses, by name: commands, results, flags and enums, from pymavlink's dialect.

One place for them, so no module of gcs writes a command or a result as a bare number (``command(22, …)``)
and a reader sees which command is meant. ``ardupilotmega`` is ``common`` plus ArduPilot's own messages;
every value here is ``common``'s. Typed ``int`` (the generated dialect is untyped).
"""

from __future__ import annotations

from typing import Final

from pymavlink.dialects.v20 import ardupilotmega as dialect

# MAV_CMD: the commands gcs sends (COMMAND_LONG)
MAV_CMD_NAV_TAKEOFF: Final[int] = dialect.MAV_CMD_NAV_TAKEOFF
MAV_CMD_NAV_LAND: Final[int] = dialect.MAV_CMD_NAV_LAND
MAV_CMD_DO_SET_MODE: Final[int] = dialect.MAV_CMD_DO_SET_MODE
MAV_CMD_COMPONENT_ARM_DISARM: Final[int] = dialect.MAV_CMD_COMPONENT_ARM_DISARM
MAV_CMD_SET_MESSAGE_INTERVAL: Final[int] = dialect.MAV_CMD_SET_MESSAGE_INTERVAL

# MAV_RESULT: the answers (COMMAND_ACK)
MAV_RESULT_ACCEPTED: Final[int] = dialect.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED: Final[int] = dialect.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_DENIED: Final[int] = dialect.MAV_RESULT_DENIED
MAV_RESULT_FAILED: Final[int] = dialect.MAV_RESULT_FAILED
MAV_RESULT_IN_PROGRESS: Final[int] = dialect.MAV_RESULT_IN_PROGRESS

# COMPONENT_ARM_DISARM param 2: arm or disarm whatever the safety checks say
ARM_DISARM_FORCE: Final[int] = 21196

# HEARTBEAT
MAV_MODE_FLAG_SAFETY_ARMED: Final[int] = dialect.MAV_MODE_FLAG_SAFETY_ARMED
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: Final[int] = dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_AUTOPILOT_PX4: Final[int] = dialect.MAV_AUTOPILOT_PX4
MAV_AUTOPILOT_ARDUPILOTMEGA: Final[int] = dialect.MAV_AUTOPILOT_ARDUPILOTMEGA
MAV_AUTOPILOT_INVALID: Final[int] = dialect.MAV_AUTOPILOT_INVALID
MAV_TYPE_GCS: Final[int] = dialect.MAV_TYPE_GCS
MAV_STATE_ACTIVE: Final[int] = dialect.MAV_STATE_ACTIVE
MAV_COMP_ID_AUTOPILOT1: Final[int] = dialect.MAV_COMP_ID_AUTOPILOT1
MAVLINK_VERSION: Final[int] = 3  # HEARTBEAT's mavlink_version field

# STATUSTEXT severities (lower is worse)
MAV_SEVERITY_WARNING: Final[int] = dialect.MAV_SEVERITY_WARNING
MAV_SEVERITY_NOTICE: Final[int] = dialect.MAV_SEVERITY_NOTICE
MAV_SEVERITY_INFO: Final[int] = dialect.MAV_SEVERITY_INFO

# PARAM_SET / PARAM_VALUE types
MAV_PARAM_TYPE_REAL32: Final[int] = dialect.MAV_PARAM_TYPE_REAL32
MAV_PARAM_TYPE_INT32: Final[int] = dialect.MAV_PARAM_TYPE_INT32
MAV_PARAM_TYPE_UINT32: Final[int] = dialect.MAV_PARAM_TYPE_UINT32
MAV_PARAM_TYPE_INT16: Final[int] = dialect.MAV_PARAM_TYPE_INT16
MAV_PARAM_TYPE_UINT16: Final[int] = dialect.MAV_PARAM_TYPE_UINT16
MAV_PARAM_TYPE_INT8: Final[int] = dialect.MAV_PARAM_TYPE_INT8
MAV_PARAM_TYPE_UINT8: Final[int] = dialect.MAV_PARAM_TYPE_UINT8

_RESULT_NAMES: Final[dict[int, str]] = {k: v.name for k, v in dialect.enums["MAV_RESULT"].items()}
_COMMAND_NAMES: Final[dict[int, str]] = {k: v.name for k, v in dialect.enums["MAV_CMD"].items()}


def result_name(result: int) -> str:
    """``MAV_RESULT_DENIED`` for 2, ``?`` for a number the dialect does not know."""
    return _RESULT_NAMES.get(result, "?")


def command_name(command: int) -> str:
    """``MAV_CMD_NAV_TAKEOFF`` for 22, the number itself for one the dialect does not know."""
    return _COMMAND_NAMES.get(command, str(command))
