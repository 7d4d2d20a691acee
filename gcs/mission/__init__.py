"""Mission files (YAML, QGroundControl .plan, .waypoints): validated into frozen, SI-unit dataclasses.

The names are imported on first use (as in :mod:`gcs`): ``gcs.mission.METHODS`` (what ``gcs --help``
needs) does not import the loader and numpy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from gcs.lazy import LazyExports

if TYPE_CHECKING:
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

_MODEL = ("METHODS", "Corridor", "Fence", "Guide", "Home", "Limits", "Method", "Mission", "PlannerConfig",
          "Waypoint")  # fmt: skip
# name -> the module defining it
_API = {"load_mission": "gcs.mission.files", "parse_mission": "gcs.mission.loader"} | dict.fromkeys(
    _MODEL, "gcs.mission.model"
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


_LAZY = LazyExports("gcs.mission", _API, globals())


def __getattr__(name: str) -> Any:
    return _LAZY.attribute(name)


def __dir__() -> list[str]:
    return _LAZY.names()
