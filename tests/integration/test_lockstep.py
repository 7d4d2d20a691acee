"""Lockstep: the bundled vehicle's flight is the same, bit for bit, at any speed and on a busy machine.

Real processes (gcs fly, the gcs sim it starts), real UDP on loopback, the logs read back with the
independent ``mcap`` reader. What may differ between two runs is only wall-clock data: MCAP log times (the
clock's epoch is the wall time of the start), SYSTEM_TIME's ``time_unix_usec`` (and so the raw bytes of
those frames) and the summary's log path and real-time scheduling note.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from rig.logs import log_messages
from rig.ports import free_instance

REPO = Path(__file__).resolve().parents[2]
WALL_FIELDS = ("log", "realtime")


def _fly(tmp_path: Path, name: str, speed: str, instance: int) -> tuple[dict[str, Any], Path]:
    log = tmp_path / f"{name}.mcap"
    res = subprocess.run(
        [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / "square.yaml"), "--sim-speed",
         speed, "--instance", str(instance), "--log", str(log), "--json"],
        capture_output=True, text=True, timeout=300, cwd=REPO, check=False,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr + res.stdout
    return json.loads(res.stdout), log


def _same_summary(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    def canon(v: Any) -> str:
        return json.dumps(v, sort_keys=True, default=str).replace("NaN", "nan")

    return [k for k in sorted(set(a) | set(b)) if k not in WALL_FIELDS and canon(a.get(k)) != canon(b.get(k))]


def _first_difference(a: list[tuple[str, str]], b: list[tuple[str, str]]) -> str:
    for i, (x, y) in enumerate(zip(a, b, strict=False)):
        if x != y:
            return f"message {i}: {x[0]} {x[1][:300]}\n  vs {y[0]} {y[1][:300]}"
    return f"{len(a)} vs {len(b)} messages"


def _burners(n: int) -> list[subprocess.Popen[bytes]]:
    """Processes that keep the CPUs busy (a loaded machine), stopped by the caller."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
            for _ in range(n)]  # fmt: skip


def test_the_same_flight_at_max_in_real_time_and_on_a_busy_machine(tmp_path: Path) -> None:
    instance = free_instance(33)  # one instance for all three: the system id and ports are in the logs
    ref, ref_log = _fly(tmp_path, "max", "max", instance)
    assert ref["result"] == "completed", ref
    assert ref["rms_error_m"] <= 0.05, ref
    assert ref["max_error_m"] <= 0.15, ref
    assert ref["ticks_skipped"] == 0  # in lockstep the loop never misses a tick
    paced, paced_log = _fly(tmp_path, "1x", "1", instance)
    burners = _burners(os.cpu_count() or 2)
    try:
        busy, busy_log = _fly(tmp_path, "busy", "max", instance)
    finally:
        for p in burners:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=10)
    for other, log in ((paced, paced_log), (busy, busy_log)):
        assert _same_summary(ref, other) == [], (ref, other)
        for suffix in ("", "-vehicle"):
            a = log_messages(ref_log.with_name(ref_log.stem + suffix + ".mcap"))
            b = log_messages(log.with_name(log.stem + suffix + ".mcap"))
            assert a == b, f"{log.stem}{suffix}: {_first_difference(a, b)}"
    # The flight is the vehicle's whole timeline: take-off to landing, on the vehicle's clock
    assert math.isfinite(ref["landing_error_m"]), ref
    assert ref["landing_error_m"] < 0.2, ref
