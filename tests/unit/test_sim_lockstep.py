"""The bundled vehicle in lockstep: time moves only at grants, what arrives between them waits for one.

A real ``Simulation`` (kinematic vehicle, real UDP on 127.0.0.1) runs ``run_lockstep`` in a thread; the
test is the ground station, speaking MAVLink from a plain socket.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from rig.ports import free_instance
from sim.endpoint import API_LOCAL_PORT, API_REMOTE_PORT
from sim.runner import KinematicVehicle, SimConfig, Simulation


class Ground:
    def __init__(self, instance: int, sysid: int = 255) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", API_REMOTE_PORT + instance))
        self.vehicle = ("127.0.0.1", API_LOCAL_PORT + instance)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.rx = mavlink.MAVLink(None)
        self.rx.robust_parsing = True

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), self.vehicle)

    def grant(self, t_ms: int) -> None:
        self.send(mavlink.MAVLink_system_time_message(0, t_ms))

    def receive(self, wall_s: float, until: str | None = None, until_ms: int | None = None) -> list[Any]:
        """Messages within ``wall_s`` (real seconds), or up to the SYSTEM_TIME answer ``until_ms``."""
        out: list[Any] = []
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            self.sock.settimeout(max(end - time.monotonic(), 0.001))
            try:
                data = self.sock.recv(8000)
            except TimeoutError:
                break
            for m in self.rx.parse_buffer(data) or []:
                out.append(m)
                if (
                    until is not None
                    and m.get_type() == until
                    and (until_ms is None or m.time_boot_ms >= until_ms)
                ):
                    return out
        return out

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def lockstep() -> Iterator[tuple[Simulation, Ground, threading.Event, list[bool]]]:
    instance = free_instance(120)
    ground = Ground(instance)
    cfg = SimConfig(instance=instance, lockstep=True, lockstep_release_s=0.5, status_interval_s=0.0)
    sim = Simulation(cfg, vehicle=KinematicVehicle())
    stop = threading.Event()
    released: list[bool] = []
    thread = threading.Thread(target=lambda: released.append(sim.run_lockstep(stop)), daemon=True)
    thread.start()
    try:
        yield sim, ground, stop, released
    finally:
        stop.set()
        thread.join(timeout=5)
        sim.close()
        ground.close()


def test_time_stands_still_without_a_grant(lockstep: Any) -> None:
    sim, ground, _, _ = lockstep
    first = ground.receive(0.3)
    assert "HEARTBEAT" in [m.get_type() for m in first]  # what it says at boot, unasked
    assert {getattr(m, "time_boot_ms", 0) for m in first} == {0}
    assert sim.t_s == 0.0


def test_what_arrives_between_grants_is_handled_at_the_next_one(lockstep: Any) -> None:
    sim, ground, _, _ = lockstep
    ground.receive(0.2)
    ground.send(mavlink.MAVLink_command_long_message(1 + sim.config.instance, 1,
                mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                0, 0, 0, 0, 0, 0))  # fmt: skip
    assert [m.get_type() for m in ground.receive(0.3)] == []  # deferred: no answer without a grant
    ground.grant(20)
    got = ground.receive(5.0, until="SYSTEM_TIME", until_ms=20)
    names = [m.get_type() for m in got]
    assert names[-1] == "SYSTEM_TIME", names
    assert got[-1].time_boot_ms == 20
    # the command was answered at the grant's start (t = 0), before any telemetry of the step
    assert names.index("COMMAND_ACK") < min(i for i, m in enumerate(got) if getattr(m, "time_boot_ms", 0) > 0)
    assert max(getattr(m, "time_boot_ms", 0) for m in got) == 20
    assert sim.t_s == pytest.approx(0.020)
    assert ground.receive(0.3) == []  # the step is over: silence until the next grant


def test_a_grant_from_another_system_is_not_a_grant(lockstep: Any) -> None:
    sim, ground, _, _ = lockstep
    ground.grant(10)
    ground.receive(5.0, until="SYSTEM_TIME", until_ms=10)
    other = Ground.__new__(Ground)
    other.sock, other.vehicle = ground.sock, ground.vehicle
    other.mav = mavlink.MAVLink(None, srcSystem=77, srcComponent=190)
    other.grant(500)
    end = time.monotonic() + 5.0
    while sim.endpoint.counters.lockstep_foreign == 0 and time.monotonic() < end:
        time.sleep(0.01)  # until the vehicle has read it (its loop polls every 50 ms)
    assert sim.endpoint.counters.lockstep_foreign == 1
    ground.grant(20)  # the partner's next grant is served: the stranger's 500 ms was not
    ground.receive(5.0, until="SYSTEM_TIME", until_ms=20)
    assert sim.t_s == pytest.approx(0.020)


def _request(ground: Ground, sysid: int) -> None:
    ground.send(mavlink.MAVLink_command_long_message(sysid, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))  # fmt: skip


def test_a_silent_partner_releases_the_vehicle_to_its_clock(lockstep: Any) -> None:
    sim, ground, _stop, released = lockstep
    ground.grant(10)
    ground.receive(5.0, until="SYSTEM_TIME", until_ms=10)
    _request(ground, 1 + sim.config.instance)  # waits for a grant that never comes
    said = ground.receive(3.0, until="STATUSTEXT")
    assert said[-1].text.startswith("lockstep partner silent")
    deadline = time.monotonic() + 2.0
    while not released and time.monotonic() < deadline:
        time.sleep(0.01)
    assert released == [True]
    assert not sim.endpoint.lockstep
    assert sim.endpoint.counters.commands == 1  # what waited was handled at the release
    _request(ground, 1 + sim.config.instance)
    end = time.monotonic() + 3.0
    while sim.endpoint.counters.commands < 2 and time.monotonic() < end:
        sim.endpoint.poll(0.05)  # (its loop has returned: the test polls) handled at once, no grant
    assert sim.endpoint.counters.commands == 2
