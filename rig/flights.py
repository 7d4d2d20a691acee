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
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.exitcode import ExitCode
from gcs.relay import Faults, Relay
from rig.ports import API_PORT, RELAY_GCS_OFFSET
from rig.procs import REPO, gcs_command, start_sim, stop
from rig.watch import GroundLink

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


def fly_through_relay(
    mission: Path,
    mode: str,
    condition: Condition,
    *,
    instance: int,
    log_dir: Path,
    seed: int = 1,
    cwd: Path = REPO,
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
    watcher = GroundLink.bundled(instance)
    relay = Relay(("127.0.0.1", API_PORT + instance), ("127.0.0.1", gcs_port), up=condition.up,
                  down=condition.down, seed=seed)  # fmt: skip
    sim: subprocess.Popen[bytes] | None = None
    fly: subprocess.Popen[str] | None = None
    code: int | None = None
    out = err = ""
    try:
        relay.start()
        sim = start_sim(instance, speed=1.0, cwd=cwd)
        fly_args = gcs_command("fly", mission, "--connect", f"udpin:127.0.0.1:{gcs_port}", "--mode", mode,
                               "--log", log, "--json", *extra_fly_args)  # fmt: skip
        fly = subprocess.Popen(fly_args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, cwd=cwd)  # fmt: skip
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
        stop(fly, sim)
        relay.stop()
        watcher.close()
    summary = None
    lines = [line for line in out.splitlines() if line.startswith("{")]
    if lines:
        with contextlib.suppress(json.JSONDecodeError):
            summary = json.loads(lines[-1])
    tail = " | ".join(err.strip().splitlines()[-3:])
    return LossyFlight(condition.name, mission.stem, mode, code, summary, relay.snapshot(), watcher.history,
                       safe, time.monotonic() - t0, tail, watcher.texts[-20:], str(log))  # fmt: skip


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
