"""Benchmark: our exact minimum-snap planner against two peers on identical seeded problems.

Run ``pip install -e '.[bench]'`` then ``python benchmarks/planner.py`` (``--quick`` for a smoke run).
Results and discussion: ``docs/performance.md``.

Every size gets one problem from a seeded :class:`numpy.random.Generator`: a 3-D random walk of 3 m steps
(uniformly random direction), a random yaw at every waypoint and random segment times in [1, 3] s. All
planners get the same waypoints and the same segment times. A "plan" is 4 axes: x, y, z minimum snap
(degree 7, at rest at both ends: velocity, acceleration and jerk zero) and yaw.

* ours: ``min_derivative_coefficients`` once for x, y, z (order 4) and once for yaw (order 2, minimum
  acceleration, i.e. the clamped cubic spline with zero end yaw rate).
* minsnap-trajectories: ``generate_trajectory(..., algorithm="closed-form")`` (Bry & Roy's unconstrained
  reformulation, dense). x, y, z: degree 7, only snap weighted, 4 continuous orders (position ..
  jerk) and velocity, acceleration and jerk pinned to zero at both ends, which is exactly our problem
  (its default of 3 continuous orders is a different, under-constrained problem). Yaw: degree 5,
  only acceleration weighted, 3 continuous orders, end velocity zero and end acceleration explicitly
  free (NaN; its default would pin it to zero). The optimum of that problem is our cubic yaw spline.
* rotorpy ``MinSnap``: one dense QP per axis solved by cvxopt. It allocates times itself as
  ``delta_t = seg_dist / v_avg``; ``v_avg`` is only ever used in that division, so passing the per
  segment array ``v_avg = seg_dist / durations`` makes it use our segment times (to within 1 ulp,
  checked) without patching anything. Its per-segment midpoint-speed inequalities (``v_max``,
  ``yaw_rate_max``) are set to 1e6 so that they are inactive. Its yaw is minimum *snap*, not minimum
  acceleration, so its yaw is checked against ours solved with order 4 (untimed); its time still covers
  4 axes.

Each cell: one untimed warm-up solve (its result is the one checked), then repeated timed solves
(``time.perf_counter``, garbage collector paused) until a time budget or a repeat cap; the median is
reported. Differences are taken at 20 samples per segment (plus the final time) in absolute time: the
largest Euclidean position difference and the largest yaw difference. Input objects a peer needs
(``Waypoint`` lists, the ``v_avg`` array) are built outside the timed region.

BLAS threads: by default every loaded BLAS (numpy's, scipy's and cvxopt's own OpenBLAS copies) is limited to
one thread with threadpoolctl for the whole run. With the libraries' defaults, two 2-thread OpenBLAS pools in
one process on a 2-core machine made the dense peers erratic (some sizes many times slower than larger
ones); one thread is their faster and steadier setting here, and ours barely uses BLAS threads.
``--blas-threads 0`` leaves the defaults.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import importlib.metadata
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from gcs.planning.minderiv import min_derivative_coefficients
from gcs.planning.polynomial import PiecewisePolynomial

FloatArray = NDArray[np.float64]

STEP_M = 3.0
DURATION_RANGE_S = (1.0, 3.0)
SAMPLES_PER_SEGMENT = 20
INACTIVE_BOUND = 1e6  # rotorpy's midpoint speed / yaw-rate bounds, far above anything these problems reach
POSITION_TOLERANCE_M = 1e-8
YAW_TOLERANCE_RAD = 1e-8
PEER_SIZES = (5, 10, 20, 50, 100, 200)
OURS_ONLY_SIZES = (500, 1000, 2000, 5000, 10000, 20000)
QUICK_PEER_SIZES = (5, 10, 20)
QUICK_OURS_ONLY_SIZES = (200, 2000)
# Waypoints -> time budget for our 4-axis plan (the targets in docs/performance.md).
TARGETS_S = {200: 2e-3, 2000: 20e-3, 20000: 250e-3}


@dataclass(frozen=True)
class Problem:
    """One planning problem: ``n`` waypoints, positions (n, 3) m, yaw (n,) rad, durations (n-1,) s."""

    positions: FloatArray
    yaw: FloatArray
    durations: FloatArray

    @property
    def n(self) -> int:
        return int(self.positions.shape[0])

    @property
    def breaks(self) -> FloatArray:
        return np.concatenate([[0.0], np.cumsum(self.durations)])

    def sample_times(self) -> FloatArray:
        """``SAMPLES_PER_SEGMENT`` even times per segment (its start included), plus the final time."""
        breaks = self.breaks
        s = np.arange(SAMPLES_PER_SEGMENT) / SAMPLES_PER_SEGMENT
        t = (breaks[:-1, None] + s[None, :] * self.durations[:, None]).ravel()
        return np.clip(np.append(t, breaks[-1]), breaks[0], breaks[-1])


def make_problem(n: int, rng: np.random.Generator) -> Problem:
    """Random walk of ``n`` waypoints with ``STEP_M`` steps, random yaw and random segment times."""
    directions = rng.normal(size=(n - 1, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    positions = np.vstack([np.zeros((1, 3)), np.cumsum(STEP_M * directions, axis=0)])
    yaw = rng.uniform(-np.pi, np.pi, size=n)
    durations = rng.uniform(*DURATION_RANGE_S, size=n - 1)
    return Problem(positions, yaw, durations)


@dataclass(frozen=True)
class Samples:
    """A solution sampled at the problem's sample times: position (S, 3) m, yaw (S,) rad."""

    position: FloatArray
    yaw: FloatArray


class Planner(Protocol):
    name: str
    short: str  # column prefix in the table

    def prepare(self, problem: Problem) -> Callable[[], Any]:
        """Build the peer's inputs (untimed) and return the timed solve."""
        ...

    def sample(self, result: Any, problem: Problem, t: FloatArray) -> Samples: ...


class Ours:
    name = "ours"
    short = "ours"

    def prepare(self, problem: Problem) -> Callable[[], tuple[FloatArray, FloatArray]]:
        durations, positions, yaw = problem.durations, problem.positions, problem.yaw[:, None]

        def solve() -> tuple[FloatArray, FloatArray]:
            return (
                min_derivative_coefficients(durations, positions, 4),
                min_derivative_coefficients(durations, yaw, 2),
            )

        return solve

    def sample(self, result: tuple[FloatArray, FloatArray], problem: Problem, t: FloatArray) -> Samples:
        xyz, yaw = result
        breaks = problem.breaks
        position = np.stack([PiecewisePolynomial(breaks, xyz[d])(t) for d in range(3)], axis=1)
        return Samples(position, PiecewisePolynomial(breaks, yaw[0])(t))


def ours_yaw_order4(problem: Problem, t: FloatArray) -> FloatArray:
    """Our minimum-snap yaw (the problem rotorpy solves for yaw), untimed reference."""
    coeffs = min_derivative_coefficients(problem.durations, problem.yaw[:, None], 4)
    return PiecewisePolynomial(problem.breaks, coeffs[0])(t)


class MinsnapTrajectories:
    name = "minsnap-trajectories"
    short = "MT"

    def __init__(self) -> None:
        import minsnap_trajectories

        self._ms = minsnap_trajectories

    def prepare(self, problem: Problem) -> Callable[[], tuple[Any, Any]]:
        ms = self._ms
        n = problem.n
        times = problem.breaks
        zeros3, zeros1, free1 = np.zeros(3), np.zeros(1), np.full(1, np.nan)
        ends = (0, n - 1)
        xyz_refs = [
            ms.Waypoint(time=float(times[i]), position=problem.positions[i])
            if i not in ends
            else ms.Waypoint(
                time=float(times[i]),
                position=problem.positions[i],
                velocity=zeros3,
                acceleration=zeros3,
                jerk=zeros3,
            )
            for i in range(n)
        ]
        yaw_refs = [
            ms.Waypoint(time=float(times[i]), position=problem.yaw[i : i + 1])
            if i not in ends
            else ms.Waypoint(
                time=float(times[i]), position=problem.yaw[i : i + 1], velocity=zeros1, acceleration=free1
            )
            for i in range(n)
        ]

        def solve() -> tuple[Any, Any]:
            xyz = ms.generate_trajectory(
                xyz_refs, 7, idx_minimized_orders=4, num_continuous_orders=4, algorithm="closed-form"
            )
            yaw = ms.generate_trajectory(
                yaw_refs, 5, idx_minimized_orders=2, num_continuous_orders=3, algorithm="closed-form"
            )
            return xyz, yaw

        return solve

    def sample(self, result: tuple[Any, Any], problem: Problem, t: FloatArray) -> Samples:
        xyz, yaw = result
        position = self._ms.compute_trajectory_derivatives(xyz, t, 1)[0]
        return Samples(position, self._ms.compute_trajectory_derivatives(yaw, t, 1)[0][:, 0])


class Rotorpy:
    name = "rotorpy"
    short = "RP"

    def __init__(self) -> None:
        from rotorpy.trajectories.minsnap import MinSnap

        self._minsnap = MinSnap

    def prepare(self, problem: Problem) -> Callable[[], Any]:
        minsnap = self._minsnap
        points, yaw = problem.positions, problem.yaw
        # Same expression as rotorpy's own allocation, so that seg_dist / v_avg gives back our durations.
        seg_dist = np.linalg.norm(np.diff(points, axis=0), axis=1)
        v_avg = seg_dist / problem.durations

        def solve() -> Any:
            return minsnap(
                points,
                yaw,
                yaw_rate_max=INACTIVE_BOUND,
                v_max=INACTIVE_BOUND,
                v_avg=v_avg,
                verbose=False,
            )

        return solve

    def sample(self, result: Any, problem: Problem, t: FloatArray) -> Samples:
        if result.points.shape[0] != problem.n:
            raise RuntimeError("rotorpy dropped waypoints closer than 0.1 m")
        dt_err = float(np.max(np.abs(result.delta_t - problem.durations)))
        knot_err = float(np.max(np.abs(result.t_keyframes - problem.breaks)))
        if dt_err > 1e-12 or knot_err > 1e-9:
            raise RuntimeError(
                f"rotorpy segment times differ from ours by {dt_err:.1e} s (knots {knot_err:.1e})"
            )
        idx = np.clip(np.searchsorted(result.t_keyframes, t, side="right") - 1, 0, problem.n - 2)
        tau = t - result.t_keyframes[idx]

        def horner(c: FloatArray) -> FloatArray:  # (S, k+1) descending powers of local absolute time
            acc = c[:, 0].copy()
            for j in range(1, c.shape[1]):
                acc = acc * tau + c[:, j]
            return acc

        position = np.stack([horner(result.x_poly[idx, d, :]) for d in range(3)], axis=1)
        samples = Samples(position, horner(result.yaw_poly[idx, 0, :]))
        # Our vectorised evaluation must agree with rotorpy's own (scalar) MinSnap.update.
        for k in np.linspace(0, t.size - 1, 25).astype(int):
            flat = result.update(t[k])
            err = max(
                float(np.max(np.abs(flat["x"] - position[k]))), abs(float(flat["yaw"]) - samples.yaw[k])
            )
            if err > 1e-9:
                raise RuntimeError(f"rotorpy update() disagrees with the vectorised evaluation by {err:.1e}")
        return samples


@dataclass(frozen=True)
class Cell:
    """One planner at one size."""

    median_s: float
    repeats: int
    max_dp_m: float = float("nan")  # vs ours
    max_dyaw_rad: float = float("nan")  # vs ours (rotorpy: vs ours order 4)


def time_solve(
    solve: Callable[[], Any], budget_s: float, min_repeats: int, max_repeats: int
) -> tuple[Any, Cell]:
    """Warm up once (untimed; its result is returned), then time solves until ``budget_s`` of them
    (at least ``min_repeats``, at most ``max_repeats``); median wall time."""
    result = solve()
    times: list[float] = []
    gc_was_enabled = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        while len(times) < max_repeats and (len(times) < min_repeats or sum(times) < budget_s):
            t0 = time.perf_counter()
            solve()
            times.append(time.perf_counter() - t0)
    finally:
        if gc_was_enabled:
            gc.enable()
    return result, Cell(statistics.median(times), len(times))


def waypoint_error(samples: Samples, problem: Problem) -> float:
    """Largest miss of our plan at its own waypoints (samples include every segment start and the end)."""
    at_knots = np.append(np.arange(problem.n - 1) * SAMPLES_PER_SEGMENT, samples.yaw.size - 1)
    dp = np.linalg.norm(samples.position[at_knots] - problem.positions, axis=1)
    dy = np.abs(samples.yaw[at_knots] - problem.yaw)
    return float(max(dp.max(), dy.max()))


def load_peers(stream: Any) -> list[Planner]:
    peers: list[Planner] = []
    for cls in (MinsnapTrajectories, Rotorpy):
        try:
            peers.append(cls())
        except ImportError as exc:
            print(f"# {cls.name}: not installed ({exc}); pip install -e '.[bench]'", file=stream)
    return peers


def version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_lines() -> list[str]:
    import scipy

    blas = "unknown (pip install threadpoolctl to show)"
    try:
        import threadpoolctl

        blas = "; ".join(
            f"{i.get('prefix')} {i.get('version')} {i.get('architecture')} {i.get('num_threads')} threads"
            for i in threadpoolctl.threadpool_info()
            if i.get("user_api") == "blas"
        )
    except ImportError:
        pass
    return [
        f"cpus: {os.cpu_count()} ({cpu_model()})",
        f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
        f"cvxopt {version('cvxopt')}, minsnap-trajectories {version('minsnap-trajectories')}, "
        f"rotorpy {version('rotorpy')}",
        f"BLAS: {blas}; OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', '(unset)')}, "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', '(unset)')}",
    ]


def fmt_ms(seconds: float) -> str:
    ms = seconds * 1e3
    return f"{ms:.3f}" if ms < 1 else f"{ms:.2f}" if ms < 100 else f"{ms:,.0f}"


def fmt_e(x: float) -> str:
    return "—" if np.isnan(x) else f"{x:.1e}"


def fmt_ratio(x: float) -> str:
    return f"{x:.1f}×" if x < 10 else f"{x:,.0f}×"


def markdown_table(
    sizes: Sequence[int],
    results: dict[int, dict[str, Cell]],
    peers: Sequence[Planner],
    knot_err: dict[int, float],
) -> str:
    head = ["N", "ours ms", "ours µs/wp", "ours wp err"]
    for p in peers:
        head += [f"{p.short} ms", f"{p.short}/ours", f"{p.short} max ‖Δp‖ m", f"{p.short} max ‖Δψ‖ rad"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    for n in sizes:
        row = results[n]
        ours = row["ours"]
        cells = [f"{n:,}", fmt_ms(ours.median_s), f"{ours.median_s / n * 1e6:.2f}", fmt_e(knot_err[n])]
        for p in peers:
            c = row.get(p.name)
            if c is None:
                cells += ["—"] * 4
            else:
                cells += [fmt_ms(c.median_s), fmt_ratio(c.median_s / ours.median_s)]
                cells += [fmt_e(c.max_dp_m), fmt_e(c.max_dyaw_rad)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def python_speed_reference() -> float:
    """Seconds for 2e6 interpreted additions: tells how fast this (possibly shared) machine was."""
    t0 = time.perf_counter()
    x = 0
    for i in range(2_000_000):
        x += i
    return time.perf_counter() - t0


def run(args: argparse.Namespace) -> int:
    err = sys.stderr
    peer_sizes = QUICK_PEER_SIZES if args.quick else PEER_SIZES
    ours_only = QUICK_OURS_ONLY_SIZES if args.quick else OURS_ONLY_SIZES
    budget = 0.05 if args.quick else args.budget
    min_repeats, max_repeats = (2, 20) if args.quick else (3, 500)
    peers = [] if args.no_peers else load_peers(err)
    ours = Ours()
    # Warm every planner up once on a small problem: imports, caches, first-call costs.
    tiny = make_problem(5, np.random.default_rng([args.seed, 0]))
    for planner in (ours, *peers):
        planner.prepare(tiny)()
    with contextlib.ExitStack() as stack:
        if args.blas_threads > 0:
            try:
                from threadpoolctl import threadpool_limits
            except ImportError:
                print("# threadpoolctl not installed: BLAS thread counts left as they are", file=err)
            else:
                stack.enter_context(threadpool_limits(limits=args.blas_threads, user_api="blas"))
        return measure(args, ours, peers, peer_sizes, ours_only, budget, (min_repeats, max_repeats))


def measure(
    args: argparse.Namespace,
    ours: Ours,
    peers: Sequence[Planner],
    peer_sizes: Sequence[int],
    ours_only: Sequence[int],
    budget: float,
    repeat_range: tuple[int, int],
) -> int:
    """Time and check every cell, print the report; 1 if a correctness check failed."""
    err = sys.stderr
    min_repeats, max_repeats = repeat_range
    results: dict[int, dict[str, Cell]] = {}
    knot_err: dict[int, float] = {}
    failures: list[str] = []
    for n in (*peer_sizes, *ours_only):
        problem = make_problem(n, np.random.default_rng([args.seed, n]))
        t = problem.sample_times()
        result, cell = time_solve(ours.prepare(problem), budget, min_repeats, max_repeats)
        ref = ours.sample(result, problem, t)
        knot_err[n] = waypoint_error(ref, problem)
        if knot_err[n] > POSITION_TOLERANCE_M:
            failures.append(f"ours misses its waypoints by {knot_err[n]:.1e} at N={n}")
        results[n] = {"ours": cell}
        print(f"# N={n:>5} ours {fmt_ms(cell.median_s)} ms x{cell.repeats}", file=err, flush=True)
        if n not in peer_sizes:
            continue
        for peer in peers:
            res, c = time_solve(peer.prepare(problem), budget, min_repeats, max_repeats)
            got = peer.sample(res, problem, t)
            yaw_ref = ours_yaw_order4(problem, t) if isinstance(peer, Rotorpy) else ref.yaw
            dp = float(np.max(np.linalg.norm(got.position - ref.position, axis=1)))
            dyaw = float(np.max(np.abs(got.yaw - yaw_ref)))
            results[n][peer.name] = Cell(c.median_s, c.repeats, dp, dyaw)
            if not dp <= POSITION_TOLERANCE_M or not dyaw <= YAW_TOLERANCE_RAD:
                failures.append(f"{peer.name} differs from ours at N={n}: {dp:.1e} m, {dyaw:.1e} rad")
            print(
                f"# N={n:>5} {peer.name} {fmt_ms(c.median_s)} ms x{c.repeats}, "
                f"max |dp| {dp:.1e} m, max |dyaw| {dyaw:.1e} rad",
                file=err,
                flush=True,
            )

    lines = [
        *machine_lines(),
        f"speed reference: {python_speed_reference() * 1e3:.0f} ms for 2e6 Python adds",
    ]
    print("\n".join(f"<!-- {line} -->" for line in lines))
    print()
    print(markdown_table((*peer_sizes, *ours_only), results, peers, knot_err))
    print()
    legend = {"MT": "minsnap-trajectories closed form", "RP": "rotorpy MinSnap (cvxopt QP)"}
    for p in peers:
        print(f"{p.short} = {legend.get(p.short, p.name)}. ", end="")
    print(
        "Times: median of one 4-axis plan. Δp: largest position distance to ours over "
        f"{SAMPLES_PER_SEGMENT} samples per segment; Δψ: same for yaw (RP: vs our order-4 yaw, RP's yaw is "
        "minimum snap). ours wp err: our largest miss at the waypoints."
    )
    print()
    for n, limit in TARGETS_S.items():
        if n in results:
            got_s = results[n]["ours"].median_s
            verdict = "ok" if got_s <= limit else "MISSED"
            print(f"target N={n}: {fmt_ms(got_s)} ms <= {fmt_ms(limit)} ms: {verdict}")
    for f in failures:
        print(f"CHECK FAILED: {f}")
    return 1 if failures else 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--quick", action="store_true", help="small sizes and few repeats (smoke run)")
    parser.add_argument("--seed", type=int, default=20261213, help="seed of every problem (with N)")
    parser.add_argument("--budget", type=float, default=1.0, help="timed seconds per planner and size")
    parser.add_argument("--no-peers", action="store_true", help="time only our planner")
    parser.add_argument(
        "--blas-threads",
        type=int,
        default=1,
        help="BLAS threads for every loaded BLAS (threadpoolctl); 0 leaves the libraries' defaults",
    )
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
