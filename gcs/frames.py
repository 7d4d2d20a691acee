"""The one place where mission frames meet the MAVLink boundary (NED world, FRD body, quaternions w,x,y,z).

Missions are ENU (x east, y north, z up; yaw counter-clockwise from east) or NED; planning and flatness work
in the mission frame (body FLU for ENU, FRD for NED, see gcs.flatness). MAVLink wants world NED and body
FRD, with attitude quaternions in w, x, y, z order rotating body FRD into world NED. Everything that crosses
that boundary goes through these functions (quaternions of the converted rotations:
:func:`gcs.flatness.quaternion_wxyz`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

# ENU → NED swaps x and y and flips z: a proper rotation (det +1), its own inverse.
_ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
# Body FLU → FRD flips y and z (a rotation by π about x).
_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def vec_to_ned(v: ArrayLike, frame: str) -> FloatArray:
    """(..., 3) vectors (position, velocity, acceleration, ...) of ``frame`` in NED."""
    a = np.asarray(v, dtype=float)
    return a @ _ENU_TO_NED.T if frame == "enu" else a.copy()


def vec_from_ned(v: ArrayLike, frame: str) -> FloatArray:
    """(..., 3) NED vectors in ``frame``."""
    a = np.asarray(v, dtype=float)
    return a @ _ENU_TO_NED.T if frame == "enu" else a.copy()


def yaw_to_ned(yaw_rad: ArrayLike, frame: str) -> FloatArray:
    """NED heading (clockwise from north) of the mission frame's yaw (ENU: counter-clockwise from east)."""
    y = np.asarray(yaw_rad, dtype=float)
    return np.pi / 2 - y if frame == "enu" else y.copy()


def yaw_rate_to_ned(rate: ArrayLike, frame: str) -> FloatArray:
    r = np.asarray(rate, dtype=float)
    return -r if frame == "enu" else r.copy()


def rotation_to_ned_frd(rotation: ArrayLike, frame: str) -> FloatArray:
    """(..., 3, 3) body → world rotations of ``frame`` (FLU→ENU or FRD→NED) as body FRD → world NED."""
    r = np.asarray(rotation, dtype=float)
    if frame != "enu":
        return r.copy()
    return _ENU_TO_NED @ r @ _FLU_TO_FRD


def body_to_frd(v: ArrayLike, frame: str) -> FloatArray:
    """(..., 3) body-frame vectors (rates, torques) of the mission frame's body axes in FRD."""
    a = np.asarray(v, dtype=float)
    return a @ _FLU_TO_FRD.T if frame == "enu" else a.copy()
