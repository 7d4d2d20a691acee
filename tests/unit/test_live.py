"""The live view (gcs/recorder/live.py): a real foxglove-sdk server on loopback, a real WebSocket client
(tests/foxglove_client.py), the recorder teeing to it; a port in use refused before anything flies; the
default bind is loopback."""

from __future__ import annotations

import json
import signal
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.cli.main import build_parser, main
from gcs.clock import ManualClock
from gcs.recorder import Recorder, check, iter_records, schema_text
from gcs.recorder import messages as m
from gcs.recorder.live import DEFAULT_PORT, LiveError, LiveFeed, LiveServer
from tests.foxglove_client import SUBPROTOCOL, FoxgloveClient, Message

REPO = Path(__file__).resolve().parents[2]
T0 = 1_700_000_000_000_000_000


def _messages(t: int) -> list[tuple[str, str, dict[str, Any]]]:
    q = (0.9238795, 0.0, 0.0, 0.3826834)
    return [
        ("/vehicle/pose", "foxglove.PoseInFrame", m.pose_in_frame(t, "map", (1, 2, 3), q)),
        ("/events", "foxglove.Log", m.log(t, "info", "armed", name="gcs.fly")),
        ("/home", "foxglove.LocationFix", m.location_fix(t, "map", 47.3977, 8.5456, 488.0)),
    ]


def _wait_for_topics(client: FoxgloveClient, topics: set[str], within_s: float = 10.0) -> None:
    deadline = time.monotonic() + within_s
    while not topics <= {c.topic for c in client.channels.values()}:
        assert time.monotonic() < deadline, f"advertised: {sorted(client.advertised_topics)}"
        client.receive(0.1)


def _receive(client: FoxgloveClient, n: int, within_s: float = 10.0) -> list[Message]:
    out: list[Message] = []
    deadline = time.monotonic() + within_s
    while len(out) < n and time.monotonic() < deadline:
        msg = client.receive(0.2)
        if msg is not None:
            out.append(msg)
    return out


def test_the_recorder_serves_what_it_writes_with_the_files_schemas_and_bytes(tmp_path: Path) -> None:
    log = tmp_path / "f.mcap"
    with LiveServer(0) as live, FoxgloveClient(live.url) as client:
        assert client.subprotocol == SUBPROTOCOL
        assert client.server_info["op"] == "serverInfo"
        with Recorder(log, clock=ManualClock(T0), live=live) as rec:
            for topic, schema, msg in _messages(T0):
                rec.write(topic, schema, msg, T0)
            topics = {t for t, _, _ in _messages(T0)}
            _wait_for_topics(client, topics)
            client.subscribe(list(client.channels.values()))
            time.sleep(0.2)  # the SDK adds the subscriptions
            for i in range(1, 4):
                for topic, schema, msg in _messages(T0 + i * 1_000_000):
                    rec.write(topic, schema, msg, T0 + i * 1_000_000)
            got = _receive(client, 12)  # each topic's first (written once when subscribed to) and three
        assert live.failed is None
    assert rec.live_error is None
    assert check(log).ok
    for ch in client.channels.values():  # what the file says, as the file says it
        assert ch.encoding == "json"
        assert ch.schema_encoding == "jsonschema"
        assert json.loads(ch.schema) == json.loads(schema_text(ch.schema_name))
    in_file = {(r.topic, r.log_time_ns): r.data for r in iter_records(log)}
    assert len(got) == 12
    for msg in got:
        msg.channel.validate(json.loads(msg.payload))
        assert in_file[(msg.channel.topic, msg.log_time_ns)] == msg.payload  # the same bytes, the same time
    assert {(g.channel.topic, g.log_time_ns) for g in got} == {
        (t, T0 + i * 1_000_000) for t in topics for i in range(4)
    }


def test_a_topic_written_once_is_sent_to_a_late_subscriber_a_stream_is_not(tmp_path: Path) -> None:
    with LiveServer(0) as live, Recorder(tmp_path / "f.mcap", clock=ManualClock(T0), live=live) as rec:
        rec.write("/tf", "foxglove.FrameTransform", m.ned_in_map(T0), T0)  # once: like the plan, the home
        for i in range(3):  # a stream
            rec.write("/vehicle/pose", "foxglove.PoseInFrame",
                      m.pose_in_frame(T0 + i, "map", (i, 0, 0), (1, 0, 0, 0)), T0 + i)  # fmt: skip
        deadline = time.monotonic() + 10
        while live.published < 4:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        with FoxgloveClient(live.url) as client:  # connects after they were written
            _wait_for_topics(client, {"/tf", "/vehicle/pose"})
            client.subscribe(list(client.channels.values()))
            got = _receive(client, 2, within_s=1.0)
    assert [(g.channel.topic, g.log_time_ns) for g in got] == [("/tf", T0)]
    got[0].channel.validate(json.loads(got[0].payload))


def test_a_failing_live_sink_is_dropped_and_the_recording_goes_on(tmp_path: Path) -> None:
    class Broken:
        def publish(self, *args: object) -> None:
            raise RuntimeError("the live view broke")

    log = tmp_path / "f.mcap"
    with Recorder(log, clock=ManualClock(T0), live=Broken()) as rec:
        for i in range(3):
            for topic, schema, msg in _messages(T0 + i):
                rec.write(topic, schema, msg, T0 + i)
    assert isinstance(rec.live_error, RuntimeError)
    assert rec.live is None
    assert check(log).ok
    assert len(list(iter_records(log))) == 9


def test_a_live_feed_serves_without_a_file() -> None:
    with LiveServer(0) as live, FoxgloveClient(live.url) as client:
        with LiveFeed(live, clock=ManualClock(T0)) as feed:
            feed.write("/events", "foxglove.Log", m.log(T0, "info", "hello"))
            _wait_for_topics(client, {"/events"})
            client.subscribe(list(client.channels.values()))  # gets the one message (written once)
            got = _receive(client, 1)
        assert len(got) == 1
        assert json.loads(got[0].payload)["message"] == "hello"
        assert got[0].log_time_ns == T0


@pytest.fixture
def sigterm_kept() -> Iterator[None]:
    """``main`` installs its SIGTERM handler (gcs sim's sets an event): give pytest its own back."""
    before = signal.getsignal(signal.SIGTERM)
    yield
    signal.signal(signal.SIGTERM, before)


def _held_port() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    return s


def test_a_port_in_use_is_a_live_error() -> None:
    with _held_port() as held:
        port = held.getsockname()[1]
        with pytest.raises(LiveError, match=f"127.0.0.1:{port}: address already in use"):
            LiveServer(port)


@pytest.mark.usefixtures("sigterm_kept")
def test_gcs_fly_on_a_port_in_use_exits_before_anything_flies(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import gcs.fly_api

    def never(*args: object, **kwargs: object) -> Any:
        raise AssertionError("a vehicle was started")

    monkeypatch.setattr(gcs.fly_api, "start_bundled_vehicle", never)
    monkeypatch.setattr(gcs.fly_api, "fly", never)
    log = tmp_path / "x.mcap"
    with _held_port() as held:
        port = held.getsockname()[1]
        code = main(["fly", str(REPO / "missions" / "square.yaml"), "--live", str(port), "--log", str(log)])
    err = capsys.readouterr().err
    assert code == 1
    assert err.splitlines() == [f"gcs fly: cannot serve the live view on 127.0.0.1:{port}: address already "
                                "in use (another live view? give it another port: --live PORT)"]  # fmt: skip
    assert not log.exists()
    assert not list(tmp_path.iterdir())


@pytest.mark.usefixtures("sigterm_kept")
def test_gcs_sim_on_a_port_in_use_exits_before_the_vehicle_starts(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import sim.runner

    def never(*args: object, **kwargs: object) -> None:
        raise AssertionError("the vehicle was started")

    monkeypatch.setattr(sim.runner, "run", never)
    with _held_port() as held:
        port = held.getsockname()[1]
        code = main(["sim", "--live", str(port), "--instance", "250"])
    err = capsys.readouterr().err
    assert code == 1
    assert len(err.splitlines()) == 1
    assert "address already in use" in err
    assert "Traceback" not in err


def _listening(port: int) -> set[str]:
    """The local addresses of the TCP sockets listening on ``port`` (/proc/net/tcp, tcp6: no traffic)."""
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as f:
            for line in f.readlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                addr, hexport = local.split(":")
                if state == "0A" and int(hexport, 16) == port:  # 0A: LISTEN
                    out.add(socket.inet_ntoa(bytes.fromhex(addr)[::-1]) if len(addr) == 8 else addr)
    return out


def test_the_default_binds_loopback_only() -> None:
    with LiveServer(0) as live:
        assert live.url == f"ws://127.0.0.1:{live.port}"
        assert _listening(live.port) == {"127.0.0.1"}
    assert _listening(live.port) == set()  # stopped


def test_bind_is_taken_as_given() -> None:
    with LiveServer(0, host="127.0.0.2") as live:
        assert _listening(live.port) == {"127.0.0.2"}
        with pytest.raises(ConnectionRefusedError):  # not on 127.0.0.1
            socket.create_connection(("127.0.0.1", live.port), timeout=2).close()
        with FoxgloveClient(live.url) as client:
            assert client.server_info["op"] == "serverInfo"


def test_live_arguments() -> None:
    parser = build_parser()
    fly = parser.parse_args(["fly", "m.yaml", "--live"])
    assert (fly.live, fly.bind) == (DEFAULT_PORT, "127.0.0.1")
    assert parser.parse_args(["fly", "m.yaml"]).live is None
    assert parser.parse_args(["fly", "m.yaml", "--live", "9000", "--bind", "::1"]).bind == "::1"
    assert parser.parse_args(["fly", "m.yaml", "--live", "0"]).live == 0
    sim_args = parser.parse_args(["sim", "--live"])
    assert (sim_args.live, sim_args.bind) == (DEFAULT_PORT, "127.0.0.1")
    with pytest.raises(SystemExit):
        parser.parse_args(["fly", "m.yaml", "--live", "65536"])


@pytest.mark.usefixtures("sigterm_kept")
def test_bind_without_live_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["fly", str(REPO / "missions" / "square.yaml"), "--bind", "0.0.0.0"])
    assert code == 2
    assert "--bind is the address of the live view" in capsys.readouterr().err


def test_gcs_fly_live_needs_a_recorder_path(tmp_path: Path) -> None:
    import gcs

    with LiveServer(0) as live:
        with pytest.raises(gcs.FlyUsageError, match="live serves what the flight's log records"):
            gcs.fly(REPO / "missions" / "square.yaml", live=live)
        rec = Recorder(tmp_path / "f.mcap", clock=ManualClock(T0))
        with rec, pytest.raises(gcs.FlyUsageError, match="an open Recorder takes its own"):
            gcs.fly(REPO / "missions" / "square.yaml", live=live, recorder=rec)
