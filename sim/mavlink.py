"""MAVLink helpers for the endpoint: framing, signature checks, PX4 parameter encoding, setpoint decoding.

Pure functions over bytes and pymavlink's v2 ``common`` dialect (imported directly, never through
``mavutil``'s environment variables).
"""

from __future__ import annotations

import hashlib
import math
import struct
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from sim.interfaces import AttitudeTarget, PositionTarget, Vec
from wire.framing import IFLAG_SIGNED, MAGIC_V1, MAGIC_V2, SIGNATURE_LEN, split_frames
from wire.signing import KeyFileError, read_key, signing_timestamp

__all__ = ["IFLAG_SIGNED", "MAGIC_V1", "MAGIC_V2", "SIGNATURE_LEN", "signing_timestamp", "split_frames"]

# type_mask bits of SET_POSITION_TARGET_LOCAL_NED
POS_IGNORE_X, POS_IGNORE_Y, POS_IGNORE_Z = 1, 2, 4
POS_IGNORE_VX, POS_IGNORE_VY, POS_IGNORE_VZ = 8, 16, 32
POS_IGNORE_AX, POS_IGNORE_AY, POS_IGNORE_AZ = 64, 128, 256
POS_FORCE = 512
POS_IGNORE_YAW = 1024
POS_IGNORE_YAW_RATE = 2048

# type_mask bits of SET_ATTITUDE_TARGET
ATT_IGNORE_ROLL_RATE, ATT_IGNORE_PITCH_RATE, ATT_IGNORE_YAW_RATE = 1, 2, 4
ATT_THRUST_BODY = 32
ATT_IGNORE_THRUST = 64
ATT_IGNORE_ATTITUDE = 128

FRAME_LOCAL_NED = 1
FRAME_LOCAL_OFFSET_NED = 7
FRAME_BODY_NED = 8
FRAME_BODY_OFFSET_NED = 9
FRAME_BODY_FRD = 12


def new_mav(sysid: int, compid: int) -> mavlink2.MAVLink:
    """A MAVLink 2 encoder/decoder (no file: packets are packed with ``msg.pack(mav)``)."""
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    return mav


@dataclass
class SignatureChecker:
    """Checks MAVLink 2 signatures of incoming frames, HMAC first, then the timestamp.

    pymavlink's own check records a stream's timestamp before it checks the signature, so one forged frame
    with a far-future timestamp would lock the real sender out; this one records only authentic frames.
    Replays (timestamp not above the stream's last, per link id, sysid, compid) and new streams more than
    60 s behind ``now_ts`` are rejected.
    """

    key: bytes
    streams: dict[tuple[int, int, int], int] = field(default_factory=dict)

    def check(self, frame: bytes, now_ts: int) -> str | None:
        """``None`` when the frame is signed, authentic and fresh; else the reason for rejecting it."""
        if len(frame) < 12 or frame[0] != MAGIC_V2 or not frame[2] & IFLAG_SIGNED:
            return "unsigned"
        if len(frame) < 12 + SIGNATURE_LEN:
            return "truncated"
        digest = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if digest != frame[-6:]:
            return "bad signature"
        link_id = frame[-13]
        tlow, thigh = struct.unpack("<IH", frame[-12:-6])
        ts = tlow | thigh << 32
        stream = (link_id, frame[5], frame[6])
        last = self.streams.get(stream)
        if last is not None and ts <= last:
            return "replay"
        if last is None and ts + 6_000_000 < now_ts:
            return "stale timestamp"
        self.streams[stream] = ts
        return None


def load_key(path: str) -> bytes:
    """A 32-byte signing key from a file of 64 hex characters (whitespace ignored)."""
    try:
        return read_key(path, private=False)
    except KeyFileError as exc:
        raise ValueError(str(exc)) from None


# ----- PX4 parameters ---------------------------------------------------------------------------------------
def encode_param_value(value: float, kind: str) -> tuple[float, int]:
    """PARAM_VALUE's ``(param_value, param_type)``; INT32 travels byte-wise in the float (PX4 style)."""
    if kind == "INT32":
        raw = struct.pack("<i", round(value))
        return struct.unpack("<f", raw)[0], mavlink2.MAV_PARAM_TYPE_INT32
    return float(np.float32(value)), mavlink2.MAV_PARAM_TYPE_REAL32


def decode_param_value(param_value: float, param_type: int) -> float:
    """The value a PARAM_SET carries: INT32 types are reinterpreted from the float's bytes."""
    if param_type in (
        mavlink2.MAV_PARAM_TYPE_INT32,
        mavlink2.MAV_PARAM_TYPE_UINT32,
        mavlink2.MAV_PARAM_TYPE_INT16,
        mavlink2.MAV_PARAM_TYPE_UINT16,
        mavlink2.MAV_PARAM_TYPE_INT8,
        mavlink2.MAV_PARAM_TYPE_UINT8,
    ):
        raw = struct.pack("<f", param_value)
        fmt = "<I" if param_type == mavlink2.MAV_PARAM_TYPE_UINT32 else "<i"
        return float(struct.unpack(fmt, raw)[0])
    return float(param_value)


def param_id_str(raw: bytes | str) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return raw.split("\x00", 1)[0]


# ----- setpoints --------------------------------------------------------------------------------------------
def _rot_yaw(yaw: float, v: Vec) -> Vec:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])


def _vector(values: tuple[float, float, float], mask: int, bits: tuple[int, int, int]) -> Vec | None:
    """A 3-vector with NaN where its type_mask bit says ignore; None when all three are ignored."""
    given = [not mask & b for b in bits]
    if not any(given):
        return None
    return np.array([float(v) if g else math.nan for v, g in zip(values, given, strict=True)])


def position_target(
    msg: mavlink2.MAVLink_set_position_target_local_ned_message, pos_ned_m: Vec, yaw_rad: float
) -> PositionTarget | str:
    """SET_POSITION_TARGET_LOCAL_NED → :class:`PositionTarget`, or the reason it is rejected.

    Axes ignored singly carry NaN (PX4 does the same); a vector with every axis ignored is ``None``. Frames:
    LOCAL_NED; LOCAL_OFFSET_NED (position relative to the current one); BODY_NED / BODY_FRD (velocity and
    acceleration rotated by the current yaw); BODY_OFFSET_NED (position too, relative to the current one).
    ``pos_ned_m``/``yaw_rad`` are the current estimate, for the relative frames."""
    mask = int(msg.type_mask)
    if mask & POS_FORCE:
        return "force setpoints are not supported"
    frame = int(msg.coordinate_frame)
    if frame not in (
        FRAME_LOCAL_NED,
        FRAME_LOCAL_OFFSET_NED,
        FRAME_BODY_NED,
        FRAME_BODY_OFFSET_NED,
        FRAME_BODY_FRD,
    ):
        return f"frame {frame} not supported"
    values = [msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz, msg.yaw, msg.yaw_rate]
    pos = _vector((msg.x, msg.y, msg.z), mask, (POS_IGNORE_X, POS_IGNORE_Y, POS_IGNORE_Z))
    vel = _vector((msg.vx, msg.vy, msg.vz), mask, (POS_IGNORE_VX, POS_IGNORE_VY, POS_IGNORE_VZ))
    acc = _vector((msg.afx, msg.afy, msg.afz), mask, (POS_IGNORE_AX, POS_IGNORE_AY, POS_IGNORE_AZ))
    yaw = None if mask & POS_IGNORE_YAW else float(msg.yaw)
    yaw_rate = None if mask & POS_IGNORE_YAW_RATE else float(msg.yaw_rate)
    if any(math.isinf(v) for v in values):
        return "infinite value"
    used = [v for v in (pos, vel, acc) if v is not None]
    if any(np.isnan(v).all() for v in used) or (yaw is not None and math.isnan(yaw)):
        return "NaN in a used field"
    if frame in (FRAME_BODY_NED, FRAME_BODY_FRD, FRAME_BODY_OFFSET_NED):
        vel = None if vel is None else _rot_yaw(yaw_rad, vel)
        acc = None if acc is None else _rot_yaw(yaw_rad, acc)
    if pos is not None and frame in (FRAME_LOCAL_OFFSET_NED, FRAME_BODY_OFFSET_NED):
        rel = _rot_yaw(yaw_rad, pos) if frame == FRAME_BODY_OFFSET_NED else pos
        pos = np.asarray(pos_ned_m, dtype=float) + rel
    if pos is None and vel is None and acc is None and yaw is None and yaw_rate is None:
        return "every field ignored"
    return PositionTarget(
        pos_ned_m=pos, vel_ned_mps=vel, acc_ned_mps2=acc, yaw_rad=yaw, yaw_rate_radps=yaw_rate
    )


def attitude_target(msg: mavlink2.MAVLink_set_attitude_target_message) -> AttitudeTarget | str:
    """SET_ATTITUDE_TARGET → :class:`AttitudeTarget`, or the reason it is rejected.

    ``q`` is w, x, y, z (body FRD → NED, normalised here); body rates ignored singly are 0 when any rate is
    given; thrust is the plain ``thrust`` field, clipped to 0..1."""
    mask = int(msg.type_mask)
    q: Vec | None = None
    if not mask & ATT_IGNORE_ATTITUDE:
        q = np.array([float(c) for c in msg.q])
        norm = float(np.linalg.norm(q))
        if not math.isfinite(norm) or norm < 1e-6:
            return "invalid quaternion"
        q = q / norm
    rates: Vec | None = None
    bits = (ATT_IGNORE_ROLL_RATE, ATT_IGNORE_PITCH_RATE, ATT_IGNORE_YAW_RATE)
    raw = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
    if any(not mask & b for b in bits):
        rates = np.array([0.0 if mask & b else float(v) for v, b in zip(raw, bits, strict=True)])
        if not np.isfinite(rates).all():
            return "non-finite body rate"
    thrust: float | None = None
    if not mask & ATT_IGNORE_THRUST:
        thrust = float(msg.thrust)
        if not math.isfinite(thrust):
            return "non-finite thrust"
        thrust = min(1.0, max(0.0, thrust))
    if q is None and rates is None and thrust is None:
        return "every field ignored"
    return AttitudeTarget(q_wxyz=q, body_rate_frd_radps=rates, thrust_norm=thrust)
