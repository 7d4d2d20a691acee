"""``gcs fly --live`` and ``gcs sim --live`` as a person uses them: real processes, the bundled vehicle, a
real Foxglove WebSocket client (tests/foxglove_client.py) connected during the flight, every message
received decoded and validated against the schema the server advertised, and the MCAP written read back."""

from __future__ import annotations

import json
import queue
import re
import socket
import subprocess
import threading
import time
from collections import Counter
from pathlib import Path
from typing import IO

from gcs.recorder import check, inspect, iter_records
from rig.ports import free_instance
from rig.procs import MISSIONS, REPO, gcs_command, stop
from tests.foxglove_client import FoxgloveClient, Message, connect_when_up

URL = re.compile(r"live view on (ws://\S+)")


def _lines(stream: IO[str], into: queue.SimpleQueue[str]) -> threading.Thread:
    def read() -> None:
        for line in stream:
            into.put(line)

    t = threading.Thread(target=read, daemon=True)
    t.start()
    return t


def _announced_url(proc: subprocess.Popen[str], lines: queue.SimpleQueue[str], *, within_s: float) -> str:
    """The URL the process printed on stderr (``gcs fly: live view on ws://...``)."""
    deadline = time.monotonic() + within_s
    seen = []
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.2)
        except queue.Empty:
            assert proc.poll() is None, f"exited {proc.returncode}: {''.join(seen)}"
            continue
        seen.append(line)
        found = URL.search(line)
        if found:
            return found.group(1)
    raise AssertionError(f"no live view announced within {within_s} s: {''.join(seen)}")


def _drained(q: queue.SimpleQueue[str]) -> list[str]:
    out = []
    while True:
        try:
            out.append(q.get_nowait())
        except queue.Empty:
            return out


def _validated(msgs: list[Message]) -> Counter[str]:
    """Messages per topic, after each was decoded as JSON and validated against its advertised schema."""
    for msg in msgs:
        msg.channel.validate(json.loads(msg.payload))
    return Counter(msg.channel.topic for msg in msgs)


def test_gcs_fly_live_serves_the_flight_as_it_is_recorded(tmp_path: Path) -> None:
    log = tmp_path / "flight.mcap"
    instance = free_instance(200)  # above the other flight tests' and the SITL rigs'
    proc = subprocess.Popen(
        gcs_command("fly", MISSIONS / "square.yaml", "--sim-speed", "max", "--instance", instance,
                    "--live", "0", "--log", log, "--json"),
        cwd=REPO, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    err: queue.SimpleQueue[str] = queue.SimpleQueue()
    out: queue.SimpleQueue[str] = queue.SimpleQueue()
    try:
        assert proc.stdout is not None
        assert proc.stderr is not None
        _lines(proc.stderr, err)
        _lines(proc.stdout, out)
        url = _announced_url(proc, err, within_s=60)
        assert url.startswith("ws://127.0.0.1:")
        with connect_when_up(url, within_s=10) as client:
            msgs = client.receive_all(until_s=240)  # until the flight ends and the server closes
        proc.wait(timeout=60)
    finally:
        stop(proc)
    stderr = "".join(_drained(err))
    assert proc.returncode == 0, stderr
    summary = json.loads("".join(_drained(out)))
    assert summary["result"] == "completed"
    counts = _validated(msgs)
    flight = {"/setpoint", "/telemetry", "/vehicle/pose", "/tracking_error", "/events", "/mavlink/in",
              "/mavlink/out", "/plan/trajectory", "/plan/scene"}  # fmt: skip
    assert flight <= set(counts), counts
    assert counts["/setpoint"] > 100, counts
    # The same topics as the file, with the file's schemas; every message of the file validates too.
    info = inspect(log)
    assert info.finished
    assert check(log).ok
    in_file = {c.topic: c.schema for c in info.channels}
    assert client.advertised_topics == set(in_file)
    for ch in {m.channel.id: m.channel for m in msgs}.values():
        assert (ch.schema_name, ch.encoding, ch.schema_encoding) == (in_file[ch.topic], "json", "jsonschema")
    assert "live view stopped" not in stderr
    # Each message served is one of the file's, byte for byte at its log time; a topic written once (the
    # plan) is served once; the last message of every topic is served (nothing is cut off at the end).
    records = list(iter_records(log))
    written = {(r.topic, r.log_time_ns, r.data) for r in records}
    served = [(m.channel.topic, m.log_time_ns, m.payload) for m in msgs]
    assert set(served) <= written
    last = {r.topic: (r.topic, r.log_time_ns, r.data) for r in records}
    assert set(last.values()) <= set(served)
    for c in info.channels:
        if c.messages == 1:
            assert counts[c.topic] == 1, c.topic


def test_gcs_sim_live_serves_ground_truth_until_stopped() -> None:
    instance = free_instance(200)
    proc = subprocess.Popen(gcs_command("sim", "--instance", instance, "--live", "0"), cwd=REPO,
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    err: queue.SimpleQueue[str] = queue.SimpleQueue()
    try:
        assert proc.stderr is not None
        reader = _lines(proc.stderr, err)
        url = _announced_url(proc, err, within_s=60)
        port = int(url.rsplit(":", 1)[1])
        with connect_when_up(url, within_s=10) as client:
            msgs = client.receive_all(until_s=60, count=200)
            # A client that comes later gets the frame tree too (map → map_ned → base_link_truth at the
            # truth's rate).
            with FoxgloveClient(url) as late:
                later = late.receive_all(until_s=60, count=50)
            stop(proc)  # SIGTERM: the vehicle stops between steps, the server with it
        reader.join(timeout=5)
    finally:
        stop(proc)
    assert proc.returncode == 0, "".join(_drained(err))
    counts = _validated(msgs)
    assert counts["/sim/truth"] >= 20, counts
    assert counts["/tf"] >= 20, counts
    assert {"/sim/truth", "/sim/truth/pose", "/sim/estimate", "/tf"} <= client.advertised_topics
    late_counts = _validated(later)
    assert late_counts["/tf"] >= 1, late_counts
    assert late_counts["/sim/truth"] >= 5, late_counts
    with socket.socket() as s:  # the port was given back
        assert s.connect_ex(("127.0.0.1", port)) != 0
