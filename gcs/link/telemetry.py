"""The vehicle's messages the flight reads, as typed values in SI units and MAVLink frames.

Only what gcs.offboard needs that is more than reading a field by its name: a position report with its
vehicle time, a TIMESYNC answer's round trip, a warning's text, the attitude from whichever message the
vehicle sends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.link import mav

MAX_RTT_S = 5.0  # a TIMESYNC "answer" slower than this is not one of ours


@dataclass(frozen=True)
class LocalPosition:
    """LOCAL_POSITION_NED: the vehicle's time of the sample, position and velocity in its local frame."""

    t_boot_s: float
    pos_ned_m: np.ndarray
    vel_ned_mps: np.ndarray


def local_position(msg: Any) -> LocalPosition:
    return LocalPosition(msg.time_boot_ms / 1000.0, np.array([msg.x, msg.y, msg.z]),
                         np.array([msg.vx, msg.vy, msg.vz]))  # fmt: skip


def timesync_rtt_s(msg: Any, now_s: float) -> float | None:
    """The round trip of a TIMESYNC that answers one of ours (tc1 set, ts1 our send time in ns), else None."""
    if msg.tc1 == 0:
        return None
    rtt = now_s - msg.ts1 / 1e9
    return rtt if 0.0 <= rtt < MAX_RTT_S else None


def warning_text(msg: Any) -> str | None:
    """A STATUSTEXT's text when it is a warning or worse, else None."""
    return str(msg.text) if msg.severity <= mav.MAV_SEVERITY_WARNING else None


def attitude_wxyz(latest: dict[str, Any]) -> np.ndarray:
    """The vehicle's attitude, w, x, y, z (FRD → NED): ATTITUDE_QUATERNION, else from ATTITUDE's Euler angles
    (ArduPilot without ATTITUDE_QUATERNION), else level."""
    att = latest.get("ATTITUDE_QUATERNION")
    if att is not None:
        return np.array([att.q1, att.q2, att.q3, att.q4])
    eul = latest.get("ATTITUDE")
    if eul is not None:
        return quat_from_euler(eul.roll, eul.pitch, eul.yaw)
    return np.array([1.0, 0, 0, 0])


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """w, x, y, z of the FRD → NED rotation with ZYX Euler angles (ATTITUDE's roll, pitch, yaw)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])  # fmt: skip


def global_position(msg: Any) -> tuple[float, float, float]:
    """GLOBAL_POSITION_INT: latitude and longitude (degrees, WGS-84) and altitude (m above mean sea level)."""
    return msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0


def home_position(msg: Any) -> tuple[float, float, float]:
    """HOME_POSITION: the vehicle's home, latitude and longitude (degrees) and altitude (m above mean sea
    level)."""
    return msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0
