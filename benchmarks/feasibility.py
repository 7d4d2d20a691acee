"""Feasibility check + time scaling, and trapezoidal vs optimised time allocation.

Seeded 3-D random walks (3 m steps, random yaw), the default vehicle, limits on speed (3 m/s), tilt (25°) and
body rate (120 °/s). For each size: median time of one full check, of check + scaling to the limits, the
number of plans the scaling needed; then, on untimed missions, the trapezoidal allocation against
`time_allocation: optimize` (ρ = 1): min-snap cost and total time after scaling to the same limits.

    python benchmarks/feasibility.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from gcs.feasibility import check_feasibility, plan_feasible, scale_to_limits
from gcs.mission import Limits, Mission, PlannerConfig, Waypoint
from gcs.planning import Trajectory, Waypoints, plan_waypoints
from gcs.vehicle import default_vehicle

LIMITS = Limits(velocity_mps=3.0, tilt_rad=np.radians(25.0), body_rate_radps=np.radians(120.0))


def random_walk(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    steps = rng.normal(size=(n - 1, 3))
    steps = 3.0 * steps / np.linalg.norm(steps, axis=1)[:, None]
    steps[:, 2] *= 0.3
    pos = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)]) + np.array([0.0, 0.0, 5.0])
    return pos, rng.uniform(-np.pi, np.pi, n)


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    sizes = (10, 50) if args.quick else (10, 50, 100, 200)
    repeats = 3 if args.quick else 7
    vehicle = default_vehicle()
    rng = np.random.default_rng(20261213)
    print("| waypoints | check ms | check + scaling ms | plans | scale k | feasible |")
    print("|---:|---:|---:|---:|---:|---|")
    for n in sizes:
        pos, yaw = random_walk(rng, n)
        stops = np.zeros(n, dtype=bool)
        d0 = np.full(n - 1, 1.2)

        def plan(
            d: np.ndarray, pos: np.ndarray = pos, yaw: np.ndarray = yaw, stops: np.ndarray = stops
        ) -> Trajectory:
            times = np.concatenate([[0.0], np.cumsum(d)])
            return plan_waypoints(Waypoints(times, pos, yaw, stops), method="min_snap", yaw_method="min_jerk")

        traj = plan(d0)
        count = [0]

        def check(tr: Trajectory, count: list[int] = count) -> object:
            count[0] += 1
            return check_feasibility(tr, vehicle, LIMITS)

        check_ms = median_ms(lambda traj=traj: check_feasibility(traj, vehicle, LIMITS), repeats)
        scale_ms = median_ms(
            lambda plan=plan, d0=d0, check=check: scale_to_limits(plan, d0, check, allow_speedup=False),
            repeats,
        )
        count[0] = 0
        _, report = scale_to_limits(plan, d0, check, allow_speedup=False)
        print(
            f"| {n} | {check_ms:.1f} | {scale_ms:.1f} | {count[0]} | {report.scale:.4f} | {report.feasible} |"
        )

    print()
    print("| waypoints | allocation | total time s | min-snap cost | solve ms |")
    print("|---:|---|---:|---:|---:|")
    for n in sizes[:3]:
        pos, yaw = random_walk(rng, n)
        for allocation in ("trapezoid", "optimize"):
            mission = Mission(
                name=f"walk{n}",
                waypoints=tuple(
                    Waypoint(float(p[0]), float(p[1]), float(p[2]), float(y))
                    for p, y in zip(pos, yaw, strict=True)
                ),
                planner=PlannerConfig(
                    method="min_snap",
                    yaw_method="min_jerk",
                    speed_mps=3.0,
                    limits=LIMITS,
                    time_allocation=allocation,
                ),
            )
            t0 = time.perf_counter()
            traj, report = plan_feasible(mission, vehicle)
            ms = (time.perf_counter() - t0) * 1e3
            cost = sum(a.integral_of_squared(4) for a in (traj.x, traj.y, traj.z))
            print(f"| {n} | {allocation} | {traj.duration:.2f} | {cost:.4g} | {ms:.0f} |")


if __name__ == "__main__":
    main()
