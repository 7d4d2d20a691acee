"""Lockstep: how much faster than real time the bundled vehicle flies, and that the flight does not change.

Flies missions/square.yaml and missions/warehouse.yaml with `gcs fly --sim-speed max` twice and at 1x once
(all in lockstep, the default), and reports for each: the vehicle's time from boot to the end of the flight
(the last ground truth in its log), the wall time of the whole `gcs fly` (process start to exit: planning,
starting the vehicle, take-off, flight, landing), their ratio, the CPU seconds of gcs fly and of the vehicle
process, the tracking RMS and max, and whether the flight logs of the runs are the same message for message
(wall-clock fields aside, as in tests/integration/test_lockstep.py).

    python benchmarks/lockstep.py [--missions square warehouse] [--no-realtime]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from rig.logs import log_messages  # noqa: E402  (the comparison tests/integration/test_lockstep.py makes)


def fly(mission: str, speed: str, instance: int, log: Path) -> dict[str, Any]:
    start = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / f"{mission}.yaml"),
         "--sim-speed", speed, "--instance", str(instance), "--log", str(log), "--json"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    out = proc.stdout.read() if proc.stdout else ""
    err = proc.stderr.read() if proc.stderr else ""
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"gcs fly {mission} at {speed} failed: {out}{err[-500:]}")
    summary = json.loads(out)
    times = []
    with log.with_name(log.stem + "-vehicle.mcap").open("rb") as f:
        for _s, _c, message in make_reader(f).iter_messages(topics=["/sim/truth"], log_time_order=False):
            times.append(message.log_time / 1e9)
    return {
        "summary": summary, "wall_s": wall, "vehicle_s": max(times) - min(times),
        "cpu_s": usage.ru_utime + usage.ru_stime,  # gcs fly and the vehicle process it waited for
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--missions", nargs="*", default=["square", "warehouse"])
    parser.add_argument("--no-realtime", action="store_true", help="skip the 1x flights")
    parser.add_argument("--instance", type=int, default=35)
    args = parser.parse_args()
    print("| mission | speed | vehicle s | wall s | × real time | CPU s (gcs fly + vehicle) | RMS cm "
          "| max cm | same flight as the first |")  # fmt: skip
    print("|---|---|---:|---:|---:|---:|---:|---:|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for mission in args.missions:
            runs = [("max", "a"), ("max", "b")] + ([] if args.no_realtime else [("1", "c")])
            ref: list[tuple[str, str]] | None = None
            for speed, tag in runs:
                log = Path(tmp) / f"{mission}-{tag}.mcap"
                r = fly(mission, speed, args.instance, log)
                msgs = log_messages(log)
                same = "—" if ref is None else ("yes" if msgs == ref else "NO")
                ref = msgs if ref is None else ref
                s = r["summary"]
                print(
                    f"| {mission} | {speed} | {r['vehicle_s']:.1f} | {r['wall_s']:.1f} | "
                    f"{r['vehicle_s'] / r['wall_s']:.1f} | {r['cpu_s']:.1f} | "
                    f"{100 * s['rms_error_m']:.2f} | {100 * s['max_error_m']:.2f} | {same} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
