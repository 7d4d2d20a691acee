"""The mission data model: frozen dataclasses in SI units and radians, already validated.

Produced by :func:`gcs.mission.load_mission`; nothing here parses or checks input.
"""

from __future__ import annotations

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

    def segment_corridor(self, i: int) -> Corridor | None:
        """Corridor of segment ``i`` (from waypoint i to i+1): the waypoint's override or the planner's."""
        return self.waypoints[i + 1].corridor or self.planner.corridor

    def segment_guide(self, i: int) -> Guide | None:
        """Guide of segment ``i``: the override on waypoint i+1 or the planner's."""
        return self.waypoints[i + 1].guide or self.planner.guide

    @property
    def timed(self) -> bool:
        """Whether the waypoints carry their own times."""
        return self.waypoints[0].t_s is not None
