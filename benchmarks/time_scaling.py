"""Time scaling before and after re-timing, side by side in one run.

"old": every stretch solved again (``plan_feasible(..., retime=False)``) and the previous search (a fixed
point on the scaling laws, then bisection; kept below verbatim as :func:`legacy_scale_to_limits`);
"new": the first plan re-timed where the method is invariant under a stretch, the stretch from the laws
with a secant on the nonlinear limits, and the rest-thrust refusal. Both use this checkout's check and
corridor solver, so the ratio is the scaling's own. Cases: a 14-waypoint timed survey that needs scaling
(three sets of limits: speed binds; the minimum rotor speed binds; tilt and thrust bind), seeded random
walks, and the planner-robustness seeds docs/reliability.md names (5536 and 1240 refused for thrust, 7786
tight tubes, guides, boxes). Wall clock, median of ``--repeats``; "plans" are the trajectories the scaling
made (solved again), "checks" the full checks it ran (the first plan's not counted).

    python benchmarks/time_scaling.py [--quick] [--repeats N]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the rigs (rig/) and this checkout's gcs

import gcs.feasibility as feasibility
from gcs.errors import GcsError, InfeasibleTrajectory
from gcs.feasibility import (
    LIMITS,
    MAX_FLIGHT_S,
    SCALE_TOLERANCE,
    FeasibilityReport,
    PlanTimings,
    plan_feasible,
)
from gcs.mission import Mission, parse_mission
from gcs.planning.polynomial import FloatArray
from gcs.planning.trajectory import Trajectory
from gcs.vehicle import default_vehicle
from rig.survey import survey

_MAX_GROWTH_STEPS = 40

SURVEY_LIMITS = {
    "survey14, speed binds": "{velocity: 3.0, acceleration: 2.5, jerk: 8.0, tilt_deg: 20, body_rate_dps: 90, "
    "yaw_rate_dps: 60}",
    "survey14, min rotor speed binds": "{velocity: 6, acceleration: 5, tilt_deg: 15}",
    "survey14, tilt + thrust bind": "{tilt_deg: 12, body_rate_dps: 45, thrust: {min: 0.3, max: 0.6}}",
}


def legacy_scale_to_limits(
    plan: Callable[[FloatArray], Trajectory],
    durations: FloatArray,
    check: Callable[[Trajectory], FeasibilityReport],
    *,
    allow_speedup: bool,
    min_stretch: float = 0.0,
    tolerance: float = SCALE_TOLERANCE,
    first: tuple[Trajectory, FeasibilityReport] | None = None,
    **_new_options: object,
) -> tuple[Trajectory, FeasibilityReport]:
    """(Before re-timing: verbatim but for the name and ``_new_options``.)

    The shortest uniform stretch ``k · durations`` whose plan passes ``check``.

    ``plan(durations)`` builds the trajectory; with ``allow_speedup`` False, ``k >= 1``, else
    ``k >= min_stretch`` (the speed-up that keeps every segment at its floor, ``min_segment_time``).
    ``first``: ``plan(durations)`` and its check, when the caller has them (k = 1 is not planned again).
    Raises :class:`InfeasibleTrajectory` when no stretch helps (a limit that even hovering breaks).
    """
    cache: dict[float, tuple[Trajectory, FeasibilityReport]] = {} if first is None else {1.0: first}

    def attempt(k: float) -> tuple[Trajectory, FeasibilityReport]:
        if k not in cache:
            tr = plan(durations * k)
            cache[k] = (tr, check(tr))
        return cache[k]

    def feasible(k: float) -> bool:
        return attempt(k)[1].feasible

    def done(k: float) -> tuple[Trajectory, FeasibilityReport]:
        tr, rep = attempt(k)
        return tr, FeasibilityReport(rep.checks, k)

    def binding_factor(rep: FeasibilityReport) -> float:
        """The stretch that puts the most binding limit on its bound, by its scaling law."""
        factors = []
        for c in rep.checks:
            if c.bound is None or c.bound <= 0:
                continue
            expo = LIMITS[c.name][2]
            if c.kind == "max":
                ratio = (c.peak + c.error_bound) / c.bound if c.peak > 0 else 0.0
            else:
                low = c.peak - c.error_bound
                ratio = c.bound / low if low > 0 else 2.0
            if ratio > 0:
                factors.append(ratio ** (1.0 / expo))
        return max(factors) if factors else 1.0

    # Fixed point on the scaling laws: exact for speed, acceleration and jerk, close for the others, so it
    # usually lands within the tolerance in two or three plans. Bisection finishes the job otherwise.
    floor = 1.0 if not allow_speedup else min(max(min_stretch, 0.0), 1.0)
    k = 1.0
    feasible_k = math.inf
    infeasible_k = floor
    for _ in range(8):
        rep = attempt(k)[1]
        if rep.feasible:
            feasible_k = min(feasible_k, k)
        else:
            infeasible_k = max(infeasible_k, k)
        k_next = max(k * binding_factor(rep), floor)
        total_s = k_next * float(np.sum(durations))
        if not rep.feasible and total_s > MAX_FLIGHT_S:  # refuse now, before the stretch overflows
            raise InfeasibleTrajectory(
                f"meeting the limits needs {total_s:.3g} s ({k_next:.3g}x the times), more than the "
                f"{MAX_FLIGHT_S:.0f} s a mission may last; give the waypoints more time or relax the limits: "
                + "; ".join(v.describe() for v in rep.violations())
            )
        if rep.feasible and (abs(k_next / k - 1.0) < tolerance / 2 or k_next == k):
            return done(k)
        if not math.isfinite(k_next) or k_next <= 0:
            break
        k = k_next
    if not math.isfinite(feasible_k):
        hi = max(k, infeasible_k, 1e-6)
        found = False
        for _ in range(_MAX_GROWTH_STEPS):
            if feasible(hi):
                found = True
                break
            infeasible_k = max(infeasible_k, hi)
            hi *= 1.25
            if hi * float(np.sum(durations)) > MAX_FLIGHT_S:
                break
        if not found:
            what = "; ".join(v.describe() for v in attempt(hi)[1].violations())
            raise InfeasibleTrajectory(f"no time scaling meets the limits (even {hi:.3g}x the times): {what}")
        feasible_k = hi
    lo, hi = infeasible_k, feasible_k
    if lo <= 0:
        lo = hi / 2.0
        while feasible(lo) and lo > 1e-3 * hi:
            hi, lo = lo, lo / 2.0
    if not allow_speedup and hi <= 1.0:
        return done(1.0)
    while hi / lo > 1.0 + tolerance:
        mid = math.sqrt(lo * hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return done(hi)


def walk_mission(n: int, seed: int) -> Mission:
    """A timed 3-D random walk (3 m steps, 1.2 s each) with limits on speed, tilt and body rate."""
    rng = np.random.default_rng(seed)
    steps = rng.normal(size=(n - 1, 3))
    steps = 3.0 * steps / np.linalg.norm(steps, axis=1)[:, None]
    steps[:, 2] *= 0.3
    pos = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)]) + np.array([0.0, 0.0, 5.0])
    lines = [f"name: walk{n}", "planner:", "  method: min_snap", "  yaw_method: min_jerk",
             "  limits: {velocity: 3.0, tilt_deg: 25, body_rate_dps: 120}", "waypoints:"]  # fmt: skip
    for i, p in enumerate(pos):
        x, y, z = (f"{v:.4f}" for v in p)
        lines.append(f"  - {{x: {x}, y: {y}, z: {z}, yaw_deg: {30 * i % 360}, t: {1.2 * i:.1f}}}")
    return parse_mission("\n".join(lines) + "\n", source=f"walk{n}.yaml")


def cases(quick: bool) -> list[tuple[str, Mission]]:
    from rig.planner_robustness import generate_case

    out = [(name, survey(lim)) for name, lim in SURVEY_LIMITS.items()]
    out += [(f"walk {n} waypoints", walk_mission(n, 20261218 + n)) for n in ((50,) if quick else (50, 200))]
    for seed in (5536, 1240) if quick else (5536, 1240, 7786):
        out.append(
            (f"robustness seed {seed}", parse_mission(generate_case(seed).yaml, source=f"case{seed}.yaml"))
        )
    return out


def run(mission: Mission, old: bool) -> tuple[float, str, int, int, int]:
    """One plan_feasible: wall ms, outcome (scale or refusal), plans, solves, checks."""
    count = [0]
    real_check = feasibility.check_feasibility
    real_search = feasibility.scale_to_limits

    def counted(*args: object, **kwargs: object) -> FeasibilityReport:
        count[0] += 1
        return real_check(*args, **kwargs)  # type: ignore[arg-type]

    feasibility.check_feasibility = counted  # type: ignore[assignment]
    if old:
        feasibility.scale_to_limits = legacy_scale_to_limits  # type: ignore[assignment]
    spent = PlanTimings()
    started = time.perf_counter()
    try:
        _, report = plan_feasible(mission, default_vehicle(), timings=spent, retime=not old)
        outcome = f"{report.scale:.5g}x"
    except GcsError:
        outcome = "refused"
    finally:
        feasibility.check_feasibility = real_check
        feasibility.scale_to_limits = real_search
    ms = (time.perf_counter() - started) * 1e3
    return ms, outcome, spent.scaling_plans, spent.scaling_solves, max(count[0] - 1, 0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer cases (no 200-waypoint walk, no 7786)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(
        "| case | old ms | new ms | old / new | old plans (solved) / checks | new plans (solved) / checks "
        "| old scale | new scale |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, mission in cases(args.quick):
        results = {}
        for old in (True, False):
            runs = [run(mission, old) for _ in range(args.repeats)]
            ms = statistics.median(r[0] for r in runs)
            results[old] = (ms, *runs[0][1:])
        (o_ms, o_out, o_pl, o_so, o_ch), (n_ms, n_out, n_pl, n_so, n_ch) = results[True], results[False]
        print(
            f"| {name} | {o_ms:.1f} | {n_ms:.1f} | {o_ms / n_ms:.1f}x | {o_pl} ({o_so}) / {o_ch} "
            f"| {n_pl} ({n_so}) / {n_ch} | {o_out} | {n_out} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
