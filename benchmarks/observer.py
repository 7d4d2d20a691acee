"""What the disturbance observer costs per setpoint, against the constant-acceleration filter it replaces in
attitude mode: one setpoint tick is ``predict_to`` + the setpoint (with or without the correction) +
``command``; a telemetry report (50 Hz) is ``update``. Per-call times on this machine, best of 5 runs.

    python benchmarks/observer.py [--cycles 400]

The loop's period error with the observer in it: ``python benchmarks/flight.py --rates 250 --observer on
off`` (a real flight at 250 Hz, both ways, one run).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from gcs.feasibility import mission_vehicle, plan_feasible
from gcs.mission import load_mission
from gcs.offboard.disturbance import DisturbanceFilter
from gcs.offboard.estimator import TelemetryFilter
from gcs.offboard.setpoints import SetpointGenerator

REPO = Path(__file__).resolve().parents[1]


def _cycle_us(f: TelemetryFilter | DisturbanceFilter, gen: SetpointGenerator, duration_s: float,
              cycles: int) -> tuple[float, float]:  # fmt: skip
    """µs per setpoint tick (predict, setpoint, command) and per report (update), over 5 ticks + 1 report
    cycles (250 Hz setpoints, 50 Hz reports), best of 5 runs."""
    rng = np.random.default_rng(0)
    f.update(0.0, np.zeros(3), np.zeros(3))
    if isinstance(f, DisturbanceFilter):
        f.engage(0.0)
    t = 0.0
    best_tick = best_report = float("inf")
    for _ in range(5):
        tick_s = report_s = 0.0
        for _ in range(cycles):
            t0 = time.perf_counter()
            for _ in range(5):
                t += 0.004
                pos, vel = f.predict_to(t + 0.01)
                corr = f.correction() if isinstance(f, DisturbanceFilter) else None
                sp = gen.setpoint(t % duration_s, pos, vel, corr)
                if isinstance(f, DisturbanceFilter) and sp.specific_thrust_ned is not None:
                    f.command(t + 0.01, sp.specific_thrust_ned, sp.vel_ned_mps, sp.saturated)
            t1 = time.perf_counter()
            f.update(t, rng.normal(0, 0.02, 3), rng.normal(0, 0.05, 3))
            t2 = time.perf_counter()
            tick_s += (t1 - t0) / 5
            report_s += t2 - t1
        best_tick, best_report = min(best_tick, tick_s / cycles), min(best_report, report_s / cycles)
    return best_tick * 1e6, best_report * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cycles", type=int, default=400)
    args = parser.parse_args()
    mission = load_mission(REPO / "missions" / "square.yaml")
    vehicle = mission_vehicle(mission)
    traj, _ = plan_feasible(mission, vehicle)
    gen = SetpointGenerator(traj, vehicle)
    rows = []
    for name, f in (("constant-acceleration filter (no observer)", TelemetryFilter()),
                    ("disturbance observer", DisturbanceFilter(drag_prior_per_s=0.5))):  # fmt: skip
        tick_us, report_us = _cycle_us(f, gen, traj.duration, args.cycles)
        rows.append((name, tick_us, report_us, tick_us + report_us / 5.0))
    print("| estimator | per setpoint tick µs | per report µs | per tick at 250 Hz with 50 Hz reports µs |")
    print("|---|---:|---:|---:|")
    for name, tick_us, report_us, total in rows:
        print(f"| {name} | {tick_us:.0f} | {report_us:.0f} | {total:.0f} |")
    base, obs = rows[0][3], rows[1][3]
    print(f"\nobserver / no observer: {obs / base:.2f}x per tick; +{obs - base:.0f} µs of a 4000 µs period")


if __name__ == "__main__":
    main()
