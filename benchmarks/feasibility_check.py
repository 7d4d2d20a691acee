"""The feasibility check against the plan it checks, this checkout side by side with an earlier commit.

The problems are the planner benchmark's (benchmarks/planner.py `make_problem`: a 3-D random walk of 3 m
steps, random yaw, segment times uniform in [1, 3] s; seed 20261213), planned min-snap with min-jerk yaw,
checked against limits on speed (3 m/s), tilt (25°) and body rate (120 °/s) with the default vehicle. For
each size: the median CPU time of the plan and of one `check_feasibility`, and their ratio — for this
checkout and for the baseline commit (default: the last commit before the pruned check), each measured in
its own subprocess in the same run (the baseline from `git archive`). It also reports how far apart the
two checks' peaks are (the baseline sampled fast-turning pieces more densely, the pruned check bounds them
instead) and whether each peak lies within the other's error bound.

    python benchmarks/feasibility_check.py [--sizes 10 50 200 2000 20000] [--baseline REV] [--no-baseline]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "76b1173"  # the last commit before the certified-bounds check


def _cpu_ms(fn: Callable[[], object], budget_s: float = 1.0, least: int = 3, most: int = 50) -> float:
    fn()
    samples: list[float] = []
    spent = 0.0
    while len(samples) < least or (spent < budget_s and len(samples) < most):
        t0 = time.process_time()
        fn()
        dt = time.process_time() - t0
        samples.append(dt * 1e3)
        spent += dt
    return statistics.median(samples)


def worker(sizes: list[int]) -> dict[str, dict[str, Any]]:
    """Plan and check each size with the ``gcs`` first on ``sys.path``: times and the peaks found."""
    import numpy as np

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from planner import make_problem

    from gcs.feasibility import check_feasibility
    from gcs.mission import Limits
    from gcs.planning import Waypoints, plan_waypoints
    from gcs.vehicle import default_vehicle

    vehicle = default_vehicle()
    limits = Limits(
        velocity_mps=3.0, tilt_rad=float(np.radians(25.0)), body_rate_radps=float(np.radians(120.0))
    )
    out: dict[str, dict[str, Any]] = {}
    for n in sizes:
        problem = make_problem(n, np.random.default_rng([20261213, n]))
        times = np.concatenate([[0.0], np.cumsum(problem.durations)])
        waypoints = Waypoints(times, problem.positions, problem.yaw, np.zeros(n, dtype=bool))

        def plan(waypoints: Waypoints = waypoints) -> object:
            return plan_waypoints(waypoints, method="min_snap", yaw_method="min_jerk")

        traj = plan()
        plan_ms = _cpu_ms(plan)
        check_ms = _cpu_ms(lambda traj=traj: check_feasibility(traj, vehicle, limits))
        report = check_feasibility(traj, vehicle, limits)
        out[str(n)] = {
            "plan_ms": plan_ms,
            "check_ms": check_ms,
            "peaks": report.peaks(),
            "errors": report.error_bounds(),
            "kinds": {c.name: c.kind for c in report.checks},
        }
    return out


def _run_worker(path: Path, sizes: list[int]) -> dict[str, dict[str, Any]]:
    env = dict(os.environ, PYTHONPATH=str(path), OPENBLAS_NUM_THREADS="1")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", *map(str, sizes)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True, cwd=path)
    result: dict[str, dict[str, Any]] = json.loads(done.stdout)
    return result


def _export(rev: str, into: Path) -> Path:
    archive = into / "baseline.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(archive), rev], check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into / "src", filter="data")
    return into / "src"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 50, 200, 2000, 20000])
    parser.add_argument("--baseline", default=BASELINE, help=f"commit to compare with (default {BASELINE})")
    parser.add_argument("--no-baseline", action="store_true")
    parser.add_argument("--worker", type=int, nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker)))
        return 0
    ours = _run_worker(ROOT, args.sizes)
    base: dict[str, dict[str, Any]] = {}
    if not args.no_baseline:
        with tempfile.TemporaryDirectory() as tmp:
            base = _run_worker(_export(args.baseline, Path(tmp)), args.sizes)
    print(
        f"load average {os.getloadavg()[0]:.2f}; CPU ms, medians; baseline {args.baseline if base else '-'}"
    )
    print()
    head = "| waypoints | plan ms | check ms | check / plan | baseline check ms | baseline check / plan |"
    print(head + " speed-up | peak difference | within bounds |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    worst = 0.0
    for n in map(str, args.sizes):
        o = ours[n]
        row = (
            f"| {int(n):,} | {o['plan_ms']:.2f} | {o['check_ms']:.2f} | {o['check_ms'] / o['plan_ms']:.1f}x |"
        )
        if base:
            b = base[n]
            rel = max(abs(o["peaks"][k] - b["peaks"][k]) / max(abs(b["peaks"][k]), 1e-12) for k in b["peaks"])
            worst = max(worst, rel)
            within = all(_covers(o, b, k) and _covers(b, o, k) for k in b["peaks"])
            b_ratio, speedup = b["check_ms"] / b["plan_ms"], b["check_ms"] / o["check_ms"]
            row += f" {b['check_ms']:.2f} | {b_ratio:.1f}x | {speedup:.1f}x | {rel:.1e} | {within} |"
        else:
            row += " — | — | — | — | — |"
        print(row)
    if base:
        print()
        print(f"largest relative difference of any peak between the two: {worst:.2e}")
    return 0


def _covers(a: dict[str, Any], b: dict[str, Any], name: str) -> bool:
    """Whether ``b``'s peak for ``name`` lies within ``a``'s peak and error bound (1e-9 slack)."""
    peak, err, other = a["peaks"][name], a["errors"][name], b["peaks"][name]
    tol = 1e-9 * max(abs(peak), 1.0)
    return bool(other <= peak + err + tol if a["kinds"][name] == "max" else other >= peak - err - tol)


if __name__ == "__main__":
    raise SystemExit(main())
