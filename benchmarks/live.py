"""The live view's cost to the setpoint loop: `gcs fly` at 250 Hz with and without `--live`, a client on it.

Each pair flies missions/square.yaml with the bundled vehicle in real time (speed 1, attitude mode,
recording on, lockstep off by default: the loop paced by the wall clock, as with a real vehicle), once
without `--live` and once with `--live 0` and a Foxglove WebSocket client (the `websockets` library, in this
process) subscribed to every channel as it is advertised, so that every message is served. Pairs are flown
alternately (`--repeat` of them) so that a change in the machine's load falls on both. Reports each run's
achieved rate, period error p50/p99 (|interval between consecutive setpoints − nominal period|, from the
flight's summary), CPU seconds of the `gcs fly` process per second of the run, messages the client received;
then the median p99 of each side and their ratio.

    python benchmarks/live.py [--rate 250] [--repeat 3] [--lockstep off|on] [--realtime auto|off]
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import IO, Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from gcs.bundled import free_instance

REPO = Path(__file__).resolve().parents[1]
URL = re.compile(r"live view on (ws://\S+)")


class Client(threading.Thread):
    """Subscribes to every advertised channel and counts the message frames, until the server goes."""

    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.url = url
        self.received = 0
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            with connect(self.url, subprotocols=["foxglove.sdk.v1"], open_timeout=10, max_size=None) as ws:  # type: ignore[list-item]
                subscribed = 0
                while True:
                    frame = ws.recv(timeout=120)
                    if isinstance(frame, bytes):
                        self.received += frame[0] == 0x01
                        continue
                    op = json.loads(frame)
                    if op.get("op") == "advertise":
                        subs = []
                        for ch in op["channels"]:
                            subscribed += 1
                            subs.append({"id": subscribed, "channelId": ch["id"]})
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        except ConnectionClosed:
            return
        except BaseException as exc:
            self.error = exc


def _lines(stream: IO[str], into: queue.SimpleQueue[str]) -> None:
    for line in stream:
        into.put(line)


def fly(rate: float, lockstep: str, realtime: str, log: Path, live: bool) -> dict[str, Any]:
    instance = free_instance(60)
    cmd = [sys.executable, "-m", "gcs.cli.main", "fly", str(REPO / "missions" / "square.yaml"), "--rate",
           str(rate), "--instance", str(instance), "--log", str(log), "--json",
           "--lockstep", lockstep, "--realtime", realtime]  # fmt: skip
    if live:
        cmd += ["--live", "0"]
    start = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=REPO, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    assert proc.stdout is not None
    assert proc.stderr is not None
    err: queue.SimpleQueue[str] = queue.SimpleQueue()
    threading.Thread(target=_lines, args=(proc.stderr, err), daemon=True).start()
    client = None
    if live:
        deadline = time.monotonic() + 60
        while client is None and time.monotonic() < deadline:
            try:
                found = URL.search(err.get(timeout=1))
            except queue.Empty:
                continue
            if found:
                client = Client(found.group(1))
                client.start()
        if client is None:
            proc.kill()
            raise SystemExit("gcs fly --live announced no live view")
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.monotonic() - start
    proc.stdout.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"gcs fly failed: {out}")
    summary = json.loads(out)
    if client is not None:
        client.join(timeout=30)
        if client.error is not None:
            raise SystemExit(f"the live client failed: {client.error!r}")
    return {
        "live": live,
        "rate_hz": summary["rate_hz"],
        "p50_ms": summary["period_p50_ms"],
        "p99_ms": summary["period_p99_ms"],
        "cpu_per_s": (usage.ru_utime + usage.ru_stime) / wall,
        "received": client.received if client is not None else 0,
        "result": summary["result"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rate", type=float, default=250.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--lockstep", choices=("off", "on"), default="off")
    parser.add_argument("--realtime", choices=("auto", "off"), default="auto",
                        help="gcs fly --realtime (auto: SCHED_FIFO where allowed)")  # fmt: skip
    args = parser.parse_args()

    print(f"rate {args.rate:g} Hz, lockstep {args.lockstep}, realtime {args.realtime}, {args.repeat} pairs; "
          f"load average before: "
          f"{os.getloadavg()[0]:.2f}")  # fmt: skip
    print("| run | --live | achieved Hz | period error p50 ms | p99 ms | CPU s per s (gcs fly) "
          "| messages served to the client |")  # fmt: skip
    print("|---:|---|---:|---:|---:|---:|---:|")
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            for live in (False, True):
                r = fly(args.rate, args.lockstep, args.realtime, Path(tmp) / f"r{k}-{live}.mcap", live)
                runs.append(r)
                print(f"| {k + 1} | {'yes' if live else 'no'} | {r['rate_hz']:.1f} | {r['p50_ms']:.2f} "
                      f"| {r['p99_ms']:.2f} | {r['cpu_per_s']:.2f} | {r['received']} |",
                      flush=True)  # fmt: skip
    without = statistics.median(r["p99_ms"] for r in runs if not r["live"])
    with_live = statistics.median(r["p99_ms"] for r in runs if r["live"])
    cpu0 = statistics.median(r["cpu_per_s"] for r in runs if not r["live"])
    cpu1 = statistics.median(r["cpu_per_s"] for r in runs if r["live"])
    print(f"\nmedian p99: {without:.2f} ms without --live, {with_live:.2f} ms with (ratio "
          f"{with_live / without:.2f}); median CPU: {cpu0:.2f} and {cpu1:.2f} s/s (ratio "
          f"{cpu1 / cpu0:.2f}); load average after: {os.getloadavg()[0]:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
