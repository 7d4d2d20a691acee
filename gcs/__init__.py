"""gcs: waypoint missions to minimum-snap trajectories, flown over MAVLink.

The Python API (docs/api.md): ``gcs.plan(mission) -> Plan`` and ``gcs.fly(mission) -> FlightSummary``, with
the types of :mod:`gcs.api`. They are imported on first use, so ``import gcs`` (and ``gcs --help``) stays
light.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from gcs.lazy import LazyExports

__version__ = "0.1.0"

if TYPE_CHECKING:
    from gcs.bundled import BundledVehicle, free_instance, start_bundled_vehicle
    from gcs.exitcode import ExitCode
    from gcs.flightlog import LogFolder
    from gcs.fly_api import (
        FlightAborted,
        FlightOptions,
        FlightSummary,
        FlyUsageError,
        ScenarioFileError,
        SimOptions,
        default_options,
        fly,
    )
    from gcs.plan_api import Plan, plan

# name -> the module defining it: gcs.plan(...) imports the planner only, gcs.fly(...) the flight too
_API = {
    "plan": "gcs.plan_api",
    "Plan": "gcs.plan_api",
    "fly": "gcs.fly_api",
    "default_options": "gcs.fly_api",
    "FlightAborted": "gcs.fly_api",
    "FlightOptions": "gcs.fly_api",
    "FlightSummary": "gcs.fly_api",
    "FlyUsageError": "gcs.fly_api",
    "ScenarioFileError": "gcs.fly_api",
    "SimOptions": "gcs.fly_api",
    "LogFolder": "gcs.flightlog",
    "BundledVehicle": "gcs.bundled",
    "start_bundled_vehicle": "gcs.bundled",
    "free_instance": "gcs.bundled",
    "ExitCode": "gcs.exitcode",
}

__all__ = [
    "BundledVehicle",
    "ExitCode",
    "FlightAborted",
    "FlightOptions",
    "FlightSummary",
    "FlyUsageError",
    "LogFolder",
    "Plan",
    "ScenarioFileError",
    "SimOptions",
    "__version__",
    "default_options",
    "fly",
    "free_instance",
    "plan",
    "start_bundled_vehicle",
]


_LAZY = LazyExports("gcs", _API, globals())


def __getattr__(name: str) -> Any:
    return _LAZY.attribute(name)


def __dir__() -> list[str]:
    return _LAZY.names()
