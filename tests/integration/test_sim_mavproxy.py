"""MAVProxy, a real third-party ground station, reads back what was uploaded to the bundled vehicle.

A pymavlink client uploads a mission and a fence on the API link; ``mavproxy.py`` on the GCS link
(``udpin:127.0.0.1:14550+i``, QGroundControl's end) is driven through its stdin and its own ``wp list`` /
``fence list`` output is parsed. Every wait is bounded; MAVProxy runs in its own process group, in a
temporary directory and home (no ``~/.mavinit.scr``), and is killed at the end.
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import re
import shutil
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest

from tests.integration.test_sim_endpoint import vehicle
from tests.integration.test_sim_missions_udp import five_items, square, upload

MAVPROXY = shutil.which("mavproxy.py")
pytestmark = pytest.mark.skipif(
    MAVPROXY is None or importlib.util.find_spec("MAVProxy") is None,
    reason="MAVProxy is not installed (pip install MAVProxy, in the dev extra)",
)
START_TIMEOUT_S = 40.0  # MAVProxy's imports and first heartbeat
LIST_TIMEOUT_S = 20.0
# MAVProxy prints each item as: command frame lat lon alt p1=.. p2=.. p3=.. p4=.. cur=.. auto=..
ITEM = re.compile(
    r"(?P<cmd>\d+) (?P<frame>\d+) (?P<lat>-?\d+\.\d+) (?P<lon>-?\d+\.\d+) (?P<alt>-?\d+\.\d+) "
    r"p1=(?P<p1>-?[\d.]+|nan) p2=(?P<p2>-?[\d.]+|nan) p3=(?P<p3>-?[\d.]+|nan) p4=(?P<p4>-?[\d.]+|nan)"
)


class MavProxy:
    """``mavproxy.py`` with its output collected line by line on a thread."""

    def __init__(self, port: int, target_sysid: int, cwd: Path) -> None:
        assert MAVPROXY is not None
        env = dict(os.environ, HOME=str(cwd))
        args = [MAVPROXY, f"--master=udpin:127.0.0.1:{port}", "--source-system=250",
                f"--target-system={target_sysid}", "--default-modules=wp,fence,rally"]  # fmt: skip
        self.proc = subprocess.Popen(args, cwd=cwd, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, start_new_session=True)  # fmt: skip
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, text: str, timeout_s: float, start: int = 0) -> int:
        """Index of the first output line from ``start`` containing ``text``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for i in range(start, len(self.lines)):
                if text in self.lines[i]:
                    return i
            if self.proc.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.05)
        raise AssertionError(f"MAVProxy printed no {text!r} within {timeout_s} s: {self.lines[-30:]}")

    def command(self, line: str) -> int:
        """Send one command; returns the index the output after it starts at."""
        assert self.proc.stdin is not None
        start = len(self.lines)
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return start

    def listed(self, command: str, header: str, saved: str) -> list[dict[str, float]]:
        """Run ``wp list`` / ``fence list`` and parse the items it prints between its header and 'Saved'."""
        start = self.wait_for(header, LIST_TIMEOUT_S, self.command(command))
        end = self.wait_for(saved, LIST_TIMEOUT_S, start)
        items = [m.groupdict() for line in self.lines[start:end] if (m := ITEM.search(line))]
        return [{k: float(v) for k, v in it.items()} for it in items]

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self._reader.join(5)
        for pipe in (self.proc.stdin, self.proc.stdout):
            if pipe is not None:
                with contextlib.suppress(OSError):
                    pipe.close()


def _check(listed: list[dict[str, float]], sent: list[tuple[float, ...]]) -> None:
    assert len(listed) == len(sent), listed
    for got, (frame, cmd, _cur, _auto, p1, p2, p3, p4, x, y, z) in zip(listed, sent, strict=True):
        assert (got["cmd"], got["frame"]) == (cmd, frame)
        assert got["lat"] == pytest.approx(x * 1e-7, abs=2e-10)
        assert got["lon"] == pytest.approx(y * 1e-7, abs=2e-10)
        assert got["alt"] == pytest.approx(z, abs=1e-5)
        for name, want in zip(("p1", "p2", "p3", "p4"), (p1, p2, p3, p4), strict=True):
            if math.isnan(want):
                assert math.isnan(got[name]), name
            else:
                assert got[name] == pytest.approx(want, abs=0.05), name


def test_mavproxy_lists_what_was_uploaded(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    with vehicle(230, monkeypatch, speed=2.0) as v:
        mission, fence = five_items(), square(10.0)
        assert upload(v, mission).type == 0
        assert upload(v, fence, 1).type == 0
        mp = MavProxy(14550 + v.instance, v.sysid, tmp_path)
        try:
            mp.wait_for(f"Detected vehicle {v.sysid}:1", START_TIMEOUT_S)
            _check(mp.listed("wp list", "Requesting 5 waypoints", "Saved 5 waypoints"), mission)
            _check(mp.listed("fence list", "Requesting 4 fence items", "Saved 4 fence items"), fence)
        finally:
            mp.stop()
