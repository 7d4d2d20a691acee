"""The fleet data model: vehicles, each with its validated mission, start time and offset (docs/fleets.md).

Produced by :func:`gcs.fleet.load_fleet`; nothing here parses or checks input.
"""

from __future__ import annotations

from dataclasses import dataclass

from gcs.mission.model import Frame, Home, Mission

DEFAULT_SEPARATION_M = 1.0


@dataclass(frozen=True)
class FleetVehicle:
    """One vehicle of a fleet.

    ``id`` names it (MCAP namespaces ``/ID/...``); ``sysid`` its MAVLink system id and/or ``connect`` its
    connection string (at least one is set). ``mission`` is planned in its own frame; in the fleet's
    shared frame it is translated by ``offset_m`` (x, y, z, m) and flown from fleet time ``start_s``.
    ``line`` is the 1-based line of the vehicle in the fleet file, for messages.
    """

    id: str
    mission: Mission
    sysid: int | None = None
    connect: str | None = None
    start_s: float = 0.0
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    line: int = 0


@dataclass(frozen=True)
class Fleet:
    """A validated fleet: vehicles sharing one frame (and home, when any has one).

    ``separation_m``: the least distance any two vehicles may come to, m.
    """

    name: str
    vehicles: tuple[FleetVehicle, ...]
    separation_m: float = DEFAULT_SEPARATION_M
    frame: Frame = "enu"
    home: Home | None = None
    source: str = "<memory>"

    def vehicle(self, vehicle_id: str) -> FleetVehicle:
        """The vehicle named ``vehicle_id`` (KeyError when none is)."""
        for v in self.vehicles:
            if v.id == vehicle_id:
                return v
        raise KeyError(vehicle_id)
