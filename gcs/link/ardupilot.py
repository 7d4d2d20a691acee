"""ArduCopter's flight modes: HEARTBEAT ``custom_mode`` is the mode number itself (ArduCopter's mode.h).

gcs flies ArduPilot in GUIDED: SET_POSITION_TARGET_LOCAL_NED (position, velocity and acceleration
feed-forward, yaw, yaw rate) or, with ``GUID_OPTIONS`` bit 3 set for the flight, SET_ATTITUDE_TARGET with a
normalised thrust (gcs.link.flight_params). It takes off with MAV_CMD_NAV_TAKEOFF (the altitude in param 7:
ArduPilot has no takeoff-altitude parameter), holds in GUIDED on a position-only target (LOITER follows the
pilot's sticks) and lands in LAND, which disarms on touchdown.
"""

from __future__ import annotations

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
