"""Mission files (YAML, QGroundControl .plan, .waypoints): validated into frozen, SI-unit dataclasses."""

from gcs.mission.files import load_mission
from gcs.mission.loader import parse_mission
from gcs.mission.model import (
    METHODS,
    Corridor,
    Fence,
    Guide,
    Home,
    Limits,
    Method,
    Mission,
    PlannerConfig,
    Waypoint,
)

__all__ = [
    "METHODS",
    "Corridor",
    "Fence",
    "Guide",
    "Home",
    "Limits",
    "Method",
    "Mission",
    "PlannerConfig",
    "Waypoint",
    "load_mission",
    "parse_mission",
]
