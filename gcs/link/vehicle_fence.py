"""The mission's fence as the vehicle's own: what of it the vehicle can hold, set before arming, read back,
and put back as it was after the flight.

PX4 keeps a geofence about its home position in parameters: ``GF_MAX_HOR_DIST`` (a cylinder's radius, m) and
``GF_MAX_VER_DIST`` (a ceiling above home, m); 0 turns either off, and ``GF_ACTION`` says what a breach does
(0: nothing). ArduPilot's are ``FENCE_RADIUS`` and ``FENCE_ALT_MAX``, switched on by the circle and
max-altitude bits of ``FENCE_TYPE`` (added to the bits already set: the vehicle's other fences stay) and by
``FENCE_ENABLE``; ``FENCE_ACTION`` 0 only reports. A mission's ``fence.cylinder`` is centred on the local
origin, where gcs maps the mission, so a vehicle that takes off at its origin holds the same cylinder; the
radius and ceiling are the fence's own (the mission's ``margin`` is an allowance for the planned path, not
for the vehicle). A box's x-y bounds or a mission polygon become an inclusion polygon that travels by the
MAVLink fence protocol in latitude and longitude (gcs.link.vehicle_mission); ArduPilot's polygon bit of
``FENCE_TYPE`` is added as the circle's is, and the box's heights are the ceiling. What cannot be held is
named instead of dropped: a floor above home and a ceiling at or below home.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from gcs.link.errors import LinkError
from gcs.link.flight_params import put_back
from gcs.mission.model import Fence

RADIUS = "GF_MAX_HOR_DIST"
CEILING = "GF_MAX_VER_DIST"
ACTION = "GF_ACTION"
HOME_OFFSET_WARN_M = 0.5  # the vehicle's fence is about home: say so when home is this far from the origin

# ArduPilot (AC_Fence): FENCE_TYPE bits, FENCE_ENABLE, FENCE_RADIUS and FENCE_ALT_MAX about home
AP_TYPE, AP_ENABLE, AP_RADIUS, AP_ALT_MAX, AP_ACTION = (
    "FENCE_TYPE", "FENCE_ENABLE", "FENCE_RADIUS", "FENCE_ALT_MAX", "FENCE_ACTION"
)  # fmt: skip
AP_TYPE_ALT_MAX, AP_TYPE_CIRCLE, AP_TYPE_POLYGON = 1, 2, 4

_UNBOUNDED_BOX = "a box bounding neither x nor y is no horizontal fence: only its heights go on the vehicle"


@dataclass(frozen=True)
class VehicleFence:
    """The parameters that put (part of) a mission fence on a vehicle, and what they leave out.

    ``params`` are set in order (restored in reverse); ``or_bits`` are integer bitmask parameters whose bits
    are added to what the vehicle has (its other fences stay on); ``int_params`` travel as integers;
    ``action`` is the parameter whose 0 means "no action on a breach". ``polygon_xy_m``: the horizontal
    inclusion polygon (mission frame x, y; a box's corners or the mission's polygon) that goes up with the
    fence protocol (gcs.link.vehicle_mission) before the parameters are set."""

    params: dict[str, float]
    left_out: tuple[str, ...] = ()
    or_bits: dict[str, int] = field(default_factory=dict)
    int_params: frozenset[str] = frozenset()
    action: str = ACTION
    radius: str = RADIUS
    ceiling: str = CEILING
    ardupilot: bool = False
    polygon_xy_m: tuple[tuple[float, float], ...] | None = None

    def in_force(self, name: str, before: dict[str, float]) -> bool:
        """Whether the vehicle's own bound ``name`` (radius or ceiling) was on before the flight: PX4's when
        positive; ArduPilot's when FENCE_ENABLE was 1 and its FENCE_TYPE bit set."""
        if not self.ardupilot:
            return before.get(name, 0.0) > 0
        bit = AP_TYPE_CIRCLE if name == self.radius else AP_TYPE_ALT_MAX
        return before.get(AP_ENABLE) == 1 and bool(int(before.get(AP_TYPE, 0)) & bit)


def _heights(fence: Fence, frame: str) -> tuple[float, float] | None:
    """The fence's (ceiling, floor) in metres above home, or None when it has no z bounds."""
    lo_hi = fence.z_m if fence.box is None else fence.box[2]
    if lo_hi is None:
        return None
    lo, hi = lo_hi
    return (hi, lo) if frame == "enu" else (-lo, -hi)


def _polygon(fence: Fence) -> tuple[tuple[tuple[float, float], ...] | None, list[str]]:
    polygon = fence.horizontal_polygon()
    notes = [_UNBOUNDED_BOX] if fence.box is not None and polygon is None else []
    return polygon, notes


def px4_fence(fence: Fence, frame: str) -> VehicleFence:
    """The PX4 geofence for ``fence`` given in the mission ``frame`` ("enu": z up, "ned"): a cylinder's
    radius (GF_MAX_HOR_DIST) or a polygon (the fence protocol), and the ceiling (GF_MAX_VER_DIST)."""
    polygon, left_out = _polygon(fence)
    params: dict[str, float] = {}
    if fence.radius_m is not None:
        params[RADIUS] = float(fence.radius_m)
    heights = _heights(fence, frame)
    if heights is not None:
        ceiling_m, floor_m = heights
        if ceiling_m > 0:
            params[CEILING] = float(ceiling_m)
        else:
            left_out.append(f"the ceiling ({ceiling_m:g} m above home): GF_MAX_VER_DIST must be > 0")
        if floor_m > 0:
            left_out.append(f"the floor ({floor_m:g} m above home): PX4 has no floor parameter")
    return VehicleFence(params, tuple(left_out), polygon_xy_m=polygon)


def ardupilot_fence(fence: Fence, frame: str) -> VehicleFence:
    """ArduPilot's circle (FENCE_RADIUS) or polygon (the fence protocol) and ceiling (FENCE_ALT_MAX), their
    FENCE_TYPE bits added to the vehicle's, then FENCE_ENABLE = 1 (about home, as PX4's)."""
    polygon, left_out = _polygon(fence)
    params: dict[str, float] = {}
    bits = 0
    if fence.radius_m is not None:
        params[AP_RADIUS] = float(fence.radius_m)
        bits |= AP_TYPE_CIRCLE
    if polygon is not None:
        bits |= AP_TYPE_POLYGON
    heights = _heights(fence, frame)
    if heights is not None:
        ceiling_m, floor_m = heights
        if ceiling_m > 0:
            params[AP_ALT_MAX] = float(ceiling_m)
            bits |= AP_TYPE_ALT_MAX
        else:
            left_out.append(f"the ceiling ({ceiling_m:g} m above home): FENCE_ALT_MAX must be > 0")
        if floor_m > 0:
            left_out.append(f"the floor ({floor_m:g} m above home): not put on the vehicle (gcs sets "
                            "ArduPilot's circle or polygon and ceiling only)")  # fmt: skip
    if not bits:
        return VehicleFence({}, tuple(left_out), action=AP_ACTION, ardupilot=True)
    params[AP_ENABLE] = 1.0  # last: the fence turns on with every bound already in place
    return VehicleFence(params, tuple(left_out), or_bits={AP_TYPE: bits},
                        int_params=frozenset({AP_TYPE, AP_ENABLE}), action=AP_ACTION, radius=AP_RADIUS,
                        ceiling=AP_ALT_MAX, ardupilot=True, polygon_xy_m=polygon)  # fmt: skip


def vehicle_fence(fence: Fence, frame: str, *, ardupilot: bool) -> VehicleFence:
    return ardupilot_fence(fence, frame) if ardupilot else px4_fence(fence, frame)


@dataclass
class FenceUpload:
    """A vehicle fence put on the vehicle for one flight: what was there before, what was set, whether it
    was put back (the flight summary's ``vehicle_fence``)."""

    wanted: VehicleFence
    before: dict[str, float] = field(default_factory=dict)
    set: dict[str, float] = field(default_factory=dict)
    kept: dict[str, float] = field(default_factory=dict)  # the vehicle's own, tighter bounds: not loosened
    action: float | None = None
    restored: bool = False
    notes: list[str] = field(default_factory=list)

    def apply(
        self,
        read: Callable[[str], float],
        write: Callable[[str, float, bool], float],
        home_offset_m: float,
    ) -> None:
        """Read every parameter to change, then set each (``write(name, value, is_int)``) and keep what the
        vehicle reports. ``read`` and ``write`` raise the link's errors (a parameter that cannot be set
        stops the flight before arming)."""
        w = self.wanted
        self.notes.extend(w.left_out)
        if not w.params and not w.or_bits:
            return
        for name in [*w.or_bits, *w.params]:
            self.before[name] = read(name)
        for name, bits in w.or_bits.items():  # the type bits first, then the bounds, the enable last
            self.set[name] = write(name, float(int(self.before[name]) | bits), True)
        for name, value in w.params.items():
            old = self.before[name]
            if name in (w.radius, w.ceiling) and w.in_force(name, self.before) and old < value:
                self.kept[name] = old  # gcs never loosens a fence the vehicle already has
                self.notes.append(f"kept the vehicle's tighter {name} = {old:g} (the mission's: {value:g})")
                continue
            self.set[name] = write(name, value, name in w.int_params)
        try:
            self.action = read(w.action)
        except LinkError:  # informative only: the fence itself is set
            self.action = None
        if self.action == 0:
            self.notes.append(f"{w.action} is 0: the vehicle will not act on a breach of its fence")
        if home_offset_m > HOME_OFFSET_WARN_M:
            self.notes.append(f"the vehicle is {home_offset_m:.2f} m from the mission origin: its fence is "
                              "centred on its home (where it arms), the mission's on the origin")  # fmt: skip

    def in_force(self) -> tuple[float | None, float | None]:
        """The radius and ceiling (m about / above home) the vehicle holds for the flight."""
        w = self.wanted
        held = {**self.set, **self.kept}
        return held.get(w.radius), held.get(w.ceiling)

    def restore(self, write: Callable[[str, float, bool], float]) -> None:
        """Put every parameter that was changed back as it was, in reverse order (an ArduPilot fence is
        disabled before its bounds change), each tried even when another fails; only after the vehicle has
        disarmed (see Flight). ``restored`` when all of them were confirmed."""
        w = self.wanted
        failed = put_back(list(self.set), self.before, lambda n: n in w.int_params or n in w.or_bits, write)
        if failed:
            self.notes.append(f"not restored: {'; '.join(failed)}")
        self.restored = bool(self.set) and not failed

    def as_dict(self) -> dict[str, Any]:
        return {"set": dict(self.set), "kept": dict(self.kept), "before": dict(self.before),
                "action": self.action, "restored": self.restored, "notes": list(self.notes)}  # fmt: skip
