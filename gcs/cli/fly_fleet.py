"""``gcs fly FLEET.yaml``: a fleet file (docs/fleets.md) flown from this one process (gcs.offboard.fleet).

Planned first as ``gcs plan FLEET.yaml`` plans it (every vehicle's feasibility, every pair's separation in
continuous time): an infeasible vehicle or a conflict is exit 3 and nothing flies. A vehicle with
``connect`` is flown there (its ``sysid`` chosen on that link); one without is a bundled vehicle of instance
``sysid - 1`` (PX4 multi-instance: system id 1 + instance), started on the ground below its first waypoint.
The shared frame's origin is the fleet's ``home`` (else the bundled vehicle's default); every vehicle's
mission is placed about it through the vehicle's own GPS origin.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from gcs.exitcode import ExitCode


def run(args: argparse.Namespace, option_changes: dict[str, Any]) -> int:
    from gcs.errors import PlanningError
    from gcs.fleet.planner import plan_fleet
    from gcs.flightlog import LogFolder
    from gcs.fly_api import FlyUsageError
    from gcs.offboard.fleet import FleetFlightOptions, FleetMember, fly_fleet

    if args.connect is not None or args.sysid is not None:
        raise FlyUsageError("a fleet names each vehicle's link in its file (connect, sysid): --connect and "
                            "--sysid are for one vehicle")  # fmt: skip
    if args.live is not None or args.upload_mission or args.vehicle is not None:
        raise FlyUsageError("--live, --upload-mission and --vehicle fly one vehicle; a fleet's vehicles "
                            "name their vehicle files in their missions")  # fmt: skip
    try:
        fp = plan_fleet(args.mission)
    except PlanningError as exc:
        sys.stderr.write(f"gcs fly: {exc}\n")
        return ExitCode.UNPLANNABLE
    conflict = fp.conflict_error()
    if conflict is not None:
        sys.stderr.write(f"gcs fly: {conflict}; nothing flies\n")
        return ExitCode.UNPLANNABLE
    if fp.feasible is False:
        bad = [vp.vehicle.id for vp in fp.vehicles if vp.plan.feasible is False]
        sys.stderr.write(f"gcs fly: {', '.join(bad)}: the plan exceeds its limits (gcs plan says where); "
                         "nothing flies\n")  # fmt: skip
        return ExitCode.UNPLANNABLE
    members = []
    for vp in fp.vehicles:
        v = vp.vehicle
        if v.offset_m[2] != 0.0:
            raise FlyUsageError(f"vehicle {v.id}: a vertical offset is not flown (the mission's heights are "
                                "above the ground its vehicle arms on): put it in the mission")  # fmt: skip
        bundled = v.connect is None
        instance = (v.sysid or 1) - 1 if bundled else 0
        members.append(FleetMember(v.id, vp.plan, vp.start_s, link=v.connect, sysid=v.sysid,
                                   instance=instance, offset_m=(v.offset_m[0], v.offset_m[1])))  # fmt: skip
    home = fp.fleet.home
    lockstep = args.lockstep == "on"
    if math.isinf(args.sim_speed) and not lockstep:
        raise FlyUsageError("--sim-speed max is for bundled vehicles in lockstep")
    options = FleetFlightOptions(
        on_fault=args.on_fault, origin_geo=None if home is None else (home.lat_deg, home.lon_deg, home.alt_m),
        speed=args.sim_speed, lockstep=lockstep, changes=option_changes,
    )  # fmt: skip
    log = args.log or LogFolder(Path("flights")).new_log(fp.fleet.name)
    say = None if args.quiet else _say
    summary = fly_fleet(members, options, log_path=str(log), progress=say)
    info = summary.as_dict()
    if args.json:
        sys.stdout.write(json.dumps(info) + "\n")
    else:
        _print(info)
    return int(summary.exit_code)


def _say(line: str) -> None:
    sys.stderr.write(line + "\n")
    sys.stderr.flush()


def _print(info: dict[str, Any]) -> None:
    out = [f"result    {info['result']}"]
    for v in info["vehicles"]:
        rms, peak = v.get("rms_error_m", math.nan), v.get("max_error_m", math.nan)
        landed = v.get("landing_error_m", math.nan)
        end = f"landed {landed * 100:.1f} cm from its end" if landed == landed else ""
        out.append(
            f"  {v['id']:8} {v['result'][:70]:70} RMS {rms * 100:5.1f} cm  max {peak * 100:5.1f} cm  {end}"
        )
    d = info["min_separation_flown_m"]
    if d == d:
        a, b = info["min_separation_pair"]
        out.append(f"separation flown: {d:.2f} m at its closest ({a} and {b}, fleet time "
                   f"{info['min_separation_t_s']:.2f} s)")  # fmt: skip
    if info["first_fault"]:
        out.append(f"first fault: {info['first_fault']} (--on-fault {info['on_fault']})")
    out.append(f"log       {info['log']}")
    sys.stdout.write("\n".join(out) + "\n")
