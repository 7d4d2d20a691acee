"""A bundled vehicle instance of its own for each concurrent run: free ports, held for the flight.

Instance ``i`` uses four UDP ports on loopback (wire/ports.py): 14540 + i (gcs's end of the API link),
14550 + i (a ground station's end of the GCS link), 14580 + i and 18570 + i (the vehicle's ends). The plan
overlaps itself (``i + 10``'s API port is ``i``'s GCS port, ``i + 40``'s is ``i``'s vehicle port), so what is
held is ports, not instance numbers: :func:`lease_instance` takes an exclusive ``flock`` on one lock file
per port (every worker process on the machine, any campaign, sees them; the kernel drops them when a process
dies), then checks with the OS that nobody else has those ports bound (a wildcard bind without
``SO_REUSEADDR``: a vehicle or ground station outside the campaign), and tries the next instance otherwise.
"""

from __future__ import annotations

import fcntl
import os
import socket
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from gcs.campaign.errors import NoFreeInstance
from wire import ports as plan

DEFAULT_BASE = 200  # above the instances the test rigs take first (30..89, 160..)
DEFAULT_SPAN = 55
MAX_INSTANCE = 254  # system id 1 + i is one byte (0 and 255 are not vehicles')


def default_lock_dir() -> Path:
    return Path(tempfile.gettempdir()) / "gcs-ports"


def instance_ports(instance: int) -> tuple[int, ...]:
    """The UDP ports instance ``instance`` and its ground stations bind."""
    return (plan.API_GROUND_PORT + instance, plan.GCS_GROUND_PORT + instance,
            plan.API_VEHICLE_PORT + instance, plan.GCS_VEHICLE_PORT + instance)  # fmt: skip


def talkers(instance: int) -> tuple[int, ...]:
    """Ports whose owners would send to this instance's ports: the vehicle of ``instance - 10`` (its GCS
    link goes to 14550 + i - 10 = 14540 + i)."""
    return (plan.GCS_VEHICLE_PORT + instance - 10,) if instance >= 10 else ()


def port_free(port: int) -> bool:
    """Nobody has UDP ``port`` bound, on any address (a bind of the wildcard address without
    ``SO_REUSEADDR`` fails for any other socket on it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def ports_free(ports: Iterable[int]) -> bool:
    return all(port_free(p) for p in ports)


def _lock(lock_dir: Path, port: int) -> int | None:
    """An exclusive lock on ``port``'s lock file (its descriptor), or None if someone holds it."""
    fd = os.open(lock_dir / f"udp-{port}.lock", os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def _release(fds: Iterable[int]) -> None:
    for fd in fds:
        with suppress(OSError):
            os.close(fd)  # closing the descriptor drops its lock


@contextmanager
def lease_instance(
    *, base: int = DEFAULT_BASE, span: int = DEFAULT_SPAN, lock_dir: Path | None = None,
    skip: Iterable[int] = (),
) -> Iterator[int]:  # fmt: skip
    """The first instance from ``base`` (up to ``base + span - 1`` and 254, not in ``skip``) whose ports this
    process could lock and the OS reports free; held until the block ends. Raises :class:`NoFreeInstance`."""
    folder = lock_dir if lock_dir is not None else default_lock_dir()
    folder.mkdir(parents=True, exist_ok=True)
    skipped = set(skip)
    last = min(base + span - 1, MAX_INSTANCE)
    if not 0 <= base <= last:
        raise NoFreeInstance(f"instances run from 0 to {MAX_INSTANCE} (system id 1 + i), not from {base}")
    for i in range(base, last + 1):
        if i in skipped:
            continue
        held: list[int] = []
        for port in instance_ports(i):
            fd = _lock(folder, port)
            if fd is None:
                break
            held.append(fd)
        if len(held) == len(instance_ports(i)) and ports_free((*instance_ports(i), *talkers(i))):
            try:
                yield i
            finally:
                _release(held)
            return
        _release(held)
    raise NoFreeInstance(f"no bundled vehicle instance in {base}..{last} has its ports free")
