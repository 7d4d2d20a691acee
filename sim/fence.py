"""Uploaded geofence areas in the vehicle's local frame: polygons and circles, horizontal only.

Pure geometry, no MAVLink: the endpoint turns an uploaded FENCE list into these (north/east metres from the
local NED origin) and hands them to :meth:`sim.autopilot.Autopilot.set_fence`. The semantics are PX4's
(``src/modules/navigator/geofence.cpp``, ``isInsidePolygonOrCircle``): a point is inside the fence when it is
inside *at least one* inclusion area (if there is any inclusion area at all) and inside *no* exclusion area.
Altitude is not part of these areas (PX4 checks it separately, as ``GF_MAX_VER_DIST`` does here).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

NorthEast = tuple[float, float]  # (north_m, east_m)


@dataclass(frozen=True)
class FencePolygon:
    """A polygon of at least three vertices (north_m, east_m); ``inclusion``: the vehicle must be inside."""

    inclusion: bool
    vertices_ne_m: tuple[NorthEast, ...]

    def __post_init__(self) -> None:
        if len(self.vertices_ne_m) < 3:
            raise ValueError("a fence polygon needs at least 3 vertices")

    def contains(self, north_m: float, east_m: float) -> bool:
        """Even-odd ray casting (a point on an edge may count either way, as in PX4)."""
        inside = False
        v = self.vertices_ne_m
        j = len(v) - 1
        for i in range(len(v)):
            ni, ei = v[i]
            nj, ej = v[j]
            if (ei > east_m) != (ej > east_m) and north_m < (nj - ni) * (east_m - ei) / (ej - ei) + ni:
                inside = not inside
            j = i
        return inside


@dataclass(frozen=True)
class FenceCircle:
    """A circle around (north_m, east_m) of ``radius_m``; ``inclusion``: the vehicle must be inside."""

    inclusion: bool
    center_ne_m: NorthEast
    radius_m: float

    def contains(self, north_m: float, east_m: float) -> bool:
        return math.hypot(north_m - self.center_ne_m[0], east_m - self.center_ne_m[1]) <= self.radius_m


@dataclass(frozen=True)
class FenceAreas:
    """The uploaded fence: every polygon and circle (empty: no fence)."""

    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()

    @classmethod
    def of(cls, polygons: Sequence[FencePolygon], circles: Sequence[FenceCircle]) -> FenceAreas:
        return cls(tuple(polygons), tuple(circles))

    @property
    def empty(self) -> bool:
        return not self.polygons and not self.circles

    def allows(self, north_m: float, east_m: float) -> bool:
        """Inside at least one inclusion area (when there is one) and outside every exclusion area."""
        areas: list[FencePolygon | FenceCircle] = [*self.polygons, *self.circles]
        inclusions = [a for a in areas if a.inclusion]
        if any(a.contains(north_m, east_m) for a in areas if not a.inclusion):
            return False
        return not inclusions or any(a.contains(north_m, east_m) for a in inclusions)
