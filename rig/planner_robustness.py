"""Planner robustness: seeded random missions through the planner, every result checked independently.

Each case is a mission written as YAML and read by ``gcs.mission.parse_mission`` (so validation is part of
the path, as in ``gcs plan``), then planned the way ``gcs plan`` plans it: ``plan_feasible`` with time
scaling (the default), ``plan_feasible(scale=False)`` (``--no-scale``) or ``plan_mission``
(``--no-feasibility``). The generator mixes near-duplicate waypoints (1e-9..1e-3 m apart, with and without
times), hairpin reversals, collinear runs, 1e-3 s and 1e4 s segments, stops, every method, yaw wraps, tight
tubes and boxes, tight limits, guides and both time allocations, and a few invalid missions (mixed or
reversed times, exact duplicates without times).

The property: a case either raises a :class:`gcs.errors.GcsError` (a typed refusal) or returns a
trajectory that passes checks computed here from its coefficients alone — never the planner's own peak,
extremum or corridor code:

- every coefficient and break is finite;
- waypoint times are the mission's (timed), the trapezoid allocation recomputed here (untimed), times the
  reported scale; the trajectory is at each waypoint, from both sides, in position and yaw (yaw modulo 2π,
  consecutive headings at most π apart);
- continuity at every break of derivatives 0..c with c what the method guarantees (C^(2r-2) for the optimal
  splines, C^(r-1) at stops and with corridors or guides, C^(r-1) for the rest-to-rest family, C¹ LSPB, C⁰
  linear);
- corridors: the exact largest excursion (critical points of the squared distance on each branch, plus
  dense samples) stays within the corridor + 1 mm;
- limits, when the plan reports feasible: speed, acceleration, jerk and yaw rate exactly (roots of the
  derivative of each piece's squared norm), tilt and thrust on a dense offset grid from m(a + g·up) + k·v,
  body rate by finite differences of the attitude built here, rotor speeds on the same dense grid.

The large runs: ``scripts/planner_robustness.py``; a bounded one: ``tests/unit/test_planner_robustness.py``.
"""

from __future__ import annotations

import contextlib
import ctypes
import itertools
import math
import os
import re
import signal
import sys
import tempfile
import time
import warnings
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from types import FrameType

import numpy as np
from numpy.polynomial import polynomial as npoly

from gcs.errors import GcsError, MissionError
from gcs.feasibility import FeasibilityReport, plan_feasible
from gcs.flatness import trajectory_state
from gcs.mission import Mission, parse_mission
from gcs.planning import Trajectory, plan_mission
from gcs.vehicle import Vehicle, default_vehicle

METHODS = ("linear", "lspb", "cubic", "quintic", "septic", "global_poly", "min_accel", "min_jerk", "min_snap")
YAW_METHODS = tuple(m for m in METHODS if m != "global_poly")
OPTIMAL = {"min_accel": 2, "min_jerk": 3, "min_snap": 4}
REST = {"cubic": 2, "quintic": 3, "septic": 4}
MODES = ("scale", "no_scale", "plan_only")

CORRIDOR_TOL_M = 1e-3  # what the planner promises beyond the corridor
SLOW_CASE_S = 2.0
HANG_S = 60.0
WAYPOINT_REL_TOL = 1e-9  # of the trajectory's coordinate scale
CONTINUITY_REL_TOL = 1e-9  # of the derivative's rounding scale at the knot
LIMIT_REL_TOL = 1e-6  # exact and dense-sampled limits
BODY_RATE_REL_TOL = 1e-4  # finite differences
TIME_REL_TOL = 1e-9
MIN_STEP_S = 1e-3  # the shortest segment a timed mission may have (gcs.mission.loader)
MAX_FLIGHT_S = 1e6  # the longest a mission, or a time-scaled plan, may last (gcs.mission.loader)


# ----------------------------------------------------------------------------------------------- generator
@dataclass(frozen=True)
class Case:
    seed: int
    yaml: str
    mode: str
    tags: tuple[str, ...]


def _num(v: float) -> str:
    """A float as YAML text that reads back exactly."""
    return repr(float(v))


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return np.asarray(v / max(float(np.linalg.norm(v)), 1e-300))


def _positions(rng: np.random.Generator, n: int, tags: set[str]) -> np.ndarray:
    """n waypoint positions from a random walk with near-duplicates, hairpins and collinear runs."""
    origin = rng.uniform(-20, 20, size=3)
    if rng.random() < 0.05:
        origin = rng.uniform(-1e5, 1e5, size=3)  # far from the frame's origin
        tags.add("far")
    pts = [origin]
    direction = _unit(rng)
    for _ in range(n - 1):
        prev = pts[-1]
        kind = rng.choice(
            ["step", "near_dup", "hairpin", "collinear", "dup"], p=[0.5, 0.15, 0.12, 0.18, 0.05]
        )
        if kind == "near_dup":
            nxt = prev + _unit(rng) * 10 ** rng.uniform(-9, -3)
        elif kind == "hairpin" and len(pts) >= 2:
            back = pts[-2] - prev
            nxt = (
                prev + back * rng.uniform(0.5, 1.0) + _unit(rng) * 10 ** rng.uniform(-9, -1) * rng.integers(2)
            )
        elif kind == "collinear":
            nxt = prev + direction * _log_uniform(rng, 0.05, 30.0)
        elif kind == "dup":
            nxt = prev.copy()
        else:
            direction = _unit(rng)
            if rng.random() < 0.3:  # axis-aligned steps leave other coordinates exactly equal
                direction = np.eye(3)[rng.integers(3)] * rng.choice([-1.0, 1.0])
            nxt = prev + direction * _log_uniform(rng, 0.05, 50.0)
        tags.add(str(kind))
        pts.append(nxt)
    return np.clip(np.array(pts), -9e5, 9e5)


def _yaws(rng: np.random.Generator, n: int, tags: set[str]) -> list[float | None]:
    style = rng.choice(["none", "constant", "random", "wrap", "half_turns", "huge"])
    tags.add(f"yaw_{style}")
    if style == "none":
        return [None] * n
    if style == "constant":
        return [float(rng.uniform(-180, 180))] * n
    if style == "random":
        return [float(v) for v in rng.uniform(-360, 360, size=n)]
    if style == "wrap":  # 350 ↔ 10 style crossings, each the short way
        base = float(rng.uniform(-180, 180))
        return [base + float(rng.choice([-1, 1])) * float(rng.uniform(170, 190)) * i for i in range(n)]
    if style == "half_turns":  # exactly 180° apart: the tie of the shortest arc
        return [float(rng.uniform(-10, 10)) + 180.0 * i for i in range(n)]
    return [float(v) for v in rng.uniform(-1e5, 1e5, size=n)]


def _durations(rng: np.random.Generator, n: int, tags: set[str]) -> np.ndarray:
    out = np.empty(n)
    for i in range(n):
        u = rng.random()
        if u < 0.005:
            out[i] = 1e-4  # below the loader's shortest step: refused
            tags.add("t_too_short")
        elif u < 0.1:
            out[i] = MIN_STEP_S
            tags.add("t_short")
        elif u < 0.15:
            out[i] = 1e4
            tags.add("t_long")
        elif u < 0.2:
            out[i] = _log_uniform(rng, 1e-3, 0.05)
        else:
            out[i] = _log_uniform(rng, 0.05, 30.0)
    return out


def _times(durations: np.ndarray) -> np.ndarray:
    """Waypoint times with the given segment durations; no step below the loader's 1e-3 s after rounding
    (1e-3 s segments are meant to be the shortest valid ones, not refused)."""
    times = np.zeros(durations.size + 1)
    for i, d in enumerate(durations):
        t = times[i] + d
        while d >= MIN_STEP_S and t - times[i] < MIN_STEP_S:
            t = np.nextafter(t, np.inf)
        times[i + 1] = t
    return times


def _limits(rng: np.random.Generator, tags: set[str]) -> list[str]:
    lines: list[str] = []
    options = [
        ("velocity", lambda: _log_uniform(rng, 0.05, 20.0)),
        ("acceleration", lambda: _log_uniform(rng, 0.05, 20.0)),
        ("jerk", lambda: _log_uniform(rng, 0.1, 200.0)),
        ("tilt_deg", lambda: float(rng.uniform(1.0, 89.0))),
        ("body_rate_dps", lambda: _log_uniform(rng, 5.0, 1000.0)),
        ("yaw_rate_dps", lambda: _log_uniform(rng, 5.0, 1000.0)),
    ]
    for key, value in options:
        if rng.random() < 0.3:
            lines.append(f"    {key}: {_num(value())}")
            tags.add(f"lim_{key}")
    if rng.random() < 0.2:
        lo = float(rng.uniform(0.0, 0.4))
        hi = float(rng.uniform(lo + 0.05, 1.0))
        lines.append(f"    thrust: {{min: {_num(lo)}, max: {_num(hi)}}}")
        tags.add("lim_thrust")
    if rng.random() < 0.05:
        lines.append("    rotor_speed: {min: 200.0, max: 900.0}")
        tags.add("lim_rotor")
    return lines


def _corridor_text(rng: np.random.Generator, pts: np.ndarray, tags: set[str]) -> str:
    samples = int(rng.integers(1, 21))
    if rng.random() < 0.6:
        width = _log_uniform(rng, 1e-3, 3.0)
        tags.add("tube")
        return f"{{width: {_num(width)}, samples: {samples}}}"
    tags.add("box")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    parts = []
    for axis, name in enumerate("xyz"):
        if rng.random() < 0.3:
            continue
        margins = [0.0 if rng.random() < 0.15 else _log_uniform(rng, 1e-3, 2.0) for _ in range(2)]
        parts.append(f"{name}: [{_num(lo[axis] - margins[0])}, {_num(hi[axis] + margins[1])}]")
    if not parts:
        parts.append(f"z: [{_num(lo[2] - 0.5)}, {_num(hi[2] + 0.5)}]")
    return f"{{box: {{{', '.join(parts)}}}, samples: {samples}}}"


def _guide_text(rng: np.random.Generator) -> str:
    weight = 0.0 if rng.random() < 0.1 else _log_uniform(rng, 1e-3, 1e4)
    return f"{{weight: {_num(weight)}, samples: {int(rng.integers(1, 13))}}}"


def generate_case(seed: int) -> Case:
    """The mission of case ``seed`` (deterministic) and how it is planned."""
    rng = np.random.default_rng(seed)
    tags: set[str] = set()
    n = int(rng.integers(2, 9)) if rng.random() < 0.7 else int(rng.integers(9, 31))
    pts = _positions(rng, n, tags)
    yaws = _yaws(rng, n, tags)
    timed = rng.random() < 0.5
    method = str(rng.choice(METHODS))
    if rng.random() < 0.5:  # the optimal methods carry corridors and guides: weigh them up
        method = str(rng.choice(list(OPTIMAL)))
    yaw_method = str(rng.choice(YAW_METHODS))
    invalid = rng.random()
    if invalid < 0.01:
        yaw_method = "global_poly"
        tags.add("bad_yaw_method")
    tags.update({method, f"yaw:{yaw_method}", "timed" if timed else "untimed"})
    frame = "ned" if rng.random() < 0.2 else "enu"

    lines = [
        f"name: case{seed}",
        f"frame: {frame}",
        "planner:",
        f"  method: {method}",
        f"  yaw_method: {yaw_method}",
    ]
    if rng.random() < 0.7:
        lines.append(f"  speed: {_num(_log_uniform(rng, 0.1, 100.0))}")
    if rng.random() < 0.3:
        lines.append(f"  min_segment_time: {_num(_log_uniform(rng, 0.01, 5.0))}")
    if rng.random() < 0.25:
        lines.append("  time_allocation: optimize")
        lines.append(f"  time_weight: {_num(_log_uniform(rng, 1e-3, 1e3))}")
        tags.add("optimize")
    lim = _limits(rng, tags)
    if lim:
        lines.append("  limits:")
        lines.extend(lim)
    # Corridors and guides need an optimal method; on the others they are a (typed) refusal, kept rare.
    shaping = 1.0 if method in OPTIMAL else 0.1
    if rng.random() < 0.25 * shaping:
        lines.append(f"  corridor: {_corridor_text(rng, pts, tags)}")
    if rng.random() < 0.15 * shaping:
        lines.append(f"  guide: {_guide_text(rng)}")
        tags.add("guide")

    times = _times(_durations(rng, n - 1, tags)) if timed else None
    if times is not None and invalid > 0.99:
        i = int(rng.integers(1, n))
        times[i] = times[i - 1]  # not strictly increasing
        tags.add("bad_times")
    mixed = times is not None and 0.98 < invalid <= 0.99
    if mixed:
        tags.add("mixed_times")
    lines.append("waypoints:")
    for i in range(n):
        fields = [f"x: {_num(pts[i, 0])}", f"y: {_num(pts[i, 1])}", f"z: {_num(pts[i, 2])}"]
        if yaws[i] is not None:
            fields.append(f"yaw_deg: {_num(float(yaws[i]))}")  # type: ignore[arg-type]
        if times is not None and not (mixed and i == n - 1):
            fields.append(f"t: {_num(times[i])}")
        if 0 < i < n - 1 and rng.random() < 0.15:
            fields.append("stop: true")
            tags.add("stop")
        if i > 0 and rng.random() < 0.1 * shaping:
            fields.append(f"corridor: {_corridor_text(rng, pts[i - 1 : i + 1], tags)}")
        if i > 0 and rng.random() < 0.05 * shaping:
            fields.append(f"guide: {_guide_text(rng)}")
            tags.add("guide")
        lines.append(f"  - {{{', '.join(fields)}}}")
    mode = str(rng.choice(MODES, p=[0.6, 0.2, 0.2]))
    tags.add(f"mode:{mode}")
    return Case(seed, "\n".join(lines) + "\n", mode, tuple(sorted(tags)))


# ---------------------------------------------------------------------------------- independent evaluation
def _piece_derivative(coeffs: np.ndarray, k: int) -> np.ndarray:
    """(P, m+1-k) coefficients in s of the k-th derivative in s of every piece (ascending powers)."""
    if k >= coeffs.shape[1]:
        return np.zeros((coeffs.shape[0], 1))
    return np.stack([npoly.polyder(c, k) for c in coeffs]) if k else coeffs


def _eval_pieces(coeffs: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Value of piece i at s[i, :] (rows), by numpy's own polyval on each row."""
    return np.stack([npoly.polyval(s[i], coeffs[i]) for i in range(coeffs.shape[0])])


def _real_roots_01(c: np.ndarray) -> np.ndarray:
    """Real roots in [0, 1] of the polynomial with ascending coefficients c."""
    c = np.trim_zeros(np.asarray(c, dtype=float), "b")
    if c.size < 2 or not np.any(c[1:]):
        return np.zeros(0)
    roots = npoly.polyroots(c)
    tol = 1e-6
    real = roots[np.abs(roots.imag) <= tol * (1 + np.abs(roots.real))].real
    return np.clip(real[(real >= -tol) & (real <= 1 + tol)], 0.0, 1.0)


def _max_poly_01(c: np.ndarray) -> float:
    """Exact max of a polynomial on [0, 1]: the ends and the real critical points."""
    cand = np.concatenate([[0.0, 1.0], _real_roots_01(npoly.polyder(c)) if c.size > 1 else []])
    return float(np.max(npoly.polyval(cand, c)))


# ------------------------------------------------------------------------------------------------- checks
@dataclass
class Metrics:
    waypoint_err: float = 0.0  # worst position/yaw error at a waypoint, in tolerances
    continuity: float = 0.0  # worst jump, in tolerances
    corridor_excess_m: float = -math.inf  # worst distance beyond a corridor (negative: inside)
    limit_ratio: float = 0.0  # worst peak / bound (independent)
    duration_s: float = 0.0  # of the returned trajectory
    failures: list[str] = field(default_factory=list)

    def fail(self, what: str) -> None:
        self.failures.append(what)


def expected_durations(mission: Mission) -> np.ndarray:
    """The trapezoid allocation of docs/planning.md, recomputed here (shortest-arc yaw by remainder)."""
    cfg = mission.planner
    lim = cfg.limits
    v = min(cfg.speed_mps, lim.velocity_mps) if lim.velocity_mps is not None else cfg.speed_mps
    a = lim.acceleration_mps2 if lim.acceleration_mps2 is not None else 2.0
    w = lim.yaw_rate_radps if lim.yaw_rate_radps is not None else math.radians(90.0)
    alpha = math.radians(180.0)

    def trap(d: float, vm: float, am: float) -> float:
        return d / vm + vm / am if d >= vm * vm / am else 2.0 * math.sqrt(d / am)

    out = []
    wps = mission.waypoints
    for p, q in itertools.pairwise(wps):
        dist = math.dist(p.pos_m, q.pos_m)
        turn = abs(math.remainder(q.yaw_rad - p.yaw_rad, 2 * math.pi))
        out.append(max(trap(dist, v, a), trap(turn, w, alpha), cfg.min_segment_time_s))
    return np.array(out)


def _continuity_order(mission: Mission, method: str, axis: str) -> tuple[int, int]:
    """(order guaranteed at ordinary knots, at stop waypoints) for ``axis`` planned by ``method``."""
    if method in OPTIMAL:
        r = OPTIMAL[method]
        if axis != "yaw" and _constrained(mission):
            guiding = any((g := mission.segment_guide(i)) is not None and g.weight > 0
                          for i in range(len(mission.waypoints) - 1))  # fmt: skip
            h = max(r, 3) if guiding else r
            return h - 1, h - 1
        return 2 * r - 2, r - 1
    if method in REST:
        return REST[method] - 1, REST[method] - 1
    if method == "lspb":
        return 1, 1
    if method == "global_poly":
        return 4, 4
    return 0, 0


def flyable_by_construction(mission: Mission) -> bool:
    """Whether the mission's position method gives continuous velocity and acceleration everywhere."""
    method = mission.planner.method
    if method in ("quintic", "septic", "global_poly", "min_jerk", "min_snap"):
        return True
    if method != "min_accel":
        return False
    n = len(mission.waypoints) - 1
    guiding = any((g := mission.segment_guide(i)) is not None and g.weight > 0 for i in range(n))
    stops = any(w.stop for w in mission.waypoints[1:-1])
    # Guided, knots share acceleration (C²); a cubic spline is C² except at stops; with a corridor and no
    # guide only C¹ (shared velocity).
    return guiding or not (stops or _constrained(mission))


def _constrained(mission: Mission) -> bool:
    n = len(mission.waypoints) - 1
    return any(
        mission.segment_corridor(i) is not None
        or ((g := mission.segment_guide(i)) is not None and g.weight > 0)
        for i in range(n)
    )


def check_trajectory(
    mission: Mission, traj: Trajectory, mode: str, report: FeasibilityReport | None, vehicle: Vehicle
) -> Metrics:
    m = Metrics()
    axes = {"x": traj.x, "y": traj.y, "z": traj.z, "yaw": traj.yaw}
    for name, ax in axes.items():
        if not (np.all(np.isfinite(ax.coeffs)) and np.all(np.isfinite(ax.breaks))):
            m.fail(f"non-finite coefficients on {name}")
            return m
    wt = np.asarray(traj.waypoint_times)
    if report is not None and not all(math.isfinite(v) for v in report.peaks().values()):
        m.fail(f"non-finite peak in the report: {report.peaks()}")
    _check_times(mission, traj, mode, report, m)
    _check_waypoints(mission, traj, wt, m)
    for name, ax in axes.items():
        method = traj.yaw_method if name == "yaw" else traj.method
        _check_continuity(mission, name, ax, method, wt, m)
    _check_corridors(mission, traj, wt, m)
    if report is not None and report.feasible:
        _check_limits(mission, traj, vehicle, m)
        if mode == "scale" or mode == "no_scale":
            _check_flyable(traj, m)
    return m


def _check_times(
    mission: Mission, traj: Trajectory, mode: str, report: FeasibilityReport | None, m: Metrics
) -> None:
    got = np.diff(traj.waypoint_times)
    m.duration_s = traj.duration
    if mode == "scale" and traj.duration > MAX_FLIGHT_S * (1 + 1e-12):
        m.fail(f"a scaled plan of {traj.duration:.3g} s, beyond the {MAX_FLIGHT_S:g} s a mission may last")
    k = report.scale if (report is not None and mode == "scale") else 1.0
    if not np.all(got > 0):
        m.fail("waypoint times not strictly increasing")
        return
    if mission.timed:
        base = np.diff(np.array([w.t_s for w in mission.waypoints], dtype=float))
        if mode == "scale" and k < 1.0:
            m.fail(f"a timed mission was sped up (scale {k:.6g})")
    elif mission.planner.time_allocation == "optimize":
        floor = mission.planner.min_segment_time_s * k
        if np.any(got < floor * (1 - 1e-9)):
            m.fail(f"optimised segment of {got.min():.6g} s below the floor {floor:.6g} s")
        return
    else:
        base = expected_durations(mission)
    want = base * k
    err = np.max(np.abs(got - want) / want)
    if err > TIME_REL_TOL * max(1.0, got.size):
        i = int(np.argmax(np.abs(got - want) / want))
        m.fail(f"segment {i} lasts {got[i]:.9g} s, expected {want[i]:.9g} s (scale {k:.6g})")


def _side_values(ax_coeffs: np.ndarray, ax_breaks: np.ndarray, t: float, k: int) -> tuple[float, float]:
    """k-th time derivative just before and just after ``t`` from the pieces on each side (own coefficients;
    the first/last waypoint uses the same piece on both sides)."""
    i = int(np.searchsorted(ax_breaks, t, side="left"))
    left = min(max(i - 1, 0), ax_coeffs.shape[0] - 1)
    right = min(i, ax_coeffs.shape[0] - 1)
    out = []
    for piece in (left, right):
        tau = ax_breaks[piece + 1] - ax_breaks[piece]
        s = (t - ax_breaks[piece]) / tau
        c = npoly.polyder(ax_coeffs[piece], k) if k else ax_coeffs[piece]
        out.append(float(npoly.polyval(s, c)) / tau**k)
    return out[0], out[1]


def _check_waypoints(mission: Mission, traj: Trajectory, wt: np.ndarray, m: Metrics) -> None:
    pos = np.array([w.pos_m for w in mission.waypoints])
    scale = max(
        1.0, float(np.max(np.abs(pos))), *(float(np.max(np.abs(a.coeffs))) for a in (traj.x, traj.y, traj.z))
    )
    tol = WAYPOINT_REL_TOL * scale
    for name, ax in (("x", traj.x), ("y", traj.y), ("z", traj.z), ("yaw", traj.yaw)):
        missing = np.setdiff1d(wt, ax.breaks)
        if missing.size:
            m.fail(f"waypoint time {missing[0]!r} s is not a break of axis {name}")
            return
    for i, t in enumerate(wt):
        for axis, ax in enumerate((traj.x, traj.y, traj.z)):
            for v in _side_values(ax.coeffs, ax.breaks, float(t), 0):
                err = abs(v - pos[i, axis]) / tol
                if err > m.waypoint_err:
                    m.waypoint_err = err
                if err > 1:
                    m.fail(f"waypoint {i} {'xyz'[axis]}: trajectory {v!r}, waypoint {pos[i, axis]!r}")
                    return
    yaws = [w.yaw_rad for w in mission.waypoints]
    yscale = max(1.0, float(np.max(np.abs(traj.yaw.coeffs))), max(abs(y) for y in yaws))
    ytol = WAYPOINT_REL_TOL * yscale
    prev = None
    for i, t in enumerate(wt):
        for v in _side_values(traj.yaw.coeffs, traj.yaw.breaks, float(t), 0):
            err = abs(math.remainder(v - yaws[i], 2 * math.pi)) / ytol
            m.waypoint_err = max(m.waypoint_err, err)
            if err > 1:
                m.fail(f"waypoint {i} yaw: trajectory {v!r} rad, waypoint {yaws[i]!r} rad (mod 2π)")
                return
        here = _side_values(traj.yaw.coeffs, traj.yaw.breaks, float(t), 0)[0]
        if i == 0 and abs(here - yaws[0]) > ytol:
            m.fail(f"yaw starts at {here!r} rad, the first waypoint is {yaws[0]!r} rad")
        if prev is not None and abs(here - prev) > math.pi + ytol:
            m.fail(f"yaw turns {here - prev:.6g} rad between waypoints {i - 1} and {i}: not the short way")
            return
        prev = here


def _check_continuity(
    mission: Mission, name: str, ax: object, method: str, wt: np.ndarray, m: Metrics
) -> None:
    coeffs = np.asarray(ax.coeffs)  # type: ignore[attr-defined]
    breaks = np.asarray(ax.breaks)  # type: ignore[attr-defined]
    if coeffs.shape[0] < 2:
        return
    order, at_stop = _continuity_order(mission, method, name)
    stop_times = {float(wt[i]) for i, w in enumerate(mission.waypoints) if w.stop}
    tau = np.diff(breaks)
    deg = coeffs.shape[1] - 1
    for k in range(0, min(order, deg) + 1):
        d = _piece_derivative(coeffs, k)
        left = np.array([npoly.polyval(1.0, c) for c in d[:-1]]) / tau[:-1] ** k
        right = d[1:, 0] / tau[1:] ** k
        # Rounding scale of each side: a piece's coefficients carry errors of the order of eps times the
        # largest of them (positions included), which its k-th derivative multiplies by up to deg^k / τ^k.
        rounding = np.max(np.abs(coeffs), axis=1) * float(max(deg, 1)) ** k / tau**k
        scale = np.maximum(rounding[:-1], rounding[1:])
        jump = np.abs(left - right) / (CONTINUITY_REL_TOL * scale + 1e-300)
        knots = breaks[1:-1]
        limit_k = np.array([at_stop if float(t) in stop_times else order for t in knots])
        jump = np.where(limit_k >= k, jump, 0.0)
        worst = float(np.max(jump))
        m.continuity = max(m.continuity, worst)
        if worst > 1:
            j = int(np.argmax(jump))
            m.fail(f"{name}: derivative {k} jumps by {abs(left[j] - right[j]):.3g} at t={knots[j]:.9g} "
                   f"({method}, C^{limit_k[j]} expected)")  # fmt: skip
            return


def _segment_pieces(breaks: np.ndarray, t0: float, t1: float) -> np.ndarray:
    mid = 0.5 * (breaks[:-1] + breaks[1:])
    return np.flatnonzero((mid > t0) & (mid < t1))


def _tube_excess(c3: np.ndarray, a: np.ndarray, b: np.ndarray, width: float) -> float:
    """Largest distance to the segment a→b minus ``width`` for one piece (c3: (3, m+1)), exactly."""
    rel = c3.copy()
    rel[:, 0] -= a
    ab = b - a
    length_sq = float(ab @ ab)
    full = sum(np.convolve(rel[i], rel[i]) for i in range(3))
    rel_b = c3.copy()
    rel_b[:, 0] -= b
    end = sum(np.convolve(rel_b[i], rel_b[i]) for i in range(3))
    branches = [full, end]
    if length_sq > 0:
        along = sum(rel[i] * ab[i] for i in range(3))
        branches.append(full - np.convolve(along, along) / length_sq)
    cand = [np.linspace(0.0, 1.0, 257)]
    for br in branches:
        cand.append(_real_roots_01(npoly.polyder(np.asarray(br))))
    s = np.concatenate(cand)
    p = np.stack([npoly.polyval(s, c3[i]) for i in range(3)], axis=1)
    if length_sq > 0:
        u = np.clip((p - a) @ ab / length_sq, 0.0, 1.0)
        closest = a + u[:, None] * ab
    else:
        closest = np.broadcast_to(a, p.shape)
    return float(np.max(np.linalg.norm(p - closest, axis=1))) - width


def _check_corridors(mission: Mission, traj: Trajectory, wt: np.ndarray, m: Metrics) -> None:
    wps = mission.waypoints
    for i in range(len(wps) - 1):
        corridor = mission.segment_corridor(i)
        if corridor is None:
            continue
        pieces = _segment_pieces(traj.x.breaks, float(wt[i]), float(wt[i + 1]))
        c3 = np.stack([traj.x.coeffs[pieces], traj.y.coeffs[pieces], traj.z.coeffs[pieces]], axis=1)
        worst = -math.inf
        if corridor.width_m is not None:
            a, b = np.array(wps[i].pos_m), np.array(wps[i + 1].pos_m)
            for c in c3:
                worst = max(worst, _tube_excess(c, a, b, corridor.width_m))
        else:
            assert corridor.box is not None
            for axis, bounds in enumerate(corridor.box):
                if bounds is None:
                    continue
                for c in c3[:, axis]:
                    worst = max(worst, _max_poly_01(c) - bounds[1], _max_poly_01(-c) + bounds[0])
        m.corridor_excess_m = max(m.corridor_excess_m, worst)
        if worst > CORRIDOR_TOL_M * (1 + 1e-6) + 1e-9 * max(1.0, float(np.max(np.abs(c3)))):
            m.fail(f"segment {i} leaves its corridor by {worst * 1e3:.4g} mm")
            return


def _norm_sq_poly(coeffs_xyz: list[np.ndarray], piece: int, k: int, tau: float) -> np.ndarray:
    total: np.ndarray = np.zeros(1)
    for c in coeffs_xyz:
        d = npoly.polyder(c[piece], k) / tau**k if k else c[piece]
        total = np.asarray(npoly.polyadd(total, np.convolve(d, d)))
    return total


def _bounds(mission: Mission, vehicle: Vehicle) -> dict[str, float | None]:
    lim = mission.planner.limits
    speed = lim.velocity_mps
    if not mission.timed:
        speed = min(v for v in (mission.planner.speed_mps, lim.velocity_mps) if v is not None)
    return {
        "speed": speed,
        "accel": lim.acceleration_mps2,
        "jerk": lim.jerk_mps3,
        "yaw_rate": lim.yaw_rate_radps,
        "tilt": lim.tilt_rad if lim.tilt_rad is not None else math.pi / 2,
        "thrust_max": lim.thrust_max_frac,
        "thrust_min": lim.thrust_min_frac,
        "body_rate": lim.body_rate_radps,
        "rotor_max": min(vehicle.rotor_speed_max_radps, lim.rotor_speed_max_radps or math.inf),
        "rotor_min": max(vehicle.rotor_speed_min_radps, lim.rotor_speed_min_radps or 0.0),
    }


def _ratio(m: Metrics, what: str, peak: float, bound: float | None, kind: str, tol: float, t: float) -> None:
    if bound is None:
        return
    ratio = peak / bound if kind == "max" else (bound / peak if peak > 0 else math.inf)
    m.limit_ratio = max(m.limit_ratio, ratio)
    if ratio > 1 + tol:
        m.fail(f"{what} {peak:.6g} against its limit {bound:.6g} near t={t:.6g} s (independent check)")


def _check_limits(mission: Mission, traj: Trajectory, vehicle: Vehicle, m: Metrics) -> None:
    bounds = _bounds(mission, vehicle)
    xyz = [traj.x.coeffs, traj.y.coeffs, traj.z.coeffs]
    breaks = traj.x.breaks
    shared = all(np.array_equal(a.breaks, breaks) for a in (traj.y, traj.z))
    assert shared, "position axes with different breaks"
    tau = np.diff(breaks)
    for k, what in ((1, "speed"), (2, "accel"), (3, "jerk")):
        if bounds[what] is None:
            continue
        peaks = [_max_poly_01(_norm_sq_poly(xyz, i, k, tau[i])) for i in range(tau.size)]
        i = int(np.argmax(peaks))
        _ratio(m, what, math.sqrt(max(peaks[i], 0.0)), bounds[what], "max", LIMIT_REL_TOL, float(breaks[i]))
    if bounds["yaw_rate"] is not None:
        yb, yc = traj.yaw.breaks, traj.yaw.coeffs
        ytau = np.diff(yb)
        vals = [max(_max_poly_01(npoly.polyder(c) / T), _max_poly_01(-npoly.polyder(c) / T)) if c.size > 1
                else 0.0 for c, T in zip(yc, ytau, strict=True)]  # fmt: skip
        i = int(np.argmax(vals))
        _ratio(m, "yaw rate", vals[i], bounds["yaw_rate"], "max", LIMIT_REL_TOL, float(yb[i]))

    # Dense offset grid: never the planner's own sample points (j/64 of each piece).
    n_pieces = tau.size
    per = int(np.clip(60000 // max(n_pieces, 1), 8, 97))
    s = (np.arange(per) + 0.37) / per
    t = (breaks[:-1, None] + tau[:, None] * s[None, :]).reshape(-1)
    t = np.concatenate([t, breaks])
    up = np.array([0.0, 0.0, 1.0 if traj.frame == "enu" else -1.0])
    vel, acc = traj.position(t, 1), traj.position(t, 2)
    force = vehicle.mass_kg * (acc + vehicle.gravity_mps2 * up) + vehicle.linear_drag_coeff * vel
    thrust = np.linalg.norm(force, axis=1)
    tilt = np.arccos(np.clip(force @ up / np.maximum(thrust, 1e-300), -1.0, 1.0))
    i = int(np.argmax(tilt))
    _ratio(m, "tilt", float(tilt[i]), bounds["tilt"], "max", LIMIT_REL_TOL, float(t[i]))
    frac = thrust / vehicle.max_thrust_n
    i, j = int(np.argmax(frac)), int(np.argmin(frac))
    _ratio(m, "thrust", float(frac[i]), bounds["thrust_max"], "max", LIMIT_REL_TOL, float(t[i]))
    _ratio(m, "minimum thrust", float(frac[j]), bounds["thrust_min"], "min", LIMIT_REL_TOL, float(t[j]))
    if bounds["body_rate"] is not None:
        rate, t_rate = _body_rate_fd(traj, vehicle, breaks, tau, s, up)
        if rate.size:
            i = int(np.argmax(rate))
            _ratio(
                m,
                "body rate",
                float(rate[i]),
                bounds["body_rate"],
                "max",
                BODY_RATE_REL_TOL,
                float(t_rate[i]),
            )
    # Rotor speeds: the library's flatness (not independent physics) at this independent dense grid.
    state = trajectory_state(traj, t, vehicle)
    sq = state.rotor_speed_sq
    top, bottom = float(np.max(sq)), float(np.min(sq))
    root = math.sqrt(max(top, 0.0))
    _ratio(m, "rotor speed", root, bounds["rotor_max"], "max", LIMIT_REL_TOL, 0.0)
    low = math.copysign(math.sqrt(abs(bottom)), bottom)
    _ratio(m, "minimum rotor speed", max(low, 1e-300), bounds["rotor_min"], "min", LIMIT_REL_TOL, 0.0)


def _attitude(f: np.ndarray, psi: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body→world rotations from the thrust force and the heading (b_y = b_z × b_n / ‖…‖), and ‖b_z × b_n‖."""
    b_z = f / np.linalg.norm(f, axis=1)[:, None] * up[2]
    b_n = np.stack([np.cos(psi), np.sin(psi), np.zeros_like(psi)], axis=1)
    cr = np.cross(b_z, b_n)
    nrm = np.linalg.norm(cr, axis=1)
    b_y = cr / np.maximum(nrm, 1e-300)[:, None]
    b_x = np.cross(b_y, b_z)
    return np.stack([b_x, b_y, b_z], axis=2), nrm


def _body_rate_fd(
    traj: Trajectory, vehicle: Vehicle, breaks: np.ndarray, tau: np.ndarray, s: np.ndarray, up: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """|ω| by central differences of the attitude, inside each piece (yaw pieces may differ: only where
    the yaw is smooth across the stencil)."""
    h = tau[:, None] * 1e-5 * np.ones_like(s)[None, :]
    t = (breaks[:-1, None] + tau[:, None] * s[None, :]).reshape(-1)
    h = h.reshape(-1)
    ok = np.ones(t.size, dtype=bool)
    yb = traj.yaw.breaks
    yi_lo = np.searchsorted(yb, t - h, side="right")
    yi_hi = np.searchsorted(yb, t + h, side="right")
    ok &= yi_lo == yi_hi  # a yaw break inside the stencil: skip (yaw rate may jump there)
    t, h = t[ok], h[ok]

    def force(tt: np.ndarray) -> np.ndarray:
        v, a = traj.position(tt, 1), traj.position(tt, 2)
        return vehicle.mass_kg * (a + vehicle.gravity_mps2 * up) + vehicle.linear_drag_coeff * v

    r0, n0 = _attitude(force(t), traj.yaw(t), up)
    rp, n_p = _attitude(force(t + h), traj.yaw(t + h), up)
    rm, n_m = _attitude(force(t - h), traj.yaw(t - h), up)
    r_dot = (rp - rm) / (2.0 * h)[:, None, None]
    w = r_dot @ np.transpose(r0, (0, 2, 1))
    omega = 0.5 * np.stack(
        [w[:, 2, 1] - w[:, 1, 2], w[:, 0, 2] - w[:, 2, 0], w[:, 1, 0] - w[:, 0, 1]], axis=1
    )
    good = np.minimum(np.minimum(n0, n_p), n_m) > 1e-2  # the paper's heading is well defined
    return np.linalg.norm(omega[good], axis=1), t[good]


def _check_flyable(traj: Trajectory, m: Metrics) -> None:
    """A plan accepted for flight has continuous velocity and acceleration at every break."""
    for name, ax in (("x", traj.x), ("y", traj.y), ("z", traj.z)):
        tau = ax.durations
        if tau.size < 2:
            continue
        for k in (1, 2):
            d = _piece_derivative(ax.coeffs, k)
            left = np.array([npoly.polyval(1.0, c) for c in d[:-1]]) / tau[:-1] ** k
            right = d[1:, 0] / tau[1:] ** k
            # A jump: beyond 1e-7 of the derivative's largest value on the axis, and beyond rounding there.
            rounding = np.max(np.abs(ax.coeffs), axis=1) * float(max(ax.degree, 1)) ** k / tau**k
            ends = np.array([npoly.polyval(1.0, c) for c in d]) / tau**k
            largest = max(float(np.max(np.abs(ends))), float(np.max(np.abs(d[:, 0] / tau**k))))
            jump = np.abs(left - right)
            bad = (jump > CONTINUITY_REL_TOL * np.maximum(rounding[:-1], rounding[1:])) & (
                jump > 1e-7 * largest
            )
            if np.any(bad):
                j = int(np.argmax(bad))
                m.fail(
                    f"accepted for flight with a jump in {name} derivative {k} at t={ax.breaks[j + 1]:.6g}"
                )
                return


# ---------------------------------------------------------------------------------------------- running
class Hang(Exception):
    pass


def _alarm(signum: int, frame: FrameType | None) -> None:
    raise Hang()


@dataclass
class Result:
    seed: int
    outcome: str
    detail: str
    seconds: float
    metrics: Metrics
    mode: str
    tags: tuple[str, ...]

    @property
    def failed(self) -> bool:
        return self.outcome.startswith("FAIL")


def reason_key(exc: BaseException) -> str:
    """A short, number-free name for a refusal, to count alike refusals together."""
    if isinstance(exc, MissionError):
        issue = exc.issues[0]
        text = f"{issue.location.field}: {issue.message}"
    else:
        text = str(exc)
    text = re.sub(r"\[\d+\]", "[#]", text)
    text = re.sub(r"[-+]?\d+(\.\d*)?([eE][-+]?\d+)?", "#", text)
    text = re.split(r"[:;(]", text.split(", got")[0])[0] if not isinstance(exc, MissionError) else text
    return text.strip()[:72]


VEHICLE = default_vehicle()


@contextlib.contextmanager
def _captured_output() -> Iterator[list[str]]:
    """Collect whatever is written to file descriptors 1 and 2 (C libraries print there, past sys.stdout):
    ``gcs plan --json`` must print nothing but its JSON."""
    out: list[str] = []
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 1)
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            with contextlib.suppress(OSError, AttributeError, TypeError):
                ctypes.CDLL(None).fflush(None)  # what C code printed, still in its stdio buffers
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            tmp.seek(0)
            text = tmp.read().decode(errors="replace").strip()
            if text:
                out.append(text)


def run_case(case: Case, *, hang_s: float = HANG_S, capture: bool = True) -> Result:
    """Plan ``case`` as ``gcs plan`` would, with warnings as errors, output captured and a hang alarm, then
    check what it returned."""
    started = time.perf_counter()
    metrics = Metrics()
    use_alarm = hang_s > 0 and hasattr(signal, "setitimer")
    printed: list[str] = []
    outcome: tuple[str, str] | None = None
    traj: Trajectory | None = None
    report: FeasibilityReport | None = None
    mission: Mission | None = None
    previous = signal.signal(signal.SIGALRM, _alarm) if use_alarm else None
    try:
        with contextlib.ExitStack() as stack:
            if capture:
                printed = stack.enter_context(_captured_output())
            stack.enter_context(warnings.catch_warnings())
            warnings.simplefilter("error")
            if use_alarm:
                signal.setitimer(signal.ITIMER_REAL, hang_s)
            try:
                mission = parse_mission(case.yaml, source=f"case{case.seed}.yaml")
                if case.mode == "plan_only":
                    traj = plan_mission(mission)
                else:
                    traj, report = plan_feasible(mission, VEHICLE, scale=case.mode == "scale")
            except Hang:
                outcome = ("FAIL hang", f"> {hang_s:g} s")
            except GcsError as exc:
                outcome = (f"refused {type(exc).__name__}", reason_key(exc))
                if mission is not None and "is not flyable" in str(exc) and flyable_by_construction(mission):
                    outcome = ("FAIL false refusal", str(exc)[:200])
            except Exception as exc:
                outcome = (f"FAIL {type(exc).__name__}", str(exc)[:200])
            finally:
                if use_alarm:
                    signal.setitimer(signal.ITIMER_REAL, 0)
    finally:
        if use_alarm:
            signal.signal(signal.SIGALRM, previous)
    planned = time.perf_counter() - started
    if printed:
        return Result(case.seed, "FAIL printed", printed[0][:200], planned, metrics, case.mode, case.tags)
    if outcome is not None:
        return Result(case.seed, outcome[0], outcome[1], planned, metrics, case.mode, case.tags)
    assert traj is not None
    assert mission is not None
    try:
        metrics = check_trajectory(mission, traj, case.mode, report, VEHICLE)
    except Exception as exc:  # the checker's own fault: reported apart from the planner's
        detail = f"{type(exc).__name__}: {exc}"[:200]
        return Result(case.seed, "FAIL checker", detail, planned, metrics, case.mode, case.tags)
    if metrics.failures:
        return Result(case.seed, "FAIL check", metrics.failures[0], planned, metrics, case.mode, case.tags)
    if report is not None and not report.feasible:
        detail = ", ".join(c.name for c in report.violations())
        return Result(case.seed, "refused (no-scale): limits", detail, planned, metrics, case.mode, case.tags)
    return Result(case.seed, "ok", "", planned, metrics, case.mode, case.tags)


def summarise(results: list[Result], elapsed_s: float, out: object = sys.stdout) -> str:
    lines = []
    outcomes = Counter(r.outcome for r in results)
    reasons = Counter((r.outcome, r.detail) for r in results if r.outcome.startswith("refused"))
    lines.append(
        f"{len(results)} cases in {elapsed_s:.1f} s ({len(results) / max(elapsed_s, 1e-9):.1f} cases/s)"
    )
    lines.append("")
    lines.append(f"{'outcome':<44} {'cases':>7}")
    for outcome, count in sorted(outcomes.items(), key=lambda kv: -kv[1]):
        lines.append(f"{outcome:<44} {count:>7}")
    lines.append("")
    lines.append(f"{'refusal reason':<92} {'cases':>6}")
    for (outcome, detail), count in sorted(reasons.items(), key=lambda kv: -kv[1]):
        lines.append(f"  {outcome.removeprefix('refused '):<22} {detail:<67} {count:>6}")
    ok = [r for r in results if r.outcome in ("ok", "refused (no-scale): limits")]

    def worst(key: str) -> Result | None:
        cands = [r for r in ok if math.isfinite(getattr(r.metrics, key))]
        return max(cands, key=lambda r: getattr(r.metrics, key)) if cands else None

    lines.append("")
    for key, label, unit in (
        ("waypoint_err", "worst waypoint error", "x tolerance (1e-9 of scale)"),
        ("continuity", "worst continuity jump", "x tolerance (1e-9 of rounding scale)"),
        ("corridor_excess_m", "worst corridor excess", "m beyond the corridor (allowed 1e-3)"),
        ("limit_ratio", "worst limit ratio", "peak / bound, independent (allowed 1 + 1e-6)"),
        ("duration_s", "longest plan", "s"),
    ):
        r = worst(key)
        if r is None:
            lines.append(f"{label:<24} -")
        else:
            lines.append(f"{label:<24} {getattr(r.metrics, key):.4g} {unit}  (seed {r.seed})")
    slow = sorted(results, key=lambda r: -r.seconds)[:5]
    lines.append(
        f"{'slowest cases':<24} " + ", ".join(f"{r.seconds:.2f} s (seed {r.seed}, {r.outcome})" for r in slow)
    )
    n_slow = sum(r.seconds > SLOW_CASE_S for r in results)
    lines.append(f"{'cases over 2 s':<24} {n_slow}")
    failed = [r for r in results if r.failed]
    lines.append("")
    lines.append(f"FAILURES: {len(failed)}")
    for r in failed[:50]:
        lines.append(f"  seed {r.seed}: {r.outcome}: {r.detail}   [{r.mode}; {' '.join(r.tags)}]")
    if failed:
        lines.append(f"  reproduce: python scripts/planner_robustness.py --only {failed[0].seed} --show")
    text = "\n".join(lines)
    return text
