"""The autopilot parameters a flight sets for itself, and puts back afterwards.

gcs changes as little as it can, and only what makes the flight safe or possible, each change read back by
its PARAM_VALUE and restored in reverse order once the vehicle has disarmed:

ArduCopter
- ``FS_GCS_ENABLE``: the GCS failsafe (it watches our HEARTBEATs). 0 (off) becomes 5 (LAND): killed, gcs
  leaves a copter that lands by itself ``FS_GCS_TIMEOUT`` later; a non-zero choice of the user's is kept.
  ArduCopter's ``FS_OPTIONS`` has no "continue in GUIDED" choice for the GCS failsafe (bit 4, set by
  default, continues in pilot-controlled modes only; GUIDED is not one), so it is read and left alone. The
  failsafe counts the HEARTBEATs of ``MAV_GCS_SYSID`` (``SYSID_MYGCS`` before 4.7; 255 by default, gcs's
  own system id by default) and engages only after the first one.
- ``GUID_TIMEOUT``: how long GUIDED extrapolates the last velocity/acceleration target when they stop (3 s by
  default: it integrates them into its position target, and a copter killed mid-flight reached 6.9 m/s);
  attitude targets level out and hold the altitude after it. At most 0.5 s for the flight.
- ``GUID_OPTIONS`` bit 3 (8), attitude mode only: SET_ATTITUDE_TARGET's thrust is a normalised thrust, not a
  climb rate.

PX4
- ``COM_OBL_RC_ACT``: what offboard loss does (after ``COM_OF_LOSS_T``). Its default, position mode, needs a
  manual control input that a companion-driven vehicle often lacks, and then PX4 holds in the air; gcs asks
  for 4 (Land) for the flight unless the user chose Land, Return or Terminate already.

With ``--failsafe keep`` the failsafes are left as they are (what the vehicle would do is still read and
reported); ArduPilot's attitude mode still sets ``GUID_OPTIONS`` bit 3, without which it cannot fly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from gcs.link.errors import LinkError, LinkTimeout, ParamNotSet

# ArduCopter
FS_GCS_ENABLE = "FS_GCS_ENABLE"
FS_GCS_TIMEOUT = "FS_GCS_TIMEOUT"
FS_OPTIONS = "FS_OPTIONS"
MAV_GCS_SYSID = "MAV_GCS_SYSID"
SYSID_MYGCS = "SYSID_MYGCS"
GUID_TIMEOUT = "GUID_TIMEOUT"
GUID_OPTIONS = "GUID_OPTIONS"
MOT_THST_HOVER = "MOT_THST_HOVER"
FS_GCS_LAND = 5
GUID_OPTIONS_THRUST = 8  # bit 3: SetAttitudeTarget interprets thrust as thrust
MAX_GUID_TIMEOUT_S = 0.5

# PX4
COM_OF_LOSS_T = "COM_OF_LOSS_T"
COM_OBL_RC_ACT = "COM_OBL_RC_ACT"
NAV_DLL_ACT = "NAV_DLL_ACT"
PX4_OBL_LAND = 4
PX4_OBL_SAFE = (3, 4, 6)  # Return, Land, Terminate: kept as the user set them


@dataclass(frozen=True)
class Change:
    name: str
    value: float
    is_int: bool
    why: str


@dataclass
class FlightParams:
    """Parameters set for one flight: ``before`` (as read), ``set`` (as confirmed), ``restored``."""

    before: dict[str, float] = field(default_factory=dict)
    set: dict[str, float] = field(default_factory=dict)
    is_int: dict[str, bool] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    restored: bool = False

    def apply(self, changes: list[Change], write: Callable[[str, float, bool], float]) -> None:
        for c in changes:
            self.is_int[c.name] = c.is_int
            self.set[c.name] = write(c.name, c.value, c.is_int)
            self.notes.append(f"{c.name} = {c.value:g} (was {self.before[c.name]:g}): {c.why}")

    def restore(self, write: Callable[[str, float, bool], float]) -> None:
        failed = put_back(list(self.set), self.before, self.is_int.__getitem__, write)
        if failed:
            self.notes.append(f"not restored: {'; '.join(failed)}")
        self.restored = bool(self.set) and not failed

    def as_dict(self) -> dict[str, Any]:
        return {"set": dict(self.set), "before": dict(self.before), "restored": self.restored,
                "notes": list(self.notes)}  # fmt: skip


def put_back(
    names: list[str],
    before: dict[str, float],
    is_int: Callable[[str], bool],
    write: Callable[[str, float, bool], float],
) -> list[str]:
    """Write ``before`` back for ``names`` in reverse order, each tried even when another fails; the
    failures' messages."""
    failed = []
    for name in reversed(names):
        try:
            write(name, before[name], is_int(name))
        except (LinkTimeout, ParamNotSet) as exc:
            failed.append(str(exc))
    return failed


def _read_all(read: Callable[[str], float], names: list[str], into: dict[str, float]) -> None:
    for name in names:
        try:
            into[name] = read(name)
        except LinkError:
            continue


def ardupilot_changes(
    read: Callable[[str], float], out: FlightParams, *, attitude: bool, failsafe: bool, gcs_sysid: int = 255
) -> list[Change]:
    """What an ArduCopter flight changes (reads everything first; a missing parameter is a note)."""
    names = [FS_GCS_ENABLE, FS_GCS_TIMEOUT, FS_OPTIONS, GUID_TIMEOUT, GUID_OPTIONS, MAV_GCS_SYSID]
    _read_all(read, names, out.before)
    b = out.before
    changes = []
    if failsafe:
        if FS_GCS_ENABLE not in b:
            out.notes.append(f"{FS_GCS_ENABLE} not readable: the GCS failsafe is unknown")
        elif b[FS_GCS_ENABLE] == 0:
            changes.append(Change(FS_GCS_ENABLE, FS_GCS_LAND, True, "land when gcs's heartbeats stop"))
        if MAV_GCS_SYSID not in b:
            _read_all(read, [SYSID_MYGCS], b)  # before 4.7
        mygcs = b.get(MAV_GCS_SYSID, b.get(SYSID_MYGCS))
        if mygcs is not None and int(mygcs) != gcs_sysid:
            out.notes.append(f"the vehicle's GCS is system {mygcs:g}, gcs flies as {gcs_sysid}: its GCS "
                             "failsafe "
                             "does not watch gcs's heartbeats")  # fmt: skip
        if b.get(GUID_TIMEOUT, 0.0) > MAX_GUID_TIMEOUT_S:
            changes.append(Change(GUID_TIMEOUT, MAX_GUID_TIMEOUT_S, False,
                                  "GUIDED stops extrapolating our last target within 0.5 s"))  # fmt: skip
    if attitude:
        if GUID_OPTIONS not in b:
            raise LinkTimeout(f"{GUID_OPTIONS} not readable: attitude targets need its bit 3 (thrust)")
        opts = int(b[GUID_OPTIONS])
        if not opts & GUID_OPTIONS_THRUST:
            changes.append(Change(GUID_OPTIONS, opts | GUID_OPTIONS_THRUST, True,
                                  "SET_ATTITUDE_TARGET thrust is a normalised thrust"))  # fmt: skip
    return changes


def px4_changes(read: Callable[[str], float], out: FlightParams, *, failsafe: bool) -> list[Change]:
    _read_all(read, [COM_OF_LOSS_T, COM_OBL_RC_ACT, NAV_DLL_ACT], out.before)
    b = out.before
    if not failsafe:
        return []
    if COM_OBL_RC_ACT not in b:
        out.notes.append(f"{COM_OBL_RC_ACT} not readable: what offboard loss does is unknown")
        return []
    if int(b[COM_OBL_RC_ACT]) in PX4_OBL_SAFE:
        return []
    return [Change(COM_OBL_RC_ACT, PX4_OBL_LAND, True, "land when gcs's setpoints stop")]
