"""The flight judged whole: the vehicle's reported position against what gcs commanded, in every phase.

Each phase gcs streams (``transfer`` to the start, the ``trajectory``, the ``hold`` of the final frame) is a
trajectory with the vehicle time at which its t = 0 applies. Every LOCAL_POSITION_NED that arrives during a
phase is compared with that phase's planned position at the message's own time (``time_boot_ms``): the
error of what the vehicle says it did, not of gcs's filtered copy of it, and without the link's delay in
it. A hold compares with the final frame whatever the time. The summary's ``rms_error_m`` / ``max_error_m``
are over all phases together; each phase has its own figures beside them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs.frames import vec_to_ned
from gcs.planning.trajectory import Trajectory


@dataclass
class _Phase:
    name: str
    traj: Trajectory
    tv0_s: float  # vehicle time at which the phase's trajectory time 0 applies
    final: bool  # the final frame whatever the time (a hold)
    errors_m: list[float] = field(default_factory=list)


class FlightJudge:
    def __init__(self) -> None:
        self.phases: list[_Phase] = []
        self._active: _Phase | None = None

    def begin(self, name: str, traj: Trajectory, tv0_s: float, *, final: bool = False) -> None:
        self._active = _Phase(name, traj, tv0_s, final)
        self.phases.append(self._active)

    def end(self) -> None:
        self._active = None

    def reference(self, t_vehicle_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The active phase's planned position and velocity (NED) at a vehicle time, or None outside the
        phases; a hold's is the final frame at rest."""
        p = self._active
        if p is None:
            return None
        tr = p.traj
        if p.final:
            return vec_to_ned(tr.position(tr.end_time), tr.frame), np.zeros(3)
        t = min(max(tr.start_time + t_vehicle_s - p.tv0_s, tr.start_time), tr.end_time)
        return vec_to_ned(tr.position(t), tr.frame), vec_to_ned(tr.position(t, 1), tr.frame)

    def reference_ned(self, t_vehicle_s: float) -> np.ndarray | None:
        ref = self.reference(t_vehicle_s)
        return None if ref is None else ref[0]

    def add(self, error_m: float) -> None:
        """One measured error, to the active phase."""
        if self._active is not None:
            self._active.errors_m.append(error_m)

    @property
    def active(self) -> str | None:
        return None if self._active is None else self._active.name

    def observe(self, t_vehicle_s: float, pos_ned_m: np.ndarray) -> float | None:
        """The error of one reported position (mission-origin NED), or None outside the phases."""
        ref = self.reference_ned(t_vehicle_s)
        if ref is None:
            return None
        err = float(np.linalg.norm(np.asarray(pos_ned_m) - ref))
        self.add(err)
        return err

    def all_errors(self) -> np.ndarray:
        return np.array([e for p in self.phases for e in p.errors_m])

    def totals(self) -> tuple[float, float]:
        """(RMS, max) over every phase, NaN when nothing was measured."""
        e = self.all_errors()
        if e.size == 0:
            return math.nan, math.nan
        return float(np.sqrt(np.mean(e**2))), float(np.max(e))

    def by_phase(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for p in self.phases:
            e = np.asarray(p.errors_m)
            row = out.setdefault(p.name, {"samples": 0, "rms_error_m": math.nan, "max_error_m": math.nan,
                                          "_sq": 0.0})  # fmt: skip
            if e.size:
                row["_sq"] += float(np.sum(e**2))
                row["samples"] += int(e.size)
                row["max_error_m"] = float(np.nanmax([row["max_error_m"], float(np.max(e))]))
                row["rms_error_m"] = math.sqrt(row["_sq"] / row["samples"])
        for row in out.values():
            row.pop("_sq")
        return out
