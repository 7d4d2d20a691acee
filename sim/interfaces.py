"""The contracts between the bundled vehicle's parts: physics, controller, estimator, autopilot, endpoint.

Frames and units, fixed for all of ``sim``: world NED (x north, y east, z down, metres), body FRD (x
forward, y right, z down), quaternions in **w, x, y, z** order rotating body FRD into world NED (the
MAVLink convention), angular rates in the body frame (rad/s). Time ``t_s`` is simulated seconds since boot.
Thrust acts along body −z (up). Rotors are numbered as in the paper's eq. 7: 1 front, 2 right, 3 rear,
4 left; 1 and 3 spin counter-clockwise seen from above, 2 and 4 clockwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class TruthState:
    """Ground truth of the rigid body and its rotors (what the recorder logs as ``/sim/truth``)."""

    t_s: float
    pos_ned_m: Vec  # (3,)
    vel_ned_mps: Vec  # (3,)
    q_wxyz: Vec  # (4,) body FRD → world NED
    omega_frd_radps: Vec  # (3,) body rates
    rotor_speed_radps: Vec  # (4,) actual (lagged) rotor speeds
    landed: bool  # resting on the ground


@dataclass(frozen=True)
class Estimate:
    """The onboard estimate that telemetry reports (same frames as the truth)."""

    t_s: float
    pos_ned_m: Vec
    vel_ned_mps: Vec
    q_wxyz: Vec
    omega_frd_radps: Vec
    pos_valid: bool  # the position estimate has converged (an arming check)
    cov_diag: Vec = field(default_factory=lambda: np.zeros(6))  # position and velocity variances


@dataclass(frozen=True)
class PositionTarget:
    """Position-control target (HOLD, TAKEOFF, LAND, position OFFBOARD); None = not commanded."""

    pos_ned_m: Vec | None = None
    vel_ned_mps: Vec | None = None
    acc_ned_mps2: Vec | None = None
    yaw_rad: float | None = None
    yaw_rate_radps: float | None = None


@dataclass(frozen=True)
class AttitudeTarget:
    """Attitude-control target (attitude OFFBOARD): quaternion, body-rate feed-forward, thrust 0..1."""

    q_wxyz: Vec | None = None
    body_rate_frd_radps: Vec | None = None
    thrust_norm: float | None = None


@dataclass(frozen=True)
class MotorsOff:
    """Disarmed: every rotor stopped."""


Target = PositionTarget | AttitudeTarget | MotorsOff
