"""A polygon fence checked exactly on a trajectory's x(s), y(s) pieces (s in [0, 1] on each piece).

The signed distance of a point to the polygon is the distance to its nearest edge, + inside and − outside.
For one edge A→B (length L, inward unit normal n, the polygon counter-clockwise) and a piece p(s):

- ``l(s) = n·(p − A)``, the signed distance to the edge's line, and ``w(s) = (B − A)·(p − A)`` (the
  projection parameter times L²) are polynomials; so are ``|p − A|²`` and ``|p − B|²``;
- the distance to the segment is ``|l|`` while 0 <= w <= L², else ``|p − A|`` or ``|p − B|``;
- so its smallest value on the piece is at an end of the piece, a root of ``l'`` or of ``l`` (crossing the
  edge), a root of ``w`` or ``w − L²`` (changing regime), or a root of ``(|p − A|²)'`` or ``(|p − B|²)'``.

All of those (companion-matrix roots, :func:`~gcs.planning.extrema.critical_points`) are the candidates
of each (edge, piece); the candidate nearest its edge is that row's minimum. The minimum of the signed
distance over the trajectory, while it stays inside, is the least of those row minima (a minimum over
time and edges is one over edges and time), found by evaluating the full signed distance there: exact.

Once the trajectory reaches the boundary (a row minimum is 0: it crosses or touches an edge) the pieces
where it does are searched further: every candidate of every edge on them, the midpoints between
consecutive candidates (an excursion outside lies between two crossings, both candidates, so a midpoint
is outside), a 64-point grid, and the roots of the differences of the squared distances to the features
(line, end vertices) of the edges nearest at those points: the distance to the polygon outside is a
minimum of those features' distances, whose largest value is at a critical point of one of them (already
a candidate) or where two of them are equal. The excess reported then is the largest found: exact when the
edges nearest the farthest point are among those seen nearest at the samples (a lower bound otherwise,
and always at least the margin: the trajectory is refused either way).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.planning.extrema import GRID, critical_points, max_on_unit_interval, polyval_rows, product_rows
from gcs.planning.polynomial import FloatArray

CHUNK = 2_000_000  # points × edges evaluated at once by the full signed distance
TOUCH_M = 1.0e-9  # a row minimum this close to its edge: the trajectory reaches the boundary
BOX_PAD_M = 1.0e-6  # pieces' bounding boxes are widened by this (their extremes are found to rounding)


@dataclass(frozen=True)
class PolygonWorst:
    """The least signed distance (m, + inside) of the trajectory to the polygon, where, and its edge."""

    inside_m: float
    piece: int
    s: float
    edge: int


def roots_on_unit_interval(rows: FloatArray) -> FloatArray:
    """(N, K) real roots in [0, 1] of each polynomial row (N, m+1), ascending; unused slots hold 0."""
    integral = np.zeros((rows.shape[0], rows.shape[1] + 1))
    integral[:, 1:] = rows / np.arange(1, rows.shape[1] + 1)
    return critical_points(integral)


def signed_distance(vertices: FloatArray, pts: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(M,) signed distance (+ inside, even-odd rule) of ``pts`` (M, 2) to the polygon, and (M,) its edge."""
    a = vertices
    d = np.roll(vertices, -1, axis=0) - a
    length2 = np.einsum("ij,ij->i", d, d)
    step = max(1, CHUNK // len(a))
    dist, edge, inside = np.empty(len(pts)), np.empty(len(pts), dtype=int), np.empty(len(pts), dtype=bool)
    for lo in range(0, len(pts), step):
        p = pts[lo : lo + step, None, :]  # (M, 1, 2)
        rel = p - a[None]  # (M, E, 2)
        u = np.clip(np.einsum("mej,ej->me", rel, d) / length2, 0.0, 1.0)
        gap = np.hypot(rel[..., 0] - u * d[:, 0], rel[..., 1] - u * d[:, 1])
        k = np.argmin(gap, axis=1)
        dist[lo : lo + step], edge[lo : lo + step] = gap[np.arange(len(k)), k], k
        y0, y1 = a[None, :, 1], a[None, :, 1] + d[None, :, 1]
        spans = (y0 > p[..., 1]) != (y1 > p[..., 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[None, :, 0] + (p[..., 1] - y0) * d[None, :, 0] / (y1 - y0)
        inside[lo : lo + step] = (np.count_nonzero(spans & (p[..., 0] < x_cross), axis=1) % 2) == 1
    return np.where(inside, dist, -dist), edge


def _edge_rows(
    x: FloatArray, y: FloatArray, vertices: FloatArray, edge: np.ndarray, piece: np.ndarray
) -> dict[str, FloatArray]:
    """Per (``edge[r]``, ``piece[r]``) row: the polynomials of the module docstring, and its x, y."""
    a = vertices[edge]
    d = np.roll(vertices, -1, axis=0)[edge] - a
    length = np.hypot(d[:, 0], d[:, 1])[:, None]
    X, Y = x[piece], y[piece]
    rx, ry = X.copy(), Y.copy()
    rx[:, 0] -= a[:, 0]
    ry[:, 0] -= a[:, 1]
    bx, by = rx.copy(), ry.copy()
    bx[:, 0] -= d[:, 0]
    by[:, 0] -= d[:, 1]
    w = d[:, :1] * rx + d[:, 1:] * ry
    w_end = w.copy()
    w_end[:, 0] -= length[:, 0] ** 2
    return {
        "x": X, "y": Y, "a": a, "d": d,
        "line": (-d[:, 1:] * rx + d[:, :1] * ry) / length,
        "w": w, "w_end": w_end,
        "to_a": product_rows(rx, rx) + product_rows(ry, ry),
        "to_b": product_rows(bx, bx) + product_rows(by, by),
    }  # fmt: skip


def _candidates(rows: dict[str, FloatArray]) -> FloatArray:
    """(R, K) every candidate s of each row: its ends and the roots of the module docstring."""
    n = rows["x"].shape[0]
    return np.concatenate([
        np.zeros((n, 1)), np.ones((n, 1)),
        critical_points(rows["line"]), roots_on_unit_interval(rows["line"]),
        roots_on_unit_interval(rows["w"]), roots_on_unit_interval(rows["w_end"]),
        critical_points(rows["to_a"]), critical_points(rows["to_b"]),
    ], axis=1)  # fmt: skip


def _edge_distance(rows: dict[str, FloatArray], s: FloatArray) -> FloatArray:
    """(R, K) each row's distance to its own edge at ``s`` (R, K)."""
    a, d = rows["a"][:, None, :], rows["d"][:, None, :]
    px, py = polyval_rows(rows["x"], s) - a[..., 0], polyval_rows(rows["y"], s) - a[..., 1]
    u = np.clip((px * d[..., 0] + py * d[..., 1]) / (d[..., 0] ** 2 + d[..., 1] ** 2), 0.0, 1.0)
    return np.asarray(np.hypot(px - u * d[..., 0], py - u * d[..., 1]))


def _worst_rows(
    x: FloatArray, y: FloatArray, vertices: FloatArray, piece: np.ndarray, s: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(signed distance, nearest edge) at the points of pieces ``piece`` (M,) at ``s`` (M,)."""
    pts = np.column_stack([polyval_rows(x[piece], s), polyval_rows(y[piece], s)])
    return signed_distance(vertices, pts)


def _worst_at(
    x: FloatArray, y: FloatArray, vertices: FloatArray, piece: np.ndarray, s: FloatArray
) -> PolygonWorst:
    """The least signed distance among the points of pieces ``piece`` (M,) at ``s`` (M,)."""
    sd, edge = _worst_rows(x, y, vertices, piece, s)
    return _least(piece, s, sd, edge)


def _least(piece: np.ndarray, s: FloatArray, sd: FloatArray, edge: FloatArray) -> PolygonWorst:
    k = int(np.argmin(sd))
    return PolygonWorst(float(sd[k]), int(piece[k]), float(s[k]), int(edge[k]))


def _box_gaps_m(x: FloatArray, y: FloatArray, vertices: FloatArray) -> FloatArray:
    """(E, P) the gap between each edge's bounding box and each piece's (a lower bound of their distance)."""
    lo_x, _ = max_on_unit_interval(-x)
    hi_x, _ = max_on_unit_interval(x)
    lo_y, _ = max_on_unit_interval(-y)
    hi_y, _ = max_on_unit_interval(y)
    pad = BOX_PAD_M
    piece_lo = np.column_stack([-lo_x - pad, -lo_y - pad])  # (P, 2)
    piece_hi = np.column_stack([hi_x + pad, hi_y + pad])
    b = np.roll(vertices, -1, axis=0)
    edge_lo, edge_hi = np.minimum(vertices, b), np.maximum(vertices, b)  # (E, 2)
    gap = np.maximum(
        0.0, np.maximum(edge_lo[:, None, :] - piece_hi[None], piece_lo[None] - edge_hi[:, None, :])
    )
    return np.asarray(np.hypot(gap[..., 0], gap[..., 1]))


def polygon_worst(x: FloatArray, y: FloatArray, polygon: tuple[tuple[float, float], ...]) -> PolygonWorst:
    """The least signed distance to ``polygon`` (counter-clockwise) of the pieces ``x``, ``y`` (P, m+1).

    Only the (edge, piece) rows that can hold the least distance are solved: those whose bounding boxes are
    no farther apart than the least distance at a 64-point grid on every piece.
    """
    vertices = np.asarray(polygon, dtype=float)
    n_pieces = x.shape[0]
    grid = np.linspace(0.0, 1.0, GRID + 1)
    grid_p, grid_s = np.repeat(np.arange(n_pieces), grid.size), np.tile(grid, n_pieces)
    sd_grid, edge_grid = _worst_rows(x, y, vertices, grid_p, grid_s)
    edge, piece = np.nonzero(_box_gaps_m(x, y, vertices) <= float(np.min(np.abs(sd_grid))))
    rows = _edge_rows(x, y, vertices, edge, piece)
    cand = _candidates(rows)
    dist = _edge_distance(rows, cand)
    best = np.argmin(dist, axis=1)
    at = np.arange(len(best))
    worst = _worst_at(x, y, vertices, piece, cand[at, best])
    touched = piece[dist[at, best] <= TOUCH_M]
    outside = grid_p[sd_grid < 0.0]
    if worst.inside_m > TOUCH_M and touched.size == 0 and outside.size == 0:
        return worst
    found = [worst, _least(grid_p, grid_s, sd_grid, edge_grid)]
    for p in np.unique(np.concatenate([touched, outside])):
        s = np.concatenate([cand[piece == p].ravel(), grid])
        found.append(_deeper_on_piece(x, y, vertices, s, int(p)))
    return min(found, key=lambda w: w.inside_m)


def _deeper_on_piece(
    x: FloatArray, y: FloatArray, vertices: FloatArray, s: FloatArray, p: int
) -> PolygonWorst:
    """The least signed distance on piece ``p`` where it reaches or leaves the polygon.

    Searched: the candidates ``s`` already found on the piece, the midpoints between consecutive ones, and,
    for the edges nearest at those points, their own candidates and where two of their features (an edge's
    line, its end vertices) are equally far (the farthest point outside can be such a kink of the distance).
    """
    s = np.unique(s)
    s = np.concatenate([s, 0.5 * (s[:-1] + s[1:])])
    _, nearest = _worst_rows(x, y, vertices, np.full(s.size, p), s)
    edges = np.unique(nearest)
    rows = _edge_rows(x, y, vertices, edges, np.full(edges.size, p))
    line = rows["line"]
    features = np.concatenate([product_rows(line, line), rows["to_a"], rows["to_b"]])
    i, j = np.triu_indices(len(features), k=1)
    kinks = roots_on_unit_interval(features[i] - features[j]).ravel()
    s = np.concatenate([s, _candidates(rows).ravel(), kinks])
    return _worst_at(x, y, vertices, np.full(s.size, p), s)
