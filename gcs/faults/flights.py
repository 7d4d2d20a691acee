"""Flights through the fault relay: the bundled vehicle and ``gcs fly`` as subprocesses, the relay between
them, a watcher on the vehicle's GCS link (outside the relay) that sees how the vehicle ends.

Used by ``tests/integration/test_fly_lossy.py`` (a few flights) and ``scripts/link_faults.py`` (the matrix).
Everything runs on 127.0.0.1; every process, socket and thread started here is stopped before returning,
also on failure. The vehicle runs in real time (speed 1): with ``--connect`` gcs keeps its setpoint rate and
heartbeat timeout on the wall clock, so only at speed 1 do the relay's wall-clock delays, the 100 Hz
stream and the 3 s link-loss rule mean in vehicle time what they say.
"""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from gcs.exitcode import ExitCode
from gcs.faults.relay import Faults, Relay
from gcs.link import px4

API_PORT, GCS_LINK_PORT, VEHICLE_API_PORT, VEHICLE_GCS_PORT = 14540, 14550, 14580, 18570
RELAY_GCS_OFFSET = 10000  # gcs listens on 24540 + i behind the relay (as `gcs relay` by default)
RMS_BOUND_M, MAX_BOUND_M = 0.05, 0.15  # issue 6's tracking bounds
# What each abort code's summary says (gcs.offboard.flight): the code must match its reason.
REASONS = {10: ("tracking error",), 11: ("heartbeat lost",), 12: ("left OFFBOARD",),
           13: ("not reached", "refused", "timed out")}  # fmt: skip


@dataclass(frozen=True)
class Condition:
    """A named pair of faults: ``up`` gcs → vehicle, ``down`` vehicle → gcs."""

    name: str
    up: Faults
    down: Faults

    @classmethod
    def both(cls, name: str, faults: Faults) -> Condition:
        return cls(name, faults, faults)


CONDITIONS: dict[str, Condition] = {
    c.name: c
    for c in (
        Condition.both("clean", Faults()),
        Condition.both("loss 5%", Faults(loss=0.05)),
        Condition.both("loss 20%", Faults(loss=0.20)),
        Condition.both("delay 50+20 ms", Faults(delay_s=0.050, jitter_s=0.020)),
        Condition.both("corrupt 1%", Faults(corrupt=0.01)),
        Condition.both("dup 5%, reorder 5%", Faults(duplicate=0.05, reorder=0.05, reorder_s=0.010)),
        # diagnosis of the delay case: one direction at a time
        Condition("delay 50+20 ms up only", Faults(delay_s=0.050, jitter_s=0.020), Faults()),
        Condition("delay 50+20 ms down only", Faults(), Faults(delay_s=0.050, jitter_s=0.020)),
    )
}
# The issue's conditions (both directions each) plus duplication and reordering: the default matrix.
MATRIX = ("clean", "loss 5%", "loss 20%", "delay 50+20 ms", "corrupt 1%", "dup 5%, reorder 5%")


def free_instance(start: int, *, span: int = 60) -> int:
    """The first instance from ``start`` whose vehicle, watcher and relay ports are all free on 127.0.0.1."""
    for i in range(start, start + span):
        ports = (API_PORT + i, GCS_LINK_PORT + i, VEHICLE_API_PORT + i, VEHICLE_GCS_PORT + i,
                 API_PORT + RELAY_GCS_OFFSET + i)  # fmt: skip
        try:
            for port in ports:
                with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                    s.bind(("127.0.0.1", port))
            return i
        except OSError:
            continue
    raise RuntimeError(f"no free instance in {start}..{start + span - 1}")


class VehicleWatcher:
    """Listens on the vehicle's GCS link (not through the relay): mode, armed, altitude, landed state."""

    def __init__(self, instance: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(("127.0.0.1", GCS_LINK_PORT + instance))
        except OSError:
            self.sock.close()
            raise
        self.sock.settimeout(0.1)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.mode = ""
        self.armed = False
        self.ever_armed = False
        self.landed_state = 0
        self.alt_m = 0.0
        self.history: list[str] = []
        self.statustext: list[str] = []

    def poll(self) -> None:
        try:
            data, _ = self.sock.recvfrom(65535)
        except (TimeoutError, OSError):
            return
        for msg in self.parser.parse_buffer(data) or []:
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.mode = px4.name(msg.custom_mode)
                self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                self.ever_armed |= self.armed
                if not self.history or self.history[-1] != self.mode:
                    self.history.append(self.mode)
            elif kind == "LOCAL_POSITION_NED":
                self.alt_m = -float(msg.z)
            elif kind == "EXTENDED_SYS_STATE":
                self.landed_state = int(msg.landed_state)
            elif kind == "STATUSTEXT":
                self.statustext.append(str(msg.text))

    def wait(self, cond: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.poll()
            if cond():
                return True
        return False

    @property
    def on_ground_disarmed(self) -> bool:
        return not self.armed and self.alt_m < 0.2 and self.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND

    def close(self) -> None:
        self.sock.close()


@dataclass
class LossyFlight:
    """One flight through the relay and how it ended."""

    condition: str
    mission: str
    mode: str
    exit_code: int | None  # None: gcs fly did not end in time (killed)
    summary: dict[str, Any] | None
    relay: dict[str, Any]
    vehicle_modes: list[str]
    vehicle_safe: bool  # disarmed on the ground at the end (seen on the GCS link)
    wall_s: float
    stderr_tail: str = ""
    statustext: list[str] = field(default_factory=list)
    log: str = ""

    @property
    def verdict(self) -> tuple[bool, str]:
        """(acceptable, outcome): completed within the bounds, or aborted with the code its reason says,
        and in both cases the vehicle disarmed on the ground."""
        code, s = self.exit_code, self.summary
        if code is None:
            return False, "HANG (killed)"
        if s is None:
            return False, f"exit {code}, no summary: {self.stderr_tail or '?'}"
        land = "" if self.vehicle_safe else ", VEHICLE NOT LANDED"
        if code == 0:
            rms, peak = s["rms_error_m"], s["max_error_m"]
            within = rms <= RMS_BOUND_M and peak <= MAX_BOUND_M
            ok = within and s["result"] == "completed" and self.vehicle_safe
            return ok, ("completed" if within else "completed OUT OF BOUND") + land
        if code in REASONS:
            matches = any(r in s["result"] for r in REASONS[code])
            reason = "" if matches else f", WRONG CODE for {s['result']!r}"
            return matches and self.vehicle_safe, f"aborted {code} ({ExitCode(code).label}){reason}{land}"
        return False, f"exit {code} (unexpected): {s.get('result', '?')}{land}"

    def row(self) -> dict[str, Any]:
        s = self.summary or {}
        up, down = self.relay.get("up", {}), self.relay.get("down", {})
        ok, outcome = self.verdict
        return {
            "condition": self.condition,
            "mission": self.mission,
            "mode": self.mode,
            "ok": ok,
            "outcome": outcome,
            "exit": self.exit_code,
            "rms_cm": _cm(s.get("rms_error_m")),
            "max_cm": _cm(s.get("max_error_m")),
            "rate_hz": s.get("rate_hz"),
            "lost": (up.get("lost", 0), down.get("lost", 0)),
            "duplicated": (up.get("duplicated", 0), down.get("duplicated", 0)),
            "corrupted": (up.get("corrupted", 0), down.get("corrupted", 0)),
            "reordered": (up.get("reordered", 0), down.get("reordered", 0)),
            "datagrams": (up.get("received", 0), down.get("received", 0)),
            "vehicle_modes": self.vehicle_modes,
            "vehicle_statustext": self.statustext,
            "gcs_modes": s.get("modes"),
            "result": s.get("result"),
            "wall_s": self.wall_s,
            "log": self.log,
        }


def _cm(x: object) -> float | None:
    return None if not isinstance(x, int | float) else float(x) * 100.0


def _stop(proc: subprocess.Popen[Any] | None, timeout_s: float = 15.0) -> None:
    if proc is None:
        return
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            with contextlib.suppress(OSError):
                stream.close()


def fly_through_relay(
    mission: Path,
    mode: str,
    condition: Condition,
    *,
    instance: int,
    log_dir: Path,
    seed: int = 1,
    cwd: Path | None = None,
    fly_timeout_s: float = 240.0,
    settle_s: float = 45.0,
    extra_fly_args: tuple[str, ...] = (),
) -> LossyFlight:
    """Start the vehicle (instance ``instance``, real time), the relay with ``condition`` and ``gcs fly
    MISSION --connect udpin:127.0.0.1:24540+i``; wait for gcs to end (killed after ``fly_timeout_s``), then
    up to ``settle_s`` for the vehicle to be disarmed on the ground; stop everything."""
    t0 = time.monotonic()
    gcs_port = API_PORT + RELAY_GCS_OFFSET + instance
    tag = condition.name.replace(" ", "_").replace("%", "pc").replace(",", "").replace("+", "_")
    log = log_dir / f"{mission.stem}-{mode}-{tag}-seed{seed}.mcap"
    py = [sys.executable, "-m", "gcs.cli.main"]
    watcher = VehicleWatcher(instance)
    relay = Relay(("127.0.0.1", API_PORT + instance), ("127.0.0.1", gcs_port), up=condition.up,
                  down=condition.down, seed=seed)  # fmt: skip
    sim: subprocess.Popen[bytes] | None = None
    fly: subprocess.Popen[str] | None = None
    code: int | None = None
    out = err = ""
    try:
        relay.start()
        quiet: dict[str, Any] = {"stdin": subprocess.DEVNULL, "cwd": cwd}
        sim = subprocess.Popen([*py, "sim", "--instance", str(instance), "--speed", "1"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, **quiet)  # fmt: skip
        fly_args = [*py, "fly", str(mission), "--connect", f"udpin:127.0.0.1:{gcs_port}", "--mode", mode,
                    "--log", str(log), "--json", *extra_fly_args]  # fmt: skip
        fly = subprocess.Popen(fly_args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **quiet)
        deadline = time.monotonic() + fly_timeout_s
        while fly.poll() is None and time.monotonic() < deadline:
            watcher.poll()  # keeps the watcher's socket drained while gcs flies
        if fly.poll() is None:
            fly.kill()
        out, err = fly.communicate(timeout=15)
        code = fly.returncode if time.monotonic() < deadline else None
        # Disarmed on the ground: by gcs's landing, or the vehicle's own failsafe (hold, then land).
        watcher.wait(lambda: watcher.on_ground_disarmed, settle_s)
        safe = watcher.on_ground_disarmed
    finally:
        _stop(fly)
        _stop(sim)
        relay.stop()
        watcher.close()
    summary = None
    lines = [line for line in out.splitlines() if line.startswith("{")]
    if lines:
        with contextlib.suppress(json.JSONDecodeError):
            summary = json.loads(lines[-1])
    tail = " | ".join(err.strip().splitlines()[-3:])
    return LossyFlight(condition.name, mission.stem, mode, code, summary, relay.snapshot(), watcher.history,
                       safe, time.monotonic() - t0, tail, watcher.statustext[-20:], str(log))  # fmt: skip


def markdown_table(flights: list[LossyFlight]) -> str:
    """The table of docs/reliability-link.md: one row per flight."""
    head = ("| condition | mission | mode | outcome (exit) | RMS cm | max cm | rate Hz | datagrams up/down "
            "| lost | dup | corrupt | reordered | vehicle modes |")  # fmt: skip
    rows = [head, "|" + "---|" * 4 + "---:|" * 8 + "---|"]

    def num(x: float | None, fmt: str) -> str:
        return "—" if x is None or x != x else format(x, fmt)

    for f in flights:
        r = f.row()
        exit_text = "—" if r["exit"] is None else str(r["exit"])
        mark = "" if r["ok"] else " ✗"
        pairs = "".join(f"| {r[k][0]}/{r[k][1]} " for k in ("datagrams", "lost", "duplicated", "corrupted",
                                                            "reordered"))  # fmt: skip
        rows.append(
            f"| {r['condition']} | {r['mission']} | {r['mode']} | {r['outcome']} ({exit_text}){mark} "
            f"| {num(r['rms_cm'], '.1f')} | {num(r['max_cm'], '.1f')} | {num(r['rate_hz'], '.1f')} "
            f"{pairs}| {' → '.join(r['vehicle_modes'])} |"
        )
    return "\n".join(rows) + "\n"
