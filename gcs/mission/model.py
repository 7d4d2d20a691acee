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
    """Kinematic limits; ``None`` means the mission sets none (defaults apply where one is needed)."""

    velocity_mps: float | None = None
    acceleration_mps2: float | None = None
    yaw_rate_radps: float | None = None


@dataclass(frozen=True)
class PlannerConfig:
    """How the mission is to be planned."""

    method: Method = "min_snap"
    yaw_method: Method = "min_accel"
    speed_mps: float = 2.0
    limits: Limits = field(default_factory=Limits)
    min_segment_time_s: float = 0.5


@dataclass(frozen=True)
class Waypoint:
    """One frame to pass: position in the mission frame (m), yaw about its z axis (rad).

    ``t_s`` is the absolute time from the start, or ``None`` when the mission leaves timing to the planner.
    ``stop`` asks for rest (zero velocity and higher derivatives up to the method's order) at this waypoint.
    ``line`` is the 1-based line of the waypoint in its file, for messages.
    """

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    t_s: float | None = None
    stop: bool = False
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

    @property
    def timed(self) -> bool:
        """Whether the waypoints carry their own times."""
        return self.waypoints[0].t_s is not None
