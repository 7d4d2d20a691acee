"""Setpoint rate, period jitter and CPU of `gcs fly` at 50, 100 and 250 Hz, with recording on.

Each run flies missions/square.yaml with the bundled vehicle in real time (speed 1), attitude mode, and
reports the achieved rate, the period error (|actual − nominal| of consecutive setpoints) at p50/p99, the
CPU seconds the `gcs fly` process used per second of flight, and the tracking error.

    python benchmarks/flight.py [--rates 50 100 250] [--mode attitude] [--observer on off]

With ``--observer on off`` each rate is flown twice, with and without the disturbance observer.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def fly(
    rate: float, mode: str, instance: int, log: Path, observer: str = "on"
) -> tuple[dict[str, object], float]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / "square.yaml"),
         "--rate", str(rate), "--mode", mode, "--instance", str(instance), "--log", str(log), "--json",
         "--observer", observer],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    _, status, usage = os.wait4(proc.pid, 0)
    out = proc.stdout.read() if proc.stdout else ""
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"gcs fly at {rate} Hz failed: {out}")
    # The child `gcs fly` (and, below it, the vehicle process) — report the flier's own CPU only.
    return json.loads(out), usage.ru_utime + usage.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rates", type=float, nargs="*", default=[50.0, 100.0, 250.0])
    parser.add_argument("--mode", default="attitude")
    parser.add_argument("--observer", nargs="*", choices=("on", "off"), default=["on"])
    args = parser.parse_args()
    print("| rate Hz | observer | achieved Hz | period error p50 ms | p99 ms "
          "| CPU s per s (gcs fly + vehicle) | RMS error cm | max error cm |")  # fmt: skip
    print("|---:|---|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        runs = [(rate, obs) for rate in args.rates for obs in args.observer]
        for k, (rate, obs) in enumerate(runs):
            summary, cpu = fly(rate, args.mode, 40 + k, Path(tmp) / f"r{k}.mcap", obs)
            total = float(summary["duration_s"]) + 20.0  # type: ignore[arg-type]  # the process also takes off and lands
            rms = 100 * float(summary["rms_error_m"])  # type: ignore[arg-type]
            worst = 100 * float(summary["max_error_m"])  # type: ignore[arg-type]
            cells = [
                f"{rate:g}",
                obs,
                f"{summary['rate_hz']:.1f}",
                f"{summary['period_p50_ms']:.2f}",
                f"{summary['period_p99_ms']:.2f}",
                f"{cpu / total:.2f}",
                f"{rms:.2f}",
                f"{worst:.2f}",
            ]
            print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
