"""Benchmark: the corridor-constrained minimum-snap QP (``gcs.planning.corridor.plan_corridor``).

Run ``python benchmarks/corridor.py`` (``--quick`` for a smoke run, ``--profile`` to add a cProfile summary
of the 50-waypoint case). Results and discussion: ``docs/performance-corridor.md``.

Problems: for each size N one seeded 3-D random walk (``numpy.random.default_rng([seed, N])``) of N
waypoints with 3 m steps in uniformly random directions, at rest at both ends only. Segment times:

* ``dist``: distance / 2 m/s. With 3 m steps that is 1.5 s for every segment, i.e. the same as a fixed
  1.5 s (the brief's two options coincide for this walk);
* ``rand``: uniform random durations in [1, 2] s (mean 1.5 s) from the same generator, to see non-uniform
  times. (Any distance-based rule gives equal times on this walk, and a uniform time scale leaves the
  geometric problem unchanged: ``allocate_times`` at 2 m/s, 2 m/s² gives 2.5 s per segment and exactly the
  same rows, iterations, violation and cost ratio as 1.5 s.)

Every segment gets the same :class:`SegmentSpec`: a tube (half-width 0.3 m or 0.1 m) imposed at 10 samples
per segment, optionally a guide (β = 10, 10 pieces per segment). Order 4 (minimum snap).

Per case: one untimed warm-up solve (its result is the one checked), then timed solves of the whole
``plan_corridor`` call (``time.perf_counter``, garbage collector paused; that includes building the QP,
OSQP, the active-set finish and the continuous-time verification) until a time budget or a repeat cap;
the median is reported. Checks, all independent of the planner's own verification:

* containment: the result is sampled at 200 points per segment and the distance of every sample to the
  segment's straight line segment (between its two waypoints) computed here; "excess" is that distance
  minus the half-width. The planner's tube is a finite cylinder extended by the half-width beyond each end,
  which contains this capsule; the cylinder excess (radial distance minus half-width, or overshoot past the
  extended ends) is computed too and is the one held to the tolerance;
* the planner's verified ``max_violation_m`` must be ≤ 1e-3 m, and so must the dense cylinder excess;
* the result passes through every waypoint (1e-6 m) and is at rest at both ends;
* cost ratio: ``Σ_axes ∫ snap²`` of the result over that of the unconstrained optimum
  (``plan_axes("min_snap", ...)``); it must be ≥ 1 (to 1e-9): a constraint cannot lower the optimum.

The exit status is 1 when a check fails (a missed time target is reported, not a failure).
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import io
import os
import platform
import pstats
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from gcs.errors import InfeasibleTrajectory, PlanningError
from gcs.mission import Corridor
from gcs.planning import (
    CorridorReport,
    PiecewisePolynomial,
    SegmentSpec,
    plan_axes,
    plan_corridor,
)

FloatArray = NDArray[np.float64]
Timing = Literal["dist", "rand"]

STEP_M = 3.0
SPEED_MPS = 2.0
RAND_DURATION_S = (1.0, 2.0)
ORDER = 4  # minimum snap
SAMPLES = 10  # corridor samples per segment
DENSE_SAMPLES = 200  # independent containment check, per segment
TOLERANCE_M = 1e-3
WAYPOINT_TOLERANCE_M = 1e-6
REST_TOLERANCE = 1e-6
# Waypoints -> time budget for one plan_corridor call (the targets).
TARGETS_S = {50: 50e-3, 200: 300e-3}


@dataclass(frozen=True)
class Case:
    """One benchmark problem: N waypoints, corridor half-width (None: no corridor), guide, timing."""

    n: int
    width_m: float | None
    guide_weight: float = 0.0
    pieces: int = 1
    timing: Timing = "dist"

    @property
    def label(self) -> str:
        tube = f"tube {self.width_m:g} m" if self.width_m is not None else "no corridor"
        guide = f", guide β={self.guide_weight:g}×{self.pieces}" if self.guide_weight > 0 else ""
        return f"{tube}{guide}, {self.timing}"

    def specs(self) -> list[SegmentSpec]:
        corridor = Corridor(width_m=self.width_m, samples=SAMPLES) if self.width_m is not None else None
        spec = SegmentSpec(
            corridor=corridor, guide_weight=self.guide_weight, pieces=self.pieces, samples=SAMPLES
        )
        return [spec] * (self.n - 1)


@dataclass(frozen=True)
class Problem:
    times: FloatArray  # (n,) s
    pos: FloatArray  # (n, 3) m
    stops: NDArray[np.bool_]  # (n,)


@dataclass(frozen=True)
class Result:
    case: Case
    report: CorridorReport | None
    error: str | None
    median_s: float
    repeats: int
    dense_dist_m: float  # max distance of the dense samples to their segment
    capsule_excess_m: float  # dense_dist - width (nan without corridor)
    cylinder_excess_m: float  # excess over the planner's tube (finite cylinder), nan without corridor
    waypoint_err_m: float
    rest_err: float
    cost_ratio: float
    failures: tuple[str, ...]


def make_problem(n: int, timing: Timing, seed: int) -> Problem:
    rng = np.random.default_rng([seed, n])
    directions = rng.normal(size=(n - 1, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    pos = np.vstack([np.zeros(3), np.cumsum(STEP_M * directions, axis=0)])
    dist = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    durations = dist / SPEED_MPS if timing == "dist" else rng.uniform(*RAND_DURATION_S, size=n - 1)
    times = np.concatenate([[0.0], np.cumsum(durations)])
    stops = np.zeros(n, dtype=bool)
    return Problem(times, pos, stops)


def snap_cost(axes: list[PiecewisePolynomial]) -> float:
    return sum(a.integral_of_squared(ORDER) for a in axes)


def containment(
    axes: list[PiecewisePolynomial], problem: Problem, width_m: float | None
) -> tuple[float, float, float]:
    """(max distance to the segment, capsule excess, cylinder excess) over DENSE_SAMPLES per segment."""
    t0, t1 = problem.times[:-1], problem.times[1:]
    frac = np.linspace(0.0, 1.0, DENSE_SAMPLES + 1)
    t = t0[:, None] + (t1 - t0)[:, None] * frac[None, :]  # (n-1, S)
    p = np.stack([ax(t) for ax in axes], axis=-1)  # (n-1, S, 3)
    a, b = problem.pos[:-1], problem.pos[1:]
    delta = b - a
    length = np.linalg.norm(delta, axis=1)
    unit = delta / np.maximum(length, 1e-300)[:, None]
    rel = p - a[:, None, :]
    along = np.einsum("ksx,kx->ks", rel, unit)
    u = np.clip(along / np.maximum(length, 1e-300)[:, None], 0.0, 1.0)
    nearest = a[:, None, :] + u[..., None] * delta[:, None, :]
    dist = np.linalg.norm(p - nearest, axis=-1)
    if width_m is None:
        return float(dist.max()), float("nan"), float("nan")
    radial = np.linalg.norm(rel - along[..., None] * unit[:, None, :], axis=-1)
    cyl = np.maximum.reduce([radial - width_m, -width_m - along, along - (length[:, None] + width_m)])
    return float(dist.max()), float(dist.max() - width_m), float(cyl.max())


def run_case(case: Case, seed: int, budget_s: float, max_repeats: int, min_repeats: int) -> Result:
    problem = make_problem(case.n, case.timing, seed)
    specs = case.specs()
    args = (problem.times, problem.pos, problem.stops, ORDER, specs)
    nan = float("nan")
    try:
        axes, report = plan_corridor(*args)  # warm-up; this result is checked
    except (InfeasibleTrajectory, PlanningError) as exc:
        return Result(case, None, f"{type(exc).__name__}: {exc}", nan, 0, nan, nan, nan, nan, nan, nan, ())
    samples: list[float] = []
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        start = time.perf_counter()
        while len(samples) < max_repeats and (
            len(samples) < min_repeats or time.perf_counter() - start < budget_s
        ):
            t = time.perf_counter()
            plan_corridor(*args)
            samples.append(time.perf_counter() - t)
    finally:
        if gc_was_enabled:
            gc.enable()

    dense, capsule, cylinder = containment(axes, problem, case.width_m)
    at_waypoints = np.stack([ax(problem.times) for ax in axes], axis=-1)
    waypoint_err = float(np.max(np.linalg.norm(at_waypoints - problem.pos, axis=1)))
    rest_err = 0.0
    for ax in axes:
        for k in range(1, ORDER):
            first, last = ax.boundary_values(k)
            rest_err = max(rest_err, abs(float(first[0])), abs(float(last[-1])))
    free = plan_axes("min_snap", problem.times, problem.pos, problem.stops)
    ratio = snap_cost(axes) / snap_cost(free)

    failures: list[str] = []
    if case.width_m is not None:
        if not report.max_violation_m <= TOLERANCE_M:
            failures.append(f"verified violation {report.max_violation_m:.3g} m > {TOLERANCE_M:g} m")
        if not cylinder <= TOLERANCE_M:
            failures.append(f"dense cylinder excess {cylinder:.3g} m > {TOLERANCE_M:g} m")
    if not waypoint_err <= WAYPOINT_TOLERANCE_M:
        failures.append(f"waypoint error {waypoint_err:.3g} m")
    if not rest_err <= REST_TOLERANCE:
        failures.append(f"end derivatives {rest_err:.3g} not at rest")
    if not ratio >= 1.0 - 1e-9:
        failures.append(f"cost ratio {ratio:.12g} < 1")
    return Result(
        case,
        report,
        None,
        statistics.median(samples),
        len(samples),
        dense,
        capsule,
        cylinder,
        waypoint_err,
        rest_err,
        ratio,
        tuple(failures),
    )


def cases(quick: bool) -> list[Case]:
    if quick:
        return [
            Case(10, 0.3),
            Case(50, 0.3),
            Case(10, None, 10.0, 10),
            Case(10, 0.3, 10.0, 10),
        ]
    out = [Case(n, 0.3) for n in (10, 50, 100, 200)]
    out += [Case(n, 0.1) for n in (10, 50, 100, 200)]
    out += [Case(n, 0.3, timing="rand") for n in (50, 200)]
    out += [Case(n, None, 10.0, 10) for n in (10, 50)]
    out += [Case(n, 0.3, 10.0, 10) for n in (10, 50)]
    return out


def fmt_ms(seconds: float) -> str:
    ms = seconds * 1e3
    return f"{ms:.1f}" if ms < 100 else f"{ms:.0f}"


def fmt_mm(metres: float) -> str:
    return "—" if np.isnan(metres) else f"{metres * 1e3:+.3f}"


def table(results: list[Result]) -> str:
    head = (
        "| case | N | median ms | target | rows | solves | OSQP it | AS it | verified viol mm | "
        "dense dist m | capsule excess mm | cylinder excess mm | cost ratio | checks |"
    )
    lines = [head, "|" + "|".join([" --- "] * (head.count("|") - 1)) + "|"]
    for r in results:
        c = r.case
        target = (
            TARGETS_S.get(c.n)
            if c.width_m is not None and c.guide_weight == 0 and c.timing == "dist"
            else None
        )
        if r.report is None:
            lines.append(f"| {c.label} | {c.n} | — | — | — | — | — | — | — | — | — | — | — | {r.error} |")
            continue
        rep = r.report
        tgt = (
            "" if target is None else f"{target * 1e3:.0f} ms {'ok' if r.median_s <= target else '**MISS**'}"
        )
        viol = f"{rep.max_violation_m * 1e3:.3f}" if c.width_m is not None else "—"
        checks = "ok" if not r.failures else "**FAIL**: " + "; ".join(r.failures)
        lines.append(
            f"| {c.label} | {c.n} | {fmt_ms(r.median_s)} | {tgt} | {rep.constraint_rows} | {rep.solves} | "
            f"{rep.osqp_iterations} | {rep.active_set_iterations} | {viol} | {r.dense_dist_m:.3f} | "
            f"{fmt_mm(r.capsule_excess_m)} | {fmt_mm(r.cylinder_excess_m)} | {r.cost_ratio:.4f} | {checks} |"
        )
    return "\n".join(lines)


def machine() -> str:
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import osqp
    import scipy

    return (
        f"nproc {os.cpu_count()}, CPU {cpu}, Python {platform.python_version()}, numpy {np.__version__}, "
        f"scipy {scipy.__version__}, osqp {osqp.__version__}, {platform.system()} {platform.release()}"
    )


def _short(func: tuple[str, int, str]) -> str:
    filename, line, name = func
    if filename == "~":
        return name
    parts = filename.replace("\\", "/").split("/")
    if "gcs" in parts:
        where = "/".join(parts[parts.index("gcs") :])
    elif "site-packages" in parts:
        where = "/".join(parts[parts.index("site-packages") + 1 :])
    else:
        where = parts[-1]
    return f"{where}:{line}({name})"


def _find(stats: pstats.Stats, name: str) -> tuple[str, int, str]:
    raw = stats.stats  # type: ignore[attr-defined]
    matches = [f for f in raw if f[2] == name and "gcs/planning/corridor.py" in f[0].replace("\\", "/")]
    if not matches:
        raise KeyError(name)
    found: tuple[str, int, str] = matches[0]
    return found


def _children(stats: pstats.Stats, parent: tuple[str, int, str], per: int) -> list[tuple[float, int, str]]:
    """(cumulative ms per plan, calls per plan, callee) for the direct callees of ``parent``."""
    raw = stats.stats  # type: ignore[attr-defined]
    out = []
    for func, (_cc, _nc, _tt, _ct, callers) in raw.items():
        if parent in callers:
            edge = callers[parent]
            out.append((edge[3] * 1e3 / per, round(edge[1] / per), _short(func)))
    out.append((raw[parent][2] * 1e3 / per, 1, "(self)"))
    return sorted(out, reverse=True)


def phase_split(args: tuple[object, ...], repeats: int) -> tuple[float, dict[str, tuple[float, float]]]:
    """Wall-clock ms per plan in the main phases, without cProfile's overhead.

    The phases are private functions of ``gcs.planning.corridor`` (and OSQP's ``setup``/``solve``), wrapped
    with timers for the duration of the measurement and restored afterwards; a name that no longer exists
    is skipped. ``_KKT.solve`` runs inside ``_active_set``. Returns (ms per plan, {phase: (ms, calls)}).
    """
    import osqp

    import gcs.planning.corridor as corridor_module

    targets: list[tuple[object, str, str]] = [
        (corridor_module, name, name)
        for name in ("_initial_points", "_geometry", "_constraint_matrix", "_active_set", "_verify", "_axes")
    ]
    kkt = getattr(corridor_module, "_KKT", None)
    if kkt is not None:
        targets.append((kkt, "solve", "_KKT.solve (in _active_set)"))
    targets += [(osqp.OSQP, "setup", "OSQP.setup"), (osqp.OSQP, "solve", "OSQP.solve")]
    spent: dict[str, list[float]] = {}
    saved: list[tuple[object, str, object]] = []

    def timed(fn: Callable[..., object], label: str) -> Callable[..., object]:
        def wrapper(*a: object, **k: object) -> object:
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                cell = spent.setdefault(label, [0.0, 0.0])
                cell[0] += time.perf_counter() - t
                cell[1] += 1

        return wrapper

    for owner, name, label in targets:
        fn = getattr(owner, name, None)
        if callable(fn):
            saved.append((owner, name, fn))
            setattr(owner, name, timed(fn, label))
    try:
        t = time.perf_counter()
        for _ in range(repeats):
            plan_corridor(*args)  # type: ignore[arg-type]
        total = (time.perf_counter() - t) / repeats
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)
    phases = {k: (v[0] * 1e3 / repeats, v[1] / repeats) for k, v in spent.items()}
    return total * 1e3, dict(sorted(phases.items(), key=lambda kv: -kv[1][0]))


def profile(seed: int, n: int, repeats: int) -> str:
    """cProfile summary of ``plan_corridor`` on the N-waypoint 0.3 m tube case, per call."""
    case = Case(n, 0.3)
    problem = make_problem(case.n, case.timing, seed)
    args = (problem.times, problem.pos, problem.stops, ORDER, case.specs())
    plan_corridor(*args)
    t = time.perf_counter()
    for _ in range(repeats):
        plan_corridor(*args)
    plain = (time.perf_counter() - t) / repeats
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(repeats):
        plan_corridor(*args)
    prof.disable()
    wall, phases = phase_split(args, repeats)
    stats = pstats.Stats(prof, stream=io.StringIO())
    top = _find(stats, "plan_corridor")
    total = stats.stats[top][3] * 1e3 / repeats  # type: ignore[attr-defined]
    out = [
        f"cProfile of `plan_corridor`, {case.label}, N = {n}, {repeats} calls; ms per call "
        f"(profiled total {total:.1f} ms; unprofiled {plain * 1e3:.1f} ms — cProfile inflates the "
        "Python-heavy parts).",
        "",
        f"Wall-clock split without cProfile (timers around the phases; {wall:.1f} ms per plan):",
        "",
        "| ms / plan | calls / plan | phase |",
        "| ---: | ---: | --- |",
    ]
    out += [f"| {ms:.1f} | {calls:g} | `{name}` |" for name, (ms, calls) in phases.items()]
    out.append("")
    for parent in ("plan_corridor", "_active_set", "solve", "_initial_points", "_bounds_at"):
        try:
            func = _find(stats, parent)
        except KeyError:
            continue
        if parent == "solve":  # _KKT.solve
            raw = stats.stats  # type: ignore[attr-defined]
            kkt = [
                f for f in raw if f[2] == "solve" and "gcs/planning/corridor.py" in f[0].replace("\\", "/")
            ]
            if not kkt:
                continue
            func = kkt[0]
        cum = stats.stats[func][3] * 1e3 / repeats  # type: ignore[attr-defined]
        calls = stats.stats[func][1] / repeats  # type: ignore[attr-defined]
        out.append(f"{_short(func)}: {cum:.1f} ms cumulative, {calls:g} calls per plan; direct callees:")
        out.append("")
        out.append("| ms / plan | calls / plan | callee |")
        out.append("| ---: | ---: | --- |")
        for ms, calls_, name in _children(stats, func, repeats):
            if ms >= 0.3:
                out.append(f"| {ms:.1f} | {calls_} | `{name}` |")
        out.append("")
    text = io.StringIO()
    stats.stream = text  # type: ignore[attr-defined]
    stats.sort_stats("tottime").print_stats(15)
    body = text.getvalue()
    body = body[body.index("ncalls") :] if "ncalls" in body else body
    for prefix in sorted({os.path.dirname(os.path.dirname(np.__file__)), os.getcwd()}, key=len, reverse=True):
        body = body.replace(prefix + os.sep, "")
    out.append(f"Top 15 by own time (totals over the {repeats} calls, seconds):")
    out.append("")
    out.append("```")
    out.append(body.rstrip())
    out.append("```")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smoke run: N = 10, 50, few repeats")
    parser.add_argument("--seed", type=int, default=20261213)
    parser.add_argument(
        "--budget", type=float, default=None, help="timed seconds per case (default 2, quick 0.2)"
    )
    parser.add_argument(
        "--profile", type=int, nargs="*", metavar="N", help="append cProfile summaries (default N = 50)"
    )
    parser.add_argument("--profile-repeats", type=int, default=10)
    opts = parser.parse_args(argv)
    budget = opts.budget if opts.budget is not None else (0.2 if opts.quick else 2.0)
    max_repeats, min_repeats = (5, 1) if opts.quick else (30, 3)

    print(f"machine: {machine()}", file=sys.stderr)
    results = []
    t_all = time.perf_counter()
    for case in cases(opts.quick):
        t = time.perf_counter()
        r = run_case(case, opts.seed, budget, max_repeats, min_repeats)
        results.append(r)
        status = r.error or ("ok" if not r.failures else "FAIL " + "; ".join(r.failures))
        print(
            f"  {case.label:<40} N={case.n:<4} median {fmt_ms(r.median_s):>6} ms x{r.repeats:<3} "
            f"({time.perf_counter() - t:.1f} s) {status}",
            file=sys.stderr,
        )
    print(f"total {time.perf_counter() - t_all:.1f} s", file=sys.stderr)
    print(f"Machine: {machine()}\n")
    print(table(results))
    if opts.profile is not None:
        for n in opts.profile or [50]:
            print()
            print(profile(opts.seed, n, opts.profile_repeats))
    failed = any(r.failures or r.error for r in results)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
