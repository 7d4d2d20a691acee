"""Fleets: vehicles, each with its mission, start time and offset in one shared frame (docs/fleets.md).

:func:`load_fleet` reads a fleet file (located errors, exit 2); :func:`plan_fleet` plans every vehicle as
``gcs plan`` does and measures every pair's separation in continuous time (:mod:`gcs.fleet.separation`);
:func:`resolve_delay` delays start times until every pair keeps the fleet's separation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from gcs.lazy import LazyExports

if TYPE_CHECKING:
    from gcs.fleet.loader import is_fleet_file, is_fleet_text, load_fleet, parse_fleet
    from gcs.fleet.model import Fleet, FleetVehicle
    from gcs.fleet.planner import FleetPlan, PairReport, SeparationConflict, plan_fleet
    from gcs.fleet.resolve import DelayResolution, UnresolvedConflict, resolve_delay
    from gcs.fleet.separation import Separation, placed, separation

# name -> the module defining it: imported on first use, so that ``gcs plan`` asking whether a file is a
# fleet (gcs.fleet.loader) does not import the planner, the separation check and with them scipy and osqp
_API = {
    **dict.fromkeys(("is_fleet_file", "is_fleet_text", "load_fleet", "parse_fleet"), "gcs.fleet.loader"),
    **dict.fromkeys(("Fleet", "FleetVehicle"), "gcs.fleet.model"),
    **dict.fromkeys(("FleetPlan", "PairReport", "SeparationConflict", "plan_fleet"), "gcs.fleet.planner"),
    **dict.fromkeys(("DelayResolution", "UnresolvedConflict", "resolve_delay"), "gcs.fleet.resolve"),
    **dict.fromkeys(("Separation", "placed", "separation"), "gcs.fleet.separation"),
}

__all__ = [
    "DelayResolution",
    "Fleet",
    "FleetPlan",
    "FleetVehicle",
    "PairReport",
    "Separation",
    "SeparationConflict",
    "UnresolvedConflict",
    "is_fleet_file",
    "is_fleet_text",
    "load_fleet",
    "parse_fleet",
    "placed",
    "plan_fleet",
    "resolve_delay",
    "separation",
]


_LAZY = LazyExports("gcs.fleet", _API, globals())


def __getattr__(name: str) -> Any:
    return _LAZY.attribute(name)


def __dir__() -> list[str]:
    return _LAZY.names()
