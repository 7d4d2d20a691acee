"""The Python API of gcs (docs/api.md): ``gcs.plan`` and ``gcs.fly``, and the types they take and return.

``import gcs`` stays light: these names are imported from here the first time they are used
(``gcs.plan(...)``, ``gcs.fly(...)``); ``from gcs.api import ...`` imports them all at once.
"""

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
    "default_options",
    "fly",
    "free_instance",
    "plan",
    "start_bundled_vehicle",
]
