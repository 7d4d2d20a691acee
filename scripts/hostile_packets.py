"""Hostile packets during a flight: 100,000 seeded random and mutated datagrams, and what became of them.

``gcs fly`` flies a mission with the bundled vehicle (``gcs sim`` started by gcs fly, instance ``i``). Once
the vehicle is in OFFBOARD, :mod:`rig.hostile` sends the datagrams — a third each to the vehicle's
API port (``14580 + i``), its GCS-link port (``18570 + i``) and the port gcs fly listens on
(``14540 + i``) — at ``--rate`` per second. Printed: datagrams by kind and port, the rate achieved, the
vehicle's receive counters (its ``rx ...`` STATUSTEXT reports, read back from its MCAP recording), gcs's
counters (``gcs fly --json``: ``link``), and the flight: result, tracking RMS and max against the bounds
(5 cm, 15 cm), setpoint rate and period error.

``--signed``: the flight is signed with signing required (a fresh key), and the authority kinds join the
mix: commands, setpoints and vehicle telemetry in the flown system's name, unsigned, with a forged
signature, or replayed with a valid old one.

Usage::

    python scripts/hostile_packets.py                       # 100,000 datagrams, square mission
    python scripts/hostile_packets.py --signed --json       # the authority variant, figures as JSON
    python scripts/hostile_packets.py --datagrams 20000 --rate 2000 --seed 3

Exit status 0 when the flight completed within the bounds with no vehicle handler error, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # the rigs (rig/) and this checkout's gcs, run from anywhere

from rig.hostile import AttackResult, fly_under_attack, frames_from_log  # noqa: E402
from rig.ports import free_instance  # noqa: E402

RMS_BOUND_M, MAX_BOUND_M = 0.05, 0.15
VEHICLE_KEYS = {
    "dg": "datagrams received",
    "ok": "messages accepted",
    "bad": "malformed (garbage, truncated, CRC, length)",
    "unk": "unknown message id",
    "tgt": "addressed to another system/component",
    "sig": "signing rejected",
    "sp": "setpoints rejected",
    "err": "handler errors (bugs)",
}


def _report(r: AttackResult, wall_s: float) -> str:
    f = r.summary
    s = r.sent
    lines = [
        f"sent      {s.sent} datagrams, {s.bytes / 1e6:.1f} MB in {s.elapsed_s:.1f} s = {s.rate_per_s:.0f}/s",
        f"          {s.errors} send errors; generated in {r.generate_s:.1f} s ({r.redrawn} draws redrawn)",
        "by port   " + ", ".join(f"{k} {v}" for k, v in sorted(s.by_target.items())),
        "by kind",
    ]
    for kind, n in sorted(s.by_kind.items(), key=lambda kv: -kv[1]):
        lines.append(f"  {kind:18s} {n:7d}  {100 * n / max(s.sent, 1):5.1f} %")
    lines.append("vehicle (its rx reports)")
    for key, what in VEHICLE_KEYS.items():
        if key in r.vehicle:
            lines.append(f"  {key:4s} {r.vehicle[key]:8d}  {what}")
    lines.append("gcs (gcs fly --json: link)")
    for key, n in (f.get("link") or {}).items():
        lines.append(f"  {key:26s} {n:8d}")
    rms, peak = 100 * f.get("rms_error_m", float("nan")), 100 * f.get("max_error_m", float("nan"))
    lines.append(f"flight    exit {r.exit_code}: {f.get('result')}; RMS {rms:.1f} cm, max {peak:.1f} cm; "
                 f"{f.get('rate_hz', 0):.1f} Hz, period p99 {f.get('period_p99_ms', 0):.1f} ms")  # fmt: skip
    modes = " → ".join(f.get("modes", r.history))
    lines.append(f"modes     {modes} (during the attack: {', '.join(r.during)})")
    lines.append(f"wall      {wall_s:.0f} s")
    return "\n".join(lines)


def _ok(r: AttackResult) -> bool:
    f = r.summary
    return (
        r.exit_code == 0
        and f.get("result") == "completed"
        and f.get("rms_error_m", 1.0) <= RMS_BOUND_M
        and f.get("max_error_m", 1.0) <= MAX_BOUND_M
        and r.vehicle.get("err", 0) == 0
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--datagrams", type=int, default=100_000)
    parser.add_argument(
        "--rate", type=float, default=7000.0, help="datagrams per second (all ports together)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--instance", type=int, default=40, help="first instance to try (ports + i)")
    parser.add_argument("--mission", type=Path, default=REPO / "missions" / "square.yaml")
    parser.add_argument("--sim-speed", type=float, default=1.0)
    parser.add_argument(
        "--signed", action="store_true", help="signed flight, signing required, authority kinds"
    )
    parser.add_argument("--captures", type=Path, help="mutate frames from this flight log (default: typical)")
    parser.add_argument("--out", type=Path, help="keep the flight logs here (default: a temporary folder)")
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    args = parser.parse_args(argv)
    captures = frames_from_log(args.captures) if args.captures else []
    with tempfile.TemporaryDirectory(prefix="hostile-") as tmp:
        out = args.out or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        key_file = None
        if args.signed:
            key_file = Path(tmp) / "key.hex"
            key_file.write_text(secrets.token_hex(32))
            os.chmod(key_file, 0o600)
        t0 = time.monotonic()
        result = fly_under_attack(args.mission, out / "hostile.mcap", datagrams=args.datagrams,
                                  rate_per_s=args.rate, seed=args.seed, instance=free_instance(args.instance),
                                  sim_speed=args.sim_speed, signing_key_file=key_file,
                                  captures=captures)  # fmt: skip
        wall_s = time.monotonic() - t0
    if args.json:
        sys.stdout.write(
            json.dumps({**result.as_dict(), "wall_s": round(wall_s, 1), "ok": _ok(result)}) + "\n"
        )
    else:
        sys.stdout.write(_report(result, wall_s) + "\n")
        if result.exit_code != 0:
            sys.stdout.write(f"gcs fly stderr:\n{result.stderr}\n")
    return 0 if _ok(result) else 1


if __name__ == "__main__":
    sys.exit(main())
