"""The bundled vehicle as a process: ``gcs sim`` started on loopback for one flight, and stopped after it.

:func:`start_bundled_vehicle` is the one place that starts it (``gcs fly`` without ``--connect``, and
``gcs.fly(link=None)``); what it returns knows the process, its ports, its log, its clock, how to open
the link to it and how to stop it.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from gcs.clock import Clock, ScaledClock, WallClock
from wire import ports

if TYPE_CHECKING:
    from gcs.link.transport import Transport

API_PORT = ports.API_GROUND_PORT  # instance i sends its API link to 14540 + i (PX4 SITL's plan): gcs's port
# The other loopback UDP ports of instance i (sim/endpoint.py): its API end, the GCS link's two ends.
OTHER_PORTS = (ports.API_VEHICLE_PORT, ports.GCS_GROUND_PORT, ports.GCS_VEHICLE_PORT)
STOP_WAIT_S = 15.0  # after SIGTERM (it finishes its log), before it is killed


@dataclass
class BundledVehicle:
    """A running bundled vehicle: instance ``i`` is system ``1 + i`` on API port ``14540 + i``.

    ``clock`` is the flight's clock. In lockstep (the default) it is the link itself
    (:class:`gcs.link.lockstep.LockstepLink`, bound before the vehicle started, so nothing it says is lost):
    the vehicle's time advances only as the flight waits, paced to ``speed`` times real time (``math.inf``:
    not paced). Otherwise the vehicle runs ``speed`` times real time on its own. ``log_path`` is its own
    log (ground truth, estimate, wind, its MAVLink), or None.
    """

    process: subprocess.Popen[bytes]
    instance: int
    speed: float
    log_path: Path | None
    clock: Clock
    _key_file: Path | None = field(default=None, repr=False)  # a key given as bytes, written for it
    _link: Transport | None = field(default=None, repr=False)  # lockstep: the link, opened already

    @property
    def api_port(self) -> int:
        return API_PORT + self.instance

    @property
    def sysid(self) -> int:
        return 1 + self.instance

    @property
    def connection(self) -> str:
        return f"udpin:127.0.0.1:{self.api_port}"

    @property
    def lockstep(self) -> bool:
        return self._link is not None

    def open(self) -> Transport:
        """The link to it (gcs's end: it binds the API port the vehicle sends to; in lockstep, the link
        bound before the vehicle started, which is also the clock)."""
        if self._link is not None:
            return self._link
        from gcs.link import open_transport, parse_connection

        return open_transport(parse_connection(self.connection))

    def stop(self) -> None:
        """SIGTERM (the vehicle finishes its log), killed if it has not exited in ``STOP_WAIT_S``."""
        try:
            if self.process.poll() is None:
                self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=5)
        finally:
            if self._link is not None:
                self._link.close()  # the lockstep link, bound at the start (closing twice is harmless)
            if self._key_file is not None:
                self._key_file.unlink(missing_ok=True)
                self._key_file = None

    def __enter__(self) -> BundledVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def free_instance(start: int = 0, *, span: int = 100) -> int:
    """The first instance from ``start`` whose loopback ports are all free now (for flights side by side;
    another process may still take them before the vehicle starts)."""
    for i in range(start, min(start + span, 255)):  # system id 1 + i: at most 255
        socks: list[socket.socket] = []
        try:
            for port in (API_PORT, *OTHER_PORTS):
                socks.append(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
                socks[-1].bind(("127.0.0.1", port + i))
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
        return i
    raise OSError(f"no bundled vehicle instance in {start}..{start + span - 1} has its ports free")


def start_bundled_vehicle(
    *,
    instance: int = 0,
    speed: float = 1.0,
    record: Path | None = None,
    signing_key: bytes | Path | None = None,
    require_signing: bool = False,
    vehicle_file: Path | None = None,
    scenario: Path | None = None,
    extra_args: Sequence[str] = (),
    lockstep: bool = True,
    home: tuple[float, float, float] | None = None,
) -> BundledVehicle:
    """Start ``gcs sim`` (this Python, this gcs) for one flight; it runs until :meth:`BundledVehicle.stop`.

    ``record``: its log; ``signing_key``: a key file, or the 32 key bytes (written to a private temporary
    file for it); ``vehicle_file`` / ``scenario`` / ``extra_args``: what it flies (``gcs sim --vehicle``,
    ``--scenario``, any other ``gcs sim`` argument). ``lockstep`` (default): ``gcs sim --lockstep``, its
    time granted by the link (``speed`` may then be ``math.inf``). Its output is discarded. It runs in its
    own session: Ctrl-C in the terminal is gcs's to handle (hold, land), then gcs stops it. ``home``: its
    home (latitude, longitude in degrees, altitude in m above mean sea level): the mission's, so its GPS track
    lies where the plan is on a map.
    """
    if not (speed > 0 and (lockstep or math.isfinite(speed))):
        raise ValueError(f"speed must be positive (math.inf only in lockstep), got {speed}")
    key_file, temp_key = None, None
    if isinstance(signing_key, bytes):
        fd, name = tempfile.mkstemp(prefix="gcs-sim-key-", suffix=".hex")  # mode 0600
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(signing_key.hex())
        key_file = temp_key = Path(name)
    elif signing_key is not None:
        key_file = signing_key
    # In lockstep gcs paces the vehicle; its own --speed is for after a release (gcs gone)
    args = ["--instance", str(instance), "--speed", str(speed if math.isfinite(speed) else 1.0)]
    args += ["--lockstep"] if lockstep else []
    args += ["--record", str(record)] if record is not None else []
    args += ["--signing-key", str(key_file)] if key_file is not None else []
    args += ["--require-signing"] if require_signing else []
    args += ["--vehicle", str(vehicle_file)] if vehicle_file is not None else []
    args += ["--scenario", str(scenario)] if scenario is not None else []
    args += ["--home", ",".join(f"{x:.9g}" for x in home)] if home is not None else []
    # In lockstep both logs share one time base: the flight's clock reads epoch + granted vehicle time, and
    # the vehicle stamps its log epoch + its simulated time (without it they were 0.74 s apart)
    epoch_ns = time.time_ns()
    args += ["--record-epoch-ns", str(epoch_ns)] if lockstep and record is not None else []
    args += list(extra_args)
    link = None
    try:
        if lockstep:  # bound before the vehicle starts: nothing it says is lost (a port in use: LinkError)
            from gcs.link.lockstep import LockstepLink
            from gcs.link.transport import UdpTransport, parse_connection

            udp = UdpTransport(parse_connection(f"udpin:127.0.0.1:{API_PORT + instance}"))
            link = LockstepLink(udp, speed=speed, start_ns=epoch_ns)
        process = subprocess.Popen(
            [sys.executable, "-m", "gcs.cli.main", "sim", *args],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True,
        )  # fmt: skip
    except BaseException:
        if temp_key is not None:
            temp_key.unlink(missing_ok=True)
        if link is not None:
            link.close()
        raise
    clock: Clock = link if link is not None else ScaledClock(speed) if speed != 1.0 else WallClock()
    return BundledVehicle(process, instance, speed, record, clock, temp_key, link)
