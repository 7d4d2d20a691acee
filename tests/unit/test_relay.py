"""The fault-injecting relay: the pure channel (time passed in) and the real relay on 127.0.0.1.

Fractions are checked against binomial bounds (4.5 standard deviations: with fixed seeds the results are
deterministic anyway, the bounds say the generator does what it is configured to do).
"""

from __future__ import annotations

import itertools
import json
import math
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gcs.relay import FaultChannel, Faults, FaultSpecError, Relay, RelayError, parse_address, parse_faults
from rig.flights import LossyFlight, markdown_table
from rig.ports import free_port

REPO = Path(__file__).resolve().parents[2]
N = 3000


def _payload(seq: int, size: int = 48) -> bytes:
    body = struct.pack("<I", seq)
    return body + bytes((seq * 7 + k) & 0xFF for k in range(size - len(body)))


def _seq(data: bytes) -> int:
    return int(struct.unpack("<I", data[:4])[0])


def _within_binomial(count: int, n: int, p: float, sigmas: float = 4.5) -> bool:
    sd = math.sqrt(n * p * (1 - p))
    return abs(count - n * p) <= sigmas * sd + 1


def _channel(faults: Faults, seed: int = 1) -> FaultChannel:
    return FaultChannel(faults, np.random.default_rng(seed))


def _run_channel(ch: FaultChannel, n: int, dt_s: float = 0.001) -> list[tuple[float, bytes]]:
    """Push ``n`` datagrams ``dt_s`` apart and collect what leaves, with its leaving time (exact steps)."""
    out: list[tuple[float, bytes]] = []
    t = 0.0
    for i in range(n):
        t = i * dt_s
        ch.push(_payload(i), t)
        out += [(t, d) for d in ch.pop_due(t)]
    for k in range(1, 200_000):  # drain: bounded
        due = ch.next_due_s()
        if due is None:
            break
        t = max(t, due)
        out += [(t, d) for d in ch.pop_due(t)]
        assert k < 199_999
    return out


# ----- the pure channel ---------------------------------------------------------------------------------
def test_loss_duplication_and_corruption_fractions_match_the_configuration() -> None:
    ch = _channel(Faults(loss=0.05, duplicate=0.03, corrupt=0.02), seed=7)
    out = _run_channel(ch, N)
    sent = {_payload(i) for i in range(N)}
    c = ch.counters
    assert _within_binomial(c.lost, N, 0.05)
    assert _within_binomial(c.duplicated, N - c.lost, 0.03)
    assert _within_binomial(c.corrupted, N - c.lost, 0.02)
    assert len(out) == N - c.lost + c.duplicated == c.received - c.lost + c.duplicated
    bad = [d for _, d in out if d not in sent]
    assert len(set(bad)) == c.corrupted  # (a corrupted datagram that is also duplicated appears twice)
    for d in set(bad):  # exactly one byte flipped, same length
        k = _seq(d)
        candidates = [k] if k < N and _hamming(d, _payload(k)) == 1 else range(N)
        assert any(_hamming(d, _payload(j)) == 1 for j in candidates)


def _hamming(a: bytes, b: bytes) -> int:
    return sum(x != y for x, y in zip(a, b, strict=True))


def test_jitter_alone_keeps_the_order_and_delays_stay_within_the_configured_window() -> None:
    f = Faults(delay_s=0.05, jitter_s=0.02)
    ch = _channel(f)
    out = _run_channel(ch, 2000, dt_s=0.002)
    seqs = [_seq(d) for _, d in out]
    assert seqs == sorted(seqs)
    delays = np.array([t - _seq(d) * 0.002 for t, d in out])
    assert delays.min() >= 0.05 - 1e-12
    assert delays.max() <= 0.05 + 0.02 + 0.002  # jitter, plus at most one step of waiting behind the previous
    # the FIFO rule only ever adds delay; jitter draws are uniform: the mean is above delay + jitter/2
    assert delays.mean() >= 0.05 + 0.01 - 0.002


def test_reordering_happens_only_when_enabled() -> None:
    base = Faults(delay_s=0.01, jitter_s=0.02, duplicate=0.05, loss=0.05)
    ordered = _run_channel(_channel(base), N)
    seqs = [_seq(d) for _, d in ordered]
    assert all(a <= b for a, b in itertools.pairwise(seqs))  # duplicates adjacent, never earlier
    ch = _channel(Faults(reorder=0.1, reorder_s=0.005))
    out = _run_channel(ch, N)
    seqs = [_seq(d) for _, d in out]
    late = sum(1 for k, s in enumerate(seqs) if k and s < max(seqs[:k]))
    assert _within_binomial(ch.counters.reordered, N, 0.1)
    assert late == ch.counters.reordered  # every held datagram is overtaken (5 ms hold, 1 ms spacing)
    assert sorted(seqs) == list(range(N))  # nothing lost or duplicated by reordering


def test_seeded_channels_repeat_exactly_and_seeds_differ() -> None:
    f = Faults(loss=0.1, delay_s=0.01, jitter_s=0.03, duplicate=0.05, reorder=0.2, corrupt=0.05)
    a = _run_channel(_channel(f, seed=3), 1000)
    b = _run_channel(_channel(f, seed=3), 1000)
    c = _run_channel(_channel(f, seed=4), 1000)
    assert a == b
    assert a != c


def test_decisions_depend_on_the_index_not_on_the_other_faults() -> None:
    # The same seed loses and corrupts the same datagrams whatever else is configured.
    assert _lost(Faults(loss=0.1)) == _lost(Faults(loss=0.1, duplicate=0.2, jitter_s=0.01, reorder=0.5))
    corrupted = Faults(loss=0.1, corrupt=0.3)
    assert _outputs(corrupted) == _outputs(replace(corrupted, duplicate=0.2, jitter_s=0.01, reorder=0.5))


def _outputs(f: Faults) -> set[bytes]:
    return {d for _, d in _run_channel(_channel(f, seed=11), 1000)}


def _lost(f: Faults) -> set[int]:
    return set(range(1000)) - {_seq(d) for d in _outputs(f)}


def test_the_queue_is_bounded() -> None:
    ch = FaultChannel(Faults(delay_s=10.0), np.random.default_rng(0), max_queue=100)
    for i in range(250):
        ch.push(_payload(i), 0.0)
    assert len(ch) == 100
    assert ch.counters.overflow == 150


def test_fault_specs_parse_and_bad_ones_are_refused() -> None:
    f = parse_faults("loss=5%, delay_ms=50, jitter_ms=20, dup=0.01, reorder=0.1, reorder_ms=10, corrupt=1%")
    assert f == Faults(loss=0.05, delay_s=0.05, jitter_s=0.02, duplicate=0.01, reorder=0.1, reorder_s=0.01,
                       corrupt=0.01)  # fmt: skip
    assert parse_faults("loss=0.2", Faults(delay_s=0.05)) == Faults(loss=0.2, delay_s=0.05)
    assert parse_faults("") == Faults()
    for bad in ("loss=1.5", "loss=-0.1", "delay_ms=-1", "jitter_ms=nan", "speed=3", "loss", "loss=x",
                "corrupt_bytes=0", "corrupt_bytes=1.5", "delay_ms=100000"):  # fmt: skip
        with pytest.raises(FaultSpecError):
            parse_faults(bad)
    assert Faults(delay_s=0.05, jitter_s=0.02).scaled_in_time(0.5) == Faults(delay_s=0.025, jitter_s=0.01,
                                                                              reorder_s=0.0025)  # fmt: skip
    assert parse_address("127.0.0.1:14540") == ("127.0.0.1", 14540)
    for bad in ("127.0.0.1", ":1", "h:0", "h:70000", "h:x"):
        with pytest.raises(FaultSpecError):
            parse_address(bad)


# ----- the real relay on 127.0.0.1 ----------------------------------------------------------------------
class Peer:
    """A UDP socket on 127.0.0.1 with a receiving thread that stamps every datagram on arrival."""

    def __init__(self, port: int = 0) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.02)
        self.got: list[tuple[float, bytes, tuple[str, int]]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            self.got.append((time.monotonic(), data, addr))

    def send(self, data: bytes, addr: tuple[str, int]) -> float:
        t = time.monotonic()
        self.sock.sendto(data, addr)
        return t

    def wait_quiet(self, quiet_s: float = 0.3, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        last = -1
        while time.monotonic() < deadline:
            n = len(self.got)
            if n == last:
                return
            last = n
            time.sleep(quiet_s)
        raise AssertionError("the relay kept delivering")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.sock.close()


@pytest.fixture
def peers() -> object:
    vehicle, gcs = Peer(), Peer()
    yield vehicle, gcs
    vehicle.close()
    gcs.close()


def _pump(src: Peer, dst: tuple[str, int], n: int, interval_s: float = 0.0002) -> dict[int, float]:
    sent: dict[int, float] = {}
    t0 = time.monotonic()
    for i in range(n):
        sent[i] = src.send(_payload(i), dst)
        delay = t0 + (i + 1) * interval_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    return sent


def test_relay_both_directions_with_their_own_faults(peers: tuple[Peer, Peer]) -> None:
    vehicle, gcs = peers
    up = Faults(loss=0.2, corrupt=0.05)
    down = Faults(loss=0.05, duplicate=0.1)
    with Relay(("127.0.0.1", 0), gcs.address, up=up, down=down, seed=5) as relay:
        _pump(vehicle, relay.listen_address, N)  # vehicle → gcs first: the relay learns the vehicle
        gcs.wait_quiet()
        _pump(gcs, relay.gcs_side_address, N)
        vehicle.wait_quiet()
        stats = relay.snapshot()
        assert relay.vehicle_addr == vehicle.address
        listen, gcs_side = relay.listen_address, relay.gcs_side_address
    d, u = stats["down"], stats["up"]
    assert d["received"] == N
    assert u["received"] == N  # loopback lost nothing before the relay
    # down: loss and duplicates, as measured at gcs
    down_seqs = [_seq(data) for _, data, _ in gcs.got]
    assert len(set(down_seqs)) == N - d["lost"]
    assert len(down_seqs) - len(set(down_seqs)) == d["duplicated"]
    assert _within_binomial(d["lost"], N, 0.05)
    assert _within_binomial(d["duplicated"], N - d["lost"], 0.1)
    assert d["corrupted"] == 0
    assert {addr for *_, addr in gcs.got} == {gcs_side}
    # up: loss and corruption, as measured at the vehicle, which sees the relay's listening address
    valid = {_payload(i) for i in range(N)}
    up_data = [data for _, data, _ in vehicle.got]
    assert len(up_data) == N - u["lost"]
    assert sum(1 for x in up_data if x not in valid) == u["corrupted"]
    assert _within_binomial(u["lost"], N, 0.2)
    assert _within_binomial(u["corrupted"], N - u["lost"], 0.05)
    assert {addr for *_, addr in vehicle.got} == {listen}  # the vehicle sees one peer, as without a relay
    assert u["duplicated"] == 0
    assert u["delivered"] == len(up_data)
    assert d["delivered"] == len(down_seqs)


def test_relay_delays_are_at_least_the_minimum_and_within_the_jitter(peers: tuple[Peer, Peer]) -> None:
    vehicle, gcs = peers
    f = Faults(delay_s=0.03, jitter_s=0.02)
    with Relay(("127.0.0.1", 0), gcs.address, down=f, seed=2) as relay:
        sent = _pump(vehicle, relay.listen_address, 600, interval_s=0.002)
        gcs.wait_quiet()
    lat = np.array([t - sent[_seq(data)] for t, data, _ in gcs.got])
    assert lat.size == 600
    assert lat.min() >= 0.03  # never early
    # within the jitter window, plus scheduling on a busy 2-core machine (median well inside)
    assert np.percentile(lat, 99) <= 0.03 + 0.02 + 0.004
    assert lat.max() <= 0.03 + 0.02 + 0.025
    # the relay follows the channel's model: the same seed and send times give the same delays, plus
    # a fraction of a millisecond of scheduling
    model = FaultChannel(f, np.random.default_rng([2, 1]))  # the relay's down generator for seed 2
    leave: dict[int, float] = {}
    for seq, t in sorted(sent.items()):
        model.push(_payload(seq), t)
    while (due := model.next_due_s()) is not None:
        leave.update((_seq(d), due) for d in model.pop_due(due))
    extra = np.array([t - leave[_seq(data)] for t, data, _ in gcs.got])
    assert extra.min() >= 0.0
    assert float(np.median(extra)) <= 0.002
    seqs = [_seq(data) for _, data, _ in gcs.got]
    assert seqs == sorted(seqs)  # jitter without --reorder keeps the order


def test_relay_reorders_only_when_asked(peers: tuple[Peer, Peer]) -> None:
    vehicle, gcs = peers
    with Relay(("127.0.0.1", 0), gcs.address, down=Faults(jitter_s=0.01), seed=1) as relay:
        _pump(vehicle, relay.listen_address, 1000, interval_s=0.0005)
        gcs.wait_quiet()
    seqs = [_seq(data) for _, data, _ in gcs.got]
    assert seqs == list(range(1000))
    gcs.got.clear()
    with Relay(("127.0.0.1", 0), gcs.address, down=Faults(reorder=0.1, reorder_s=0.01), seed=1) as relay:
        _pump(vehicle, relay.listen_address, 1000, interval_s=0.0005)
        gcs.wait_quiet()
        held = relay.snapshot()["down"]["reordered"]
    seqs = [_seq(data) for _, data, _ in gcs.got]
    assert sorted(seqs) == list(range(1000))
    late = sum(1 for k, s in enumerate(seqs) if k and s < max(seqs[:k]))
    assert _within_binomial(held, 1000, 0.1)
    assert late >= 0.9 * held  # 10 ms hold at 0.5 ms spacing: held datagrams are overtaken


def test_seeded_relay_runs_repeat_exactly(peers: tuple[Peer, Peer]) -> None:
    vehicle, gcs = peers
    f = Faults(loss=0.1, duplicate=0.05, corrupt=0.05)
    runs = []
    for seed in (9, 9, 10):
        gcs.got.clear()
        with Relay(("127.0.0.1", 0), gcs.address, down=f, seed=seed) as relay:
            _pump(vehicle, relay.listen_address, 1000)
            gcs.wait_quiet()
            assert relay.snapshot()["down"]["received"] == 1000
        runs.append([data for _, data, _ in gcs.got])
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_relay_stops_promptly_and_frees_its_ports() -> None:
    relay = Relay(("127.0.0.1", 0), ("127.0.0.1", 9), down=Faults(delay_s=5.0))
    relay.start()
    listen = relay.listen_address
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(b"queued for 5 s", listen)
    time.sleep(0.05)
    t0 = time.monotonic()
    relay.stop()
    assert time.monotonic() - t0 < 2.5  # not the 5 s the queued datagram waits (any load)
    assert not relay.running
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(listen)  # free again
    # a port in use is a typed error, and nothing is left open
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        busy = s.getsockname()
        with pytest.raises(RelayError, match="cannot bind"):
            Relay(busy, ("127.0.0.1", 9)).start()


def test_gcs_relay_command_line(peers: tuple[Peer, Peer]) -> None:
    vehicle, gcs = peers
    listen = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli.main", "relay", "--listen", f"127.0.0.1:{listen}", "--gcs",
         f"127.0.0.1:{gcs.address[1]}", "--loss", "0.5", "--down", "dup=0.2", "--seed", "4", "--json"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert proc.stderr is not None
        banner = proc.stderr.readline()  # written once both sockets are bound
        assert "gcs relay:" in banner, banner + proc.stderr.read()
        _pump(vehicle, ("127.0.0.1", listen), 400, interval_s=0.001)
        gcs.wait_quiet()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=5)
    assert proc.returncode == 0, err
    stats = json.loads(out)
    d = stats["down"]
    assert d["received"] == 400
    assert _within_binomial(d["lost"], 400, 0.5)
    assert d["delivered"] == len(gcs.got) == 400 - d["lost"] + d["duplicated"]
    assert d["duplicated"] > 0


def test_gcs_relay_refuses_bad_arguments() -> None:
    res = subprocess.run([sys.executable, "-m", "gcs.cli.main", "relay", "--loss", "2"], cwd=REPO,
                         capture_output=True, text=True, timeout=30, check=False)  # fmt: skip
    assert res.returncode == 2
    assert "loss must be a probability" in res.stderr
    assert "Traceback" not in res.stderr


# ----- judging a flight through the relay (rig.flights, no processes) ---------------------------------------
def _flight(code: int | None, result: str = "completed", rms: float = 0.01, peak: float = 0.02,
            safe: bool = True) -> LossyFlight:  # fmt: skip
    summary = {"result": result, "rms_error_m": rms, "max_error_m": peak, "rate_hz": 100.0}
    relay = {"up": {"received": 10, "lost": 2}, "down": {"received": 20, "lost": 3, "corrupted": 1}}
    return LossyFlight(
        "loss 20%", "square", "attitude", code, summary, relay, ["HOLD", "OFFBOARD"], safe, 30.0
    )


@pytest.mark.parametrize(
    ("flight", "ok", "outcome"),
    [
        (_flight(0), True, "completed"),
        (_flight(0, rms=0.051), False, "completed OUT OF BOUND"),
        (_flight(0, peak=0.151), False, "completed OUT OF BOUND"),
        (_flight(0, safe=False), False, "completed, VEHICLE NOT LANDED"),
        (_flight(11, "aborted: heartbeat lost for more than 3 s"), True, "aborted 11 (link lost)"),
        (_flight(10, "aborted: tracking error 0.2 m at t=1 s is beyond 0.15 m"), True,
         "aborted 10 (tracking)"),
        (_flight(12, "aborted: heartbeat lost for more than 3 s"), False,
         "aborted 12 (left offboard), WRONG CODE for 'aborted: heartbeat lost for more than 3 s'"),
        (_flight(13, "aborted: takeoff: not reached within 60 s", safe=False), False,
         "aborted 13 (preflight), VEHICLE NOT LANDED"),
        (_flight(5, "?"), False, "exit 5 (unexpected): ?"),
        (_flight(None), False, "HANG (killed)"),
    ],
)  # fmt: skip
def test_a_flight_is_judged_by_its_bound_its_exit_code_and_how_the_vehicle_ended(
    flight: LossyFlight, ok: bool, outcome: str
) -> None:
    assert flight.verdict == (ok, outcome)


def test_a_flight_without_a_summary_is_a_failure_and_the_table_shows_every_counter() -> None:
    f = _flight(5)
    f.summary = None
    f.stderr_tail = "gcs fly: arm: no COMMAND_ACK after 4 tries of 1 s"
    assert f.verdict == (False, "exit 5, no summary: gcs fly: arm: no COMMAND_ACK after 4 tries of 1 s")
    table = markdown_table([_flight(0), f])
    lines = table.splitlines()
    assert len(lines) == 4
    assert lines[2].startswith(
        "| loss 20% | square | attitude | completed (0) | 1.0 | 2.0 | 100.0 | 10/20 | 2/3 |"
    )
    assert "✗" in lines[3]
    assert lines[3].count("—") == 3  # no RMS, max, rate
