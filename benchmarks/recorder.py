"""Recorder throughput: can it keep up with a 250 Hz setpoint loop and full telemetry, off the hot path?

Measures, for a realistic mix (setpoint, raw MAVLink out/in, pose, telemetry, tracking error):
- the cost of ``Recorder.write`` on the caller's thread (what the setpoint loop pays), per message;
- sustained throughput of the whole pipeline (queue → JSON → MCAP → disk), messages/s;
- bytes per message on disk;
and, side by side, the synchronous way (``json.dumps`` + ``mcap.Writer.add_message`` in the caller), as a
ratio. A 250 Hz loop with full telemetry writes about 1,500 messages/s.

    python benchmarks/recorder.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from mcap.writer import CompressionType, Writer
from pymavlink.dialects.v20 import common as mavlink2

from gcs.clock import WallClock, stamp
from gcs.recorder import Recorder, schema_text
from gcs.recorder import messages as m

LOOP_RATE_HZ = 250
MESSAGES_PER_CYCLE = 6


def cycle_messages(i: int, heartbeat_record: dict[str, Any]) -> list[tuple[str, str, dict[str, Any]]]:
    t = time.time_ns()
    q = [0.99, 0.01, 0.02, 0.1]
    setpoint = {
        "timestamp": stamp(t), "mode": "attitude", "t_traj_s": i / LOOP_RATE_HZ,
        "pos_ned_m": [1.0, 2.0, -3.0], "vel_ned_mps": [0.1, 0.2, 0.0], "acc_ned_mps2": [0.0, 0.0, 0.1],
        "yaw_rad": 0.3, "yaw_rate_radps": 0.0, "q_wxyz": q, "body_rate_radps": [0.0, 0.1, 0.0],
        "thrust_norm": 0.41,
    }  # fmt: skip
    telemetry = {
        "timestamp": stamp(t), "pos_ned_m": [1.0, 2.0, -3.0], "vel_ned_mps": [0.0, 0.0, 0.0], "q_wxyz": q,
        "body_rate_radps": [0.0, 0.0, 0.0], "mode": "OFFBOARD", "armed": True,
    }  # fmt: skip
    error = {
        "timestamp": stamp(t),
        "pos_error_m": [0.1, 0.0, 0.0],
        "norm_m": 0.1,
        "vel_error_mps": [0.0, 0.0, 0.0],
    }
    return [
        ("/setpoint", "gcs.Setpoint", setpoint),
        ("/mavlink/out", "gcs.MavlinkMessage", heartbeat_record),
        ("/mavlink/in", "gcs.MavlinkMessage", heartbeat_record),
        ("/vehicle/pose", "foxglove.PoseInFrame", m.pose_in_frame(t, "map", (1, 2, 3), q)),
        ("/telemetry", "gcs.Telemetry", telemetry),
        ("/tracking_error", "gcs.TrackingError", error),
    ]


def heartbeat() -> dict[str, Any]:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = mavlink2.MAVLink_attitude_target_message(123, 0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.1, 0.0, 0.41)
    msg.pack(mav)
    return m.mavlink_record("out", msg)


def run_recorder(path: Path, cycles: int, record: dict[str, Any]) -> tuple[float, float, int]:
    """(µs per write on the caller, total messages/s to a finished file, messages)."""
    batches = [cycle_messages(i, record) for i in range(min(cycles, 500))]
    start = time.perf_counter()
    caller = 0.0
    with Recorder(path, clock=WallClock()) as rec:
        for i in range(cycles):
            t0 = time.perf_counter()
            for topic, schema, msg in batches[i % len(batches)]:
                rec.write(topic, schema, msg)
            caller += time.perf_counter() - t0
    total = time.perf_counter() - start
    n = cycles * MESSAGES_PER_CYCLE
    return caller / n * 1e6, n / total, n


def run_synchronous(path: Path, cycles: int, record: dict[str, Any]) -> tuple[float, int]:
    """(µs per message when the caller encodes and writes itself, messages)."""
    batches = [cycle_messages(i, record) for i in range(min(cycles, 500))]
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start("gcs", "bench")
        ids: dict[str, int] = {}
        schemas: dict[str, int] = {}
        start = time.perf_counter()
        for i in range(cycles):
            for topic, schema, msg in batches[i % len(batches)]:
                if schema not in schemas:
                    schemas[schema] = w.register_schema(schema, "jsonschema", schema_text(schema))
                key = topic + schema
                if key not in ids:
                    ids[key] = w.register_channel(topic, "json", schemas[schema])
                t = time.time_ns()
                w.add_message(ids[key], t, json.dumps(msg, separators=(",", ":")).encode(), t)
        w.finish()
        elapsed = time.perf_counter() - start
    n = cycles * MESSAGES_PER_CYCLE
    return elapsed / n * 1e6, n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    cycles = 2_000 if args.quick else 20_000  # 20,000 cycles = 80 s of a 250 Hz flight
    record = heartbeat()
    with tempfile.TemporaryDirectory() as tmp:
        rec_path, sync_path = Path(tmp) / "rec.mcap", Path(tmp) / "sync.mcap"
        caller_us, rate, n = run_recorder(rec_path, cycles, record)
        sync_us, _ = run_synchronous(sync_path, cycles, record)
        size = rec_path.stat().st_size
    need = LOOP_RATE_HZ * MESSAGES_PER_CYCLE
    header = "| messages | caller µs/msg (queued) | synchronous µs/msg | ratio | pipeline msg/s | needed |"
    print(header + " bytes/msg |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    ratio = sync_us / caller_us
    print(
        f"| {n} | {caller_us:.2f} | {sync_us:.2f} | {ratio:.1f}× | {rate:,.0f} | {need:,} | {size / n:.1f} |"
    )
    print()
    per_cycle = caller_us * MESSAGES_PER_CYCLE
    print(f"At 250 Hz the loop pays {per_cycle:.1f} µs per 4,000 µs cycle ({per_cycle / 40:.2f} %); "
          f"the pipeline sustains {rate / need:.1f}x the load.")  # fmt: skip


if __name__ == "__main__":
    main()
