"""Corridor-constrained and guided minimum-derivative trajectories (paper §4.3–4.4).

Every guided segment is cut into ``pieces`` at virtual waypoints (the paper's virtual polynomials); corridor
segments keep one polynomial and are constrained at ``samples`` points. The unknowns are the Hermite data of
every knot — position and derivatives ``0..h-1`` at virtual waypoints, derivatives ``1..h-1`` at real ones —
with ``h = r`` (``h = max(r, 3)`` when guiding, so velocity and acceleration stay continuous for every β).
In these unknowns:

- the minimum-derivative cost is the exact block-tridiagonal quadratic of :mod:`gcs.planning.minderiv`;
- the guide adds ``β C_r T_i^(-2r) ∫_segment ‖p − ℓ‖² dt`` with ℓ the straight line through the
  segment's waypoints, linear in time (eqs. 51–52: ℓ takes the value λ at each virtual waypoint and has
  slope v); the factor makes β dimensionless: a deviation of one segment length held over the segment costs
  β times the segment's rest-to-rest derivative cost ``C_r D² / T^(2r-1)`` (C_r = 12, 720, 100800);
- the corridor is a set of linear inequalities on positions at sample points (eq. 50 for a box; for a tube,
  the set within its half-width of the segment, an inscribed octagon around it and bounds along it).

Without inequalities the problem is a sparse SPD linear system (solved directly). With them it is a sparse QP:
OSQP on a Jacobi-scaled problem names the active set, and the Goldfarb–Idnani dual active-set method finishes
it exactly (:func:`_active_set`). Sampled constraints can be violated between samples, so after every solve
the whole trajectory is checked in continuous time (:func:`_verify`); wherever it leaves the corridor by more
than the tolerance, a constraint is added at the worst point of each offending piece and the QP is solved
again from the last working set. docs/planning.md explains why (ADMM alone is not accurate enough here).
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import TypeAlias

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from gcs.errors import InfeasibleTrajectory, PlanningError
from gcs.mission.model import Corridor
from gcs.planning.extrema import (
    critical_points,
    grid_local_maxima,
    max_humps,
    max_on_unit_interval,
    polyval_rows,
    product_rows,
    refine_max,
    sampling_slack,
    unit_grid,
)
from gcs.planning.hermite import (
    coefficients_from_hermite,
    hermite_gram,
    hermite_inverse,
    hermite_moments,
    piece_hessians,
)
from gcs.planning.polynomial import FloatArray, PiecewisePolynomial

TOLERANCE_M = 1e-3
MAX_ROUNDS = 12
REFINE_STEPS = 2  # iterative refinement of the P solves in the active-set method
_OCTAGON_APOTHEM = math.cos(math.pi / 8)  # inscribed regular octagon: inside the true tube
_USABLE_STATUS = ("solved", "solved inaccurate", "maximum iterations reached")
_OSQP_ERRORS: tuple[type[Exception], ...] = (
    getattr(getattr(osqp, "interface", None), "OSQPException", ValueError),
)
_OSQP_SETTINGS = {
    "eps_abs": 1e-3,  # ADMM only has to name the active set; the active-set method finishes exactly
    "eps_rel": 1e-3,
    "max_iter": 1000,
    "polishing": False,  # the active-set step finishes exactly (OSQP's polish also prints when idle)
    "verbose": False,
    "adaptive_rho": True,
    "sigma": 1e-13,
}


@dataclass(frozen=True)
class SegmentSpec:
    """What constrains one segment.

    corridor : where it must stay (None: anywhere); ``samples`` — the corridor is imposed at the virtual
    waypoints ``j / samples`` of the segment (j = 1..samples-1), before the continuous-time check.
    guide_weight : β of the guide (0: none); ``pieces`` — polynomial pieces between virtual waypoints
    (the paper's virtual polynomials); 1 keeps one polynomial per segment, as in the unguided problem.
    """

    corridor: Corridor | None = None
    guide_weight: float = 0.0
    pieces: int = 1
    samples: int = 1
    name: str = ""  # for messages: "segment 2 (waypoints[2] to waypoints[3])"; "" names it by its index


@dataclass(frozen=True)
class CorridorReport:
    """What the constrained solve did, and the verified result."""

    solver: str  # "direct" (no inequalities) or "osqp"
    solves: int
    osqp_iterations: int
    constraint_rows: int
    pieces: int
    max_violation_m: float  # verified in continuous time over every corridor segment; 0 when inside
    worst_segment: int | None
    guide_weights: tuple[float, ...]
    active_set_iterations: int = 0  # KKT solves of the exact active-set finish, over all solves


@dataclass(frozen=True)
class _Layout:
    knot_t: FloatArray  # (K+1,) s
    tau: FloatArray  # (K,) s, piece durations
    seg: np.ndarray  # (K,) segment of each piece
    frac0: FloatArray  # (K,) segment fraction at each piece start
    dfrac: FloatArray  # (K,) segment fraction spanned by each piece
    h: int


def _layout(times: FloatArray, specs: list[SegmentSpec], h: int, t_unit: float = 1.0) -> _Layout:
    """Pieces of every segment; ``knot_t`` in s, ``tau`` in units of ``t_unit``.

    The piece durations are the differences of the knot times as stored (not the nominal T/pieces): the
    trajectory is evaluated with those, and at t = 1e4 s a nominal duration differs from them by an ulp of
    t — 1e-8 of a 1e-4 s piece, a velocity jump of that much (scripts/planner_robustness.py).
    """
    samples = np.array([max(1, s.pieces) for s in specs])
    seg = np.repeat(np.arange(len(specs)), samples)
    starts = np.concatenate([[0], np.cumsum(samples)[:-1]])
    local = np.arange(seg.size) - starts[seg]
    frac0 = local / samples[seg]
    dfrac = 1.0 / samples[seg]
    durations = np.diff(times)
    knot_t = np.concatenate([times[seg] + durations[seg] * frac0, times[-1:]])
    tau = np.diff(knot_t) / t_unit
    return _Layout(knot_t, tau, seg, frac0, dfrac, h)


def plan_corridor(
    times: FloatArray,
    pos: FloatArray,
    stops: np.ndarray,
    order: int,
    specs: list[SegmentSpec],
    *,
    tolerance_m: float = TOLERANCE_M,
    max_rounds: int = MAX_ROUNDS,
) -> tuple[list[PiecewisePolynomial], CorridorReport]:
    """Minimum-``order`` trajectory through ``pos`` (n+1, 3) at ``times`` with per-segment ``specs``.

    Returns the three position axes and the report. Raises :class:`InfeasibleTrajectory` when a segment
    cannot be kept inside its corridor, :class:`PlanningError` when the solver fails.

    The problem is solved in normalised units — time divided by the geometric mean of the segment times,
    positions relative to the first waypoint — and mapped back exactly: the optimum is invariant under a
    uniform time stretch (every cost term scales by the same power of it) and under translation, and the
    piece coefficients are in normalised local time already. The solver's tolerances are then meaningful
    whatever the mission's scale: time-scaled by 1e7 for a tight jerk limit, the scaled rows of a raw
    solve fell below the active-set tolerances, and a corridor the unscaled plan met was refused
    (scripts/planner_robustness.py).
    """
    n = times.size - 1
    if len(specs) != n:
        raise ValueError(f"{len(specs)} segment specs for {n} segments")
    times = np.asarray(times, dtype=float)
    pos = np.asarray(pos, dtype=float)
    durations = np.diff(times)
    if n < 1 or not np.all(np.isfinite(durations)) or np.any(durations <= 0):
        raise PlanningError("every segment needs a positive, finite duration")
    t_ref = float(np.exp(np.mean(np.log(durations))))
    origin = pos[0].copy()
    specs_n = [replace(s, corridor=_shifted(s.corridor, origin)) for s in specs]
    axes_n, report = _plan_normalised(
        times, pos - origin, stops, order, specs_n, tolerance_m, max_rounds, t_ref
    )
    first = np.concatenate([[0], np.cumsum([max(1, s.pieces) for s in specs])[:-1]])  # piece at each waypoint
    axes = []
    for a, ax in enumerate(axes_n):
        coeffs = ax.coeffs.copy()
        coeffs[:, 0] += origin[a]
        coeffs[first, 0] = pos[:-1, a]  # a waypoint's own piece starts on it exactly
        axes.append(PiecewisePolynomial(ax.breaks, coeffs))
    return axes, report


def _shifted(corridor: Corridor | None, origin: FloatArray) -> Corridor | None:
    """``corridor`` in coordinates relative to ``origin`` (a tube is relative to its waypoints already)."""
    if corridor is None or corridor.box is None:
        return corridor
    x, y, z = (
        None if b is None else (b[0] - float(o), b[1] - float(o))
        for b, o in zip(corridor.box, origin, strict=True)
    )
    return replace(corridor, box=(x, y, z))


def _plan_normalised(
    times: FloatArray,
    pos: FloatArray,
    stops: np.ndarray,
    order: int,
    specs: list[SegmentSpec],
    tolerance_m: float,
    max_rounds: int,
    t_unit: float = 1.0,
) -> tuple[list[PiecewisePolynomial], CorridorReport]:
    """:func:`plan_corridor` with positions relative to the first waypoint; ``times`` in s, solved in units
    of ``t_unit`` s (the returned axes have the knot times in s)."""
    guiding = any(s.guide_weight > 0 for s in specs)
    h = max(order, 3) if guiding else order
    lay = _layout(times, specs, h, t_unit)
    n_knots = lay.knot_t.size
    size = n_knots * h
    a_inv = hermite_inverse(h)

    # Knot variables (knot, derivative), per axis. Fixed: positions at real waypoints; rest at the ends and
    # at stops (derivatives 1..r-1 zero).
    real = np.zeros(n_knots, dtype=bool)
    real_idx = np.concatenate([[0], np.cumsum([max(1, s.pieces) for s in specs])])
    real[real_idx] = True
    fixed = np.zeros((n_knots, h), dtype=bool)
    fixed[real, 0] = True
    rest = np.zeros(n_knots, dtype=bool)
    rest[[0, -1]] = True
    rest[real_idx[np.asarray(stops, dtype=bool)]] = True
    fixed[rest, 1:order] = True
    x_fixed = np.zeros((n_knots, h, 3))
    x_fixed[real_idx, 0, :] = pos

    # Quadratic: derivative cost + guide, identical for the three axes.
    g = piece_hessians(lay.tau, hermite_gram(h, order), 1 - 2 * order)
    durations = np.diff(times) / t_unit
    beta = np.array([s.guide_weight for s in specs])
    # Dimensionless β: a deviation of one segment length, held over the segment, costs β times the
    # segment's own rest-to-rest derivative cost (C_r D² / T^(2r-1), C_r = 12, 720, 100800).
    c_r = float(hermite_gram(order, order)[order, order])
    w_guide = beta[lay.seg] * c_r * durations[lay.seg] ** (-2.0 * order)
    if guiding:
        g = g + w_guide[:, None, None] * piece_hessians(lay.tau, hermite_gram(h, 0), 1)
    k_full = _assemble(g, h, n_knots)

    # Linear term of the guide: -2 w τ e^T M [l0, l1] per axis, with e = S x (S = diag(τ^k)).
    lin = np.zeros((n_knots, h, 3))
    if guiding:
        line0 = pos[lay.seg] + (pos[lay.seg + 1] - pos[lay.seg]) * lay.frac0[:, None]  # (K, 3)
        line1 = (pos[lay.seg + 1] - pos[lay.seg]) * lay.dfrac[:, None]
        mom = hermite_moments(h)  # (2h, 2)
        m_l = mom[None, :, 0, None] * line0[:, None, :] + mom[None, :, 1, None] * line1[:, None, :]
        scale = lay.tau[:, None] ** np.tile(np.arange(h), 2)[None, :]  # (K, 2h)
        contrib = -2.0 * (w_guide * lay.tau)[:, None, None] * scale[:, :, None] * m_l  # (K, 2h, 3)
        lin[:-1] += contrib[:, :h]
        lin[1:] += contrib[:, h:]

    free = ~fixed.reshape(-1)
    free_idx = np.flatnonzero(free)
    n_free = free_idx.size
    k_ff = k_full[free_idx][:, free_idx].tocsc()
    k_fc = k_full[free_idx][:, np.flatnonzero(~free)]
    xc = x_fixed.reshape(size, 3)[~free]  # (n_fixed, 3)
    # J = x^T K x + lin^T x  →  gradient in the free variables: 2 K_ff z + (2 K_fc xc + lin_f).
    q_axes = 2.0 * (k_fc @ xc) + lin.reshape(size, 3)[free]  # (n_free, 3)
    diag = k_ff.diagonal()
    if np.any(diag <= 0) or not np.all(np.isfinite(diag)):
        raise PlanningError("corridor problem is degenerate (segment times out of range)")
    d = 1.0 / np.sqrt(diag)
    dmat = scipy.sparse.diags(d)
    p_scaled = (dmat @ k_ff @ dmat).tocsc()

    def knots_from(z_axes: FloatArray) -> FloatArray:
        x = x_fixed.reshape(size, 3).copy()
        x[free] = z_axes
        return x.reshape(n_knots, h, 3)

    corridor_segments = [i for i, s in enumerate(specs) if s.corridor is not None]
    lu = _factorise(p_scaled)
    y_free = lu.solve(-0.5 * (q_axes * d[:, None]))  # the unconstrained optimum, exact
    if not corridor_segments:
        knots = knots_from(y_free * d[:, None])
        axes = _axes(knots, lay, a_inv)
        report = CorridorReport("direct", 1, 0, 0, lay.tau.size, 0.0, None, tuple(float(b) for b in beta), 0)
        return axes, report

    # Inequalities: rows of (piece, s, normal, lower, upper) in physical terms.
    geo = _geometry(lay, specs, pos)
    rows = _initial_rows(lay, geo, specs)
    p_block = scipy.sparse.block_diag([p_scaled] * 3, format="csc")
    q_block = np.concatenate([q_axes[:, a] * d for a in range(3)])
    beta_t = tuple(float(b) for b in beta)
    iterations = 0
    solves = 0
    steps_total = 0
    x_free = y_free.T.reshape(-1)
    working: tuple[np.ndarray, np.ndarray] | None = None
    solver_name = "osqp"
    worst, worst_seg = 0.0, None
    for _round in range(max_rounds + 1):
        a_mat, lo, hi = _constraint_matrix(rows, lay, a_inv, free, x_fixed, d, n_free)
        solves += 1
        ax_free = a_mat @ x_free
        if _round == 0 and _inside(ax_free, lo, hi):
            # The unconstrained optimum already meets every sampled row: it is the QP's optimum.
            x_opt, solver_name = x_free, "direct"
            working = (np.zeros(lo.size, dtype=bool), np.zeros(lo.size, dtype=bool))
        else:
            if working is None:
                # ADMM converges slowly on minimum-snap objectives split into short pieces (condition
                # numbers grow like pieces^8), but its iterate names the active set long before it is
                # accurate; an exact active-set method started there finishes with direct KKT solves.
                try:
                    with _c_stdout_silenced():  # OSQP's C code prints its errors to stdout (breaks --json)
                        solver = osqp.OSQP()
                        solver.setup(P=scipy.sparse.triu(2.0 * p_block, format="csc"), q=q_block, A=a_mat,
                                     l=lo, u=hi, **_OSQP_SETTINGS)  # fmt: skip
                        res = solver.solve(raise_error=False)
                except _OSQP_ERRORS:
                    # Setup refuses P (error 4: non-convex — indefinite in double precision): as below.
                    raise PlanningError(_lost_accuracy(times)) from None
                iterations += int(res.info.iter)
                status = str(res.info.status)
                start_up = np.zeros(lo.size, dtype=bool)
                start_lo = np.zeros(lo.size, dtype=bool)
                if status == "problem non convex":
                    # The Hessian is positive definite in exact arithmetic; OSQP's factorisation found it
                    # indefinite, so no solver in double precision will do better on it.
                    raise PlanningError(_lost_accuracy(times))
                usable = status in _USABLE_STATUS and res.y is not None and np.all(np.isfinite(res.y))
                if usable:
                    y_dual = np.asarray(res.y)
                    y_scale = max(float(np.max(np.abs(y_dual))), 1e-300)
                    ranked = np.argsort(-np.abs(y_dual))
                    ranked = ranked[np.abs(y_dual[ranked]) > 1e-6 * y_scale]
                    _admit(ranked, start_up, start_lo, y_dual > 0, a_mat.tocsr(), p_block.shape[0] - 1)
                # Otherwise (OSQP failed: "Failed rho update" on badly scaled problems) the active-set method
                # starts from the empty working set — the unconstrained optimum is dual feasible — and still
                # finishes exactly, or proves the rows inconsistent. OSQP only ever names a starting set.
            else:
                # A re-solve after the continuous-time check: the last working set, and the rows just added.
                grow = lo.size - working[0].size
                start_up = np.concatenate([working[0], np.zeros(grow, dtype=bool)])
                start_lo = np.concatenate([working[1], np.zeros(grow, dtype=bool)])
            try:
                x_opt, steps, working = _active_set(
                    p_block, q_block, a_mat.tocsr(), lo, hi, start_up, start_lo, lu
                )
            except _Breakdown:
                raise PlanningError(_lost_accuracy(times)) from None
            steps_total += steps
        knots = knots_from(x_opt.reshape(3, n_free).T * d[:, None])
        axes = _axes(knots, lay, a_inv)
        worst, worst_seg, new_rows = _verify(axes, lay, geo, tolerance_m)
        if new_rows is None:
            report = CorridorReport(
                solver_name, solves, iterations, int(a_mat.shape[0]), lay.tau.size, max(worst, 0.0),
                worst_seg if worst > 0 else None, beta_t, steps_total,
            )  # fmt: skip
            return axes, report
        rows = rows.extend(new_rows)
        if solver_name == "direct":
            solver_name = "osqp"
            working = None
    named = specs[worst_seg].name if worst_seg is not None else ""
    raise InfeasibleTrajectory(
        f"{named or f'segment {worst_seg}'} cannot be kept inside its corridor: after {solves} solves the "
        f"trajectory still leaves it by {worst * 1e3:.1f} mm (tolerance {tolerance_m * 1e3:.1f} mm); widen "
        "the corridor, add samples or give the segment more time"
    )


@contextlib.contextmanager
def _c_stdout_silenced() -> Iterator[None]:
    """Send what C code writes to file descriptor 1 to /dev/null for the duration (Python's own
    ``sys.stdout`` is flushed first and is unaffected afterwards). Not for use while other threads print."""
    fd = 1  # C code writes to the file descriptor, whatever Python's sys.stdout is
    try:
        os.fstat(fd)
    except OSError:  # no stdout at all: nothing to silence
        yield
        return
    sys.stdout.flush()
    _flush_c_streams()
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        _flush_c_streams()  # C stdio buffers what it printed (fully, into a pipe): out before fd 1 returns
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


def _flush_c_streams() -> None:
    """fflush(NULL): write out every C stdio buffer (where the C runtime can be reached)."""
    with contextlib.suppress(OSError, AttributeError, TypeError):
        ctypes.CDLL(None).fflush(None)


def _inside(ax: FloatArray, lo: FloatArray, hi: FloatArray) -> bool:
    slack = 1e-9 * (1.0 + np.abs(ax))
    return bool(np.all(ax >= lo - slack) and np.all(ax <= hi + slack))


def _spd_solve(mat: FloatArray, rhs: FloatArray) -> FloatArray:
    """Solve with a symmetric positive-definite matrix (a Schur complement of independent rows)."""
    try:
        return np.asarray(scipy.linalg.cho_solve(scipy.linalg.cho_factor(mat, check_finite=False), rhs))
    except np.linalg.LinAlgError:
        return np.asarray(np.linalg.solve(mat, rhs))


def _lost_accuracy(times: FloatArray) -> str:
    seconds = np.diff(times)
    return (
        "corridor QP lost accuracy (the corridor itself always admits the straight path): segment times "
        f"from {seconds.min():.3g} s to {seconds.max():.3g} s ask for derivatives too far apart in size; "
        "give the short segments more time, add stops or widen the corridor"
    )


class _BandedCholesky:
    """A banded Cholesky factorisation with SuperLU's ``solve`` and ``shape``: P is banded (each piece
    couples the variables of two knots), and LAPACK's banded solves are one sequential sweep each, where
    SuperLU's supernodal solves call threaded BLAS on tiny blocks — seconds lost to thread start-up and
    contention over the hundreds of solves of an active-set run on a busy 2-core machine."""

    def __init__(self, factor: FloatArray, n: int) -> None:
        self.factor = factor
        self.shape = (n, n)

    def solve(self, rhs: FloatArray) -> FloatArray:
        return np.asarray(scipy.linalg.cho_solve_banded((self.factor, True), rhs, check_finite=False))


_Factor: TypeAlias = _BandedCholesky | scipy.sparse.linalg.SuperLU


def _factorise(p: scipy.sparse.csc_matrix) -> _Factor:
    """P (symmetric positive definite, banded) factorised: banded Cholesky, SuperLU where that fails."""
    coo = p.tocoo()
    lower = coo.row >= coo.col
    rows, cols, vals = coo.row[lower], coo.col[lower], coo.data[lower]
    band = int(np.max(rows - cols)) if rows.size else 0
    n = p.shape[0]
    if band < 64:
        ab = np.zeros((band + 1, n))
        np.add.at(ab, (rows - cols, cols), vals)
        try:
            return _BandedCholesky(scipy.linalg.cholesky_banded(ab, lower=True, check_finite=False), n)
        except np.linalg.LinAlgError:
            pass
    return scipy.sparse.linalg.splu(p)


class _Breakdown(Exception):
    """The active-set method lost accuracy (ill-conditioned KKT system)."""


class _KKT:
    """Solves ``[2P A_W^T; A_W 0] [p; λ] = [-g; r]`` for working sets W through the Schur complement.

    P is block-diagonal (one identical block per axis) and factorised once (``block_lu``); the columns
    ``(2P)^-1 a_i^T`` are computed once per row and cached, so a step costs a few sparse back-solves and a
    dense solve of size |W| instead of a new factorisation of the whole KKT matrix.
    """

    def __init__(
        self,
        block_lu: _Factor,
        a_mat: scipy.sparse.csr_matrix,
        block: scipy.sparse.csc_matrix | None = None,
    ) -> None:
        self.lu = block_lu
        self.block = block
        self.a_mat = a_mat
        self.m = block_lu.shape[0]
        self.n = 3 * self.m
        self.cache: dict[int, FloatArray] = {}

    def p_inv(self, v: FloatArray) -> FloatArray:
        """(2P)^-1 v for v (3m,) or (3m, k), with iterative refinement when P itself is known.

        Segment times far apart (1e-3 s next to 1e4 s) leave P ill-conditioned even after Jacobi scaling;
        two refinement steps on the residual keep the solves — and the active-set method's curvature
        tests built on them — accurate to what the conditioning allows.
        """
        mat = v.reshape(3, self.m, -1)
        k = mat.shape[2]
        # The three axes share the block: one solve with their right-hand sides side by side.
        rhs = np.ascontiguousarray(mat.transpose(1, 0, 2).reshape(self.m, 3 * k))
        x = self.lu.solve(rhs)
        if self.block is not None:
            for _ in range(REFINE_STEPS):
                x = x + self.lu.solve(np.ascontiguousarray(rhs - self.block @ x))
        return (0.5 * x.reshape(self.m, 3, k).transpose(1, 0, 2)).reshape(v.shape)

    def columns(self, rows: np.ndarray) -> FloatArray:
        missing = [int(r) for r in rows if int(r) not in self.cache]
        if missing:
            solved = self.p_inv(self.a_mat[missing].toarray().T)
            for j, r in enumerate(missing):
                self.cache[r] = solved[:, j]
        return np.stack([self.cache[int(r)] for r in rows], axis=1) if rows.size else np.zeros((self.n, 0))

    def solve(
        self, rows: np.ndarray, rhs_top: FloatArray, rhs_rows: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        x0 = self.p_inv(rhs_top)
        if rows.size == 0:
            return x0, np.zeros(0)
        y = self.columns(rows)  # (n, |W|)
        a_w = self.a_mat[rows]
        schur = np.asarray(a_w @ y)  # A_W (2P)^-1 A_W^T, SPD when the rows are independent
        lam = _spd_solve(schur, a_w @ x0 - rhs_rows)
        return x0 - y @ lam, lam


def _active_set(
    p_block: scipy.sparse.csc_matrix,
    q: FloatArray,
    a_mat: scipy.sparse.csr_matrix,
    lo: FloatArray,
    hi: FloatArray,
    upper: np.ndarray,
    lower: np.ndarray,
    block_lu: _Factor,
    max_iter: int = 20000,
) -> tuple[FloatArray, int, tuple[np.ndarray, np.ndarray]]:
    """Exact solution of ``min ½xᵀ(2P)x + qᵀx, lo ≤ Ax ≤ hi`` by the dual active-set method.

    Goldfarb & Idnani (1983): from a dual-feasible point — the minimiser on a working set whose multipliers
    all have the right sign — add the most violated row, moving primal and dual variables together and
    dropping any working row whose multiplier would change sign, until every row holds. Started from the
    working set OSQP's iterate names (or the previous round's), it needs a handful of steps; each is a
    Schur-complement solve with the factorisation of P (:class:`_KKT`). Rows are oriented as
    ``n·x ≤ b``: ``a`` for an upper bound, ``-a`` for a lower one; multipliers are ≥ 0.
    Returns (x, steps, final working set as (at upper, at lower) masks).
    """
    m = block_lu.shape[0]
    kkt = _KKT(block_lu, a_mat, p_block[:m, :m].tocsc())
    upper = upper.copy()
    lower = lower.copy()
    steps = 0

    def solve_on(work_up: np.ndarray, work_lo: np.ndarray) -> tuple[FloatArray, np.ndarray, FloatArray]:
        rows = np.flatnonzero(work_up | work_lo)
        rhs = np.where(work_up[rows], hi[rows], lo[rows])
        x, lam = kkt.solve(rows, -q, rhs)
        # λ from the KKT system multiplies +a; for a lower-bound row the oriented multiplier is -λ.
        return x, rows, np.where(work_up[rows], lam, -lam)

    # Dual feasibility of the starting working set: drop every row with a negative multiplier, and repeat
    # until none is left. (Dropping one row per solve costs a Schur factorisation per row: with a poor
    # guess from OSQP — hundreds of wrong-sign rows among 700 — that was minutes; any dual-feasible subset
    # is a valid start, the method adds back what is needed.)
    while True:
        try:
            x, rows, mult = solve_on(upper, lower)
        except np.linalg.LinAlgError:
            upper[:] = lower[:] = False
            x, rows, mult = solve_on(upper, lower)
        steps += 1
        if mult.size == 0 or mult.min() >= 0:
            break
        wrong = rows[mult < 0]
        upper[wrong] = lower[wrong] = False

    ws = _WorkingSet(kkt, a_mat, rows, np.where(upper[rows], 1.0, -1.0), mult)
    for _ in range(max_iter):
        ax = a_mat @ x
        v_hi = np.where(upper | lower, -np.inf, ax - hi)
        v_lo = np.where(upper | lower, -np.inf, lo - ax)
        tol = 1e-9 * (1.0 + np.abs(ax))
        i_hi, i_lo = int(np.argmax(v_hi - tol)), int(np.argmax(v_lo - tol))
        if v_hi[i_hi] <= tol[i_hi] and v_lo[i_lo] <= tol[i_lo]:
            return x, steps, (upper, lower)
        if v_hi[i_hi] - tol[i_hi] >= v_lo[i_lo] - tol[i_lo]:
            row, sign = i_hi, 1.0
        else:
            row, sign = i_lo, -1.0
        lo_i, hi_i = a_mat.indptr[row], a_mat.indptr[row + 1]
        n_idx = a_mat.indices[lo_i:hi_i]
        n_val = sign * a_mat.data[lo_i:hi_i]  # the oriented row n, sparse: one piece's variables
        b_row = hi[row] if sign > 0 else -lo[row]
        hn = sign * kkt.columns(np.array([row]))[:, 0]  # H^-1 n, cached: it is the row's column once added
        n_hn = float(n_val @ hn[n_idx])
        abs_n_hn = float(np.abs(n_val) @ np.abs(hn[n_idx]))
        lam_p = 0.0
        while True:
            steps += 1
            if steps > max_iter:
                raise PlanningError(
                    f"corridor QP: the dual active-set method did not finish in {max_iter} steps"
                )
            # Primal direction z and dual step r for adding n: z = H^-1 (n - N^T r), r = S^-1 N H^-1 n, with
            # N H^-1 n = Y^T n (Y = H^-1 N^T, H symmetric) read at n's few variables.
            size = ws.size
            y = ws.y[:, :size]
            nw_hn = y[n_idx].T @ n_val if size else np.zeros(0)
            if size:
                try:
                    r = _spd_solve(ws.schur[:size, :size], nw_hn)
                except np.linalg.LinAlgError:
                    raise _Breakdown("singular working set") from None  # rows are admitted independent
                z = hn - y @ r
            else:
                r = np.zeros(0)
                z = hn
            mult = ws.lam[:size]
            pos = r > 1e-14 * max(1.0, float(np.max(np.abs(r)))) if r.size else np.zeros(0, dtype=bool)
            t1, j_drop = math.inf, -1
            if pos.any():
                ratios = np.where(pos, mult / np.where(pos, r, 1.0), np.inf)
                j_drop = int(np.argmin(ratios))
                t1 = float(ratios[j_drop])
            nz = float(n_val @ z[n_idx])
            slack = float(n_val @ x[n_idx]) - b_row  # > 0: still violated
            t2 = slack / nz if nz > 1e-14 * (1.0 + abs_n_hn) else math.inf
            if not math.isfinite(t1) and not math.isfinite(t2):
                # The sampled rows always admit the straight path at rest at every knot (boxes hold their
                # waypoints, tubes their segment, cuts are inset at most half the width), so this
                # "infeasibility" is the solve losing accuracy, not the corridor.
                raise _Breakdown("the active-set method found no step")
            t = min(t1, t2)
            x = x - t * z  # z is zero when n depends on the working set: a pure dual step
            ws.lam[:size] -= t * r
            lam_p += t
            if t2 <= t1:
                if sign > 0:
                    upper[row] = True
                else:
                    lower[row] = True
                ws.add(row, hn, nw_hn, n_hn, lam_p)
                break
            dropped = ws.drop(j_drop)
            upper[dropped] = lower[dropped] = False
    raise PlanningError(f"corridor QP: the dual active-set method did not finish in {max_iter} steps")


class _WorkingSet:
    """The working rows of :func:`_active_set` with what each step reuses: the columns ``Y = H^-1 N^T`` of
    the oriented rows ``N`` and the Schur complement ``S = N Y``, grown by one row and column when a row
    is added and shrunk (the last slot moved into the freed one) when one is dropped, instead of stacked
    and multiplied again at every step; ``lam`` the rows' multipliers."""

    def __init__(
        self, kkt: _KKT, a_mat: scipy.sparse.csr_matrix, rows: np.ndarray, orient: FloatArray, lam: FloatArray
    ) -> None:
        cap = max(16, 2 * rows.size)
        self.rows = np.zeros(cap, dtype=np.int64)
        self.y = np.zeros((kkt.n, cap))
        self.schur = np.zeros((cap, cap))
        self.lam = np.zeros(cap)
        self.size = int(rows.size)
        if rows.size:
            y = kkt.columns(rows) * orient[None, :]
            n_w = a_mat[rows].multiply(orient[:, None]).tocsr()
            self.rows[: rows.size] = rows
            self.y[:, : rows.size] = y
            self.schur[: rows.size, : rows.size] = np.asarray(n_w @ y)
            self.lam[: rows.size] = lam

    def add(self, row: int, hn: FloatArray, s_col: FloatArray, s_diag: float, lam: float) -> None:
        """Add ``row`` with its oriented column ``hn``, its Schur row ``s_col`` and diagonal, multiplier."""
        k = self.size
        if k == self.rows.size:
            cap = 2 * k
            self.rows = np.concatenate([self.rows, np.zeros(k, dtype=np.int64)])
            self.y = np.concatenate([self.y, np.zeros((self.y.shape[0], k))], axis=1)
            schur = np.zeros((cap, cap))
            schur[:k, :k] = self.schur
            self.schur = schur
            self.lam = np.concatenate([self.lam, np.zeros(k)])
        self.rows[k] = row
        self.y[:, k] = hn
        self.schur[k, :k] = s_col
        self.schur[:k, k] = s_col
        self.schur[k, k] = s_diag
        self.lam[k] = lam
        self.size = k + 1

    def drop(self, slot: int) -> int:
        """Remove the row in ``slot``; returns the row."""
        row = int(self.rows[slot])
        last = self.size - 1
        if slot != last:
            self.rows[slot] = self.rows[last]
            self.y[:, slot] = self.y[:, last]
            self.schur[slot, :last] = self.schur[last, :last]
            self.schur[:last, slot] = self.schur[:last, last]
            self.schur[slot, slot] = self.schur[last, last]
            self.lam[slot] = self.lam[last]
        self.size = last
        return row


def _admit(
    order: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    at_upper: np.ndarray,
    a_mat: scipy.sparse.csr_matrix,
    capacity: int,
    limit: int | None = None,
) -> int:
    """Activate rows of ``order`` in turn (at most ``limit``), skipping any dependent on the active ones.

    A row acts on the knot data of one piece, so dependence is local: the candidate is tested (by rank)
    against the active rows that share a variable with it. Keeps the KKT matrix of the working set
    non-singular. Returns how many rows were added.
    """
    active = upper | lower
    by_col: dict[int, list[int]] = {}
    for r in np.flatnonzero(active):
        for c in a_mat.indices[a_mat.indptr[r] : a_mat.indptr[r + 1]]:
            by_col.setdefault(int(c), []).append(int(r))
    count = int(np.count_nonzero(active))
    added = 0
    for row in order:
        if count >= capacity or (limit is not None and added >= limit):
            break
        row = int(row)
        cols = a_mat.indices[a_mat.indptr[row] : a_mat.indptr[row + 1]]
        near = sorted({r for c in cols for r in by_col.get(int(c), ())})
        if near:
            block = a_mat[[*near, row]]
            used = np.unique(block.indices)
            dense = block[:, used].toarray()
            scale = float(np.max(np.abs(dense))) or 1.0
            if np.linalg.matrix_rank(dense / scale, tol=1e-9) <= len(near):
                continue
        upper[row] = bool(at_upper[row])
        lower[row] = not bool(at_upper[row])
        active[row] = True
        for c in cols:
            by_col.setdefault(int(c), []).append(row)
        count += 1
        added += 1
    return added


def _assemble(g: FloatArray, h: int, n_knots: int) -> scipy.sparse.csr_matrix:
    """Sum the per-piece (2h, 2h) blocks into the global (n_knots h)² matrix; piece p owns knots p, p+1."""
    k_pieces = g.shape[0]
    m = 2 * h
    base = (np.arange(k_pieces) * h)[:, None, None]
    rows = np.broadcast_to(base + np.arange(m)[None, :, None], g.shape)
    cols = np.broadcast_to(base + np.arange(m)[None, None, :], g.shape)
    size = n_knots * h
    return scipy.sparse.csr_matrix((g.reshape(-1), (rows.reshape(-1), cols.reshape(-1))), shape=(size, size))


def _axes(knots: FloatArray, lay: _Layout, a_inv: FloatArray) -> list[PiecewisePolynomial]:
    h = lay.h
    scale = lay.tau[:, None] ** np.tile(np.arange(h), 2)[None, :]  # (K, 2h)
    e = np.concatenate([knots[:-1], knots[1:]], axis=1) * scale[:, :, None]  # (K, 2h, 3)
    coeffs = coefficients_from_hermite(a_inv, e)
    return [PiecewisePolynomial(lay.knot_t, coeffs[a]) for a in range(3)]


@dataclass(frozen=True)
class _Rows:
    """Corridor constraint rows ``lower ≤ normal · p(t) ≤ upper`` at local time ``s`` of piece ``piece``.

    All arrays (R, ...).
    """

    piece: np.ndarray
    s: FloatArray
    normal: FloatArray  # (R, 3)
    lower: FloatArray
    upper: FloatArray

    @property
    def size(self) -> int:
        return int(self.piece.size)

    def extend(self, other: _Rows) -> _Rows:
        return _Rows(*(np.concatenate([a, b]) for a, b in zip(self._fields(), other._fields(), strict=True)))

    def _fields(self) -> tuple[np.ndarray, ...]:
        return (self.piece, self.s, self.normal, self.lower, self.upper)

    @staticmethod
    def empty() -> _Rows:
        return _Rows(np.zeros(0, dtype=int), np.zeros(0), np.zeros((0, 3)), np.zeros(0), np.zeros(0))


@dataclass(frozen=True)
class _Geometry:
    """Per-piece corridor geometry, (K, ...) arrays; pieces without a corridor have ``kind`` 0."""

    kind: np.ndarray  # (K,) 0 none, 1 box, 2 tube
    lo: FloatArray  # (K, 3) box bounds (±inf where unbounded)
    hi: FloatArray
    a: FloatArray  # (K, 3) tube start
    d: FloatArray  # (K, 3) tube unit direction (zero for a point-like tube)
    u: FloatArray  # (K, 3) unit normals of the tube (any two orthonormal for a point-like one)
    v: FloatArray
    length: FloatArray  # (K,) tube length, m
    width: FloatArray  # (K,) tube half-width, m


def _tube_frame(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """Unit direction d and two unit normals u, v of the segment a→b, and its length."""
    delta = b - a
    length = float(np.linalg.norm(delta))
    if length < 1e-12:
        return np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), 0.0
    d = delta / length
    helper = np.eye(3)[int(np.argmin(np.abs(d)))]
    u = np.cross(d, helper)
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    return d, u, v, length


def _geometry(lay: _Layout, specs: list[SegmentSpec], pos: FloatArray) -> _Geometry:
    k = lay.tau.size
    kind = np.zeros(k, dtype=int)
    lo = np.full((k, 3), -np.inf)
    hi = np.full((k, 3), np.inf)
    a, d, u, v = (np.zeros((k, 3)) for _ in range(4))
    length = np.zeros(k)
    width = np.zeros(k)
    for i, spec in enumerate(specs):
        c = spec.corridor
        if c is None:
            continue
        mask = lay.seg == i
        if c.box is not None:
            kind[mask] = 1
            for axis, bounds in enumerate(c.box):
                if bounds is not None:
                    lo[mask, axis], hi[mask, axis] = bounds
        else:
            assert c.width_m is not None
            kind[mask] = 2
            di, ui, vi, li = _tube_frame(pos[i], pos[i + 1])
            a[mask], d[mask], u[mask], v[mask] = pos[i], di, ui, vi
            length[mask], width[mask] = li, c.width_m
    return _Geometry(kind, lo, hi, a, d, u, v, length, width)


def _rows_at(piece: np.ndarray, s: FloatArray, geo: _Geometry) -> _Rows:
    """The sampled corridor rows at (piece, s) points: box bounds; for a tube, the inscribed octagon around
    the segment and bounds along it, a half-width past each end (the tube's end caps are rounded: where a
    piece leaves them, the continuous-time check adds the tangent plane there)."""
    parts = [_Rows.empty()]
    box = geo.kind[piece] == 1
    for axis in range(3):
        sel = box & (np.isfinite(geo.lo[piece, axis]) | np.isfinite(geo.hi[piece, axis]))
        if sel.any():
            p_sel = piece[sel]
            normal = np.zeros((p_sel.size, 3))
            normal[:, axis] = 1.0
            parts.append(_Rows(p_sel, s[sel], normal, geo.lo[p_sel, axis], geo.hi[p_sel, axis]))
    tube = geo.kind[piece] == 2
    line = tube & (geo.length[piece] > 0)
    if line.any():
        p_sel, s_sel = piece[line], s[line]
        a, w = geo.a[p_sel], geo.width[p_sel]
        for j in range(4):
            theta = j * math.pi / 4
            nrm = math.cos(theta) * geo.u[p_sel] + math.sin(theta) * geo.v[p_sel]
            c = np.einsum("rx,rx->r", nrm, a)
            parts.append(_Rows(p_sel, s_sel, nrm, c - w * _OCTAGON_APOTHEM, c + w * _OCTAGON_APOTHEM))
        c = np.einsum("rx,rx->r", geo.d[p_sel], a)
        parts.append(_Rows(p_sel, s_sel, geo.d[p_sel], c - w, c + geo.length[p_sel] + w))
    point = tube & (geo.length[piece] == 0)
    if point.any():
        p_sel, s_sel = piece[point], s[point]
        half = geo.width[p_sel] / math.sqrt(3.0)  # inscribed cube of the ball
        for axis in range(3):
            normal = np.zeros((p_sel.size, 3))
            normal[:, axis] = 1.0
            c = geo.a[p_sel, axis]
            parts.append(_Rows(p_sel, s_sel, normal, c - half, c + half))
    out = parts[0]
    for part in parts[1:]:
        out = out.extend(part)
    return out


def _initial_rows(lay: _Layout, geo: _Geometry, specs: list[SegmentSpec]) -> _Rows:
    """Corridor rows at the virtual waypoints ``j / samples`` of every corridor segment."""
    first_piece = np.concatenate([[0], np.cumsum([max(1, s.pieces) for s in specs])])
    pieces_l, s_l = [], []
    for i, spec in enumerate(specs):
        if spec.corridor is None or spec.samples < 2:
            continue
        n_pieces = max(1, spec.pieces)
        f = np.arange(1, spec.samples) / spec.samples * n_pieces  # position in pieces
        k = np.minimum(np.floor(f).astype(int), n_pieces - 1)
        pieces_l.append(first_piece[i] + k)
        s_l.append(f - k)
    if not pieces_l:
        return _Rows.empty()
    return _rows_at(np.concatenate(pieces_l), np.concatenate(s_l), geo)


def _constraint_matrix(
    rows_in: _Rows,
    lay: _Layout,
    a_inv: FloatArray,
    free: np.ndarray,
    x_fixed: FloatArray,
    d_scale: FloatArray,
    n_free: int,
) -> tuple[scipy.sparse.csc_matrix, FloatArray, FloatArray]:
    """OSQP's ``A, l, u`` in the scaled free variables (axis-major), rows normalised."""
    h = lay.h
    m = 2 * h
    piece, s, normal = rows_in.piece, rows_in.s, rows_in.normal
    lower, upper = rows_in.lower, rows_in.upper
    n_rows = piece.size
    # value(s) = m(s)^T A_inv S e: weight of each of the piece's 2h knot variables.
    mono = s[:, None] ** np.arange(m)[None, :]  # (R, 2h)
    scale = lay.tau[piece][:, None] ** np.tile(np.arange(h), 2)[None, :]
    wts = (mono @ a_inv) * scale  # (R, 2h)
    var = piece[:, None] * h + np.arange(m)[None, :]  # (R, 2h) knot-major variable index
    free_pos = np.cumsum(free) - 1
    is_free = free[var]
    xf = x_fixed.reshape(-1, 3)
    # Fixed variables move to the bounds.
    const = np.einsum("ra,rax,rx->r", np.where(is_free, 0.0, wts), xf[var], normal)
    rows, cols, vals = [], [], []
    for axis in range(3):
        coef = wts * normal[:, axis : axis + 1]
        mask = is_free & (coef != 0.0)
        r_idx = np.broadcast_to(np.arange(n_rows)[:, None], var.shape)[mask]
        fp = free_pos[var[mask]]
        rows.append(r_idx)
        cols.append(axis * n_free + fp)
        vals.append(coef[mask] * d_scale[fp])
    a_mat = scipy.sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_rows, 3 * n_free)
    )
    norms = np.sqrt(np.asarray(a_mat.multiply(a_mat).sum(axis=1)).reshape(-1))
    norms[norms == 0] = 1.0
    inv = scipy.sparse.diags(1.0 / norms)
    return (inv @ a_mat).tocsc(), (lower - const) / norms, (upper - const) / norms


def _capsule_excess(
    coeffs: FloatArray, a: FloatArray, d: FloatArray, length: FloatArray, width: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """How far each piece gets beyond its tube: the set within ``width`` of the segment a→a+L·d (a capsule).

    coeffs (3, T, m+1) piece polynomials. The squared distance to the segment is, per branch of the
    along-track coordinate α(s): |p−a|² − α² for 0 ≤ α ≤ L, |p−a|² for α < 0, |p−a|² − 2Lα + L² for α > L —
    each a polynomial. It is evaluated on the grid with the branch of each sample, and the best sample is
    refined by Newton on its branch. Returns (excess m, s, outward unit normal, normal · closest point).
    """
    rel = coeffs.copy()
    rel[:, :, 0] -= a.T
    along = np.einsum("tx,xtj->tj", d, rel)  # (T, m+1); zero for a point-like tube
    full = product_rows(rel[0], rel[0]) + product_rows(rel[1], rel[1]) + product_rows(rel[2], rel[2])
    branch_mid = full - product_rows(along, along)
    branch_end = full.copy()
    branch_end[:, : along.shape[1]] -= 2.0 * length[:, None] * along
    branch_end[:, 0] += length**2
    grid = unit_grid()
    n = rel.shape[1]
    g = np.broadcast_to(grid, (n, grid.size))
    alpha = polyval_rows(along, g)
    values = np.where(
        alpha < 0,
        polyval_rows(full, g),
        np.where(alpha > length[:, None], polyval_rows(branch_end, g), polyval_rows(branch_mid, g)),
    )
    best = np.argmax(values, axis=1)
    s_at = grid[best]
    v_best = values[np.arange(n), best]

    def true_sq(s: FloatArray, rows: np.ndarray | slice = slice(None)) -> FloatArray:
        """The squared distance at ``s`` (one per row of ``rows``), on the branch α(s) selects."""
        al = polyval_rows(along[rows], s)
        inside = polyval_rows(branch_mid[rows], s)
        return np.where(al < 0, polyval_rows(full[rows], s),
                        np.where(al > length[rows], polyval_rows(branch_end[rows], s), inside))  # fmt: skip

    # Refine every sampled hump, not only the best sample: nearly equal humps swap order between the grid
    # and the truth (see gcs/planning/extrema.py). Each on all three branches, scored by the true distance:
    # near an end of the segment the hump may sit on another branch than its sample (α changes sign within
    # a grid step), and Newton on the sample's branch would then find a lower point.
    branches = (full, branch_mid, branch_end)
    for start in grid_local_maxima(values, max_humps(full)).T:
        for branch in branches:
            s1 = refine_max(branch, grid[start])
            v1 = true_sq(s1)
            better = v1 > v_best
            v_best, s_at = np.where(better, v1, v_best), np.where(better, s1, s_at)
    # The largest distance is at a critical point of the branch active there (or an end): where the samples
    # cannot certify the piece (inside the tube, or at its refined value), every branch's critical points
    # are candidates too — a narrow hump can fall between two samples. The squared distance is C¹ with a
    # piecewise second derivative bounded by the branches' own, so the sampling certificate holds for it.
    slack = np.max(np.stack([sampling_slack(b) for b in branches]), axis=0)
    upper = np.max(values, axis=1) + slack
    rows = np.flatnonzero((upper > v_best) & (upper > width**2))
    if rows.size:
        for branch in branches:
            for s1 in critical_points(branch[rows]).T:
                v1 = true_sq(s1, rows)
                better = v1 > v_best[rows]
                v_best[rows] = np.where(better, v1, v_best[rows])
                s_at[rows] = np.where(better, s1, s_at[rows])
    dist = np.sqrt(np.maximum(v_best, 0.0))
    point = np.stack([polyval_rows(rel[x], s_at) for x in range(3)], axis=1) + a  # (T, 3)
    alpha_at = np.clip(np.einsum("tx,tx->t", point - a, d), 0.0, length)
    closest = a + alpha_at[:, None] * d
    off = point - closest
    nrm = off / np.maximum(np.linalg.norm(off, axis=1), 1e-12)[:, None]
    return dist - width, s_at, nrm, np.einsum("tx,tx->t", nrm, closest)


def _verify(
    axes: list[PiecewisePolynomial], lay: _Layout, geo: _Geometry, tolerance_m: float
) -> tuple[float, int | None, _Rows | None]:
    """Worst continuous-time violation (m), its segment, and rows to add where it exceeds the tolerance.

    Box: each bounded axis polynomial's extrema. Tube: the largest distance to the segment
    (:func:`_capsule_excess`).
    """
    coeffs = np.stack([ax.coeffs for ax in axes], axis=0)  # (3, K, m+1)
    k = lay.tau.size
    violation = np.full(k, -np.inf)
    where = np.zeros(k)
    normal = np.zeros((k, 3))
    lower = np.full(k, -np.inf)
    upper = np.full(k, np.inf)
    box = np.flatnonzero(geo.kind == 1)
    for axis in range(3):
        for sign, bound in ((1.0, geo.hi[box, axis]), (-1.0, geo.lo[box, axis])):
            ok = np.isfinite(bound)
            if not ok.any():
                continue
            pieces = box[ok]
            # Pieces certified inside the bound need no exact maximum (their violation stays negative).
            vmax, s_at = max_on_unit_interval(sign * coeffs[axis, pieces], only_above=sign * bound[ok])
            v = vmax - sign * bound[ok]
            better = v > violation[pieces]
            p_b = pieces[better]
            violation[p_b], where[p_b] = v[better], s_at[better]
            normal[p_b] = np.eye(3)[axis]
            lower[p_b], upper[p_b] = geo.lo[p_b, axis], geo.hi[p_b, axis]
    tube = np.flatnonzero(geo.kind == 2)
    if tube.size:
        v_t, s_t, n_t, c_t = _capsule_excess(coeffs[:, tube], geo.a[tube], geo.d[tube], geo.length[tube],
                                             geo.width[tube])  # fmt: skip
        violation[tube], where[tube], normal[tube] = v_t, s_t, n_t
        # The supporting plane where the piece left the tube, half the tolerance inside it (never more than
        # half the width inside: the segment itself must stay feasible, or a tube narrower than the
        # tolerance would get rows no trajectory meets).
        inset = np.minimum(0.5 * tolerance_m, 0.5 * geo.width[tube])
        lower[tube], upper[tube] = -np.inf, c_t + geo.width[tube] - inset
    checked = geo.kind > 0
    if not checked.any():
        return 0.0, None, None
    worst_piece = int(np.argmax(np.where(checked, violation, -np.inf)))
    worst = float(violation[worst_piece])
    add = np.flatnonzero(checked & (violation > tolerance_m))
    if add.size == 0:
        return worst, int(lay.seg[worst_piece]), None
    return worst, int(lay.seg[worst_piece]), _Rows(add, where[add], normal[add], lower[add], upper[add])
