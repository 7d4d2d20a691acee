"""Corridor-constrained and guided minimum-derivative trajectories (paper §4.3–4.4).

Every segment with a corridor or a guide is cut into ``samples`` pieces at virtual waypoints (the paper's
sampling points). The unknowns are the Hermite data of every knot — position and derivatives
``0..h-1`` at virtual waypoints, derivatives ``1..h-1`` at real ones — with ``h = r`` (``h = max(r, 3)``
when guiding, so velocity and acceleration stay continuous for every β). In these unknowns:

- the minimum-derivative cost is the exact block-tridiagonal quadratic of :mod:`gcs.planning.minderiv`;
- the guide adds ``β C_r T_i^(-2r) ∫_segment ‖p − ℓ‖² dt`` with ℓ the straight line through the
  segment's waypoints, linear in time (eqs. 51–52: ℓ takes the value λ at each virtual waypoint and has
  slope v); the factor makes β dimensionless: a deviation of one segment length held over the segment costs
  β times the segment's rest-to-rest derivative cost ``C_r D² / T^(2r-1)`` (C_r = 12, 720, 100800);
- the corridor is a set of linear inequalities on positions at sample points (eq. 50 for a box; for a tube
  an inscribed regular octagon around the segment, and bounds along it).

Without inequalities the problem is a sparse SPD linear system (solved directly). With them it is a sparse
QP solved by OSQP on a Jacobi-scaled problem (every variable O(1), so the ADMM converges; polishing on, status
checked). Sampled constraints can be violated between samples, so after every solve the whole trajectory is
checked in continuous time (:mod:`gcs.planning.extrema`); wherever it leaves the corridor by more than the
tolerance, a constraint is added at the worst point of each offending piece and the QP is solved again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse
import scipy.sparse.linalg

from gcs.errors import InfeasibleTrajectory, PlanningError
from gcs.mission.model import Corridor
from gcs.planning.extrema import max_on_unit_interval, product_rows
from gcs.planning.hermite import hermite_gram, hermite_inverse, hermite_moments, piece_hessians
from gcs.planning.polynomial import FloatArray, PiecewisePolynomial

TOLERANCE_M = 1e-3
MAX_ROUNDS = 12
_OCTAGON_APOTHEM = math.cos(math.pi / 8)  # inscribed regular octagon: inside the true tube
_USABLE_STATUS = ("solved", "solved inaccurate", "maximum iterations reached")
_OSQP_SETTINGS = {
    "eps_abs": 1e-4,
    "eps_rel": 1e-4,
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


def _layout(times: FloatArray, specs: list[SegmentSpec], h: int) -> _Layout:
    samples = np.array([max(1, s.pieces) for s in specs])
    seg = np.repeat(np.arange(len(specs)), samples)
    starts = np.concatenate([[0], np.cumsum(samples)[:-1]])
    local = np.arange(seg.size) - starts[seg]
    frac0 = local / samples[seg]
    dfrac = 1.0 / samples[seg]
    durations = np.diff(times)
    knot_t = np.concatenate([times[seg] + durations[seg] * frac0, times[-1:]])
    # Virtual waypoints split a segment into exactly equal pieces: no rounding drift in their durations.
    tau = durations[seg] * dfrac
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
    """
    n = times.size - 1
    if len(specs) != n:
        raise ValueError(f"{len(specs)} segment specs for {n} segments")
    guiding = any(s.guide_weight > 0 for s in specs)
    h = max(order, 3) if guiding else order
    lay = _layout(times, specs, h)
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
    durations = np.diff(times)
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
    lu = scipy.sparse.linalg.splu(p_scaled)
    y_free = lu.solve(-0.5 * (q_axes * d[:, None]))  # the unconstrained optimum, exact
    if not corridor_segments:
        knots = knots_from(y_free * d[:, None])
        axes = _axes(knots, lay, a_inv)
        report = CorridorReport("direct", 1, 0, 0, lay.tau.size, 0.0, None, tuple(float(b) for b in beta), 0)
        return axes, report

    # Inequalities: rows of (piece, s, normal, lower, upper) in physical terms.
    geo = _geometry(lay, specs, pos)
    points = _initial_points(lay, geo, pos, specs)
    p_block = scipy.sparse.block_diag([p_scaled] * 3, format="csc")
    q_block = np.concatenate([q_axes[:, a] * d for a in range(3)])
    iterations = 0
    solves = 0
    polish_steps = 0
    x_feasible = _straight_rest_to_rest(lay, pos, h)[..., :].reshape(size, 3)[free].T.reshape(-1) / np.tile(
        d, 3
    )
    warm: FloatArray | None = None
    for _round in range(max_rounds + 1):
        a_mat, lo, hi = _constraint_matrix(points, lay, a_inv, free, x_fixed, d, n_free)
        groups = np.array([pt.piece * 1e6 + round(pt.s * 1e5) for pt in points])
        normals = np.array([pt.normal for pt in points])
        solver = osqp.OSQP()
        solver.setup(P=scipy.sparse.triu(2.0 * p_block, format="csc"), q=q_block, A=a_mat, l=lo, u=hi,
                     **_OSQP_SETTINGS)  # fmt: skip
        if warm is not None and warm.size == q_block.size:
            solver.warm_start(x=warm)
        solves += 1
        # ADMM converges slowly on minimum-snap objectives split into short pieces (condition numbers grow
        # like pieces^8), but its iterate names the active set long before it is accurate; an exact
        # active-set method started there finishes the job with direct KKT solves.
        res = solver.solve(raise_error=False)
        iterations += int(res.info.iter)
        status = str(res.info.status)
        if status not in _USABLE_STATUS or res.x is None or not np.all(np.isfinite(res.x)):
            raise PlanningError(f"corridor QP failed: OSQP status '{status}'")
        x_opt, steps = _active_set(
            p_block, q_block, a_mat.tocsr(), lo, hi, x_feasible, res.x, res.y, groups, normals
        )
        polish_steps += steps
        warm = x_opt
        y = x_opt.reshape(3, n_free).T
        knots = knots_from(y * d[:, None])
        axes = _axes(knots, lay, a_inv)
        worst, worst_seg, new_points = _verify(axes, lay, geo, pos, tolerance_m)
        if not new_points:
            report = CorridorReport(
                "osqp", solves, iterations, int(a_mat.shape[0]), lay.tau.size, max(worst, 0.0),
                worst_seg if worst > 0 else None, tuple(float(b) for b in beta), polish_steps,
            )  # fmt: skip
            return axes, report
        points.extend(new_points)
    raise InfeasibleTrajectory(
        f"segment {worst_seg} cannot be kept inside its corridor: after {solves} solves the trajectory still "
        f"leaves it by {worst * 1e3:.1f} mm (tolerance {tolerance_m * 1e3:.1f} mm); widen the corridor, "
        "add samples or give the segment more time"
    )


class _KKT:
    """Solves ``[2P A_W^T; A_W 0] [p; λ] = [-g; r]`` for a working set W by sparse LU."""

    def __init__(self, two_p: scipy.sparse.csc_matrix, a_mat: scipy.sparse.csr_matrix) -> None:
        self.two_p = two_p
        self.a_mat = a_mat
        self.n = two_p.shape[0]

    def solve(
        self, rows: np.ndarray, rhs_top: FloatArray, rhs_rows: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        if rows.size:
            a_w = self.a_mat[rows]
            kkt = scipy.sparse.bmat([[self.two_p, a_w.T], [a_w, None]], format="csc")
        else:
            kkt = self.two_p
        sol = scipy.sparse.linalg.splu(kkt).solve(np.concatenate([rhs_top, rhs_rows]))
        return sol[: self.n], sol[self.n :]


def _straight_rest_to_rest(lay: _Layout, pos: FloatArray, h: int) -> FloatArray:
    """(n_knots, h, 3) knot data of the straight path, at rest at every real waypoint: always feasible."""
    a_inv = hermite_inverse(h)
    e = np.zeros(2 * h)
    e[h] = 1.0
    sigma = a_inv @ e  # degree 2h-1 smoothstep: 0 -> 1 with derivatives 1..h-1 zero at both ends
    frac = np.concatenate([lay.frac0, [1.0]])
    seg = np.concatenate([lay.seg, [lay.seg[-1]]])
    durations = lay.tau / lay.dfrac  # segment time of each piece
    t_seg = np.concatenate([durations, durations[-1:]])
    out = np.zeros((frac.size, h, 3))
    delta = pos[seg + 1] - pos[seg]
    for k in range(h):
        dk = np.polynomial.polynomial.polyder(sigma, k) if k else sigma
        value = np.polynomial.polynomial.polyval(frac, dk) / t_seg**k
        out[:, k, :] = (pos[seg] if k == 0 else 0.0) + value[:, None] * delta
    return out


def _active_set(
    p_block: scipy.sparse.csc_matrix,
    q: FloatArray,
    a_mat: scipy.sparse.csr_matrix,
    lo: FloatArray,
    hi: FloatArray,
    x_feasible: FloatArray,
    x_guess: FloatArray,
    y_guess: FloatArray,
    group: np.ndarray,
    normals: FloatArray,
    max_iter: int = 2000,
) -> tuple[FloatArray, int]:
    """Exact solution of ``min ½xᵀ(2P)x + qᵀx, lo ≤ Ax ≤ hi`` by a primal active-set method.

    Warm start: the equality-constrained optimum on the rows OSQP's iterate (``x_guess``, ``y_guess``) holds
    at a bound, if feasible; otherwise the feasible point (``x_feasible``, the straight rest-to-rest path)
    moved toward it as far as feasibility allows. Each iteration is one direct KKT solve (immune to the
    conditioning that slows ADMM); the working set changes by one row (Nocedal & Wright, alg. 16.3).
    Returns (x, iterations).
    """
    kkt = _KKT((2.0 * p_block).tocsc(), a_mat)
    tol = 1e-9

    def feasible_step(x: FloatArray, p: FloatArray, working: np.ndarray) -> tuple[float, int]:
        ax, ap = a_mat @ x, a_mat @ p
        alpha, block = 1.0, -1
        free_rows = ~working
        up = free_rows & (ap > 1e-14 * (1 + np.abs(ax)))
        dn = free_rows & (ap < -1e-14 * (1 + np.abs(ax)))
        if up.any():
            r = np.where(up, (hi - ax) / np.where(up, ap, 1.0), np.inf)
            i = int(np.argmin(r))
            if r[i] < alpha:
                alpha, block = max(float(r[i]), 0.0), i
        if dn.any():
            r = np.where(dn, (lo - ax) / np.where(dn, ap, -1.0), np.inf)
            i = int(np.argmin(r))
            if r[i] < alpha:
                alpha, block = max(float(r[i]), 0.0), i
        return alpha, block

    # Warm start.
    y_scale = max(float(np.max(np.abs(y_guess))), 1e-300) if y_guess.size else 1.0
    upper = np.zeros(a_mat.shape[0], dtype=bool)
    lower = np.zeros(a_mat.shape[0], dtype=bool)
    strong = np.argsort(-np.abs(y_guess))
    strong = strong[np.abs(y_guess[strong]) > 1e-6 * y_scale]
    _admit(strong, upper, lower, y_guess > 0, group, normals, kkt.n - 1)
    working = upper | lower
    rows = np.flatnonzero(working)
    x_w, _ = kkt.solve(rows, -q, np.where(upper[rows], hi[rows], lo[rows]))
    ax = a_mat @ x_w
    if np.all(ax <= hi + tol * (1 + np.abs(ax))) and np.all(ax >= lo - tol * (1 + np.abs(ax))):
        x = x_w
    else:
        working[:] = upper[:] = lower[:] = False
        alpha, block = feasible_step(x_feasible, x_guess - x_feasible, working)
        x = x_feasible + alpha * (x_guess - x_feasible)
        if block >= 0:
            upper[block] = (a_mat[block] @ x).item() > 0.5 * (lo[block] + hi[block])
            lower[block] = not upper[block]
        working = upper | lower

    on_minimum = False  # x minimises the objective on the current working set (a full step was taken)
    for it in range(1, max_iter + 1):
        rows = np.flatnonzero(working)
        g = 2.0 * (p_block @ x) + q
        p, lam = kkt.solve(rows, -g, np.zeros(rows.size))
        if on_minimum or np.max(np.abs(p)) <= 1e-12 * (1.0 + np.max(np.abs(x))):
            # Stationary on W: optimal if every multiplier has the sign of its bound (λ ≥ 0 upper, ≤ 0 lower).
            signed = np.where(upper[rows], lam, -lam)
            lam_tol = 1e-10 * max(1.0, float(np.max(np.abs(lam)))) if lam.size else 0.0
            if lam.size == 0 or signed.min() >= -lam_tol:
                return x, it
            drop = rows[int(np.argmin(signed))]
            working[drop] = upper[drop] = lower[drop] = False
            on_minimum = False
            continue
        alpha, block = feasible_step(x, p, working)
        x = x + alpha * p
        on_minimum = block < 0
        if block >= 0:
            at_upper = (a_mat[block] @ x).item() > 0.5 * (lo[block] + hi[block])
            working[block] = True
            upper[block] = at_upper
            lower[block] = not at_upper
    raise PlanningError(f"corridor QP: the active-set method did not finish in {max_iter} iterations")


def _admit(
    order: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    at_upper: np.ndarray,
    group: np.ndarray,
    normals: FloatArray,
    capacity: int,
    limit: int | None = None,
) -> int:
    """Activate rows of ``order`` in turn, skipping any whose normal is dependent on the active rows of
    the same constraint point (rows of different points act on different variables). Returns how many."""
    active = upper | lower
    count = int(np.count_nonzero(active))
    added = 0
    for row in order:
        if count >= capacity or (limit is not None and added >= limit):
            break
        same = np.flatnonzero(active & (group == group[row]))
        if same.size:
            stack = np.vstack([normals[same], normals[row]])
            if same.size >= 3 or np.linalg.matrix_rank(stack, tol=1e-6) <= same.size:
                continue
        upper[row] = bool(at_upper[row])
        lower[row] = not bool(at_upper[row])
        active[row] = True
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
    coeffs = np.einsum("ab,kbd->dka", a_inv, e)
    return [PiecewisePolynomial(lay.knot_t, coeffs[a]) for a in range(3)]


@dataclass(frozen=True)
class _Point:
    """``lower ≤ normal · p(t) ≤ upper`` at local time ``s`` of piece ``piece``."""

    piece: int
    s: float
    normal: tuple[float, float, float]
    lower: float
    upper: float


@dataclass(frozen=True)
class _Geometry:
    """Per-piece corridor geometry, (K, ...) arrays; pieces without a corridor have ``kind`` 0."""

    kind: np.ndarray  # (K,) 0 none, 1 box, 2 tube
    lo: FloatArray  # (K, 3) box bounds (±inf where unbounded)
    hi: FloatArray
    a: FloatArray  # (K, 3) tube start
    d: FloatArray  # (K, 3) tube unit direction (zero for a point-like tube)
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
    a = np.zeros((k, 3))
    d = np.zeros((k, 3))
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
            di, _, _, li = _tube_frame(pos[i], pos[i + 1])
            a[mask], d[mask], length[mask], width[mask] = pos[i], di, li, c.width_m
    return _Geometry(kind, lo, hi, a, d, length, width)


def _bounds_at(
    piece: int, s: float, geo: _Geometry, pos_start: FloatArray, pos_end: FloatArray
) -> list[_Point]:
    """The sampled corridor constraints of one point: box bounds, or the tube's octagon and end caps."""
    if geo.kind[piece] == 1:
        return [
            _Point(piece, s, tuple(np.eye(3)[axis]), float(geo.lo[piece, axis]), float(geo.hi[piece, axis]))
            for axis in range(3)
            if np.isfinite(geo.lo[piece, axis]) or np.isfinite(geo.hi[piece, axis])
        ]
    w = float(geo.width[piece])
    a = geo.a[piece]
    d, u, v, length = _tube_frame(pos_start, pos_end)
    if length == 0.0:
        half = w / math.sqrt(3.0)  # inscribed cube of the ball
        return [_Point(piece, s, tuple(e), float(e @ a) - half, float(e @ a) + half) for e in np.eye(3)]
    out = []
    for j in range(4):
        theta = j * math.pi / 4
        nrm = math.cos(theta) * u + math.sin(theta) * v
        c = float(nrm @ a)
        out.append(_Point(piece, s, tuple(nrm), c - w * _OCTAGON_APOTHEM, c + w * _OCTAGON_APOTHEM))
    c = float(d @ a)
    out.append(_Point(piece, s, tuple(d), c - w, c + length + w))
    return out


def _initial_points(lay: _Layout, geo: _Geometry, pos: FloatArray, specs: list[SegmentSpec]) -> list[_Point]:
    """Corridor constraints at the virtual waypoints ``j / samples`` of every corridor segment."""
    pts: list[_Point] = []
    first_piece = np.concatenate([[0], np.cumsum([max(1, s.pieces) for s in specs])])
    for i, spec in enumerate(specs):
        if spec.corridor is None:
            continue
        pieces = max(1, spec.pieces)
        for j in range(1, max(1, spec.samples)):
            f = j / spec.samples * pieces  # position in pieces
            k = min(math.floor(f), pieces - 1)
            p = int(first_piece[i]) + k
            pts.extend(_bounds_at(p, f - k, geo, pos[i], pos[i + 1]))
    return pts


def _constraint_matrix(
    points: list[_Point],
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
    piece = np.array([pt.piece for pt in points])
    s = np.array([pt.s for pt in points])
    normal = np.array([pt.normal for pt in points])  # (R, 3)
    lower = np.array([pt.lower for pt in points])
    upper = np.array([pt.upper for pt in points])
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


def _verify(
    axes: list[PiecewisePolynomial], lay: _Layout, geo: _Geometry, pos: FloatArray, tolerance_m: float
) -> tuple[float, int | None, list[_Point]]:
    """Worst continuous-time violation (m), its segment, and new constraint points beyond tolerance."""
    coeffs = np.stack([ax.coeffs for ax in axes], axis=0)  # (3, K, m+1)
    k = lay.tau.size
    violation = np.full(k, -np.inf)
    where = np.zeros(k)
    fix: list[tuple[int, tuple[float, float, float], float, float] | None] = [None] * k
    box = np.flatnonzero(geo.kind == 1)
    if box.size:
        for axis in range(3):
            for sign, bound in ((1.0, geo.hi[box, axis]), (-1.0, geo.lo[box, axis])):
                ok = np.isfinite(bound)
                if not ok.any():
                    continue
                pieces = box[ok]
                vmax, s_at = max_on_unit_interval(sign * coeffs[axis, pieces])
                v = vmax - sign * bound[ok]
                better = v > violation[pieces]
                for p, vv, ss in zip(pieces[better], v[better], s_at[better], strict=True):
                    violation[p], where[p] = vv, ss
                    fix[p] = (axis, tuple(np.eye(3)[axis]), float(geo.lo[p, axis]), float(geo.hi[p, axis]))
    tube = np.flatnonzero(geo.kind == 2)
    if tube.size:
        rel = coeffs[:, tube].copy()  # (3, T, m+1): p(s) - a
        rel[:, :, 0] -= geo.a[tube].T
        d = geo.d[tube]
        along = np.einsum("tx,xtj->tj", d, rel)  # (T, m+1)
        radial_sq = sum(product_rows(rel[x], rel[x]) for x in range(3)) - product_rows(along, along)
        r_max, r_s = max_on_unit_interval(radial_sq)
        v_radial = np.sqrt(np.maximum(r_max, 0.0)) - geo.width[tube]
        a_hi, a_hi_s = max_on_unit_interval(along)
        a_lo, a_lo_s = max_on_unit_interval(-along)
        v_hi = a_hi - (geo.length[tube] + geo.width[tube])
        v_lo = a_lo - geo.width[tube]
        for j, p in enumerate(tube):
            cands = (
                (v_radial[j], r_s[j], "radial"),
                (v_hi[j], a_hi_s[j], "along"),
                (v_lo[j], a_lo_s[j], "along"),
            )
            v, s_at, what = max(cands, key=lambda c: c[0])
            violation[p], where[p] = v, s_at
            if what == "radial":
                point = np.array([np.polynomial.polynomial.polyval(s_at, rel[x, j]) for x in range(3)])
                off = point - (point @ d[j]) * d[j]
                nrm = off / max(np.linalg.norm(off), 1e-12)
                c = float(nrm @ geo.a[p])
                w = float(geo.width[p]) - 0.5 * tolerance_m
                fix[p] = (-1, tuple(nrm), c - w, c + w)
            else:
                c = float(d[j] @ geo.a[p])
                fix[p] = (-1, tuple(d[j]), c - geo.width[p], c + geo.length[p] + geo.width[p])
    checked = geo.kind > 0
    if not checked.any():
        return 0.0, None, []
    worst_piece = int(np.argmax(np.where(checked, violation, -np.inf)))
    worst = float(violation[worst_piece])
    new_points = []
    for p in np.flatnonzero(checked & (violation > tolerance_m)):
        f = fix[p]
        assert f is not None
        new_points.append(_Point(int(p), float(where[p]), f[1], f[2], f[3]))
    return worst, int(lay.seg[worst_piece]), new_points
