"""Plan a fleet: every vehicle's mission as ``gcs plan`` plans it, then every pair's separation.

Each vehicle is planned by :func:`gcs.plan` (its feasibility checked, time scaled, its fence enforced)
in its mission's frame, then placed in the fleet: translated by its offset, shifted to its start
(:func:`gcs.fleet.separation.placed`). Every pair's closest approach is computed exactly
(:func:`gcs.fleet.separation.separation`); one closer than the fleet's ``separation_m`` is a conflict.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from gcs.errors import InfeasibleTrajectory, PlanningError
from gcs.fleet.loader import load_fleet
from gcs.fleet.model import Fleet, FleetVehicle
from gcs.fleet.resolve import DelayResolution, resolve_delay
from gcs.fleet.separation import Separation, placed, separation
from gcs.plan_api import Plan, plan
from gcs.planning.trajectory import Trajectory

SEPARATION_TOLERANCE_M = 1.0e-9  # closer than separation_m by less than this is rounding, not a conflict


class SeparationConflict(PlanningError):
    """Two vehicles of the fleet come closer than its ``separation_m`` (exit 3, as an infeasible plan)."""

    def __init__(self, pair: PairReport, separation_m: float) -> None:
        self.pair = pair
        s = pair.separation
        super().__init__(
            f"vehicles {pair.a} and {pair.b} come {s.min_distance_m:.3f} m apart at t={s.t_s:.3f} s "
            f"(fleet time), closer than the fleet's separation_m {separation_m:g} m "
            "(try --resolve delay, or change start_s or offset)"
        )


@dataclass(frozen=True)
class VehiclePlan:
    """One vehicle's plan and its flight: the trajectory in fleet time and the shared frame."""

    vehicle: FleetVehicle
    plan: Plan
    flight: Trajectory
    start_s: float  # the start flown (the file's, or --resolve delay's)

    def summary(self) -> dict[str, Any]:
        """The vehicle's ``gcs plan --json`` object with its ``id``, ``sysid``, ``connect``, ``start_s``,
        ``end_s`` (fleet time) and ``offset_m``."""
        v = self.vehicle
        return {
            "id": v.id,
            "sysid": v.sysid,
            "connect": v.connect,
            "start_s": self.start_s,
            "end_s": self.flight.end_time,
            "offset_m": list(v.offset_m),
            **self.plan.summary(),
        }


@dataclass(frozen=True)
class PairReport:
    """The closest approach of vehicles ``a`` and ``b`` (ids) and whether it keeps the separation."""

    a: str
    b: str
    separation: Separation
    ok: bool

    def summary(self) -> dict[str, Any]:
        s = self.separation
        return {
            "a": self.a,
            "b": self.b,
            "min_distance_m": s.min_distance_m,
            "t_s": s.t_s,
            "pos_a_m": list(s.pos_a_m),
            "pos_b_m": list(s.pos_b_m),
            "flying_min_distance_m": s.flying_min_distance_m,
            "flying_t_s": s.flying_t_s,
            "ok": self.ok,
        }


@dataclass(frozen=True)
class FleetPlan:
    """A planned fleet: each vehicle's plan and every pair's separation (``resolution``: what
    ``--resolve delay`` changed, None when not asked)."""

    fleet: Fleet
    vehicles: tuple[VehiclePlan, ...]
    pairs: tuple[PairReport, ...]
    resolution: DelayResolution | None = None

    @property
    def closest(self) -> PairReport | None:
        """The pair that comes closest (None: a fleet of one)."""
        return min(self.pairs, key=lambda p: p.separation.min_distance_m, default=None)

    @property
    def conflicts(self) -> list[PairReport]:
        return [p for p in self.pairs if not p.ok]

    @property
    def feasible(self) -> bool | None:
        """Every vehicle's plan meets its limits (None: not checked)."""
        values = [vp.plan.feasible for vp in self.vehicles]
        if any(v is None for v in values):
            return None
        return all(values)

    def conflict_error(self) -> SeparationConflict | None:
        """The error for the closest conflicting pair, None when every pair keeps the separation."""
        bad = self.conflicts
        if not bad:
            return None
        worst = min(bad, key=lambda p: p.separation.min_distance_m)
        return SeparationConflict(worst, self.fleet.separation_m)

    def summary(self) -> dict[str, Any]:
        """JSON-compatible: what ``gcs plan FLEET.yaml --json`` prints (docs/fleets.md)."""
        closest = self.closest
        res = self.resolution
        return {
            "fleet": self.fleet.name,
            "source": self.fleet.source,
            "frame": self.fleet.frame,
            "separation_m": self.fleet.separation_m,
            "feasible": self.feasible,
            "vehicles": [vp.summary() for vp in self.vehicles],
            "pairs": [p.summary() for p in self.pairs],
            "min_separation_m": closest.separation.min_distance_m if closest else None,
            "min_separation_pair": [closest.a, closest.b] if closest else None,
            "min_separation_t_s": closest.separation.t_s if closest else None,
            "conflicts": [[p.a, p.b] for p in self.conflicts],
            "resolved": None
            if res is None
            else [
                {"id": c.id, "start_s_before": c.start_s_before, "start_s_after": c.start_s_after}
                for c in res.changes
            ],
        }


def plan_vehicle(vehicle: FleetVehicle, *, method: str | None, scale: bool, feasibility: bool) -> Plan:
    """:func:`gcs.plan` of the vehicle's mission; a PlanningError names the vehicle."""
    try:
        return plan(vehicle.mission, method=method, scale=scale, feasibility=feasibility)
    except InfeasibleTrajectory as exc:
        raise InfeasibleTrajectory(f"vehicle {vehicle.id}: {exc}") from exc
    except PlanningError as exc:
        raise PlanningError(f"vehicle {vehicle.id}: {exc}") from exc


def pair_reports(fleet: Fleet, flights: list[Trajectory]) -> tuple[PairReport, ...]:
    """Every pair (i < j, in the fleet's order) with its separation."""
    out = []
    for i, j in itertools.combinations(range(len(flights)), 2):
        sep = separation(flights[i], flights[j])
        ok = sep.min_distance_m >= fleet.separation_m - SEPARATION_TOLERANCE_M
        out.append(PairReport(fleet.vehicles[i].id, fleet.vehicles[j].id, sep, ok))
    return tuple(out)


def plan_fleet(
    fleet: str | Path | Fleet,
    *,
    method: str | None = None,
    scale: bool = True,
    feasibility: bool = True,
    resolve: Literal["delay"] | None = None,
) -> FleetPlan:
    """Plan every vehicle of ``fleet`` (a fleet file or a Fleet) and every pair's separation.

    ``method``, ``scale``, ``feasibility`` as for :func:`gcs.plan`, for every vehicle. ``resolve="delay"``
    delays starts to clear conflicts (:func:`gcs.fleet.resolve.resolve_delay`; ``UnresolvedConflict`` when
    it cannot). Conflicts left are reported (``conflicts``, ``conflict_error()``), not raised.
    """
    f = fleet if isinstance(fleet, Fleet) else load_fleet(fleet)
    plans = [plan_vehicle(v, method=method, scale=scale, feasibility=feasibility) for v in f.vehicles]
    starts = [v.start_s for v in f.vehicles]
    resolution = None
    if resolve == "delay":
        resolution = resolve_delay(
            [v.id for v in f.vehicles],
            [p.trajectory for p in plans],
            starts,
            [v.offset_m for v in f.vehicles],
            f.separation_m,
        )
        starts = list(resolution.starts_s)
    elif resolve is not None:
        raise ValueError(f"unknown resolve strategy {resolve!r} (expected 'delay')")
    flights = [placed(p.trajectory, s, v.offset_m) for p, s, v in zip(plans, starts, f.vehicles, strict=True)]
    vehicles = tuple(
        VehiclePlan(v, p, fl, s) for v, p, fl, s in zip(f.vehicles, plans, flights, starts, strict=True)
    )
    return FleetPlan(f, vehicles, pair_reports(f, flights), resolution)
