"""Plane polygons in the mission frame: orientation, signed distance, simplicity (pure functions).

A polygon is a tuple of vertices ``(x_m, y_m)``, the closing edge from the last vertex back to the first
implied. Edge ``i`` runs from vertex ``i`` to vertex ``i + 1`` (mod n). "Counter-clockwise" is as seen in
the x-y plane (x to the right, y up): a positive shoelace area, whatever the mission frame's axes mean.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

Point = tuple[float, float]
Polygon = tuple[Point, ...]


def signed_area_m2(vertices: Sequence[Point]) -> float:
    """Shoelace area (m²): positive for counter-clockwise vertices, negative for clockwise."""
    n = len(vertices)
    total = 0.0
    for i in range(n):
        (x0, y0), (x1, y1) = vertices[i], vertices[(i + 1) % n]
        total += x0 * y1 - x1 * y0
    return 0.5 * total


def counter_clockwise(vertices: Sequence[Point]) -> Polygon:
    """The vertices in counter-clockwise order (reversed when they are clockwise, else as given)."""
    pts = tuple((float(x), float(y)) for x, y in vertices)
    return pts if signed_area_m2(pts) >= 0.0 else pts[::-1]


def edges(vertices: Sequence[Point]) -> list[tuple[Point, Point]]:
    """The polygon's edges ``(start, end)``, the closing one last."""
    n = len(vertices)
    return [(vertices[i], vertices[(i + 1) % n]) for i in range(n)]


def segment_distance_m(p: Point, a: Point, b: Point) -> float:
    """Distance (m) from ``p`` to the segment from ``a`` to ``b``."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    length2 = dx * dx + dy * dy
    u = 0.0 if length2 == 0.0 else ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length2
    u = min(1.0, max(0.0, u))
    return math.hypot(p[0] - (a[0] + u * dx), p[1] - (a[1] + u * dy))


def contains(vertices: Sequence[Point], p: Point) -> bool:
    """Whether ``p`` is inside the polygon (even-odd rule; a point on an edge may go either way)."""
    inside = False
    for (x0, y0), (x1, y1) in edges(vertices):
        if (y0 > p[1]) != (y1 > p[1]):
            x_cross = x0 + (p[1] - y0) * (x1 - x0) / (y1 - y0)
            if p[0] < x_cross:
                inside = not inside
    return inside


def signed_distance_m(vertices: Sequence[Point], p: Point) -> tuple[float, int]:
    """(distance to the nearest edge, + inside and − outside; that edge's index)."""
    dists = [segment_distance_m(p, a, b) for a, b in edges(vertices)]
    i = min(range(len(dists)), key=dists.__getitem__)
    return (dists[i] if contains(vertices, p) else -dists[i]), i


def edge_label(vertices: Sequence[Point], i: int) -> str:
    """``polygon edge 2 ((4,0)→(4,3))``: edge ``i`` by its index and its end points."""
    (x0, y0), (x1, y1) = vertices[i], vertices[(i + 1) % len(vertices)]
    return f"polygon edge {i} (({x0:g},{y0:g})→({x1:g},{y1:g}))"


def crossing_edges(vertices: Sequence[Point]) -> tuple[int, int] | None:
    """The first pair of edges ``(i, j)``, i < j, that meet other than at their shared vertex; else None.

    Non-adjacent edges may not touch at all (closed segments, collinear overlaps included); adjacent edges
    may not fold back onto each other (collinear, turning by 180°). ``None``: the polygon is simple.
    """
    v = np.asarray(vertices, dtype=float)
    n = len(v)
    a, b = v, np.roll(v, -1, axis=0)
    d = b - a
    scale = float(np.max(np.abs(v - v.mean(axis=0)))) or 1.0
    eps = 1e-12 * scale * scale
    turn = d[:, 0] * np.roll(d, -1, axis=0)[:, 1] - d[:, 1] * np.roll(d, -1, axis=0)[:, 0]
    back = np.einsum("ij,ij->i", d, np.roll(d, -1, axis=0))
    folds = np.flatnonzero((np.abs(turn) <= eps) & (back < 0))
    found: list[tuple[int, int]] = [(int(i), int(i + 1) % n) for i in folds]
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))
    i, j = i[keep], j[keep]
    if i.size:

        def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
            cross = (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])
            return np.where(np.abs(cross) <= eps, 0.0, np.sign(cross))

        def on_box(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
            lo, hi = np.minimum(p, q), np.maximum(p, q)
            return np.all((r >= lo - 1e-12 * scale) & (r <= hi + 1e-12 * scale), axis=1)

        p1, p2, q1, q2 = a[i], b[i], a[j], b[j]
        o1, o2, o3, o4 = orient(p1, p2, q1), orient(p1, p2, q2), orient(q1, q2, p1), orient(q1, q2, p2)
        hit = (o1 * o2 < 0) & (o3 * o4 < 0)
        hit |= (o1 == 0) & on_box(p1, p2, q1)
        hit |= (o2 == 0) & on_box(p1, p2, q2)
        hit |= (o3 == 0) & on_box(q1, q2, p1)
        hit |= (o4 == 0) & on_box(q1, q2, p2)
        found += [(int(x), int(y)) for x, y in zip(i[hit], j[hit], strict=True)]
    return min(found) if found else None


def narrowest_width_m(vertices: Sequence[Point]) -> float:
    """The polygon's smallest extent across the normal of any of its edges (m).

    A disc inside the polygon fits across every direction, so no disc wider than this fits inside.
    """
    v = np.asarray(vertices, dtype=float)
    d = np.roll(v, -1, axis=0) - v
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / np.hypot(d[:, 0], d[:, 1])[:, None]
    along = v @ normal.T  # (vertex, direction)
    return float(np.min(along.max(axis=0) - along.min(axis=0)))
