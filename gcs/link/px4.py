"""PX4's flight-mode encoding in HEARTBEAT ``custom_mode`` (main mode in bits 16–23, sub mode in 24–31)."""

from __future__ import annotations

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
