"""Ports for rigs on one machine: the bundled vehicle's per-instance UDP ports, free instances, free ports.

The bundled vehicle (``gcs sim --instance i``, as PX4 SITL) has two links: the API link sends from
``VEHICLE_API_PORT + i`` to ``API_PORT + i`` (where ``gcs fly`` listens), the GCS link from
``VEHICLE_GCS_PORT + i`` to ``GCS_LINK_PORT + i`` (where a second ground station, :mod:`rig.watch`,
listens). Behind the fault relay gcs listens on ``API_PORT + RELAY_GCS_OFFSET + i`` (``gcs relay``'s
default).

A port is free when nobody has it bound on any address: the test binds the wildcard address without
``SO_REUSEADDR``, so a TCP port in TIME_WAIT counts as taken, and so does a UDP port someone bound with
``SO_REUSEADDR`` (as pymavlink's and gcs's ``udpin`` do) or on one address only (127.0.0.1).
"""

from __future__ import annotations

import socket
from collections.abc import Iterable

from gcs.cli.relay import GCS_OFFSET as RELAY_GCS_OFFSET
from wire import ports as plan

API_PORT = plan.API_GROUND_PORT  # gcs's end of the API link: gcs fly --connect udpin:127.0.0.1:14540+i
GCS_LINK_PORT = plan.GCS_GROUND_PORT  # a ground station's end of the GCS link (QGroundControl's)
VEHICLE_API_PORT = plan.API_VEHICLE_PORT  # the vehicle's end of the API link
VEHICLE_GCS_PORT = plan.GCS_VEHICLE_PORT  # the vehicle's end of the GCS link

__all__ = [
    "API_PORT",
    "GCS_LINK_PORT",
    "RELAY_GCS_OFFSET",
    "VEHICLE_API_PORT",
    "VEHICLE_GCS_PORT",
    "NoFreeInstance",
    "free_instance",
    "free_port",
    "instance_ports",
    "port_free",
    "ports_free",
]


class NoFreeInstance(RuntimeError):
    """Every instance in the range tried has a port in use."""


def port_free(port: int, sock_type: int = socket.SOCK_DGRAM) -> bool:
    """Nobody has ``port`` bound (any address), for ``sock_type`` (UDP by default, or ``SOCK_STREAM``)."""
    with socket.socket(socket.AF_INET, sock_type) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def ports_free(ports: Iterable[int], sock_type: int = socket.SOCK_DGRAM) -> bool:
    """Every port in ``ports`` is free (:func:`port_free`)."""
    return all(port_free(port, sock_type) for port in ports)


def instance_ports(instance: int, *, relay: bool = False) -> tuple[int, ...]:
    """The UDP ports the bundled vehicle's instance ``instance`` and its ground stations use (both ends of
    both links), and with ``relay`` the port gcs listens on behind the fault relay."""
    ports = (API_PORT + instance, GCS_LINK_PORT + instance, VEHICLE_API_PORT + instance,
             VEHICLE_GCS_PORT + instance)  # fmt: skip
    return (*ports, API_PORT + RELAY_GCS_OFFSET + instance) if relay else ports


def free_instance(start: int, *, span: int = 40, relay: bool = False) -> int:
    """The first instance from ``start`` (up to ``start + span - 1``) whose :func:`instance_ports` are all
    free, so that a second run of a suite, a SITL or a person's own vehicle on the machine is not in the
    way. Raises :class:`NoFreeInstance` when there is none."""
    for i in range(start, start + span):
        # and no vehicle of instance i - 10 is up: its GCS link sends to 14550 + i - 10 = our 14540 + i
        talker = (VEHICLE_GCS_PORT + i - 10,) if i >= 10 else ()
        if ports_free((*instance_ports(i, relay=relay), *talker)):
            return i
    raise NoFreeInstance(f"no free instance in {start}..{start + span - 1}")


def free_port(sock_type: int = socket.SOCK_DGRAM) -> int:
    """A port on 127.0.0.1 that the system just gave out as free (ephemeral): for a scripted peer or a
    ``udpin`` gcs that need not be at an instance's ports. Free when returned; nothing holds it."""
    with socket.socket(socket.AF_INET, sock_type) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
