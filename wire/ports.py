"""The port plan of a vehicle instance, as PX4 SITL has it (the bundled vehicle follows it).

Instance ``i`` is system ``1 + i``. Its API link (MAVSDK, ``gcs fly``) sends from ``14580 + i`` to
``14540 + i``; its GCS link (QGroundControl, MAVProxy) from ``18570 + i`` to ``14550 + i``. The plan
overlaps itself: instance ``i + 40``'s ground port ``14580 + i`` is instance ``i``'s vehicle port, and
``i + 10``'s API ground port is ``i``'s GCS ground port — pick instances that are not 10 or 40 apart when
several run at once.
"""

from __future__ import annotations

API_GROUND_PORT = 14540  # where a vehicle's API link sends (+ instance)
API_VEHICLE_PORT = 14580  # where it listens for it
GCS_GROUND_PORT = 14550  # where its GCS link sends
GCS_VEHICLE_PORT = 18570


def sysid(instance: int) -> int:
    return 1 + instance


def api_ports(instance: int) -> tuple[int, int]:
    """(vehicle's port, ground's port) of the API link."""
    return API_VEHICLE_PORT + instance, API_GROUND_PORT + instance


def gcs_ports(instance: int) -> tuple[int, int]:
    """(vehicle's port, ground's port) of the GCS link."""
    return GCS_VEHICLE_PORT + instance, GCS_GROUND_PORT + instance
