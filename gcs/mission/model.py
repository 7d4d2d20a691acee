"""The mission data model: frozen dataclasses in SI units and radians, already validated.

Produced by :func:`gcs.mission.load_mission`; nothing here parses or checks input.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

Frame = Literal["enu", "ned"]
Method = Literal[
    "linear",
    "lspb",
    "cubic",
    "quintic",
    "septic",
    "global_poly",
    "min_accel",
    "min_jerk",
    "min_snap",
]
METHODS: tuple[str, ...] = (
    "linear",
    "lspb",
    "cubic",
    "quintic",
    "septic",
    "global_poly",
    "min_accel",
    "min_jerk",
    "min_snap",
)


@dataclass(frozen=True)
class Home:
    """Geodetic origin of the local frame (WGS-84 degrees, metres above mean sea level)."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class Limits:
    """Dynamic limits the trajectory must respect; ``None`` means the mission sets none.

    Thrust fractions are of the vehicle's maximum thrust. Rotor speeds default to the vehicle's own range
    (a physical limit that always applies); the others apply only when set.
    """

    velocity_mps: float | None = None
    acceleration_mps2: float | None = None
    jerk_mps3: float | None = None
    tilt_rad: float | None = None
    thrust_min_frac: float | None = None
    thrust_max_frac: float | None = None
    body_rate_radps: float | None = None
    yaw_rate_radps: float | None = None
    rotor_speed_min_radps: float | None = None
    rotor_speed_max_radps: float | None = None


DEFAULT_CORRIDOR_SAMPLES = 8


@dataclass(frozen=True)
class Corridor:
    """Where a segment's trajectory must stay.

    ``width_m``: a tube of that half-width (m) around the straight segment between its two waypoints (a
    finite cylinder, extended by the half-width beyond each end). ``box``: axis-aligned bounds per axis
    ``((xmin, xmax), (ymin, ymax), (zmin, zmax))`` in the mission frame, ``None`` for an unbounded axis
    (the paper's eq. 50). Exactly one of the two is set. ``samples``: virtual waypoints per segment at which
    the corridor is imposed before the continuous-time check.
    """

    width_m: float | None = None
    box: tuple[tuple[float, float] | None, tuple[float, float] | None, tuple[float, float] | None] | None = (
        None
    )
    samples: int = DEFAULT_CORRIDOR_SAMPLES


Bounds = tuple[float, float]
BoxBounds = tuple[Bounds | None, Bounds | None, Bounds | None]


@dataclass(frozen=True)
class Fence:
    """Where the whole trajectory must stay, in the mission frame (m); an axis left ``None`` is unbounded.

    Exactly one shape: ``box`` — axis-aligned bounds ``(x, y, z)``; a vertical cylinder about the frame's
    z axis through the origin (the vehicle's home) of radius ``radius_m``; or an inclusion ``polygon`` —
    vertices ``(x_m, y_m)`` in the mission frame (x east, y north for enu; x north, y east for ned), a simple
    polygon (convex or not) stored counter-clockwise as seen in the x-y plane (a positive shoelace area;
    the loader reorders clockwise input), its closing edge implied. The cylinder and the polygon lie between
    ``z_m`` when given. ``margin_m``: the trajectory must stay at least this far inside every face (tracking
    error allowance).
    """

    box: BoxBounds | None = None
    radius_m: float | None = None
    z_m: Bounds | None = None
    margin_m: float = 0.0
    polygon: tuple[tuple[float, float], ...] | None = None

    @property
    def shape(self) -> Literal["box", "cylinder", "polygon"]:
        if self.box is not None:
            return "box"
        return "polygon" if self.polygon is not None else "cylinder"

    def axis_bounds(self) -> BoxBounds:
        """Per-axis bounds (x, y, z): the box's, or only z for a cylinder or a polygon."""
        return self.box if self.box is not None else (None, None, self.z_m)

    def horizontal_polygon(self) -> tuple[tuple[float, float], ...] | None:
        """The fence's outline in the x-y plane, counter-clockwise (see the class): the polygon's vertices,
        or a box's 4 corners when it bounds both x and y; ``None`` for a cylinder or a box without both."""
        if self.polygon is not None:
            return self.polygon
        if self.box is None or self.box[0] is None or self.box[1] is None:
            return None
        (x0, x1), (y0, y1) = self.box[0], self.box[1]
        return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))

    def excess_m(self, pos_m: Sequence[float]) -> tuple[float, str]:
        """How far ``pos_m`` lies beyond the fence less its margin (m, <= 0 inside) and which face it is.

        For a polygon: the margin less the signed distance to its nearest edge (+ inside, − outside).
        """
        worst, face = -math.inf, ""
        m = self.margin_m
        for axis, bounds, value in zip("xyz", self.axis_bounds(), pos_m, strict=True):
            if bounds is None:
                continue
            for amount, name in ((value - (bounds[1] - m), f"{axis} max {bounds[1]:g}"),
                                 ((bounds[0] + m) - value, f"{axis} min {bounds[0]:g}")):  # fmt: skip
                if amount > worst:
                    worst, face = amount, name
        if self.radius_m is not None:
            amount = math.hypot(pos_m[0], pos_m[1]) - (self.radius_m - m)
            if amount > worst:
                worst, face = amount, f"radius {self.radius_m:g}"
        if self.polygon is not None:
            from gcs.mission.polygon import edge_label, signed_distance_m  # numpy, only for a polygon

            inside_m, edge = signed_distance_m(self.polygon, (pos_m[0], pos_m[1]))
            if m - inside_m > worst:
                worst, face = m - inside_m, edge_label(self.polygon, edge)
        return worst, face

    def describe(self) -> str:
        """The fence in the mission file's terms, for messages."""
        parts = [f"{axis} in [{b[0]:g}, {b[1]:g}]" for axis, b in zip("xyz", self.axis_bounds(), strict=True)
                 if b is not None]  # fmt: skip
        if self.radius_m is not None:
            parts.insert(0, f"radius {self.radius_m:g} about the origin")
        if self.polygon is not None:
            corners = " ".join(f"({x:g},{y:g})" for x, y in self.polygon[:8])
            more = f" … ({len(self.polygon)} vertices)" if len(self.polygon) > 8 else ""
            parts.insert(0, f"{corners}{more}")
        margin = f", margin {self.margin_m:g} m" if self.margin_m else ""
        return f"{self.shape} {', '.join(parts)}{margin}"


@dataclass(frozen=True)
class Guide:
    """Guided polynomials (paper §4.4): the weight β of ∫‖p − ℓ‖² against the derivative cost.

    β is dimensionless: each segment's guiding integral is scaled by ``T^-2r`` so that it weighs like the
    segment's own derivative cost (see docs/planning.md). ``samples``: virtual waypoints per segment.
    """

    weight: float
    samples: int = DEFAULT_CORRIDOR_SAMPLES


@dataclass(frozen=True)
class PlannerConfig:
    """How the mission is to be planned."""

    method: Method = "min_snap"
    yaw_method: Method = "min_accel"
    speed_mps: float = 2.0
    limits: Limits = field(default_factory=Limits)
    min_segment_time_s: float = 0.5
    corridor: Corridor | None = None
    guide: Guide | None = None
    time_allocation: Literal["trapezoid", "optimize"] = "trapezoid"
    time_weight: float = 1.0


@dataclass(frozen=True)
class Waypoint:
    """One frame to pass: position in the mission frame (m), yaw about its z axis (rad).

    ``t_s`` is the absolute time from the start, or ``None`` when the mission leaves timing to the planner.
    ``stop`` asks for rest (zero velocity and higher derivatives up to the method's order) at this waypoint.
    ``corridor`` and ``guide`` override the planner's for the segment that *ends* at this waypoint.
    ``speed_mps`` is the cruise speed of the segments from this waypoint on (untimed missions; ``None``:
    the speed before it). ``hold_s`` is a wait at rest (position and yaw held) here before the next
    segment (untimed missions; ``None``: no wait; ``stop`` is then set).
    ``line`` is the 1-based line of the waypoint in its file, for messages.
    """

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    t_s: float | None = None
    stop: bool = False
    corridor: Corridor | None = None
    guide: Guide | None = None
    line: int = 0
    speed_mps: float | None = None
    hold_s: float | None = None

    @property
    def pos_m(self) -> tuple[float, float, float]:
        """Position (x, y, z) in metres, mission frame."""
        return (self.x_m, self.y_m, self.z_m)


@dataclass(frozen=True)
class Mission:
    """A validated mission: waypoints in a local metric frame, with planning options."""

    name: str
    waypoints: tuple[Waypoint, ...]
    frame: Frame = "enu"
    home: Home | None = None
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    source: str = "<memory>"
    vehicle_path: str | None = None  # resolved vehicle file; None: the packaged default vehicle
    fence: Fence | None = None  # where the whole trajectory must stay

    def segment_corridor(self, i: int) -> Corridor | None:
        """Corridor of segment ``i`` (from waypoint i to i+1): the waypoint's override or the planner's."""
        return self.waypoints[i + 1].corridor or self.planner.corridor

    def segment_guide(self, i: int) -> Guide | None:
        """Guide of segment ``i``: the override on waypoint i+1 or the planner's."""
        return self.waypoints[i + 1].guide or self.planner.guide

    def segment_speeds_mps(self) -> tuple[float, ...]:
        """The cruise speed of each segment (m/s): the last ``speed_mps`` set at or before its start
        waypoint, else ``planner.speed_mps``."""
        speeds: list[float] = []
        current = self.planner.speed_mps
        for wp in self.waypoints[:-1]:
            current = wp.speed_mps if wp.speed_mps is not None else current
            speeds.append(current)
        return tuple(speeds)

    def hold_times_s(self) -> tuple[float, ...]:
        """Each waypoint's hold (s, 0 where none)."""
        return tuple(wp.hold_s or 0.0 for wp in self.waypoints)

    @property
    def timed(self) -> bool:
        """Whether the waypoints carry their own times."""
        return self.waypoints[0].t_s is not None
