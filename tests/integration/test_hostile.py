"""Hostile packets: what strangers' datagrams can and cannot do to gcs and to the bundled vehicle.

The fast tests pin each defence on its own, with real UDP sockets on 127.0.0.1 (a stranger cannot redirect
what gcs sends, cut a frame of the next datagram, feed telemetry before the vehicle is chosen or from
another component, hold our telemetry back in the socket, or lock gcs out with a forged signature; the
vehicle keeps its peer and reports what it rejects). Two flights: ``gcs fly`` with 15,000 seeded hostile
datagrams sent to the vehicle's two ports and to gcs's own port while it streams, and ``gcs fly --sysid``
with a second vehicle sending to the same gcs port. Every loop is bounded in count and time; every socket,
thread and process is stopped at the end.
"""

from __future__ import annotations

import contextlib
import json
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from gcs.clock import WallClock
from gcs.link import MavlinkSession, open_transport, parse_connection, px4
from gcs.recorder import iter_records
from rig.hostile import AUTHORITY_KINDS, HostileTraffic, attack_plan, fly_under_attack
from rig.ports import free_instance, free_port
from sim import autopilot as ap
from sim.endpoint import MAX_DATAGRAM_READ, PEER_TIMEOUT_S, Endpoint, EndpointConfig
from sim.runner import KinematicVehicle, SimConfig, Simulation, run, vehicle_params

REPO = Path(__file__).resolve().parents[2]
MISSION = REPO / "missions" / "square.yaml"
KEY = bytes(range(32))


def _udp(port: int = 0) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(1.0)
    return sock


def _frame(msg: Any, sysid: int, compid: int = 1, key: bytes | None = None, ts: int | None = None) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id = key, True, 0
        mav.signing.timestamp = ts if ts is not None else int((time.time() - 1420070400) * 100_000)
    return bytes(msg.pack(mav))


def _heartbeat(mode: tuple[int, int] = px4.HOLD) -> Any:
    return mavlink.MAVLink_heartbeat_message(2, 12, 1, px4.custom_mode(*mode), 3, 3)


def _position(x: float) -> Any:
    return mavlink.MAVLink_local_position_ned_message(1000, x, 0.0, -2.0, 0.0, 0.0, 0.0)


@contextlib.contextmanager
def _gcs_session(**kw: Any) -> Iterator[tuple[MavlinkSession, int]]:
    port = free_port()
    transport = open_transport(parse_connection(f"udpin:127.0.0.1:{port}"))
    try:
        yield MavlinkSession(transport, clock=WallClock(), **kw), port
    finally:
        transport.close()


def _poll_until(session: MavlinkSession, cond: Any, n: int = 100) -> None:
    for _ in range(n):  # bounded
        session.poll(0.02)
        if cond():
            return
    raise AssertionError(f"condition not met; counters {session.counters()}")


# ----- the generator ----------------------------------------------------------------------------------------
def test_the_generator_is_seeded_and_its_ordinary_kinds_never_address_the_flown_vehicle() -> None:
    a = attack_plan(3000, seed=5, instance=3, protect_sysid=4)[0]
    b = attack_plan(3000, seed=5, instance=3, protect_sysid=4)[0]
    assert [p[2].data for p in a] == [p[2].data for p in b]
    assert len(a) == 3000
    assert {p[0] for p in a} == {"vehicle_api", "vehicle_gcs_link", "gcs"}
    oracle = HostileTraffic(np.random.default_rng(0), role="vehicle", protect_sysid=4)
    assert not any(oracle.harmful(p[2].data) for p in a)
    assert len({p[2].kind for p in a}) >= 13
    # the authority kinds are exactly the frames that would act if a vehicle accepted them
    auth = HostileTraffic(
        np.random.default_rng(1), role="vehicle", protect_sysid=4, mix=AUTHORITY_KINDS, key=KEY
    )
    made = auth.datagrams(300)
    assert {d.kind for d in made} == set(AUTHORITY_KINDS)
    assert all(oracle.harmful(d.data) for d in made)


# ----- gcs's side -------------------------------------------------------------------------------------------
def test_a_stranger_cannot_redirect_what_gcs_sends() -> None:
    with _gcs_session(target_sysid=7) as (session, port):
        vehicle, stranger = _udp(), _udp()
        try:
            vehicle.sendto(_frame(_heartbeat(), 7), ("127.0.0.1", port))
            session.wait_heartbeat(timeout_s=2)
            # garbage, another system's heartbeat and a frame in our vehicle's name from another component
            for data in (b"\xfd\x09garbage", _frame(_heartbeat(), 9), _frame(_position(50.0), 7, compid=42)):
                stranger.sendto(data, ("127.0.0.1", port))
            _poll_until(session, lambda: session.counters()["datagrams"] >= 4)
            session.send(mavlink.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
            assert vehicle.recv(1000)  # the command went to the vehicle ...
            stranger.settimeout(0.2)
            with pytest.raises(TimeoutError):
                stranger.recv(1000)  # ... and nothing to the stranger
        finally:
            vehicle.close()
            stranger.close()


def test_only_the_chosen_autopilot_is_heard_and_nothing_before_it() -> None:
    with _gcs_session() as (session, port):
        tx = _udp()
        try:
            tx.sendto(_frame(_position(99.0), 5), ("127.0.0.1", port))  # telemetry before any heartbeat
            tx.sendto(_frame(_heartbeat(), 5, compid=100), ("127.0.0.1", port))  # a camera's heartbeat
            _poll_until(session, lambda: session.counters()["datagrams"] >= 2)
            assert session.vehicle is None
            assert "LOCAL_POSITION_NED" not in session.latest
            tx.sendto(_frame(_heartbeat(), 5), ("127.0.0.1", port))
            session.wait_heartbeat(timeout_s=2)
            tx.sendto(_frame(_position(50.0), 5, compid=100), ("127.0.0.1", port))  # other component
            tx.sendto(_frame(_position(60.0), 6), ("127.0.0.1", port))  # other system
            tx.sendto(_frame(_position(1.0), 5), ("127.0.0.1", port))  # ours
            _poll_until(session, lambda: "LOCAL_POSITION_NED" in session.latest)
            assert session.latest["LOCAL_POSITION_NED"].x == pytest.approx(1.0)
            c = session.counters()
            assert c["ignored_before_vehicle"] == 2
            assert c["ignored_other_components"] == 1
            assert c["ignored_other_systems"] == 1
        finally:
            tx.close()


def test_a_truncated_frame_does_not_swallow_the_next_datagram_and_one_poll_reads_past_strangers() -> None:
    with _gcs_session(target_sysid=5) as (session, port):
        tx = _udp()
        try:
            tx.sendto(_frame(_heartbeat(), 5), ("127.0.0.1", port))
            session.wait_heartbeat(timeout_s=2)
            # 50 strangers' datagrams (a frame cut short after its header first), then our telemetry
            tx.sendto(_frame(_position(9.0), 8)[:12], ("127.0.0.1", port))
            for k in range(49):
                tx.sendto(_frame(_position(float(k)), 8), ("127.0.0.1", port))
            tx.sendto(_frame(_position(2.0), 5), ("127.0.0.1", port))
            time.sleep(0.1)
            msgs = session.poll(0.5)
            assert [m.get_type() for m in msgs] == ["LOCAL_POSITION_NED"]
            assert msgs[0].x == pytest.approx(2.0)
            assert session.counters()["bad_data"] == 1
            assert session.counters()["ignored_other_systems"] == 49
        finally:
            tx.close()


def test_a_forged_signature_with_a_future_timestamp_does_not_lock_gcs_out() -> None:
    with _gcs_session(target_sysid=5) as (session, port):
        session.setup_signing(KEY)
        tx = _udp()
        try:
            tx.sendto(_frame(_heartbeat(), 5, key=KEY), ("127.0.0.1", port))
            session.wait_heartbeat(timeout_s=2)
            future = int((time.time() - 1420070400 + 3600) * 100_000)
            tx.sendto(_frame(_position(50.0), 5, key=bytes(32), ts=future), ("127.0.0.1", port))  # wrong key
            tx.sendto(_frame(_position(60.0), 5), ("127.0.0.1", port))  # unsigned
            tx.sendto(_frame(_position(1.0), 5, key=KEY), ("127.0.0.1", port))  # the vehicle, signed, now
            _poll_until(session, lambda: "LOCAL_POSITION_NED" in session.latest)
            assert session.latest["LOCAL_POSITION_NED"].x == pytest.approx(1.0)
            assert session.counters()["bad_signature"] == 2
        finally:
            tx.close()


# ----- the vehicle's side -----------------------------------------------------------------------------------
def test_the_vehicle_keeps_its_peer_against_strangers_and_reports_what_it_rejects() -> None:
    instance = free_instance(62)
    endpoint = Endpoint(ap.Autopilot(vehicle_params(SimConfig())), EndpointConfig(instance=instance))
    peer, stranger = _udp(), _udp()
    try:
        me, them = peer.getsockname(), stranger.getsockname()
        hb = _frame(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), 255, 190)
        endpoint.handle_datagram("api", hb, me)
        endpoint.tick(0.5)
        for data in (b"\x00" * 40, _frame(_heartbeat(), 77), _frame(_position(1.0), 77)[:-3]):
            endpoint.handle_datagram("api", data, them)
        assert endpoint.links["api"].remote == me  # the stranger's valid heartbeat moved nothing
        endpoint.tick(1.5)  # a report is due: counters as STATUSTEXT to the peer
        texts = []
        peer.settimeout(0.2)
        with contextlib.suppress(TimeoutError):
            for _ in range(200):  # bounded
                for msg in mavlink.MAVLink(None).parse_buffer(peer.recv(65535)) or []:
                    if msg.get_type() == "STATUSTEXT":
                        texts.append(msg.text)
        assert any(t.startswith("rx dg=4 ") and "bad=2" in t for t in texts), texts
        assert any(t.startswith("rx tgt=0 ") for t in texts), texts
        # once the peer has been silent for PEER_TIMEOUT_S, another client may take the link
        endpoint.tick(0.5 + PEER_TIMEOUT_S + 0.1)
        endpoint.handle_datagram("api", hb, them)
        assert endpoint.links["api"].remote == them
    finally:
        endpoint.close()
        peer.close()
        stranger.close()


def test_the_vehicle_reads_at_most_px4s_buffer_of_an_oversized_datagram() -> None:
    instance = free_instance(62)
    endpoint = Endpoint(ap.Autopilot(vehicle_params(SimConfig())), EndpointConfig(instance=instance))
    tx = _udp()
    try:
        frames = b"".join(_frame(_heartbeat(), 90) for _ in range(3000))  # 63 kB of valid frames
        tx.sendto(frames[:65000], ("127.0.0.1", 14580 + instance))
        for _ in range(50):  # bounded
            if endpoint.poll(0.05):
                break
        c = endpoint.counters
        assert c.rx_datagrams == 1
        assert c.by_type["HEARTBEAT"] == MAX_DATAGRAM_READ // len(_frame(_heartbeat(), 90))
        assert c.rx_malformed == 1  # the frame cut at the end of the buffer
    finally:
        endpoint.close()
        tx.close()


# ----- flights ----------------------------------------------------------------------------------------------
def test_a_flight_goes_on_under_15000_hostile_datagrams(tmp_path: Path) -> None:
    instance = free_instance(40)
    result = fly_under_attack(MISSION, tmp_path / "attacked.mcap", datagrams=15_000, rate_per_s=1500.0,
                              seed=7, instance=instance, timeout_s=150.0)  # fmt: skip
    info = result.as_dict()
    assert result.exit_code == 0, (result.stderr, info)
    flight = result.summary
    assert flight["result"] == "completed"
    assert flight["rms_error_m"] <= 0.05, flight
    assert flight["max_error_m"] <= 0.15, flight
    assert result.sent.sent == 15_000
    assert result.sent.errors == 0
    assert info["modes_during_attack"][0] == "OFFBOARD"
    link = flight["link"]
    assert link["bad_data"] > 1000
    assert link["unknown"] > 100
    assert link["ignored_other_systems"] > 1000
    assert link["ignored_other_components"] > 100
    v = result.vehicle
    assert v["bad"] > 2000, v
    assert v["unk"] > 500, v
    assert v["tgt"] > 1000, v
    assert v["err"] == 0, v
    assert v["dg"] >= 9000, v


class _ForeignVehicle:
    """A second bundled vehicle (another instance: another system id) whose API link sends to ``port``."""

    def __init__(self, instance: int, port: int) -> None:
        self.stop = threading.Event()
        self.box: dict[str, Any] = {}
        ready = threading.Event()

        def on_ready(sim: Simulation) -> None:
            sim.endpoint.links["api"].remote = ("127.0.0.1", port)
            self.box["sim"] = sim
            ready.set()

        def target() -> None:
            try:
                run(SimConfig(instance=instance, status_interval_s=0.0, dt_s=0.005), clock_or_speed=1.0,
                    stop_event=self.stop, vehicle=KinematicVehicle(dt=0.005), on_ready=on_ready)  # fmt: skip
            except BaseException as exc:
                self.box["error"] = exc
                ready.set()

        self.thread = threading.Thread(target=target, name=f"foreign-sim-{instance}", daemon=True)
        self.thread.start()
        assert ready.wait(10), "the foreign vehicle did not start"
        assert "error" not in self.box, self.box.get("error")

    @property
    def sim(self) -> Simulation:
        return self.box["sim"]

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=10)


def test_gcs_flies_only_the_vehicle_it_was_told_to(tmp_path: Path) -> None:
    ours = free_instance(40)
    theirs = free_instance(ours + 1)
    log = tmp_path / "sysid.mcap"
    foreign = _ForeignVehicle(theirs, 14540 + ours)  # its heartbeats reach gcs's port first
    try:
        res = subprocess.run(
            [sys.executable, "-m", "gcs.cli.main", "fly", str(MISSION), "--instance", str(ours), "--sysid",
             str(1 + ours), "--sim-speed", "max", "--log", str(log), "--json"],
            capture_output=True, text=True, timeout=150, cwd=REPO, check=False,
        )  # fmt: skip
    finally:
        foreign.close()
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["result"] == "completed"
    assert summary["rms_error_m"] <= 0.05
    assert summary["link"]["ignored_other_systems"] > 100  # the other vehicle's telemetry, dropped
    heard = {r.decoded()["sysid"] for r in iter_records(log) if r.topic == "/mavlink/in"}
    assert heard == {1 + ours, 1 + theirs}
    c = foreign.sim.endpoint.counters
    assert c.rx_datagrams == 0  # gcs never sent the other vehicle anything: no command, no setpoint
    assert not foreign.sim.autopilot.armed
