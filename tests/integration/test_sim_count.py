"""``gcs sim --count N``: N bundled vehicles from one command, as PX4 multi-instance SITL gives them: each on
its instance's ports with system id 1 + instance, homes ``--spacing`` apart east, all stopped by one
SIGTERM (real processes, UDP on 127.0.0.1)."""

from __future__ import annotations

import math
import signal
import subprocess

from rig.ports import free_instance
from rig.procs import gcs_command, stop
from rig.watch import GroundLink

WGS84_A, WGS84_E2 = 6378137.0, 6.69437999014e-3


def _east_m(lat0: float, lon0: float, lon: float) -> float:
    phi = math.radians(lat0)
    return math.radians(lon - lon0) * WGS84_A / math.sqrt(1.0 - WGS84_E2 * math.sin(phi) ** 2) * math.cos(phi)


def test_count_starts_every_vehicle_on_its_instance_spaced_east_and_one_sigterm_stops_them_all() -> None:
    first = free_instance(120, span=60)
    while free_instance(first + 1, span=40) != first + 1 or free_instance(first + 2, span=40) != first + 2:
        first = free_instance(first + 1, span=60)
    links = [GroundLink.bundled(first + k) for k in range(3)]
    cmd = gcs_command("sim", "--count", 3, "--instance", first, "--spacing", 5, "--quiet")
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        for k, g in enumerate(links):
            assert g.wait(lambda g=g: g.lat_lon_deg is not None, 60), f"vehicle {k}: no GLOBAL_POSITION_INT"
        (lat0, lon0), *_ = (g.lat_lon_deg for g in links if g.lat_lon_deg is not None)
        for k, g in enumerate(links):
            assert g.lat_lon_deg is not None
            assert abs(_east_m(lat0, lon0, g.lat_lon_deg[1]) - 5.0 * k) < 0.2, (k, g.lat_lon_deg)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0, proc.stderr.read() if proc.stderr else ""
        for g in links:  # what they sent before they stopped may still wait in the sockets: read it first
            g.wait(lambda: False, 0.5)
        for g in links:
            g.lat_lon_deg = None
            assert not g.wait(lambda g=g: g.lat_lon_deg is not None, 2.0), (
                "a vehicle still talks after SIGTERM"
            )
    finally:
        stop(proc)
        for g in links:
            g.close()
