"""Fleets: vehicles, each with its mission, start time and offset in one shared frame (docs/fleets.md).

:func:`load_fleet` reads a fleet file (located errors, exit 2); :func:`plan_fleet` plans every vehicle as
``gcs plan`` does and measures every pair's separation in continuous time (:mod:`gcs.fleet.separation`);
:func:`resolve_delay` delays start times until every pair keeps the fleet's separation.
"""

from gcs.fleet.loader import is_fleet_file, is_fleet_text, load_fleet, parse_fleet
from gcs.fleet.model import Fleet, FleetVehicle
from gcs.fleet.planner import FleetPlan, PairReport, SeparationConflict, plan_fleet
from gcs.fleet.resolve import DelayResolution, UnresolvedConflict, resolve_delay
from gcs.fleet.separation import Separation, placed, separation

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
