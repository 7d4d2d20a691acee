"""How many bundled vehicles one gcs process flies at 50 Hz: fleets of N (parallel 4 m lines 2 m apart,
attitude mode, one `gcs sim` process per vehicle) through gcs.offboard.fleet.fly_fleet, in lockstep at max
speed and in real time (lockstep off, speed 1: the loops paced by the wall clock, as with real vehicles).

For each N and clock: per vehicle the result, RMS / max tracking error (reported position against the plan,
every phase) and the setpoint period error p99 (|interval − period|, from each flight's summary); the fleet
passes when every vehicle completed with p99 <= 5 ms and RMS <= 5 cm. Reports the table and the largest N
that passed for each clock; stops a clock's sweep at its first failure.

    python benchmarks/fleet.py [--counts 1,2,4,6,8,10,12] [--clocks lockstep,realtime] [--rate 50]
"""

from __future__ import annotations

import argparse
import math
import time

import gcs
from gcs.bundled import free_instance
from gcs.mission.loader import parse_mission
from gcs.offboard.fleet import FleetFlightOptions, FleetMember, fly_fleet

P99_MS = 5.0
RMS_M = 0.05


def _members(n: int, base: int) -> list[FleetMember]:
    out = []
    for k in range(n):
        y = 2.0 * k
        m = parse_mission(f"""name: line{k}
frame: enu
planner: {{method: min_snap, speed: 1.5, limits: {{velocity: 3, acceleration: 3}}}}
waypoints:
  - {{x: 0, y: {y}, z: 1.5, yaw_deg: 0}}
  - {{x: 4, y: {y}, z: 1.5}}
""")
        out.append(FleetMember(f"v{k + 1}", gcs.plan(m), 0.0, instance=base + k))
    return out


def run(n: int, clock: str, rate_hz: float) -> tuple[bool, str]:
    base = free_instance(100, span=120)
    lockstep = clock == "lockstep"
    opts = FleetFlightOptions(speed=math.inf if lockstep else 1.0, lockstep=lockstep,
                              changes={"rate_hz": rate_hz, "mode": "attitude"})  # fmt: skip
    t0 = time.perf_counter()
    s = fly_fleet(_members(n, base), opts)
    wall = time.perf_counter() - t0
    p99 = max(float(v.get("period_p99_ms") or math.nan) for v in s.vehicles)
    rms = max(float(v.get("rms_error_m") or math.nan) for v in s.vehicles)
    done = sum(v["result"] == "completed" for v in s.vehicles)
    ok = done == n and p99 <= P99_MS and rms <= RMS_M
    verdict = "pass" if ok else "FAIL"
    line = (
        f"{clock:9} N={n:3}  completed {done}/{n}  worst p99 {p99:6.2f} ms  worst RMS {rms * 100:5.1f} "
        f"cm  min separation {s.min_separation_flown_m:5.2f} m  wall {wall:6.1f} s  {verdict}"
    )
    return ok, line


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--counts", default="1,2,4,6,8,10,12")
    ap.add_argument("--clocks", default="lockstep,realtime")
    ap.add_argument("--rate", type=float, default=50.0)
    a = ap.parse_args()
    counts = [int(c) for c in a.counts.split(",")]
    best: dict[str, int] = {}
    for clock in a.clocks.split(","):
        for n in counts:
            ok, line = run(n, clock, a.rate)
            print(line, flush=True)
            if not ok:
                break
            best[clock] = n
    for clock, n in best.items():
        bound = f"p99 <= {P99_MS:g} ms, RMS <= {RMS_M * 100:g} cm"
        print(f"largest N passing ({clock}, {a.rate:g} Hz, {bound}): {n}")


if __name__ == "__main__":
    main()
