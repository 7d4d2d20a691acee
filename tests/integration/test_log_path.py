"""An unwritable log path or a full disk: `gcs fly` refuses before anything starts, or holds and lands.

Root can write through permission bits, so the refusals use things that stop root too: a folder given as
the file, a regular file used as a folder, a device (``/dev/full``), sysfs (EACCES for everyone), a
per-process file size limit (``RLIMIT_FSIZE``: ``write`` fails with EFBIG, the same path through the
recorder as ENOSPC) and a free-space requirement above what the file system has. Writing to ``/dev/full``
gives a real ENOSPC to the recorder itself. The mid-flight case flies the bundled vehicle (a separate
``gcs sim``) with ``gcs fly --connect`` under a file size limit that the log reaches in the air.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from gcs.clock import WallClock
from gcs.recorder import Recorder, RecorderError, check, inspect, repair
from gcs.recorder import messages as m
from gcs.recorder.writer import PROBE_BYTES, check_log_path
from rig.ports import API_PORT, VEHICLE_API_PORT, free_instance, ports_free
from rig.procs import start_sim, stop
from rig.watch import GroundLink

REPO = Path(__file__).resolve().parents[2]
MISSION = REPO / "missions" / "square.yaml"
LIMITED = r"""
import os, resource, sys
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
os.execv(sys.executable, [sys.executable, "-m", "gcs.cli.main", *sys.argv[2:]])
"""


def _fly(
    *args: object, limit_bytes: int | None = None, timeout: float = 60
) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "gcs.cli.main", "fly", str(MISSION), *map(str, args)]
    if limit_bytes is not None:
        cmd = [sys.executable, "-c", LIMITED, str(limit_bytes), *cmd[3:]]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO, check=False)


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (lambda d: d / "adir", "is a folder"),
        (lambda d: d / "notes.txt" / "flight.mcap", "is not a folder"),
        (lambda d: d / "missing" / "flight.mcap", "does not exist"),
        (lambda d: d / "veh.mcap", "veh-vehicle.mcap: is a folder"),  # the vehicle's log beside it
        (lambda d: Path("/dev/full"), "is not a regular file"),
        (lambda d: Path("/sys/flight.mcap"), "cannot write in /sys"),
    ],
    ids=["folder", "file-as-folder", "missing-folder", "vehicle-log-folder", "dev-full", "sysfs"],
)
def test_an_unusable_log_path_is_refused_before_anything_starts(
    tmp_path: Path, make: Callable[[Path], Path], expected: str
) -> None:
    (tmp_path / "adir").mkdir()
    (tmp_path / "notes.txt").write_text("not a folder\n")
    (tmp_path / "veh-vehicle.mcap").mkdir()
    path = make(tmp_path)
    if not path.parent.exists() and path.parent.name != "missing":
        pytest.skip(f"{path.parent} does not exist here")
    before = sorted(p.name for p in tmp_path.iterdir())
    instance = free_instance(64)
    t0 = time.monotonic()
    res = _fly("--instance", instance, "--log", path, "--json")
    assert res.returncode == 1, res.stderr
    assert expected in res.stderr
    assert "Traceback" not in res.stderr
    assert res.stdout == ""  # no summary: nothing flew
    assert time.monotonic() - t0 < 20  # no vehicle was started and waited for
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing half-written, no probe left
    assert ports_free((API_PORT + instance, VEHICLE_API_PORT + instance))  # nothing bound the API link


def test_a_folder_where_nothing_can_be_written_is_refused(tmp_path: Path) -> None:
    """RLIMIT_FSIZE below the probe: every write fails with EFBIG, whoever runs the test."""
    res = _fly("--instance", free_instance(64), "--log", tmp_path / "f.mcap", limit_bytes=PROBE_BYTES // 2)
    assert res.returncode == 1, res.stderr
    assert f"cannot write in {tmp_path}: File too large" in res.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_file_system_without_room_for_the_logs_is_refused(tmp_path: Path) -> None:
    st = os.statvfs(tmp_path)
    free = st.f_bavail * st.f_frsize
    with pytest.raises(RecorderError, match="MB free; this flight's logs need about"):
        check_log_path(tmp_path / "f.mcap", need_bytes=free + 10**12)
    check_log_path(tmp_path / "f.mcap", need_bytes=1)
    assert list(tmp_path.iterdir()) == []


def _fill(rec: Recorder) -> None:
    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:  # bounded: the writer thread fails at its first flush
            rec.write("/events", "foxglove.Log", m.log(time.time_ns(), "info", "x" * 200, "test"))
            time.sleep(0.01)
    finally:
        rec.close()


def test_the_recorder_reports_a_full_disk() -> None:
    rec = Recorder("/dev/full", clock=WallClock(), flush_interval_s=0.05)
    with pytest.raises(RecorderError, match="No space left on device"):
        _fill(rec)


def test_a_log_that_fills_up_in_flight_makes_gcs_hold_then_land(tmp_path: Path) -> None:
    instance = free_instance(64)
    watcher = GroundLink.bundled(instance)
    sim = start_sim(instance, speed=None)  # gcs sim's own default speed
    log = tmp_path / "full.mcap"
    try:
        # about 55 kB/s are written: the limit is reached a few seconds into the trajectory
        res = _fly("--connect", f"udpin:127.0.0.1:{14540 + instance}", "--log", log, "--json",
                   limit_bytes=500_000, timeout=150)  # fmt: skip
        assert watcher.wait(lambda: not watcher.armed and watcher.mode != "", 30)
    finally:
        stop(sim)
        watcher.close()
    assert res.returncode == 14, res.stderr
    assert "the flight log failed" in res.stderr
    assert "File too large" in res.stderr
    assert f"gcs log repair {log}" in res.stderr
    assert "Traceback" not in res.stderr
    assert "flight log failed" in res.stdout
    assert "holding, then landing" in res.stdout
    assert '"AUTO.LAND"' in res.stdout  # it landed (and disarmed: gcs waited for it)
    assert not inspect(log).finished
    fixed = tmp_path / "fixed.mcap"
    assert repair(log, fixed).messages > 1000
    assert check(fixed).ok
