"""Crash safety of the recorder and the `gcs log` commands, with real processes and signals."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.recorder import check, inspect, iter_records
from tests.mcap_independent import assert_counts_match

REPO = Path(__file__).resolve().parents[2]

CHILD = r"""
import signal, sys, time
from gcs.clock import WallClock
from gcs.recorder import Recorder
from gcs.recorder import messages as m
if sys.argv[2] == "term":
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
with Recorder(sys.argv[1], clock=WallClock(), flush_interval_s=0.2, chunk_size=1 << 24) as rec:
    seen, i = 0, 0
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        t = time.time_ns()
        pose = m.pose_in_frame(t, "map", (i, 0, 1), (1, 0, 0, 0))
        rec.write("/vehicle/pose", "foxglove.PoseInFrame", pose, t)
        i += 1
        if rec.flushes != seen:
            seen = rec.flushes
            print("FLUSHED", rec.flushed_messages, flush=True)
        time.sleep(0.0005)
"""


def _start(path: Path, mode: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path), mode], stdout=subprocess.PIPE, text=True, cwd=REPO
    )


def _wait_for_flushes(proc: subprocess.Popen[str], count: int, timeout_s: float = 30.0) -> int:
    """Read FLUSHED lines until ``count`` were seen; returns the last flushed message count."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout_s
    seen, last = 0, 0
    while seen < count:
        assert time.monotonic() < deadline, "the writer never flushed"
        line = proc.stdout.readline()
        assert line, "the writer exited early"
        if line.startswith("FLUSHED"):
            seen += 1
            last = int(line.split()[1])
    return last


def gcs(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli.main", *map(str, args)], capture_output=True,
                          text=True, timeout=120, cwd=REPO, check=False)  # fmt: skip


def test_sigkill_loses_at_most_the_last_flush_window_and_repair_recovers_the_rest(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    proc = _start(path, "kill")
    try:
        flushed = _wait_for_flushes(proc, 3)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=10)
        assert proc.stdout is not None
        proc.stdout.close()
    assert flushed > 0
    info = inspect(path)
    assert not info.finished
    killed = assert_counts_match(path)  # the mcap package's stream reader gets the same complete chunks
    res = gcs("log", "info", path)
    assert res.returncode == 0
    assert "UNFINISHED" in res.stdout
    res = gcs("log", "check", path)
    assert res.returncode == 1
    assert "unfinished" in res.stdout
    fixed = tmp_path / "fixed.mcap"
    res = gcs("log", "repair", path, "-o", fixed)
    assert res.returncode == 0, res.stderr
    recovered = list(iter_records(fixed))
    assert len(recovered) >= flushed
    assert assert_counts_match(fixed) == killed
    # Nothing but whole, in-order messages: x counts up from 0 without a gap.
    xs = [r.decoded()["pose"]["position"]["x"] for r in recovered]
    assert xs == [float(i) for i in range(len(xs))]
    assert check(fixed).ok
    assert gcs("log", "check", fixed).returncode == 0


def test_sigterm_finishes_the_file_with_its_index(tmp_path: Path) -> None:
    path = tmp_path / "term.mcap"
    proc = _start(path, "term")
    try:
        _wait_for_flushes(proc, 2)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        assert proc.stdout is not None
        proc.stdout.close()
    assert proc.returncode == 0
    info = inspect(path)
    assert info.finished
    assert info.messages > 0
    assert check(path).ok
    assert sum(assert_counts_match(path).values()) == info.messages


def test_gcs_plan_log_writes_the_plan_for_foxglove(tmp_path: Path) -> None:
    path = tmp_path / "plan.mcap"
    res = gcs("plan", REPO / "missions" / "warehouse.yaml", "--log", path)
    assert res.returncode == 0, res.stderr
    info = inspect(path)
    assert info.finished
    topics = {c.topic: c.schema for c in info.channels}
    assert topics == {
        "/tf": "foxglove.FrameTransforms",  # map → map_ned, so the plan has its frame tree
        "/plan/trajectory": "gcs.Trajectory",
        "/plan/scene": "foxglove.SceneUpdate",
        "/plan/path": "foxglove.PosesInFrame",
        "/events": "foxglove.Log",
    }
    assert check(path).ok
    scene = next(r for r in iter_records(path) if r.topic == "/plan/scene").decoded()
    ids = [e["id"] for e in scene["entities"]]
    assert ids == ["plan/path", "plan/waypoints", "plan/corridors", "plan/fence"]  # the warehouse's walls
    res = gcs("log", "plot", path, "-o", tmp_path / "plan.png")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "plan.png").read_bytes()[:4] == b"\x89PNG"
    out = tmp_path / "path.csv"
    res = gcs("log", "export", path, "--topic", "/events", "--csv", out)
    assert res.returncode == 0, res.stderr
    assert "planned min_snap" in out.read_text()


def test_plan_log_with_home_records_a_location_fix(tmp_path: Path) -> None:
    path = tmp_path / "square.mcap"
    assert gcs("plan", REPO / "missions" / "square.yaml", "--log", path).returncode == 0
    fix = next(r for r in iter_records(path) if r.topic == "/home").decoded()
    assert (fix["latitude"], fix["longitude"], fix["altitude"]) == (47.3977, 8.5456, 488.0)


@pytest.mark.parametrize("action", ["info", "check", "repair", "plot", "export"])
def test_log_commands_on_a_missing_or_garbage_file_fail_cleanly(tmp_path: Path, action: str) -> None:
    extra = ["--topic", "/events", "--csv", tmp_path / "x.csv"] if action == "export" else []
    res = gcs("log", action, tmp_path / "nope.mcap", *extra)
    assert res.returncode == 1
    assert "no such file" in res.stderr
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an mcap file at all" * 10)
    res = gcs("log", action, garbage, *extra)
    assert "Traceback" not in res.stderr
    assert res.returncode == 1
    assert (
        res.stderr == f"gcs log: {garbage}: not an MCAP file (starts with b'not an m'; MCAP starts with "
        "b'\\x89MCAP0\\r\\n')\n"
    )
    json.dumps(res.stdout)  # printable
