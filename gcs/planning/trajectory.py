"""The trajectory: flat outputs (x, y, z, yaw) as piecewise polynomials, and its JSON form."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from gcs.planning.polynomial import FloatArray, PiecewisePolynomial

AXES = ("x", "y", "z", "yaw")
FORMAT = "gcs.trajectory/1"
BASIS = "monomial in normalised local time s = (t - breaks[i]) / (breaks[i+1] - breaks[i]), ascending powers"


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Flat-output trajectory in the mission frame.

    x, y, z : position axes, m; yaw : rad about the frame's z axis, unwrapped (continuous).
    waypoint_times : (n+1,) s, the time at which each mission waypoint is passed; the span of every axis.
    frame : "enu" or "ned" (the mission's frame). ``method`` and ``yaw_method`` say how it was planned;
    ``metadata`` is free-form JSON-compatible information (mission name, cost, ...); its
    ``knot_waypoints`` (when the mission holds somewhere) lists the mission waypoint of each knot of
    ``waypoint_times``: a hold repeats its waypoint, and the segment between the two copies is the hold.

    Axes may have different pieces (LSPB has three per segment, yaw may be planned otherwise), but all
    span the same time interval.
    """

    x: PiecewisePolynomial
    y: PiecewisePolynomial
    z: PiecewisePolynomial
    yaw: PiecewisePolynomial
    waypoint_times: FloatArray
    frame: str = "enu"
    method: str = ""
    yaw_method: str = ""
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        wt = np.ascontiguousarray(self.waypoint_times, dtype=float)
        wt.setflags(write=False)
        object.__setattr__(self, "waypoint_times", wt)
        for name in AXES:
            axis: PiecewisePolynomial = getattr(self, name)
            if axis.breaks[0] != wt[0] or axis.breaks[-1] != wt[-1]:
                raise ValueError(
                    f"axis {name} spans [{axis.breaks[0]}, {axis.breaks[-1]}], waypoints [{wt[0]}, {wt[-1]}]"
                )

    # -- time ----------------------------------------------------------------------------------
    @property
    def start_time(self) -> float:
        return float(self.waypoint_times[0])

    @property
    def end_time(self) -> float:
        return float(self.waypoint_times[-1])

    @property
    def duration(self) -> float:
        """Total time, s."""
        return self.end_time - self.start_time

    @property
    def durations(self) -> FloatArray:
        """(n,) s, duration of each waypoint-to-waypoint segment."""
        return np.diff(self.waypoint_times)

    @property
    def segment_count(self) -> int:
        return int(self.waypoint_times.size - 1)

    def knot_waypoints(self) -> list[int]:
        """The mission waypoint of each knot (``waypoint_times``): i for knot i unless holds repeat some."""
        given = self.metadata.get("knot_waypoints")
        return [int(i) for i in given] if given else list(range(self.waypoint_times.size))

    def segment_label(self, j: int) -> str:
        """Trajectory segment ``j`` in the mission's own terms: "segment k (waypoints[k] to waypoints[k+1])"
        or "the hold at waypoints[k]"."""
        knots = self.knot_waypoints()
        k, k_next = knots[j], knots[j + 1]
        if k == k_next:
            return f"the hold at waypoints[{k}]"
        return f"segment {k} (waypoints[{k}] to waypoints[{k_next}])"

    # -- evaluation -----------------------------------------------------------------------------
    def axes(self) -> tuple[PiecewisePolynomial, ...]:
        return (self.x, self.y, self.z, self.yaw)

    def position(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """(..., 3) m / s^k: the ``derivative``-th derivative of position at times ``t``."""
        return np.stack([self.x(t, derivative), self.y(t, derivative), self.z(t, derivative)], axis=-1)

    def yaw_at(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """(...) rad / s^k: yaw or its derivative at times ``t``."""
        return self.yaw(t, derivative)

    def eval(self, t: ArrayLike, derivative: int = 0) -> FloatArray:
        """(..., 4): x, y, z, yaw (or their ``derivative``-th derivatives) at times ``t``."""
        return np.stack([a(t, derivative) for a in self.axes()], axis=-1)

    # -- serialisation --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible form; floats survive a JSON round trip exactly (shortest repr)."""
        return {
            "format": FORMAT,
            "basis": BASIS,
            "frame": self.frame,
            "units": {"x": "m", "y": "m", "z": "m", "yaw": "rad", "t": "s"},
            "method": self.method,
            "yaw_method": self.yaw_method,
            "waypoint_times_s": self.waypoint_times.tolist(),
            "durations_s": self.durations.tolist(),
            "axes": {
                name: {
                    "breaks_s": axis.breaks.tolist(),
                    "coefficients": axis.coeffs.tolist(),
                }
                for name, axis in zip(AXES, self.axes(), strict=True)
            },
            "metadata": self.metadata,
        }

    def to_json(self, indent: int | None = None) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Trajectory:
        if data.get("format") != FORMAT:
            raise ValueError(f"not a gcs trajectory (format {data.get('format')!r}, expected {FORMAT!r})")
        axes = {
            name: PiecewisePolynomial(
                np.asarray(data["axes"][name]["breaks_s"], dtype=float),
                np.asarray(data["axes"][name]["coefficients"], dtype=float),
            )
            for name in AXES
        }
        return cls(
            **axes,
            waypoint_times=np.asarray(data["waypoint_times_s"], dtype=float),
            frame=str(data.get("frame", "enu")),
            method=str(data.get("method", "")),
            yaw_method=str(data.get("yaw_method", "")),
            metadata=dict(data.get("metadata", {})),
        )

    @classmethod
    def from_json(cls, text: str) -> Trajectory:
        return cls.from_dict(json.loads(text))
