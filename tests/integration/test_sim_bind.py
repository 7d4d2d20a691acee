"""The bundled vehicle listens on loopback unless told otherwise: its sockets, read from /proc."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _udp_sockets_of(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every IPv4/IPv6 UDP socket the process holds, from /proc/<pid>/fd and /proc/net."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = []
    for table, width in (("/proc/net/udp", 8), ("/proc/net/udp6", 32)):
        if not os.path.exists(table):
            continue
        with open(table) as fh:
            next(fh)
            for line in fh:
                cols = line.split()
                if cols[9] not in inodes:
                    continue
                addr_hex, port_hex = cols[1].split(":")
                raw = bytes.fromhex(addr_hex)
                if width == 8:
                    addr = socket.inet_ntop(socket.AF_INET, raw[::-1])
                else:  # four little-endian 32-bit words
                    addr = socket.inet_ntop(
                        socket.AF_INET6, b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
                    )
                found.append((addr, int(port_hex, 16)))
    return found


@pytest.mark.skipif(not os.path.exists("/proc/net/udp"), reason="needs Linux /proc")
@pytest.mark.parametrize(("args", "expected"), [((), "127.0.0.1"), (("--bind", "0.0.0.0"), "0.0.0.0")])
def test_the_vehicle_binds_loopback_unless_told_otherwise(args: tuple[str, ...], expected: str) -> None:
    quiet = subprocess.DEVNULL
    proc = subprocess.Popen([sys.executable, "-m", "gcs.cli.main", "sim", "--instance", "33", *args],
                            cwd=REPO, stdin=quiet, stdout=quiet, stderr=quiet)  # fmt: skip
    try:
        deadline = time.monotonic() + 20
        socks: list[tuple[str, int]] = []
        while time.monotonic() < deadline and len(socks) < 2:  # the API and GCS links
            time.sleep(0.1)
            socks = _udp_sockets_of(proc.pid)
        assert {port for _, port in socks} >= {14580 + 33, 18570 + 33}
        assert all(addr == expected for addr, _ in socks), socks
    finally:
        proc.terminate()
        proc.wait(timeout=15)


def test_ports_in_use_are_a_message_not_a_traceback() -> None:
    blocker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    blocker.bind(("127.0.0.1", 14580 + 34))  # the API link port of instance 34
    try:
        cmd = [sys.executable, "-m", "gcs.cli.main", "sim", "--instance", "34", "--duration", "1"]
        res = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60, check=False)
    finally:
        blocker.close()
    assert res.returncode == 1
    assert "cannot bind" in res.stderr
    assert "--instance" in res.stderr
    assert "Traceback" not in res.stderr


def test_a_failing_recording_stops_the_recording_not_the_vehicle(capsys: pytest.CaptureFixture[str]) -> None:
    from gcs.cli.sim import _RecordingHooks
    from gcs.recorder import RecorderError

    class FullDisk:
        writes = 0

        def write(self, *args: object) -> None:
            self.writes += 1
            raise RecorderError("flight.mcap: No space left on device")

    rec = FullDisk()
    hooks = _RecordingHooks(rec, 0)
    for _ in range(3):
        hooks._write("/sim/truth", "gcs.GroundTruth", {}, 0)  # no exception reaches the simulation loop
    assert rec.writes == 1  # tried once, then the recording is off
    assert "recording stopped, the vehicle goes on" in capsys.readouterr().err
