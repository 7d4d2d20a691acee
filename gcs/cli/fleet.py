"""``gcs plan FLEET.yaml``: plan every vehicle of a fleet, print each and every pair's separation."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, TextIO

from gcs.cli.output import write_atomic
from gcs.errors import InfeasibleTrajectory
from gcs.exitcode import ExitCode

# Options of `gcs plan` that write one mission's files: not for a fleet (yet).
_SINGLE_ONLY = (("out", "--out"), ("csv", "--csv"), ("log", "--log"))


def _reach(v: dict[str, Any]) -> str:
    parts = [f"sysid {v['sysid']}"] if v["sysid"] is not None else []
    if v["connect"] is not None:
        parts.append(v["connect"])
    return ", ".join(parts)


def print_fleet_summary(info: dict[str, Any], out: TextIO) -> None:
    """The fleet summary for a person: a line per vehicle, per pair, and the fleet's closest approach."""
    n = len(info["vehicles"])
    sep = info["separation_m"]
    lines = [
        f"fleet     {info['fleet']}  ({info['source']}, frame {info['frame'].upper()}, {n} vehicle"
        f"{'s' if n != 1 else ''}, separation ≥ {sep:g} m)"
    ]
    width = max(len(v["id"]) for v in info["vehicles"])
    reach = max(len(_reach(v)) for v in info["vehicles"])
    for v in info["vehicles"]:
        feasible = "not checked" if v["feasible"] is None else str(v["feasible"])
        lines.append(
            f"vehicle   {v['id']:<{width}}  {_reach(v):<{reach}}  start {v['start_s']:8.3f} s  "
            f"duration {v['total_time_s']:8.3f} s  end {v['end_s']:8.3f} s  feasible {feasible}  "
            f"({v['mission']}, {v['method']})"
        )
    for r in info["resolved"] or []:
        moved = r["start_s_after"] - r["start_s_before"]
        what = f"delayed {moved:.3f} s" if moved > 0 else "unchanged"
        lines.append(f"resolved  {r['id']:<{width}}  start {r['start_s_before']:.3f} → "
                     f"{r['start_s_after']:.3f} s ({what})")  # fmt: skip
    for p in info["pairs"]:
        mark = "ok" if p["ok"] else "CONFLICT"
        lines.append(f"pair      {p['a']} – {p['b']}  min {p['min_distance_m']:8.3f} m at "
                     f"t={p['t_s']:8.3f} s  {mark}")  # fmt: skip
    if info["min_separation_m"] is None:
        lines.append("min separation  — (one vehicle)")
    else:
        a, b = info["min_separation_pair"]
        verdict = "ok" if not info["conflicts"] else f"CONFLICT: {len(info['conflicts'])} pair(s) too close"
        lines.append(f"min separation  {info['min_separation_m']:.3f} m  {a} – {b} at "
                     f"t={info['min_separation_t_s']:.3f} s (required {sep:g} m): {verdict}")  # fmt: skip
    out.write("\n".join(lines) + "\n")


def run_fleet(args: argparse.Namespace) -> int:
    """``gcs plan`` of a fleet file: exit 3 on a conflict or an infeasible vehicle (after the summary)."""
    from gcs.fleet import plan_fleet

    for attr, flag in _SINGLE_ONLY:
        if getattr(args, attr, None):
            sys.stderr.write(f"gcs plan: {flag} writes one mission's plan; not for a fleet file\n")
            return ExitCode.USAGE
    fp = plan_fleet(
        args.mission,
        method=args.method,
        scale=not args.no_scale,
        feasibility=not args.no_feasibility,
        resolve=args.resolve,
    )
    info = fp.summary()
    if args.plot:
        from gcs.fleet.plot import plot_fleet
        from gcs.plotting import save_figure

        fig = plot_fleet(fp)
        fmt = args.plot.suffix.lstrip(".").lower() or "png"
        write_atomic(args.plot, lambda tmp: save_figure(fig, tmp, fmt=fmt))
    if args.json:
        sys.stdout.write(json.dumps(info, allow_nan=False) + "\n")
    else:
        print_fleet_summary(info, sys.stdout)
    broken = [vp for vp in fp.vehicles if vp.plan.feasible is False]
    if broken:
        raise InfeasibleTrajectory(
            "; ".join(f"vehicle {vp.vehicle.id}: the trajectory breaks its limits (--no-scale): "
                      + "; ".join(vp.plan.violations) for vp in broken)
        )  # fmt: skip
    conflict = fp.conflict_error()
    if conflict is not None:
        raise conflict
    return ExitCode.OK
