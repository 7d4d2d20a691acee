"""The mission's fence as the vehicle's own: what of it a PX4 vehicle can hold, set before arming, read back,
and put back as it was after the flight.

PX4 keeps a geofence about its home position in parameters: ``GF_MAX_HOR_DIST`` (a cylinder's radius, m) and
``GF_MAX_VER_DIST`` (a ceiling above home, m); 0 turns either off, and ``GF_ACTION`` says what a breach does
(0: nothing). A mission's ``fence.cylinder`` is centred on the local origin, where gcs maps the mission, so a
vehicle that takes off at its origin holds the same cylinder; the radius and ceiling are the fence's own
(the mission's ``margin`` is an allowance for the planned path, not for the vehicle). What PX4 cannot hold is
named instead of dropped: a floor above home, a ceiling at or below home, and any box (PX4's polygon
fences travel by the mission protocol in latitude and longitude, which gcs does not upload).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from gcs.link.errors import LinkError
from gcs.mission.model import Fence

RADIUS = "GF_MAX_HOR_DIST"
CEILING = "GF_MAX_VER_DIST"
ACTION = "GF_ACTION"
HOME_OFFSET_WARN_M = 0.5  # the vehicle's fence is about home: say so when home is this far from the origin


@dataclass(frozen=True)
class VehicleFence:
    """The parameters that put (part of) a mission fence on a PX4 vehicle, and what they leave out."""

    params: dict[str, float]
    left_out: tuple[str, ...] = ()


def px4_fence(fence: Fence, frame: str) -> VehicleFence:
    """The PX4 geofence parameters for ``fence`` given in the mission ``frame`` ("enu": z up, "ned")."""
    if fence.box is not None or fence.radius_m is None:
        return VehicleFence({}, ("a box fence: PX4 has no parameter for one (its polygon fences are uploaded "
                                 "by the mission protocol in latitude/longitude, which gcs does not do); the "
                                 "vehicle's fence is left as it is",))  # fmt: skip
    params = {RADIUS: float(fence.radius_m)}
    left_out: list[str] = []
    if fence.z_m is not None:
        lo, hi = fence.z_m
        ceiling_m, floor_m = (hi, lo) if frame == "enu" else (-lo, -hi)  # heights above home
        if ceiling_m > 0:
            params[CEILING] = float(ceiling_m)
        else:
            left_out.append(f"the ceiling ({ceiling_m:g} m above home): GF_MAX_VER_DIST must be > 0")
        if floor_m > 0:
            left_out.append(f"the floor ({floor_m:g} m above home): PX4 has no floor parameter")
    return VehicleFence(params, tuple(left_out))


@dataclass
class FenceUpload:
    """A vehicle fence put on the vehicle for one flight: what was there before, what was set, whether it
    was put back (the flight summary's ``vehicle_fence``)."""

    wanted: VehicleFence
    before: dict[str, float] = field(default_factory=dict)
    set: dict[str, float] = field(default_factory=dict)
    action: float | None = None
    restored: bool = False
    notes: list[str] = field(default_factory=list)

    def apply(
        self,
        read: Callable[[str], float],
        write: Callable[[str, float], float],
        home_offset_m: float,
    ) -> None:
        """Read every parameter to change, then set each and keep what the vehicle reports. ``read`` and
        ``write`` raise the link's errors (a parameter that cannot be set stops the flight before arming)."""
        self.notes.extend(self.wanted.left_out)
        if not self.wanted.params:
            return
        for name in self.wanted.params:
            self.before[name] = read(name)
        for name, value in self.wanted.params.items():
            self.set[name] = write(name, value)
        try:
            self.action = read(ACTION)
        except LinkError:  # informative only: the fence itself is set
            self.action = None
        if self.action == 0:
            self.notes.append("GF_ACTION is 0: the vehicle will not act on a breach of its fence")
        if home_offset_m > HOME_OFFSET_WARN_M:
            self.notes.append(f"the vehicle is {home_offset_m:.2f} m from the mission origin: its fence is "
                              "centred on its home (where it arms), the mission's on the origin")  # fmt: skip

    def restore(self, write: Callable[[str, float], float]) -> None:
        """Put every changed parameter back as it was (only after the vehicle has disarmed: see Flight)."""
        for name, value in self.before.items():
            write(name, value)  # raises the link's errors: ParamNotSet when the vehicle keeps another value
        self.restored = bool(self.before)

    def as_dict(self) -> dict[str, Any]:
        return {"set": dict(self.set), "before": dict(self.before), "action": self.action,
                "restored": self.restored, "notes": list(self.notes)}  # fmt: skip
